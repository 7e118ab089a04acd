#include <algorithm>
#include <cmath>
#include <functional>
#include <numeric>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "core/nn/layers.h"

namespace robotteam::nn {
namespace {

std::vector<double> RandomVector(size_t n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = u(rng);
  return v;
}

// As in conv3d_test.cc: elementwise relative error against central differences, floored.
double MaxRelativeError(std::vector<double>& x, const std::vector<double>& analytic,
                        const std::function<double()>& f) {
  const double h = 1e-6;
  double worst = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const double saved = x[i];
    x[i] = saved + h;
    const double plus = f();
    x[i] = saved - h;
    const double minus = f();
    x[i] = saved;
    const double numeric = (plus - minus) / (2 * h);
    const double denom = std::max({std::abs(numeric), std::abs(analytic[i]), 1e-4});
    worst = std::max(worst, std::abs(numeric - analytic[i]) / denom);
  }
  return worst;
}

TEST(NnDenseTest, GradientsMatchFiniteDifferences) {
  Dense<double> dense(5, 4);
  const int batch = 3;
  std::mt19937_64 rng(1);
  std::vector<double> x = RandomVector(batch * 5, rng), w = RandomVector(20, rng),
                      b = RandomVector(4, rng), r = RandomVector(batch * 4, rng);
  std::vector<double> y(batch * 4);
  auto loss = [&] {
    dense.Forward(x.data(), batch, w.data(), b.data(), y.data());
    return std::inner_product(r.begin(), r.end(), y.begin(), 0.0);
  };
  std::vector<double> dw(w.size()), db(b.size()), dx(x.size());
  dense.Backward(x.data(), r.data(), batch, w.data(), dw.data(), db.data(), dx.data());
  EXPECT_LT(MaxRelativeError(x, dx, loss), 1e-4);
  EXPECT_LT(MaxRelativeError(w, dw, loss), 1e-4);
  EXPECT_LT(MaxRelativeError(b, db, loss), 1e-4);
}

// The sparse path (rows of zero inputs skipped) must give what the GEMM gives. 75 outputs: the
// 64-, 16-wide blocks and a remainder of the accumulation kernel.
TEST(NnDenseTest, SparsePathSkippingZerosMatchesTheGemm) {
  Dense<float> dense(37, 75);
  std::mt19937_64 rng(2);
  std::vector<float> x(4 * 37), w(37 * 75), b(75);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (float& v : x) v = std::max(0.0f, u(rng));  // about half zeros, as after a ReLU
  for (float& v : w) v = u(rng);
  for (float& v : b) v = u(rng);
  std::vector<float> gemm(4 * 75), sparse(4 * 75);
  dense.Forward(x.data(), 4, w.data(), b.data(), gemm.data());
  dense.ForwardSparse(x.data(), 4, w.data(), b.data(), sparse.data());
  for (int i = 0; i < 4 * 75; ++i) EXPECT_NEAR(sparse[i], gemm[i], 1e-5) << i;
}

TEST(NnReluTest, BackwardMatchesFiniteDifferences) {
  std::mt19937_64 rng(3);
  std::vector<double> x = RandomVector(50, rng), r = RandomVector(50, rng);
  for (double& v : x) v += v >= 0 ? 0.1 : -0.1;  // away from the kink, where FD is undefined
  std::vector<double> y(50);
  auto loss = [&] {
    y = x;
    ReluForward(y.data(), 50);
    return std::inner_product(r.begin(), r.end(), y.begin(), 0.0);
  };
  loss();
  std::vector<double> g = r;
  ReluBackward(y.data(), g.data(), 50);
  EXPECT_LT(MaxRelativeError(x, g, loss), 1e-4);
  loss();
  for (int i = 0; i < 50; ++i) EXPECT_EQ(y[i], std::max(x[i], 0.0));
}

TEST(NnSoftmaxCrossEntropyTest, LossOfUniformLogitsIsLogOfTheClassCount) {
  std::vector<float> logits(2 * 6, 0.0f), probs(12);
  const int targets[2] = {0, 5};
  const float sum = SoftmaxCrossEntropyForward(logits.data(), 2, 6, targets, nullptr, probs.data());
  EXPECT_NEAR(sum, 2 * std::log(6.0f), 1e-5);
  for (float p : probs) EXPECT_NEAR(p, 1.0f / 6, 1e-6);
  // Masked to 3 valid actions, the target's share is 1/3.
  const uint8_t masks[12] = {1, 0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1};
  const float masked = SoftmaxCrossEntropyForward(logits.data(), 2, 6, targets, masks, probs.data());
  EXPECT_NEAR(masked, 2 * std::log(3.0f), 1e-5);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(probs[i] == 0.0f, masks[i] == 0) << i;
}

TEST(NnSoftmaxCrossEntropyTest, GradientMatchesFiniteDifferencesWithAndWithoutMask) {
  const int batch = 3, classes = 7;
  std::mt19937_64 rng(4);
  std::vector<double> z = RandomVector(batch * classes, rng);
  for (double& v : z) v *= 3;
  const int targets[batch] = {2, 0, 6};
  std::vector<uint8_t> mask(batch * classes, 1);
  mask[1] = mask[3] = mask[8] = mask[19] = 0;  // never a target (2, 7 + 0, 14 + 6)
  for (const uint8_t* m : {static_cast<const uint8_t*>(nullptr), static_cast<const uint8_t*>(mask.data())}) {
    std::vector<double> probs(z.size());
    auto loss = [&] {
      return SoftmaxCrossEntropyForward(z.data(), batch, classes, targets, m, probs.data()) / batch;
    };
    loss();
    std::vector<double> g(z.size());
    SoftmaxCrossEntropyBackward(probs.data(), batch, classes, targets, 1.0 / batch, g.data());
    EXPECT_LT(MaxRelativeError(z, g, loss), 1e-4);
    if (m != nullptr) {
      EXPECT_EQ(g[1], 0.0);  // invalid actions get no gradient
      EXPECT_EQ(g[19], 0.0);
    }
  }
}

TEST(NnSoftmaxTest, MaskedSoftmaxGivesZeroToInvalidAndSumsToOne) {
  std::vector<float> logits = {3.0f, -1.0f, 40.0f, 0.5f, 2.0f};
  const uint8_t mask[5] = {1, 1, 0, 1, 0};
  std::vector<float> p(5);
  Softmax(logits.data(), 5, mask, p.data());
  EXPECT_EQ(p[2], 0.0f);
  EXPECT_EQ(p[4], 0.0f);
  EXPECT_NEAR(p[0] + p[1] + p[3], 1.0f, 1e-6);
  EXPECT_GT(p[0], p[3]);
  const uint8_t none[5] = {0, 0, 0, 0, 0};
  Softmax(logits.data(), 5, none, p.data());
  for (float v : p) EXPECT_EQ(v, 0.0f);
  // In place, unmasked, with logits large enough to overflow a naive exp.
  std::vector<float> big = {1000.0f, 1000.0f};
  Softmax(big.data(), 2, nullptr, big.data());
  EXPECT_FLOAT_EQ(big[0], 0.5f);
}

TEST(NnDropoutTest, KeepsTheExpectedFractionScaledAndIsSeeded) {
  const int64_t n = 100001;  // odd: the last element uses half a draw
  std::vector<uint8_t> keep(n), again(n);
  std::mt19937_64 rng(5), rng2(5);
  DropoutMask(n, 0.3f, rng, keep.data());
  DropoutMask(n, 0.3f, rng2, again.data());
  EXPECT_EQ(keep, again);
  const double kept = std::accumulate(keep.begin(), keep.end(), 0.0) / n;
  EXPECT_NEAR(kept, 0.7, 0.01);
  std::vector<float> x(n, 2.0f);
  DropoutApply(keep.data(), 0.3f, x.data(), n);
  for (int64_t i = 0; i < 1000; ++i) EXPECT_FLOAT_EQ(x[i], keep[i] ? 2.0f / 0.7f : 0.0f);
  // Rate 0 keeps everything and leaves the engine untouched.
  std::mt19937_64 untouched(9), reference(9);
  DropoutMask(n, 0.0f, untouched, keep.data());
  EXPECT_EQ(untouched(), reference());
  EXPECT_TRUE(std::all_of(keep.begin(), keep.end(), [](uint8_t k) { return k == 1; }));
}

}  // namespace
}  // namespace robotteam::nn
