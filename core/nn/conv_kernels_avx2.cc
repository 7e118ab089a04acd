// The convolution kernels for AVX2 + FMA (256-bit vectors, 16 registers: tiles of 12 sums).
#include <immintrin.h>

#include <cstdint>

#include "core/nn/internal/conv_kernels.h"

namespace robotteam::nn::internal {
namespace {

struct Avx2 {
  using V = __m256;
  static constexpr int kLanes = 8;
  static constexpr int kAccumulators = 12;  // of 16 registers: the rest hold inputs
  static constexpr int kWideVectors = 2;    // 6 rows x 2 vectors
  static V Zero() { return _mm256_setzero_ps(); }
  static V Broadcast(float x) { return _mm256_set1_ps(x); }
  static V Load(const float* p) { return _mm256_loadu_ps(p); }
  static __m256i Mask(int lanes) {
    return _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  }
  static V LoadFirst(const float* p, int lanes) { return _mm256_maskload_ps(p, Mask(lanes)); }
  static void Store(float* p, V v) { _mm256_storeu_ps(p, v); }
  static void StoreFirst(float* p, V v, int lanes) { _mm256_maskstore_ps(p, Mask(lanes), v); }
  static V Fma(V a, V b, V acc) { return _mm256_fmadd_ps(a, b, acc); }
  static V Max0(V v) { return _mm256_max_ps(v, _mm256_setzero_ps()); }
};

#include "core/nn/internal/conv_kernels_impl.h"

}  // namespace

const ConvKernelTable& Avx2ConvKernels() {
  static constexpr ConvKernelTable kTable{&Forward<Avx2>, &KernelGradient<Avx2>,
                                                /*dense_forward=*/false, &FmaPeakLoop<Avx2>};
  return kTable;
}

}  // namespace robotteam::nn::internal
