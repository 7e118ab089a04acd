// The convolution kernels of conv_kernels.h, written once over an instruction set's vector
// type. Included by exactly one translation unit per instruction set, each compiled for it,
// inside that unit's anonymous namespace: so nothing here may include a header with shared
// inline code (only <immintrin.h>, whose functions are static) or have external linkage.
//
// An instruction set provides (see conv_kernels_avx2.cc):
//   using V;  static constexpr int kLanes;  static constexpr int kTileRows, kTileVectors;
//   V Zero(); V Broadcast(float); V Load(const float*); V LoadFirst(const float*, int lanes);
//   void Store(float*, V); void StoreFirst(float*, V, int lanes); V Fma(V a, V b, V acc);
//   V Max0(V);
// where LoadFirst/StoreFirst touch only the first `lanes` floats (the rest read as 0).
//
// Register tiles: MR output rows by NV vectors of output channels, MR * NV accumulators held
// in registers through the whole sum over offsets and input channels. Every loop over a tile's
// rows or vectors is unrolled completely (the pragmas): only then can the compiler keep the
// accumulator arrays in registers, at any optimisation level.

inline int Min(int a, int b) { return a < b ? a : b; }

// One tile of Forward: rows r < mr are real (the others repeat row mr-1 and are not stored).
// `in_rows[r]` is row r's sample's input, `nb_rows[r]` its position's neighbour table,
// out_rows[r] its output row. Channels [n0, n0 + NV * kLanes) of `co`, the last vector holding
// only `last_lanes` of them when kMasked.
template <class A, int MR, int NV, bool kMasked>
void ForwardTile(const float* const* in_rows, const int* const* nb_rows, int mr,
                 const int* offsets, int noffsets, const int* weight_block, int ci, int co,
                 const float* w, int n0, int last_lanes, const float* bias, bool relu,
                 float* const* out_rows) {
  using V = typename A::V;
  constexpr int L = A::kLanes;
  V acc[MR][NV];
  #pragma GCC unroll 32
  for (int v = 0; v < NV; ++v) {
    V b = A::Zero();
    if (bias != nullptr) {
      b = (kMasked && v == NV - 1) ? A::LoadFirst(bias + n0 + v * L, last_lanes)
                                   : A::Load(bias + n0 + v * L);
    }
    #pragma GCC unroll 32
    for (int r = 0; r < MR; ++r) acc[r][v] = b;
  }
  for (int j = 0; j < noffsets; ++j) {
    const int k = offsets[j];
    const float* a[MR];
    #pragma GCC unroll 32
    for (int r = 0; r < MR; ++r) a[r] = in_rows[r] + nb_rows[r][k] * ci;
    const float* b = w + (int64_t{weight_block[k]} * ci) * co + n0;
    for (int c = 0; c < ci; ++c, b += co) {
      V bv[NV];
      #pragma GCC unroll 32
      for (int v = 0; v < NV; ++v) {
        bv[v] = (kMasked && v == NV - 1) ? A::LoadFirst(b + v * L, last_lanes) : A::Load(b + v * L);
      }
      #pragma GCC unroll 32
      for (int r = 0; r < MR; ++r) {
        const V x = A::Broadcast(a[r][c]);
        #pragma GCC unroll 32
        for (int v = 0; v < NV; ++v) acc[r][v] = A::Fma(x, bv[v], acc[r][v]);
      }
    }
  }
  for (int r = 0; r < mr; ++r) {
    #pragma GCC unroll 32
    for (int v = 0; v < NV; ++v) {
      const V y = relu ? A::Max0(acc[r][v]) : acc[r][v];
      if (kMasked && v == NV - 1) {
        A::StoreFirst(out_rows[r] + n0 + v * L, y, last_lanes);
      } else {
        A::Store(out_rows[r] + n0 + v * L, y);
      }
    }
  }
}

// Channel tiles [n0, n0 + NV * kLanes) (the last vector holding only last_lanes of them when
// kMasked) for every output row: the channel tile outermost, so that its slab of the weights
// (ci x NV * kLanes per offset) stays in cache while every row tile reads it.
template <class A, int MR, int NV, bool kMasked>
void ForwardChannelTile(const robotteam::nn::internal::ConvPlan& plan, int ci, int co,
                        const float* in, int batch, const float* w, int n0, int last_lanes,
                        const float* bias, bool relu, float* out) {
  const int P = plan.positions;
  for (int c = 0; c < plan.classes; ++c) {
    const int* positions = plan.class_positions + plan.class_position_begin[c];
    const int np = plan.class_position_begin[c + 1] - plan.class_position_begin[c];
    const int* offsets = plan.class_offsets + plan.class_offset_begin[c];
    const int noffsets = plan.class_offset_begin[c + 1] - plan.class_offset_begin[c];
    const int rows = batch * np;  // row r: sample r / np, position positions[r % np]
    for (int r0 = 0; r0 < rows; r0 += MR) {
      const int mr = Min(MR, rows - r0);
      const float* in_rows[MR];
      const int* nb_rows[MR];
      float* out_rows[MR];
#pragma GCC unroll 32
      for (int r = 0; r < MR; ++r) {
        const int row = r0 + Min(r, mr - 1);
        const int s = row / np;
        const int p = positions[row % np];
        in_rows[r] = in + int64_t{s} * P * ci;
        nb_rows[r] = plan.neighbour + p * 27;
        out_rows[r] = out + (int64_t{s} * P + p) * co;
      }
      ForwardTile<A, MR, NV, kMasked>(in_rows, nb_rows, mr, offsets, noffsets, plan.weight_block,
                                      ci, co, w, n0, last_lanes, bias, relu, out_rows);
    }
  }
}

