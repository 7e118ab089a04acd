// Which SIMD kernels the network's convolutions run on, chosen at run time from the CPU, so that
// one binary is fast on every x86-64 machine it meets.
//
//   if (Status s = nn::ConfigureKernels(); !s.ok()) {   // at a program's start
//     std::fprintf(stderr, "%s\n", s.ToString().c_str());  // "ROBOTTEAM_NN_KERNELS=avx512:
//     return 2;                                             //  this CPU lacks AVX-512F ..."
//   }
//   std::printf("kernels: %s\n", nn::KernelPathName(nn::ActiveKernelPath()).data());
//
// Paths:
// - kAvx512: 512-bit kernels (AVX-512F), where the CPU has it;
// - kAvx2: 256-bit kernels (AVX2 + FMA, which the build's x86-64-v3 baseline already needs);
// - kPortable: the reference path, im2col + Eigen's GEMM, which also serves double precision.
// The AVX kernels compute each convolution directly over the in-bounds neighbours (skipping
// the zero padding, about half of a 3x3x5 volume's products) with the sums held in registers
// (layers.h). Their results equal the portable path's up to rounding (tested to a relative
// 1e-5 of the sums' magnitude); within one path, equal inputs give bit-equal outputs.
//
// The environment variable ROBOTTEAM_NN_KERNELS forces a path: "auto" (or unset: the widest the
// CPU has), "avx512", "avx2" or "portable". Forcing a path the CPU lacks is an error at start,
// never an illegal instruction in the middle of a job.
//
// Thread-safety: the choice is made once per process, on the first call of any function here or
// the first convolution; all functions may be called from any thread.
#pragma once

#include <string_view>

#include "core/status.h"

namespace robotteam::nn {

enum class KernelPath { kPortable, kAvx2, kAvx512 };

// "portable", "avx2", "avx512".
std::string_view KernelPathName(KernelPath path);

// What the CPU can run. Reads CPUID (through the compiler's builtins).
struct CpuFeatures {
  bool avx2 = false;
  bool fma = false;
  bool avx512f = false;

  static CpuFeatures Detect();
  // "AVX2, FMA, AVX-512F" (the ones present), or "none of AVX2, FMA, AVX-512F".
  std::string ToString() const;
};

// The path a request selects on a CPU: `requested` is ROBOTTEAM_NN_KERNELS's value (empty means
// auto). INVALID_ARGUMENT for an unknown value ("ROBOTTEAM_NN_KERNELS=sse: not one of auto,
// avx512, avx2, portable"); FAILED_PRECONDITION naming the missing instruction set for a path
// the CPU lacks ("ROBOTTEAM_NN_KERNELS=avx512: this CPU lacks AVX-512F (it has AVX2, FMA)").
StatusOr<KernelPath> ChooseKernelPath(std::string_view requested, const CpuFeatures& cpu);

// Chooses the process's path from ROBOTTEAM_NN_KERNELS and this CPU (once; later calls return
// the first call's result). Programs call it at start so that a bad request fails there;
// a convolution that runs first makes the same choice and aborts with the same message.
Status ConfigureKernels();

// The process's path (choosing it if nothing has yet).
KernelPath ActiveKernelPath();

}  // namespace robotteam::nn
