#include "core/nn/layers.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>
#include <cstdint>
#include <limits>
#include <map>
#include <type_traits>

#include <Eigen/Core>

#include "core/nn/internal/conv_kernels.h"
#include "core/nn/internal/kernel_choice.h"

// Gemm below drives Eigen's GEMM through its internal entry point, whose signature is Eigen 3.4's
// (the version the top-level CMakeLists requires).
static_assert(EIGEN_VERSION_AT_LEAST(3, 4, 0) && !EIGEN_VERSION_AT_LEAST(3, 5, 0),
              "core/nn/layers.cc: check Gemm against this Eigen version's "
              "general_matrix_matrix_product");

namespace robotteam::nn {
namespace {

template <typename T>
using MatrixMap = Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
template <typename T>
using ConstMatrixMap =
    Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
template <typename T>
using RowMap = Eigen::Map<Eigen::Matrix<T, 1, Eigen::Dynamic>>;
template <typename T>
using ConstRowMap = Eigen::Map<const Eigen::Matrix<T, 1, Eigen::Dynamic>>;
// Elementwise work goes through Eigen arrays, which are vectorized at any optimization level
// (the default RelWithDebInfo build is -O2, where GCC 12 barely vectorizes plain loops).
template <typename T>
using ArrayMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
template <typename T>
using ConstArrayMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>;

// sums[j] = sum_i m[i][j] for a row-major rows x cols matrix, adding row after row. Not
// colwise().sum(): Eigen reduces the SIMD-aligned columns in another order than the rest, so the
// result would depend on the buffer's address.
template <typename T>
void ColumnSums(const T* m, int64_t rows, int cols, T* sums) {
  ArrayMap<T> out(sums, cols);
  out.setZero();
  for (int64_t i = 0; i < rows; ++i) out += ConstArrayMap<T>(m + i * cols, cols);
}

template <typename V>
void Grow(V& v, int64_t n) {
  if (static_cast<int64_t>(v.size()) < n) v.resize(static_cast<size_t>(n));
}

// Eigen's blocking descriptor with the packing buffers supplied by us instead of allocated by
// Eigen (which would malloc and free up to a few MB on every product).
template <typename T>
class ReusedBlocking : public Eigen::internal::level3_blocking<T, T> {
 public:
  ReusedBlocking(Eigen::Index mc, Eigen::Index nc, Eigen::Index kc, T* block_a, T* block_b) {
    this->m_mc = mc;
    this->m_nc = nc;
    this->m_kc = kc;
    this->m_blockA = block_a;
    this->m_blockB = block_b;
  }
};

// C[m][n] = (accumulate ? C : 0) + op(A) * op(B), all row-major with leading dimensions lda,
// ldb, ldc; op(A) is A[m][k], or, if a_transposed, the transpose of A[k][m] (likewise B). This is
// what `c.noalias() += a * b` on Eigen maps does, except that the packing buffers come from a
// per-thread vector that only ever grows, so that a training step allocates nothing.
template <typename T>
void Gemm(bool accumulate, int64_t m, int64_t n, int64_t k, const T* a, int64_t lda,
          bool a_transposed, const T* b, int64_t ldb, bool b_transposed, T* c, int64_t ldc) {
  using Eigen::Index;
  namespace ei = Eigen::internal;
  if (!accumulate) {
    for (int64_t i = 0; i < m; ++i) std::fill(c + i * ldc, c + i * ldc + n, T(0));
  }
  if (m == 0 || n == 0 || k == 0) return;
  // Eigen computes a row-major product as the column-major product C^T = B^T A^T, so its
  // blocking is that of an n x m result (gemm_blocking_space<RowMajor, ...> does the same).
  Index kc = k, mc = n, nc = m;
  ei::computeProductBlockingSizes<T, T, 1>(kc, mc, nc, Index{1});
  const Index size_a = kc * mc, size_b = kc * nc;
  // Aligned to 64 bytes: the GEBP kernel uses aligned loads on the packed blocks.
  constexpr Index kAlign = 64 / sizeof(T);
  static thread_local std::vector<T> pack;
  Grow(pack, size_a + size_b + 3 * kAlign);
  auto align = [](T* p) {
    return reinterpret_cast<T*>((reinterpret_cast<uintptr_t>(p) + 63) & ~uintptr_t{63});
  };
  T* block_a = align(pack.data());
  T* block_b = align(block_a + size_a + kAlign);
  ReusedBlocking<T> blocking(mc, nc, kc, block_a, block_b);
  auto run = [&](auto a_order, auto b_order) {
    ei::general_matrix_matrix_product<Index, T, decltype(a_order)::value, false, T,
                                      decltype(b_order)::value, false, Eigen::RowMajor, 1>::
        run(m, n, k, a, lda, b, ldb, c, 1, ldc, T(1), blocking, nullptr);
  };
  using Row = std::integral_constant<int, Eigen::RowMajor>;
  using Col = std::integral_constant<int, Eigen::ColMajor>;
  // A row-major matrix read transposed is a column-major one with the same leading dimension.
  if (!a_transposed && !b_transposed) run(Row{}, Row{});
  if (!a_transposed && b_transposed) run(Row{}, Col{});
  if (a_transposed && !b_transposed) run(Col{}, Row{});
  if (a_transposed && b_transposed) run(Col{}, Col{});
}

// The im2col buffer of one chunk of samples is kept near this many bytes so that it stays in the
// L2 cache (1 MB a core here) between being written and being packed by the GEMM. Measured on
// the paper's net: 0.4 to 1.5 MB train equally fast, 4 MB (past L2) about 7 % slower.
constexpr int64_t kIm2colChunkBytes = 768 * 1024;

// Dense::ForwardSparse gathers (row, input value) pairs into lists of at most this many, on the
// stack, before multiplying them out.
constexpr int kPairChunk = 256;

// y[col, col + kBlock) += sum_j vals[j] * w[rows[j]][col, col + kBlock), the sums held in
// registers across all the rows; Eigen's fixed-size arrays compile to unrolled SIMD code.
template <typename T, int kBlock>
void AccumulateBlock(const T* w, int n, int col, const int* rows, const T* vals, int count,
                     T* y) {
  using Block = Eigen::Array<T, kBlock, 1>;
  // The rows jump around W (which may come from L3), so ask for a row well before it is used;
  // measured 7 % faster on the paper's first dense layer.
  constexpr int kAhead = 8;
  Block acc = Eigen::Map<const Block>(y + col);
  for (int j = 0; j < count; ++j) {
    if (j + kAhead < count) __builtin_prefetch(w + int64_t{rows[j + kAhead]} * n + col);
    acc += vals[j] * Eigen::Map<const Block>(w + int64_t{rows[j]} * n + col);
  }
  Eigen::Map<Block>(y + col) = acc;
}

// y[0, n) += sum_j vals[j] * w[rows[j]][0, n) for a row-major w with n columns: the inner loop of
// Dense::ForwardSparse. Columns go in blocks of 64 floats (8 AVX registers: enough independent sums
// to hide the FMA latency, and each row of a 64-channel kernel is read once), then 32, 16 and a
// remainder.
template <typename T>
void AccumulateRows(const T* w, int n, const int* rows, const T* vals, int count, T* y) {
  constexpr int kWide = 64 * 4 / static_cast<int>(sizeof(T));  // 64 floats or 32 doubles
  int col = 0;
  for (; col + kWide <= n; col += kWide) AccumulateBlock<T, kWide>(w, n, col, rows, vals, count, y);
  if (col + kWide / 2 <= n) {
    AccumulateBlock<T, kWide / 2>(w, n, col, rows, vals, count, y);
    col += kWide / 2;
  }
  if (col + kWide / 4 <= n) {
    AccumulateBlock<T, kWide / 4>(w, n, col, rows, vals, count, y);
    col += kWide / 4;
  }
  if (col < n) {
    ArrayMap<T> tail(y + col, n - col);
    for (int j = 0; j < count; ++j) {
      tail += vals[j] * ConstArrayMap<T>(w + int64_t{rows[j]} * n + col, n - col);
    }
  }
}

// One neighbour's share of an output position in Conv3d::ForwardSparse: kernel rows
// base + chans[j] times inputs x[chans[j]], for the input's non-zero channels chans[0, count).
template <typename T>
struct Segment {
  int base;
  int count;
  const int* chans;
  const T* x;
};

// y[col, col + kBlock) += the products of all segments, with the sums in registers throughout.
template <typename T, int kBlock>
void AccumulateSegmentsBlock(const T* w, int n, int col, const Segment<T>* segs, int nsegs,
                             T* y) {
  using Block = Eigen::Array<T, kBlock, 1>;
  Block acc = Eigen::Map<const Block>(y + col);
  for (int s = 0; s < nsegs; ++s) {
    const Segment<T>& g = segs[s];
    const T* wb = w + int64_t{g.base} * n + col;
    for (int j = 0; j < g.count; ++j) {
      const int c = g.chans[j];
      acc += g.x[c] * Eigen::Map<const Block>(wb + int64_t{c} * n);
    }
  }
  Eigen::Map<Block>(y + col) = acc;
}

// y[0, n) += the products of all segments; column blocks as in AccumulateRows.
template <typename T>
void AccumulateSegments(const T* w, int n, const Segment<T>* segs, int nsegs, T* y) {
  constexpr int kWide = 64 * 4 / static_cast<int>(sizeof(T));
  int col = 0;
  for (; col + kWide <= n; col += kWide) {
    AccumulateSegmentsBlock<T, kWide>(w, n, col, segs, nsegs, y);
  }
  if (col + kWide / 2 <= n) {
    AccumulateSegmentsBlock<T, kWide / 2>(w, n, col, segs, nsegs, y);
    col += kWide / 2;
  }
  if (col + kWide / 4 <= n) {
    AccumulateSegmentsBlock<T, kWide / 4>(w, n, col, segs, nsegs, y);
    col += kWide / 4;
  }
  if (col < n) {
    ArrayMap<T> tail(y + col, n - col);
    for (int s = 0; s < nsegs; ++s) {
      const Segment<T>& g = segs[s];
      for (int j = 0; j < g.count; ++j) {
        const int c = g.chans[j];
        tail += g.x[c] * ConstArrayMap<T>(w + (int64_t{g.base} + c) * n + col, n - col);
      }
    }
  }
}

}  // namespace

template <typename T>
Conv3d<T>::Conv3d(const Conv3dShape& shape) : shape_(shape) {
  assert(shape.in_channels > 0 && shape.out_channels > 0 && shape.levels > 0 && shape.rows > 0 &&
         shape.cols > 0);
  const int64_t row_bytes = int64_t{shape_.positions()} * shape_.patch_size() * int64_t{sizeof(T)};
  chunk_samples_ = static_cast<int>(std::max<int64_t>(1, kIm2colChunkBytes / row_bytes));
  neighbours_.resize(static_cast<size_t>(shape_.positions()) * 27);
  const int L = shape_.levels, R = shape_.rows, C = shape_.cols;
  for (int l = 0; l < L; ++l) {
    for (int r = 0; r < R; ++r) {
      for (int c = 0; c < C; ++c) {
        const int p = (l * R + r) * C + c;
        int k = 0;
        for (int dl = -1; dl <= 1; ++dl) {
          for (int dr = -1; dr <= 1; ++dr) {
            for (int dc = -1; dc <= 1; ++dc, ++k) {
              const int ll = l + dl, rr = r + dr, cc = c + dc;
              const bool inside = ll >= 0 && ll < L && rr >= 0 && rr < R && cc >= 0 && cc < C;
              neighbours_[static_cast<size_t>(p) * 27 + static_cast<size_t>(k)] =
                  inside ? (ll * R + rr) * C + cc : -1;
            }
          }
        }
      }
    }
  }
  // Group the positions by which offsets stay inside (a bit per offset).
  const int P = shape_.positions();
  std::map<uint32_t, std::vector<int>> by_offsets;
  for (int p = 0; p < P; ++p) {
    uint32_t mask = 0;
    for (int k = 0; k < 27; ++k) {
      if (neighbours_[static_cast<size_t>(p) * 27 + static_cast<size_t>(k)] >= 0) mask |= 1u << k;
    }
    by_offsets[mask].push_back(p);
  }
  class_position_begin_.push_back(0);
  class_offset_begin_.push_back(0);
  for (const auto& [mask, positions] : by_offsets) {
    class_positions_.insert(class_positions_.end(), positions.begin(), positions.end());
    class_position_begin_.push_back(static_cast<int>(class_positions_.size()));
    for (int k = 0; k < 27; ++k) {
      if (mask & (1u << k)) class_offsets_.push_back(k);
    }
    class_offset_begin_.push_back(static_cast<int>(class_offsets_.size()));
  }
  offset_position_begin_.push_back(0);
  for (int k = 0; k < 27; ++k) {
    for (int p = 0; p < P; ++p) {
      if (neighbours_[static_cast<size_t>(p) * 27 + static_cast<size_t>(k)] >= 0) {
        offset_positions_.push_back(p);
      }
    }
    offset_position_begin_.push_back(static_cast<int>(offset_positions_.size()));
  }
}

// weight_block for a convolution (all 27 blocks) and a dense layer's 1x1x1 plan, which is the
// same for every dense layer (ConvPlan's channel counts aside).
constexpr int kAllBlocks[27] = {0,  1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13,
                                14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26};
constexpr int kCentreOnly[27] = {-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0,
                                 -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1};
constexpr int kZeroPosition[1] = {0};
constexpr int kOneClass[2] = {0, 1};
constexpr int kCentreOffset[1] = {13};
// offset_position_begin: only offset 13 has a position.
constexpr int kCentrePositions[28] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                      1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1};