// All channel tiles: full tiles of NV vectors, then single vectors, the last one masked.
template <class A, int MR, int NV>
void ForwardWith(const robotteam::nn::internal::ConvPlan& plan, int ci, int co, const float* in,
                 int batch, const float* w, const float* bias, bool relu, float* out) {
  constexpr int L = A::kLanes;
  int n0 = 0;
  for (; n0 + NV * L <= co; n0 += NV * L) {
    ForwardChannelTile<A, MR, NV, false>(plan, ci, co, in, batch, w, n0, L, bias, relu, out);
  }
  for (; n0 + L <= co; n0 += L) {
    ForwardChannelTile<A, MR, 1, false>(plan, ci, co, in, batch, w, n0, L, bias, relu, out);
  }
  if (n0 < co) {
    ForwardChannelTile<A, MR, 1, true>(plan, ci, co, in, batch, w, n0, co - n0, bias, relu, out);
  }
}

// Narrow outputs take taller tiles, so that every tile keeps A::kAccumulators sums going.
template <class A>
void Forward(const robotteam::nn::internal::ConvPlan& plan, int ci, int co, const float* in,
             int batch, const float* w, const float* bias, bool relu, float* out) {
  if (co >= A::kWideVectors * A::kLanes) {
    ForwardWith<A, A::kAccumulators / A::kWideVectors, A::kWideVectors>(plan, ci, co, in, batch,
                                                                        w, bias, relu, out);
  } else if (co > A::kLanes) {
    ForwardWith<A, A::kAccumulators / 2, 2>(plan, ci, co, in, batch, w, bias, relu, out);
  } else {
    ForwardWith<A, A::kAccumulators, 1>(plan, ci, co, in, batch, w, bias, relu, out);
  }
}

// One tile of the kernel gradient at offset k: input channels [i0, i0 + mr) (MR rows of
// accumulators, rows past mr repeat the last) by output channels [n0, n0 + NV * kLanes).
// Sums over samples [s0, s1) and the positions that read at k; adds to what grad_w holds when
// `accumulate`.
template <class A, int MR, int NV, bool kMasked>
void KernelGradientTile(const robotteam::nn::internal::ConvPlan& plan, int k, const float* in,
                        const float* grad_out, int s0, int s1, int i0, int mr, int n0,
                        int last_lanes, bool accumulate, float* grad_w) {
  using V = typename A::V;
  constexpr int L = A::kLanes;
  const int P = plan.positions, ci = plan.in_channels, co = plan.out_channels;
  const int* positions = plan.offset_positions + plan.offset_position_begin[k];
  const int np = plan.offset_position_begin[k + 1] - plan.offset_position_begin[k];
  int roff[MR];
  #pragma GCC unroll 32
  for (int r = 0; r < MR; ++r) roff[r] = Min(r, mr - 1);
  V acc[MR][NV];
  float* dst[MR];
  #pragma GCC unroll 32
  for (int r = 0; r < MR; ++r) {
    dst[r] = grad_w + (int64_t{plan.weight_block[k]} * ci + i0 + roff[r]) * co + n0;
    #pragma GCC unroll 32
    for (int v = 0; v < NV; ++v) {
      if (!accumulate) {
        acc[r][v] = A::Zero();
      } else {
        acc[r][v] = (kMasked && v == NV - 1) ? A::LoadFirst(dst[r] + v * L, last_lanes)
                                             : A::Load(dst[r] + v * L);
      }
    }
  }
  for (int s = s0; s < s1; ++s) {
    const float* xs = in + int64_t{s} * P * ci + i0;
    const float* gs = grad_out + int64_t{s} * P * co + n0;
    for (int j = 0; j < np; ++j) {
      const int p = positions[j];
      const float* x = xs + plan.neighbour[p * 27 + k] * ci;
      const float* g = gs + p * co;
      V gv[NV];
      #pragma GCC unroll 32
      for (int v = 0; v < NV; ++v) {
        gv[v] = (kMasked && v == NV - 1) ? A::LoadFirst(g + v * L, last_lanes) : A::Load(g + v * L);
      }
      #pragma GCC unroll 32
      for (int r = 0; r < MR; ++r) {
        const V xv = A::Broadcast(x[roff[r]]);
        #pragma GCC unroll 32
        for (int v = 0; v < NV; ++v) acc[r][v] = A::Fma(xv, gv[v], acc[r][v]);
      }
    }
  }
  for (int r = 0; r < mr; ++r) {
    #pragma GCC unroll 32
    for (int v = 0; v < NV; ++v) {
      if (kMasked && v == NV - 1) {
        A::StoreFirst(dst[r] + v * L, acc[r][v], last_lanes);
      } else {
        A::Store(dst[r] + v * L, acc[r][v]);
      }
    }
  }
}

