// The SIMD convolution kernels behind Conv3d<float> (layers.h), one table per instruction set.
// Internal to core/nn: layers.cc builds the plan and picks the table (kernels.h).
//
// Every kernel works on the in-bounds neighbours only. Output positions fall into classes by
// which of the 27 kernel offsets stay inside the volume (on a 3x3x5 volume: corner, edge, face
// and interior cells, 27 classes in all); the positions of one class, across all the samples
// of a batch, share one list of offsets, so a register tile of MR output rows by NR output
// channels runs one loop over those offsets and the input channels, reading each row's input
// through its neighbour table (an "indirect" GEMM). Nothing multiplies the zero padding.
//
// The plan and the kernels' arguments are plain pointers and ints: this header is included by
// translation units compiled for other instruction sets, which must not instantiate any
// shared inline code (a std:: template compiled for AVX-512 could be the one the linker keeps
// for the whole program).
#pragma once

#include <cstdint>

namespace robotteam::nn::internal {

struct ConvPlan {
  int in_channels = 0;
  int out_channels = 0;
  int positions = 0;
  // neighbour[p * 27 + k]: the input position output position p reads at kernel offset k
  // (k = (dl+1)*9 + (dr+1)*3 + dc+1), or -1 outside the volume.
  const int* neighbour = nullptr;
  int classes = 0;
  // Class c's positions are class_positions[class_position_begin[c] .. [c+1]) and its in-bounds
  // offsets class_offsets[class_offset_begin[c] .. [c+1]), in increasing k.
  const int* class_position_begin = nullptr;
  const int* class_positions = nullptr;
  const int* class_offset_begin = nullptr;
  const int* class_offsets = nullptr;
  // For the kernel gradient: the output positions that read an input at offset k are
  // offset_positions[offset_position_begin[k] .. [k+1]).
  const int* offset_position_begin = nullptr;
  const int* offset_positions = nullptr;
  // Offset k's [ci][co] block of the weights is block weight_block[k] (-1: the weights have
  // none). A convolution has all 27 (weight_block[k] = k); a dense layer, which runs through
  // these kernels as a 1x1x1 convolution, has only the centre's (weight_block[13] = 0).
  const int* weight_block = nullptr;
};

struct ConvKernelTable {
  // out[s][p][0..co) = bias + sum over in-bounds k, i of in[s][neighbour(p,k)][i] * w[k][i][o],
  // for `batch` samples; `w` is [blocks][ci][co] (layers.h's DHWIO layout) and `co` its last
  // dimension; bias may be null (zero); relu applies max(0, .) on the way out. The plan's
  // in_channels is `ci`, but the output width is the `co` given, so that the input gradient
  // can run through the same kernel with in/out swapped.
  void (*forward)(const ConvPlan& plan, int ci, int co, const float* in, int batch,
                  const float* w, const float* bias, bool relu, float* out);
  // grad_w[k][i][o] = sum over samples s and positions p in bounds at k of
  // in[s][neighbour(p,k)][i] * grad_out[s][p][o] (overwritten, not accumulated). For a
  // convolution's plan, whose every offset has its block (dense layers' gradients stay on
  // Eigen).
  void (*kernel_gradient)(const ConvPlan& plan, const float* in, const float* grad_out,
                          int batch, float* grad_w);
  // Whether dense layers' forward passes run on `forward` too (as 1x1x1 convolutions) rather
  // than on Eigen's GEMM: only where that measured faster (nn_benchmark --layers 1: AVX-512
  // 162 against Eigen's 86 GFLOP/s on the paper's 2880 -> 256 layer; AVX2 71 against 86). Their
  // backward passes stay on Eigen everywhere (no faster here).
  bool dense_forward;
  // The machine's FMA peak for benchmarks: runs `iterations` rounds of independent FMAs on
  // every accumulator register and returns the FLOPs done (2 per lane and FMA).
  double (*fma_peak_loop)(int64_t iterations);
};

// Defined in conv_kernels_avx2.cc and conv_kernels_avx512.cc; call only on a CPU that has the
// instruction set.
const ConvKernelTable& Avx2ConvKernels();
const ConvKernelTable& Avx512ConvKernels();

}  // namespace robotteam::nn::internal