// A dense layer y = x W as a convolution over one position that reads only itself.
internal::ConvPlan DensePlan(int in, int out) {
  internal::ConvPlan plan;
  plan.in_channels = in;
  plan.out_channels = out;
  plan.positions = 1;
  plan.neighbour = kCentreOnly;
  plan.classes = 1;
  plan.class_position_begin = kOneClass;
  plan.class_positions = kZeroPosition;
  plan.class_offset_begin = kOneClass;
  plan.class_offsets = kCentreOffset;
  plan.offset_position_begin = kCentrePositions;
  plan.offset_positions = kZeroPosition;
  plan.weight_block = kCentreOnly;
  return plan;
}

template <typename T>
internal::ConvPlan Conv3d<T>::Plan() const {
  internal::ConvPlan plan;
  plan.in_channels = shape_.in_channels;
  plan.out_channels = shape_.out_channels;
  plan.positions = shape_.positions();
  plan.neighbour = neighbours_.data();
  plan.classes = static_cast<int>(class_position_begin_.size()) - 1;
  plan.class_position_begin = class_position_begin_.data();
  plan.class_positions = class_positions_.data();
  plan.class_offset_begin = class_offset_begin_.data();
  plan.class_offsets = class_offsets_.data();
  plan.offset_position_begin = offset_position_begin_.data();
  plan.offset_positions = offset_positions_.data();
  plan.weight_block = kAllBlocks;
  return plan;
}