template <class A, int MR, int NV>
void KernelGradientWith(const robotteam::nn::internal::ConvPlan& plan, const float* in,
                        const float* grad_out, int batch, float* grad_w) {
  constexpr int L = A::kLanes;
  const int P = plan.positions, ci = plan.in_channels, co = plan.out_channels;
  // Samples in chunks whose inputs and output gradients stay in L2 (about 512 KB) while every
  // tile passes over them.
  const int64_t bytes_per_sample = int64_t{P} * (ci + co) * 4;
  const int chunk = static_cast<int>(bytes_per_sample >= 512 * 1024 ? 1 : 512 * 1024 / bytes_per_sample);
  for (int k = 0; k < 27; ++k) {
    // A block that no pair reads (or an empty batch) has gradient 0.
    if (batch == 0 || plan.offset_position_begin[k + 1] == plan.offset_position_begin[k]) {
      float* block = grad_w + int64_t{plan.weight_block[k]} * ci * co;
      for (int64_t i = 0; i < int64_t{ci} * co; ++i) block[i] = 0;
    }
  }
  for (int s0 = 0; s0 < batch; s0 += chunk) {
    const int s1 = Min(batch, s0 + chunk);
    const bool accumulate = s0 > 0;
    for (int k = 0; k < 27; ++k) {
      if (plan.offset_position_begin[k + 1] == plan.offset_position_begin[k]) continue;
      for (int i0 = 0; i0 < ci; i0 += MR) {
        const int mr = Min(MR, ci - i0);
        int n0 = 0;
        for (; n0 + NV * L <= co; n0 += NV * L) {
          KernelGradientTile<A, MR, NV, false>(plan, k, in, grad_out, s0, s1, i0, mr, n0, L,
                                               accumulate, grad_w);
        }
        for (; n0 + L <= co; n0 += L) {
          KernelGradientTile<A, MR, 1, false>(plan, k, in, grad_out, s0, s1, i0, mr, n0, L,
                                              accumulate, grad_w);
        }
        if (n0 < co) {
          KernelGradientTile<A, MR, 1, true>(plan, k, in, grad_out, s0, s1, i0, mr, n0, co - n0,
                                             accumulate, grad_w);
        }
      }
    }
  }
}

// Tiles of MR input channels; a layer with few inputs (the first) takes short tiles, which
// would otherwise mostly repeat their last row.
template <class A, int NV>
void KernelGradientRows(const robotteam::nn::internal::ConvPlan& plan, const float* in,
                        const float* grad_out, int batch, float* grad_w) {
  constexpr int kFull = A::kAccumulators / NV;
  const int ci = plan.in_channels;
  if (ci <= 2 && kFull > 2) {
    KernelGradientWith<A, 2, NV>(plan, in, grad_out, batch, grad_w);
  } else if (ci <= 4 && kFull > 4) {
    KernelGradientWith<A, 4, NV>(plan, in, grad_out, batch, grad_w);
  } else {
    KernelGradientWith<A, kFull, NV>(plan, in, grad_out, batch, grad_w);
  }
}

template <class A>
void KernelGradient(const robotteam::nn::internal::ConvPlan& plan, const float* in,
                    const float* grad_out, int batch, float* grad_w) {
  const int co = plan.out_channels;
  if (co >= A::kWideVectors * A::kLanes) {
    KernelGradientRows<A, A::kWideVectors>(plan, in, grad_out, batch, grad_w);
  } else if (co > A::kLanes) {
    KernelGradientRows<A, 2>(plan, in, grad_out, batch, grad_w);
  } else {
    KernelGradientRows<A, 1>(plan, in, grad_out, batch, grad_w);
  }
}

template <class A>
double FmaPeakLoop(int64_t iterations) {
  using V = typename A::V;
  V acc[A::kAccumulators];
  #pragma GCC unroll 32
  for (int r = 0; r < A::kAccumulators; ++r) acc[r] = A::Broadcast(1.0f + 1e-7f * r);
  const V a = A::Broadcast(0.999999f), b = A::Broadcast(1e-7f);
  for (int64_t i = 0; i < iterations; ++i) {
    #pragma GCC unroll 32
    for (int r = 0; r < A::kAccumulators; ++r) acc[r] = A::Fma(acc[r], a, b);
    // Keeps the compiler from folding the loop away.
    __asm__ volatile("" : : : "memory");
  }
  float sink[A::kLanes];
  V total = acc[0];
  #pragma GCC unroll 32
  for (int r = 1; r < A::kAccumulators; ++r) total = A::Fma(acc[r], a, total);
  A::Store(sink, total);
  __asm__ volatile("" : : "r"(sink) : "memory");
  return 2.0 * A::kLanes * A::kAccumulators * static_cast<double>(iterations);
}
