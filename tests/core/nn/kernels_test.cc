// The SIMD convolution paths against the portable one, and the choice of path.
#include "core/nn/kernels.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/nn/internal/kernel_choice.h"
#include "core/nn/layers.h"
#include "core/nn/model.h"

namespace robotteam::nn {
namespace {

using ::testing::HasSubstr;

TEST(ChooseKernelPathTest, AutoTakesTheWidestTheCpuHas) {
  EXPECT_EQ(*ChooseKernelPath("", {.avx2 = true, .fma = true, .avx512f = true}),
            KernelPath::kAvx512);
  EXPECT_EQ(*ChooseKernelPath("auto", {.avx2 = true, .fma = true}), KernelPath::kAvx2);
  EXPECT_EQ(*ChooseKernelPath("auto", {}), KernelPath::kPortable);
  EXPECT_EQ(*ChooseKernelPath("avx2", {.avx2 = true, .fma = true, .avx512f = true}),
            KernelPath::kAvx2);
  EXPECT_EQ(*ChooseKernelPath("portable", {.avx2 = true, .fma = true}), KernelPath::kPortable);
}

TEST(ChooseKernelPathTest, ForcingAMissingInstructionSetNamesIt) {
  StatusOr<KernelPath> p = ChooseKernelPath("avx512", {.avx2 = true, .fma = true});
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(p.status().message(),
            "ROBOTTEAM_NN_KERNELS=avx512: this CPU lacks AVX-512F (it has AVX2, FMA)");
  p = ChooseKernelPath("avx2", {.avx2 = true});
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().message(), "ROBOTTEAM_NN_KERNELS=avx2: this CPU lacks FMA (it has AVX2)");
  p = ChooseKernelPath("avx2", {});
  EXPECT_THAT(p.status().message(), HasSubstr("lacks AVX2 (it has none of AVX2, FMA, AVX-512F)"));
}

TEST(ChooseKernelPathTest, UnknownValueIsInvalid) {
  StatusOr<KernelPath> p = ChooseKernelPath("sse", CpuFeatures::Detect());
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.status().message(),
            "ROBOTTEAM_NN_KERNELS=sse: not one of auto, avx512, avx2, portable");
}

TEST(ChooseKernelPathTest, ThisProcessConfiguresFromTheEnvironment) {
  // CTest runs this binary without ROBOTTEAM_NN_KERNELS, or with a value this CPU has.
  EXPECT_TRUE(ConfigureKernels().ok());
  EXPECT_EQ(ActiveKernelPath(), *ChooseKernelPath(std::getenv("ROBOTTEAM_NN_KERNELS") == nullptr
                                                      ? ""
                                                      : std::getenv("ROBOTTEAM_NN_KERNELS"),
                                                  CpuFeatures::Detect()));
}

// Runs the test body's convolutions on one path; skips if this CPU lacks it.
class KernelPathTest : public ::testing::TestWithParam<KernelPath> {
 protected:
  void SetUp() override {
    const CpuFeatures cpu = CpuFeatures::Detect();
    if (!ChooseKernelPath(KernelPathName(GetParam()), cpu).ok()) {
      GTEST_SKIP() << "this CPU (" << cpu.ToString() << ") cannot run the "
                   << KernelPathName(GetParam()) << " kernels";
    }
    internal::OverrideKernelPathForTesting(GetParam());
  }
  void TearDown() override { internal::OverrideKernelPathForTesting(std::nullopt); }
};

template <typename T>
std::vector<T> Random(size_t n, std::mt19937_64& rng, double zero_fraction = 0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_real_distribution<double> z(0.0, 1.0);
  std::vector<T> v(n);
  for (T& x : v) x = z(rng) < zero_fraction ? T(0) : static_cast<T>(u(rng));
  return v;
}

template <typename To, typename From>
std::vector<To> Cast(const std::vector<From>& v) {
  return std::vector<To>(v.begin(), v.end());
}