// The SIMD kernels for float on the process's path, or null (the portable path, and always for
// double).
template <typename T>
const internal::ConvKernelTable* FastConvKernels() {
  if constexpr (std::is_same_v<T, float>) {
    return internal::ActiveConvKernels();
  } else {
    return nullptr;
  }
}

template <typename T>
int Conv3d<T>::ChunkSamples(int batch) const {
  return std::min(batch, chunk_samples_);
}

template <typename T>
int64_t Conv3d<T>::ScratchSize(int batch) const {
  // One chunk of im2col rows and, for Backward, one chunk of their gradients; on the SIMD path,
  // the flipped, transposed kernel.
  return std::max(
      2 * int64_t{ChunkSamples(std::max(batch, 1))} * shape_.positions() * shape_.patch_size(),
      shape_.kernel_size());
}

template <typename T>
void Conv3d<T>::Im2col(const T* input, int n, T* cols) const {
  const int P = shape_.positions();
  const int ci = shape_.in_channels;
  const size_t bytes = sizeof(T) * static_cast<size_t>(ci);
  for (int s = 0; s < n; ++s) {
    const T* in = input + int64_t{s} * P * ci;
    for (int p = 0; p < P; ++p) {
      const int* nb = &neighbours_[static_cast<size_t>(p) * 27];
      T* row = cols + (int64_t{s} * P + p) * 27 * ci;
      for (int k = 0; k < 27; ++k) {
        if (nb[k] >= 0) {
          std::memcpy(row + k * ci, in + int64_t{nb[k]} * ci, bytes);
        } else {
          std::memset(row + k * ci, 0, bytes);
        }
      }
    }
  }
}

