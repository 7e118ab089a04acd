#include <algorithm>
#include <cmath>
#include <functional>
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

// The largest elementwise relative error between an analytic gradient and central differences
// of f with respect to x. The floor keeps entries whose true value is ~0 from dividing roundoff
// by roundoff; losses here are O(1), so it is far above the differencing noise (~1e-10).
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

// The documented formula, written out directly: channels-last volumes, DHWIO kernel.
std::vector<double> NaiveConv(const Conv3dShape& s, const std::vector<double>& in, int batch,
                              const std::vector<double>& k, const std::vector<double>& b) {
  std::vector<double> out(static_cast<size_t>(batch) * s.positions() * s.out_channels);
  for (int n = 0; n < batch; ++n)
    for (int l = 0; l < s.levels; ++l)
      for (int r = 0; r < s.rows; ++r)
        for (int c = 0; c < s.cols; ++c)
          for (int o = 0; o < s.out_channels; ++o) {
            double sum = b[o];
            for (int dl = -1; dl <= 1; ++dl)
              for (int dr = -1; dr <= 1; ++dr)
                for (int dc = -1; dc <= 1; ++dc) {
                  const int ll = l + dl, rr = r + dr, cc = c + dc;
                  if (ll < 0 || ll >= s.levels || rr < 0 || rr >= s.rows || cc < 0 ||
                      cc >= s.cols)
                    continue;
                  for (int i = 0; i < s.in_channels; ++i) {
                    const size_t src =
                        ((static_cast<size_t>(n) * s.positions() + (ll * s.rows + rr) * s.cols +
                          cc) *
                         s.in_channels) +
                        i;
                    const size_t w = ((((dl + 1) * 3 + (dr + 1)) * 3 + (dc + 1)) *
                                          static_cast<size_t>(s.in_channels) +
                                      i) *
                                         s.out_channels +
                                     o;
                    sum += in[src] * k[w];
                  }
                }
            out[(static_cast<size_t>(n) * s.positions() + (l * s.rows + r) * s.cols + c) *
                    s.out_channels +
                o] = sum;
          }
  return out;
}

// Both paths, GEMM and sparse, on volumes with every kind of border; 70 output channels cover
// the sparse kernel's 32-, 16-wide blocks and remainder (for double).
TEST(NnConv3dTest, ForwardMatchesTheDirectFormulaOnSeveralVolumes) {
  std::mt19937_64 rng(1);
  for (Conv3dShape s : {Conv3dShape{3, 2, 2, 3, 4}, Conv3dShape{2, 70, 3, 3, 5},
                        Conv3dShape{1, 1, 1, 1, 1}, Conv3dShape{4, 3, 1, 2, 7}}) {
    Conv3d<double> conv(s);
    const int batch = 2;
    std::vector<double> in = RandomVector(batch * conv.input_size(), rng);
    for (size_t i = 0; i < in.size(); i += 3) in[i] = 0;  // zeros for the sparse path to skip
    std::vector<double> k = RandomVector(s.kernel_size(), rng);
    std::vector<double> b = RandomVector(s.out_channels, rng);
    std::vector<double> out(batch * conv.output_size());
    std::vector<double> scratch(conv.ScratchSize(batch));
    conv.Forward(in.data(), batch, k.data(), b.data(), out.data(), scratch.data());
    std::vector<double> want = NaiveConv(s, in, batch, k, b);
    for (size_t i = 0; i < out.size(); ++i) ASSERT_NEAR(out[i], want[i], 1e-12) << i;
    std::vector<int> index_scratch(conv.IndexScratchSize());
    std::vector<double> sparse(out.size());
    conv.ForwardSparse(in.data(), batch, k.data(), b.data(), sparse.data(), index_scratch.data());
    for (size_t i = 0; i < out.size(); ++i) ASSERT_NEAR(sparse[i], want[i], 1e-12) << i;
  }
}