std::vector<double> Abs(std::vector<double> v) {
  for (double& x : v) x = std::abs(x);
  return v;
}

// The largest |a - b| / magnitude over the elements, where magnitude[i] is the sum of the
// absolute values of the terms that make element i: the scale of float's rounding error for a
// sum in any order (the stated tolerance is 1e-5 of it).
double WorstError(const std::vector<float>& a, const std::vector<double>& b,
                  const std::vector<double>& magnitude) {
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]) / std::max(magnitude[i], 1e-30));
  }
  return worst;
}

struct Case {
  Conv3dShape shape;
  int batch;
};

// Every kind of border and channel count the kernels tile differently: narrower than a vector,
// a vector and one more, the wide tiles, a 1-cell volume, an empty batch.
const Case kCases[] = {
    {{2, 32, 3, 3, 5}, 7},  {{32, 64, 3, 3, 5}, 9},  {{17, 32, 3, 3, 5}, 5},
    {{64, 32, 3, 3, 5}, 3}, {{3, 7, 2, 4, 3}, 4},    {{5, 17, 3, 3, 5}, 6},
    {{9, 70, 3, 3, 5}, 2},  {{33, 33, 1, 1, 1}, 13}, {{4, 16, 2, 2, 6}, 1},
    {{8, 8, 3, 3, 5}, 0},   {{1, 1, 3, 1, 2}, 3},
};

TEST_P(KernelPathTest, ForwardAndBackwardMatchDoublePrecision) {
  std::mt19937_64 rng(7);
  for (const Case& c : kCases) {
    SCOPED_TRACE("shape " + std::to_string(c.shape.in_channels) + "->" +
                 std::to_string(c.shape.out_channels) + " over " +
                 std::to_string(c.shape.levels) + "x" + std::to_string(c.shape.rows) + "x" +
                 std::to_string(c.shape.cols) + ", batch " + std::to_string(c.batch));
    Conv3d<float> f(c.shape);
    Conv3d<double> d(c.shape);  // always the portable path
    const auto in = Random<double>(static_cast<size_t>(c.batch * f.input_size()), rng, 0.3);
    const auto k = Random<double>(static_cast<size_t>(c.shape.kernel_size()), rng);
    const auto b = Random<double>(static_cast<size_t>(c.shape.out_channels), rng);
    const auto dy = Random<double>(static_cast<size_t>(c.batch * f.output_size()), rng);

    std::vector<double> dscratch(static_cast<size_t>(d.ScratchSize(c.batch)));
    // The results in double, and the same over absolute values: the magnitudes.
    auto reference = [&](const std::vector<double>& in, const std::vector<double>& k,
                         const std::vector<double>& b, const std::vector<double>& dy,
                         std::vector<double>* y, std::vector<double>* dk, std::vector<double>* db,
                         std::vector<double>* dx) {
      y->resize(dy.size());
      dk->resize(k.size());
      db->resize(b.size());
      dx->resize(in.size());
      d.Forward(in.data(), c.batch, k.data(), b.data(), y->data(), dscratch.data());
      d.Backward(in.data(), dy.data(), c.batch, k.data(), dk->data(), db->data(), dx->data(),
                 dscratch.data());
    };
    std::vector<double> y, dk, db, dx, my, mdk, mdb, mdx;
    reference(in, k, b, dy, &y, &dk, &db, &dx);
    reference(Abs(in), Abs(k), Abs(b), Abs(dy), &my, &mdk, &mdb, &mdx);

    const auto inf = Cast<float>(in), kf = Cast<float>(k), bf = Cast<float>(b), dyf = Cast<float>(dy);
    // Outputs start as NaN: every element must be written.
    std::vector<float> yf(y.size(), NAN), dkf(k.size(), NAN), dbf(b.size(), NAN),
        dxf(in.size(), NAN);
    std::vector<float> scratch(static_cast<size_t>(f.ScratchSize(c.batch)));
    f.Forward(inf.data(), c.batch, kf.data(), bf.data(), yf.data(), scratch.data());
    f.Backward(inf.data(), dyf.data(), c.batch, kf.data(), dkf.data(), dbf.data(), dxf.data(),
               scratch.data());
    EXPECT_LT(WorstError(yf, y, my), 1e-5);
    EXPECT_LT(WorstError(dxf, dx, mdx), 1e-5);
    EXPECT_LT(WorstError(dkf, dk, mdk), 1e-5);
    EXPECT_LT(WorstError(dbf, db, mdb), 1e-5);

    // The same inputs give bit-equal outputs; the fused ReLU is max(0, output) exactly.
    std::vector<float> again(yf.size()), rectified(yf.size(), NAN);
    f.Forward(inf.data(), c.batch, kf.data(), bf.data(), again.data(), scratch.data());
    EXPECT_EQ(again, yf);
    f.Forward(inf.data(), c.batch, kf.data(), bf.data(), rectified.data(), scratch.data(),
              /*relu=*/true);
    for (float& v : again) v = std::max(v, 0.0f);
    EXPECT_EQ(rectified, again);
  }
}