template <typename T>
void Conv3d<T>::Col2im(const T* cols, int n, T* grad_input) const {
  const int P = shape_.positions();
  const int ci = shape_.in_channels;
  std::fill(grad_input, grad_input + int64_t{n} * P * ci, T(0));
  for (int s = 0; s < n; ++s) {
    T* gin = grad_input + int64_t{s} * P * ci;
    for (int p = 0; p < P; ++p) {
      const int* nb = &neighbours_[static_cast<size_t>(p) * 27];
      const T* row = cols + (int64_t{s} * P + p) * 27 * ci;
      for (int k = 0; k < 27; ++k) {
        if (nb[k] < 0) continue;
        ArrayMap<T>(gin + int64_t{nb[k]} * ci, ci) += ConstArrayMap<T>(row + k * ci, ci);
      }
    }
  }
}

template <typename T>
void Conv3d<T>::Forward(const T* input, int batch, const T* kernel, const T* bias, T* output,
                        T* scratch, bool relu) const {
  const int P = shape_.positions();
  const int K = shape_.patch_size();
  const int co = shape_.out_channels;
  if (const internal::ConvKernelTable* fast = FastConvKernels<T>()) {
    if constexpr (std::is_same_v<T, float>) {
      fast->forward(Plan(), shape_.in_channels, co, input, batch, kernel, bias, relu, output);
      return;
    }
  }
  const int chunk = ChunkSamples(batch);
  ConstRowMap<T> b(bias, co);
  for (int s0 = 0; s0 < batch; s0 += chunk) {
    const int n = std::min(chunk, batch - s0);
    Im2col(input + int64_t{s0} * P * shape_.in_channels, n, scratch);
    T* out = output + int64_t{s0} * P * co;
    // Bias first, then an accumulating GEMM: the bias costs no extra pass over y.
    MatrixMap<T>(out, int64_t{n} * P, co).rowwise() = b;
    Gemm(true, int64_t{n} * P, co, K, scratch, K, false, kernel, co, false, out, co);
  }
  if (relu) ReluForward(output, int64_t{batch} * P * co);
}