TEST(NnConv3dTest, GradientsMatchFiniteDifferencesOnAnOddMultiChannelVolume) {
  const Conv3dShape s{3, 2, 2, 3, 4};  // 3 -> 2 channels over levels 2 x rows 3 x cols 4
  Conv3d<double> conv(s);
  const int batch = 2;
  std::mt19937_64 rng(2);
  std::vector<double> in = RandomVector(batch * conv.input_size(), rng);
  std::vector<double> k = RandomVector(s.kernel_size(), rng);
  std::vector<double> b = RandomVector(s.out_channels, rng);
  // Loss = sum(r * output) for a fixed random r, so dL/d(output) = r.
  std::vector<double> r = RandomVector(batch * conv.output_size(), rng);
  std::vector<double> out(r.size()), scratch(conv.ScratchSize(batch));
  auto loss = [&] {
    conv.Forward(in.data(), batch, k.data(), b.data(), out.data(), scratch.data());
    double l = 0;
    for (size_t i = 0; i < out.size(); ++i) l += r[i] * out[i];
    return l;
  };
  std::vector<double> dk(k.size()), db(b.size()), din(in.size());
  conv.Backward(in.data(), r.data(), batch, k.data(), dk.data(), db.data(), din.data(),
                scratch.data());
  EXPECT_LT(MaxRelativeError(in, din, loss), 1e-4);
  EXPECT_LT(MaxRelativeError(k, dk, loss), 1e-4);
  EXPECT_LT(MaxRelativeError(b, db, loss), 1e-4);
}

// A volume big enough that im2col runs one sample per chunk: the chunked passes must agree with
// running the samples one at a time.
TEST(NnConv3dTest, ChunkedBatchMatchesSampleBySample) {
  const Conv3dShape s{16, 3, 8, 8, 8};
  Conv3d<double> conv(s);
  const int batch = 3;
  ASSERT_LT(conv.ScratchSize(batch), 2 * int64_t{batch} * s.positions() * s.patch_size());
  std::mt19937_64 rng(3);
  std::vector<double> in = RandomVector(batch * conv.input_size(), rng);
  std::vector<double> k = RandomVector(s.kernel_size(), rng);
  std::vector<double> b = RandomVector(s.out_channels, rng);
  std::vector<double> dy = RandomVector(batch * conv.output_size(), rng);
  std::vector<double> scratch(conv.ScratchSize(batch));
  std::vector<double> out(dy.size()), dk(k.size()), db(b.size()), din(in.size());
  conv.Forward(in.data(), batch, k.data(), b.data(), out.data(), scratch.data());
  conv.Backward(in.data(), dy.data(), batch, k.data(), dk.data(), db.data(), din.data(),
                scratch.data());

  std::vector<double> dk_sum(k.size(), 0), db_sum(b.size(), 0);
  std::vector<double> out1(conv.output_size()), dk1(k.size()), db1(b.size()),
      din1(conv.input_size());
  for (int n = 0; n < batch; ++n) {
    const double* x = in.data() + n * conv.input_size();
    const double* g = dy.data() + n * conv.output_size();
    conv.Forward(x, 1, k.data(), b.data(), out1.data(), scratch.data());
    conv.Backward(x, g, 1, k.data(), dk1.data(), db1.data(), din1.data(), scratch.data());
    for (int64_t i = 0; i < conv.output_size(); ++i)
      ASSERT_NEAR(out1[i], out[n * conv.output_size() + i], 1e-12);
    for (int64_t i = 0; i < conv.input_size(); ++i)
      ASSERT_NEAR(din1[i], din[n * conv.input_size() + i], 1e-12);
    for (size_t i = 0; i < k.size(); ++i) dk_sum[i] += dk1[i];
    for (size_t i = 0; i < b.size(); ++i) db_sum[i] += db1[i];
  }
  for (size_t i = 0; i < k.size(); ++i) ASSERT_NEAR(dk_sum[i], dk[i], 1e-9);
  for (size_t i = 0; i < b.size(); ++i) ASSERT_NEAR(db_sum[i], db[i], 1e-9);
}

TEST(NnConv3dTest, FirstLayerMayOmitTheInputGradient) {
  const Conv3dShape s{2, 4, 3, 3, 5};
  Conv3d<float> conv(s);
  std::mt19937_64 rng(4);
  std::vector<float> in(conv.input_size(), 1.0f), k(s.kernel_size(), 0.5f), b(4, 0.0f);
  std::vector<float> dy(conv.output_size(), 1.0f), dk(k.size()), db(b.size());
  std::vector<float> scratch(conv.ScratchSize(1));
  conv.Backward(in.data(), dy.data(), 1, k.data(), dk.data(), db.data(), nullptr, scratch.data());
  // Each output channel's bias gradient is the number of positions.
  for (float g : db) EXPECT_FLOAT_EQ(g, 45.0f);
}

}  // namespace
}  // namespace robotteam::nn