TEST_P(KernelPathTest, DenseLayersMatchDoublePrecision) {
  std::mt19937_64 rng(9);
  struct DenseCase {
    int in, out, batch;
  };
  // The paper's hidden and output layers, a per-cell head's (rows = cells x samples), widths
  // around a vector, an empty batch.
  for (const DenseCase& c : {DenseCase{2880, 256, 9}, DenseCase{256, 90, 33}, DenseCase{64, 32, 90},
                             DenseCase{32, 2, 45}, DenseCase{7, 13, 5}, DenseCase{17, 16, 1},
                             DenseCase{5, 3, 0}}) {
    SCOPED_TRACE("dense " + std::to_string(c.in) + "->" + std::to_string(c.out) + ", batch " +
                 std::to_string(c.batch));
    Dense<float> f(c.in, c.out);
    Dense<double> d(c.in, c.out);
    const auto x = Random<double>(static_cast<size_t>(c.batch) * c.in, rng, 0.5);
    const auto w = Random<double>(static_cast<size_t>(c.in) * c.out, rng);
    const auto b = Random<double>(static_cast<size_t>(c.out), rng);
    const auto dy = Random<double>(static_cast<size_t>(c.batch) * c.out, rng);
    auto reference = [&](const std::vector<double>& x, const std::vector<double>& w,
                         const std::vector<double>& b, const std::vector<double>& dy,
                         std::vector<double>* y, std::vector<double>* dw, std::vector<double>* dx) {
      y->resize(dy.size());
      dw->resize(w.size());
      dx->resize(x.size());
      std::vector<double> db(b.size());
      d.Forward(x.data(), c.batch, w.data(), b.data(), y->data());
      d.Backward(x.data(), dy.data(), c.batch, w.data(), dw->data(), db.data(), dx->data());
    };
    std::vector<double> y, dw, dx, my, mdw, mdx;
    reference(x, w, b, dy, &y, &dw, &dx);
    reference(Abs(x), Abs(w), Abs(b), Abs(dy), &my, &mdw, &mdx);
    const auto xf = Cast<float>(x), wf = Cast<float>(w), bf = Cast<float>(b), dyf = Cast<float>(dy);
    std::vector<float> yf(y.size(), NAN), dwf(w.size(), NAN), dbf(b.size(), NAN), dxf(x.size(), NAN);
    f.Forward(xf.data(), c.batch, wf.data(), bf.data(), yf.data());
    f.Backward(xf.data(), dyf.data(), c.batch, wf.data(), dwf.data(), dbf.data(), dxf.data());
    EXPECT_LT(WorstError(yf, y, my), 1e-5);
    EXPECT_LT(WorstError(dwf, dw, mdw), 1e-5);
    EXPECT_LT(WorstError(dxf, dx, mdx), 1e-5);
  }
}