template <typename T>
int64_t Conv3d<T>::IndexScratchSize() const {
  // Per input position: its count of non-zero channels and their indices.
  return int64_t{shape_.positions()} * (shape_.in_channels + 1);
}

template <typename T>
void Conv3d<T>::ForwardSparse(const T* input, int batch, const T* kernel, const T* bias,
                              T* output, int* index_scratch) const {
  const int P = shape_.positions();
  const int ci = shape_.in_channels;
  const int co = shape_.out_channels;
  int* nz_count = index_scratch;
  int* nz_channel = nz_count + P;
  for (int s = 0; s < batch; ++s) {
    const T* in = input + int64_t{s} * P * ci;
    for (int q = 0; q < P; ++q) {
      int m = 0;
      for (int c = 0; c < ci; ++c) {  // branch-free, as in Dense::ForwardSparse
        nz_channel[int64_t{q} * ci + m] = c;
        m += in[int64_t{q} * ci + c] != T(0);
      }
      nz_count[q] = m;
    }
    for (int p = 0; p < P; ++p) {
      T* y = output + (int64_t{s} * P + p) * co;
      std::copy(bias, bias + co, y);
      const int* nb = &neighbours_[static_cast<size_t>(p) * 27];
      Segment<T> segs[27];
      int nsegs = 0;
      for (int k = 0; k < 27; ++k) {
        const int q = nb[k];
        if (q < 0 || nz_count[q] == 0) continue;
        segs[nsegs++] = {k * ci, nz_count[q], nz_channel + int64_t{q} * ci, in + int64_t{q} * ci};
      }
      AccumulateSegments(kernel, co, segs, nsegs, y);
    }
  }
}

