// The convolution kernels for AVX-512F (512-bit vectors, 32 registers: tiles of 24 sums).
// This file alone is compiled with -mavx512f (core/nn/CMakeLists.txt); kernels.cc calls it only
// on a CPU that has AVX-512F.
#include <immintrin.h>

#include <cstdint>

#include "core/nn/internal/conv_kernels.h"

namespace robotteam::nn::internal {
namespace {

struct Avx512 {
  using V = __m512;
  static constexpr int kLanes = 16;
  static constexpr int kAccumulators = 24;  // of 32 registers
  static constexpr int kWideVectors = 4;    // 6 rows x 4 vectors (64 channels)
  static V Zero() { return _mm512_setzero_ps(); }
  static V Broadcast(float x) { return _mm512_set1_ps(x); }
  static V Load(const float* p) { return _mm512_loadu_ps(p); }
  static __mmask16 Mask(int lanes) { return static_cast<__mmask16>((1u << lanes) - 1); }
  static V LoadFirst(const float* p, int lanes) { return _mm512_maskz_loadu_ps(Mask(lanes), p); }
  static void Store(float* p, V v) { _mm512_storeu_ps(p, v); }
  static void StoreFirst(float* p, V v, int lanes) { _mm512_mask_storeu_ps(p, Mask(lanes), v); }
  static V Fma(V a, V b, V acc) { return _mm512_fmadd_ps(a, b, acc); }
  static V Max0(V v) { return _mm512_max_ps(v, _mm512_setzero_ps()); }
};

#include "core/nn/internal/conv_kernels_impl.h"

}  // namespace

const ConvKernelTable& Avx512ConvKernels() {
  static constexpr ConvKernelTable kTable{&Forward<Avx512>, &KernelGradient<Avx512>,
                                                /*dense_forward=*/true, &FmaPeakLoop<Avx512>};
  return kTable;
}

}  // namespace robotteam::nn::internal