TEST_P(KernelPathTest, BackwardWithoutInputGradientStillWritesTheKernelGradient) {
  std::mt19937_64 rng(3);
  const Conv3dShape shape{2, 32, 3, 3, 5};
  Conv3d<float> f(shape);
  const int batch = 40;  // more than one of the kernel gradient's sample chunks on a wide layer
  // Values in [0, 1): each gradient element's magnitude is then its value.
  std::vector<float> in(static_cast<size_t>(batch * f.input_size()));
  std::vector<float> k(static_cast<size_t>(shape.kernel_size()));
  std::vector<float> dy(static_cast<size_t>(batch * f.output_size()));
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (auto* v : {&in, &k, &dy}) {
    for (float& x : *v) x = u(rng);
  }
  std::vector<float> dk(k.size(), NAN), db(32, NAN), scratch(f.ScratchSize(batch));
  f.Backward(in.data(), dy.data(), batch, k.data(), dk.data(), db.data(), nullptr,
             scratch.data());
  internal::OverrideKernelPathForTesting(KernelPath::kPortable);
  std::vector<float> ref_dk(k.size()), ref_db(32);
  f.Backward(in.data(), dy.data(), batch, k.data(), ref_dk.data(), ref_db.data(), nullptr,
             scratch.data());
  EXPECT_LT(WorstError(dk, Cast<double>(ref_dk), Cast<double>(ref_dk)), 1e-5);
}

TEST_P(KernelPathTest, ModelTrainingStepMatchesThePortablePath) {
  // The default search's network: per-cell head and global context over 17 input channels.
  Architecture arch = Architecture::ForWorkspace(WorkspaceSpec::Default(), 15);
  arch.conv_channels = {32, 32, 32};
  arch.dense_units = {32};
  arch.head = Head::kPerCell;
  arch.global_context = true;
  for (const Architecture& a : {Architecture::ForWorkspace(WorkspaceSpec::Default()), arch}) {
    SCOPED_TRACE(a.ToString());
    StatusOr<Model> created = Model::Create(a, 5);
    ASSERT_TRUE(created.ok());
    Model fast = *created, portable = *created;
    fast.set_threads(2);
    portable.set_threads(2);
    std::mt19937_64 data_rng(11);
    const int batch = 33;
    const auto x = Random<float>(static_cast<size_t>(batch * fast.input_size()), data_rng, 0.5);
    std::vector<int> targets(batch);
    for (int& t : targets) t = static_cast<int>(data_rng() % 90);
    std::mt19937_64 r1(1), r2(1);
    const double loss_fast = fast.ComputeGradients(x.data(), targets.data(), batch, r1);
    internal::OverrideKernelPathForTesting(KernelPath::kPortable);
    const double loss_portable = portable.ComputeGradients(x.data(), targets.data(), batch, r2);
    internal::OverrideKernelPathForTesting(GetParam());
    EXPECT_NEAR(loss_fast, loss_portable, 1e-5 * std::abs(loss_portable));
    const auto g1 = fast.flat_gradients(), g2 = portable.flat_gradients();
    double worst = 0, scale = 0;
    for (size_t i = 0; i < g2.size(); ++i) scale = std::max(scale, double{std::abs(g2[i])});
    for (size_t i = 0; i < g2.size(); ++i) worst = std::max(worst, double{std::abs(g1[i] - g2[i])});
    EXPECT_LT(worst, 1e-5 * scale);
  }
}

INSTANTIATE_TEST_SUITE_P(Paths, KernelPathTest,
                         ::testing::Values(KernelPath::kAvx2, KernelPath::kAvx512),
                         [](const auto& info) { return std::string(KernelPathName(info.param)); });

}  // namespace
}  // namespace robotteam::nn