template <typename T>
void Conv3d<T>::Backward(const T* input, const T* grad_output, int batch, const T* kernel,
                         T* grad_kernel, T* grad_bias, T* grad_input, T* scratch) const {
  const int P = shape_.positions();
  const int K = shape_.patch_size();
  const int ci = shape_.in_channels;
  const int co = shape_.out_channels;
  ColumnSums(grad_output, int64_t{batch} * P, co, grad_bias);
  if (const internal::ConvKernelTable* fast = FastConvKernels<T>()) {
    if constexpr (std::is_same_v<T, float>) {
      const internal::ConvPlan plan = Plan();
      fast->kernel_gradient(plan, input, grad_output, batch, grad_kernel);
      if (grad_input == nullptr) return;
      // dL/d(input at q) sums over the outputs that read q: those at the mirrored offset
      // 26 - k, through kernel[k] transposed. So it is a forward pass over grad_output with
      // flipped[26 - k][o][i] = kernel[k][i][o].
      T* flipped = scratch;
      for (int k = 0; k < 27; ++k) {
        const T* from = kernel + int64_t{k} * ci * co;
        T* to = flipped + int64_t{26 - k} * co * ci;
        for (int i = 0; i < ci; ++i) {
          for (int o = 0; o < co; ++o) to[int64_t{o} * ci + i] = from[int64_t{i} * co + o];
        }
      }
      fast->forward(plan, co, ci, grad_output, batch, flipped, nullptr, false, grad_input);
      return;
    }
  }
  const int chunk = ChunkSamples(batch);
  T* cols_buf = scratch;
  T* dcols_buf = scratch + int64_t{chunk} * P * K;
  for (int s0 = 0; s0 < batch; s0 += chunk) {
    const int n = std::min(chunk, batch - s0);
    Im2col(input + int64_t{s0} * P * ci, n, cols_buf);
    const T* dy = grad_output + int64_t{s0} * P * co;
    const int64_t rows = int64_t{n} * P;
    Gemm(s0 > 0, K, co, rows, cols_buf, K, true, dy, co, false, grad_kernel, co);
    if (grad_input != nullptr) {
      Gemm(false, rows, K, co, dy, co, false, kernel, co, true, dcols_buf, K);
      Col2im(dcols_buf, n, grad_input + int64_t{s0} * P * ci);
    }
  }
}

template <typename T>
void Dense<T>::Forward(const T* input, int batch, const T* kernel, const T* bias,
                       T* output) const {
  if (const internal::ConvKernelTable* fast = FastConvKernels<T>(); fast && fast->dense_forward) {
    if constexpr (std::is_same_v<T, float>) {
      fast->forward(DensePlan(in_, out_), in_, out_, input, batch, kernel, bias, false, output);
      return;
    }
  }
  MatrixMap<T>(output, batch, out_).rowwise() = ConstRowMap<T>(bias, out_);
  Gemm(true, batch, out_, in_, input, in_, false, kernel, out_, false, output, out_);
}

template <typename T>
void Dense<T>::ForwardSparse(const T* input, int batch, const T* kernel, const T* bias,
                             T* output) const {
  for (int s = 0; s < batch; ++s) {
    const T* x = input + int64_t{s} * in_;
    T* y = output + int64_t{s} * out_;
    std::copy(bias, bias + out_, y);
    int rows[kPairChunk];
    T vals[kPairChunk];
    int m = 0;
    for (int i = 0; i < in_; ++i) {
      // Branch-free compaction: whether an activation is 0 is a coin flip, which a branch
      // predictor cannot learn.
      rows[m] = i;
      vals[m] = x[i];
      m += x[i] != T(0);
      if (m == kPairChunk) {
        AccumulateRows(kernel, out_, rows, vals, m, y);
        m = 0;
      }
    }
    AccumulateRows(kernel, out_, rows, vals, m, y);
  }
}

template <typename T>
void Dense<T>::Backward(const T* input, const T* grad_output, int batch, const T* kernel,
                        T* grad_kernel, T* grad_bias, T* grad_input) const {
  Gemm(false, in_, out_, batch, input, in_, true, grad_output, out_, false, grad_kernel, out_);
  ColumnSums(grad_output, batch, out_, grad_bias);
  if (grad_input != nullptr) {
    Gemm(false, batch, in_, out_, grad_output, out_, false, kernel, out_, true, grad_input, in_);
  }
}

template <typename T>
void ReluForward(T* x, int64_t n) {
  ArrayMap<T> a(x, n);
  a = a.max(T(0));
}

template <typename T>
void ReluBackward(const T* output, T* grad, int64_t n) {
  ArrayMap<T> g(grad, n);
  g = (ConstArrayMap<T>(output, n) > T(0)).select(g, T(0));
}

void DropoutMask(int64_t n, float rate, std::mt19937_64& rng, uint8_t* keep) {
  assert(rate >= 0 && rate < 1);
  if (rate <= 0) {
    std::fill(keep, keep + n, uint8_t{1});
    return;
  }
  // Keep when a uniform 32-bit value is at or above rate * 2^32.
  const auto threshold = static_cast<uint64_t>(std::ldexp(static_cast<double>(rate), 32));
  for (int64_t i = 0; i < n; i += 2) {
    const uint64_t bits = rng();
    keep[i] = (bits & 0xffffffffu) >= threshold ? 1 : 0;
    if (i + 1 < n) keep[i + 1] = (bits >> 32) >= threshold ? 1 : 0;
  }
}

template <typename T>
void DropoutApply(const uint8_t* keep, float rate, T* x, int64_t n) {
  const T scale = T(1) / (T(1) - static_cast<T>(rate));
  for (int64_t i = 0; i < n; ++i) x[i] = keep[i] ? x[i] * scale : T(0);
}

template <typename T>
void Softmax(const T* logits, int n, const uint8_t* valid_mask, T* probs) {
  T max = -std::numeric_limits<T>::infinity();
  for (int j = 0; j < n; ++j) {
    if (valid_mask == nullptr || valid_mask[j]) max = std::max(max, logits[j]);
  }
  if (max == -std::numeric_limits<T>::infinity()) {  // nothing valid
    std::fill(probs, probs + n, T(0));
    return;
  }
  T sum = 0;
  for (int j = 0; j < n; ++j) {
    const T e = (valid_mask == nullptr || valid_mask[j]) ? std::exp(logits[j] - max) : T(0);
    probs[j] = e;
    sum += e;
  }
  const T inv = T(1) / sum;
  for (int j = 0; j < n; ++j) probs[j] *= inv;
}

template <typename T>
T SoftmaxCrossEntropyForward(const T* logits, int batch, int classes, const int* targets,
                             const uint8_t* valid_masks, T* probs) {
  T total = 0;
  for (int s = 0; s < batch; ++s) {
    const T* z = logits + int64_t{s} * classes;
    const uint8_t* mask = valid_masks ? valid_masks + int64_t{s} * classes : nullptr;
    const int t = targets[s];
    assert(t >= 0 && t < classes);
    Softmax(z, classes, mask, probs + int64_t{s} * classes);
    if (mask != nullptr && !mask[t]) {
      total += std::numeric_limits<T>::infinity();
      continue;
    }
    // -log p[t] = log(sum exp(z - max)) - (z[t] - max), computed from the logits rather than
    // from p[t] so that a confident wrong answer gives a large finite loss, not log(0).
    T max = -std::numeric_limits<T>::infinity();
    for (int j = 0; j < classes; ++j) {
      if (mask == nullptr || mask[j]) max = std::max(max, z[j]);
    }
    T sum = 0;
    for (int j = 0; j < classes; ++j) {
      if (mask == nullptr || mask[j]) sum += std::exp(z[j] - max);
    }
    total += std::log(sum) - (z[t] - max);
  }
  return total;
}

template <typename T>
void SoftmaxCrossEntropyBackward(const T* probs, int batch, int classes, const int* targets,
                                 T scale, T* grad_logits) {
  for (int s = 0; s < batch; ++s) {
    const T* p = probs + int64_t{s} * classes;
    T* g = grad_logits + int64_t{s} * classes;
    for (int j = 0; j < classes; ++j) g[j] = scale * p[j];
    g[targets[s]] -= scale;
  }
}

#define RT_NN_INSTANTIATE(T)                                                                  \
  template class Conv3d<T>;                                                                   \
  template class Dense<T>;                                                                    \
  template void ReluForward<T>(T*, int64_t);                                                  \
  template void ReluBackward<T>(const T*, T*, int64_t);                                       \
  template void DropoutApply<T>(const uint8_t*, float, T*, int64_t);                          \
  template void Softmax<T>(const T*, int, const uint8_t*, T*);                                \
  template T SoftmaxCrossEntropyForward<T>(const T*, int, int, const int*, const uint8_t*, T*); \
  template void SoftmaxCrossEntropyBackward<T>(const T*, int, int, const int*, T, T*);

RT_NN_INSTANTIATE(float)
RT_NN_INSTANTIATE(double)
#undef RT_NN_INSTANTIATE

}  // namespace robotteam::nn
