// The layers of the network, as kernels over caller-owned buffers: 3x3x3 convolution, dense
// (fully connected), ReLU, dropout and softmax cross-entropy, each with its forward and backward
// pass over a minibatch.
//
//   nn::Conv3d<float> conv({.in_channels = 2, .out_channels = 32, .levels = 3, .rows = 3,
//                           .cols = 5});
//   std::vector<float> scratch(conv.ScratchSize(batch));
//   conv.Forward(x, batch, kernel, bias, y, scratch.data(), /*relu=*/true);
//   ...
//   nn::ReluBackward(y, dy, batch * conv.output_size());
//   conv.Backward(x, dy, batch, kernel, dkernel, dbias, dx, scratch.data());
//
// Layout. A volume with C channels over levels x rows x cols is stored position-major,
// channel-minor: [levels][rows][cols][channels] ("channels last"), one sample after another.
// Channels last lets im2col copy and col2im add whole contiguous channel vectors, and it makes
// flattening a volume for a dense layer free. (State::Encode writes [channels][levels][rows][cols];
// Model transposes its input once, which costs 90 floats a sample.) Matrices are row-major.
//
// Layers are templates on the scalar type: float for training and inference, double for the
// finite-difference gradient checks. Buffers are the caller's, so a training loop reuses them
// across steps; the only memory the layers keep is the GEMMs' packing space, one buffer per
// thread that grows to the largest product seen and is then reused, so nothing allocates after
// warm-up. (Eigen's own products would malloc and free it on every call.) Backward passes
// overwrite (not accumulate) their gradient outputs. Results do not depend on buffer addresses
// (see CMakeLists.txt), so equal inputs give bit-equal outputs.
//
// Thread-safety: the layer objects are immutable after construction, so concurrent calls are
// safe as long as they write to different buffers.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace robotteam::nn {
namespace internal {
struct ConvPlan;
}  // namespace internal

// The geometry of a 3x3x3 convolution with zero "same" padding and stride 1: the output has the
// input's levels x rows x cols.
struct Conv3dShape {
  int in_channels = 0;
  int out_channels = 0;
  int levels = 0;
  int rows = 0;
  int cols = 0;

  int positions() const { return levels * rows * cols; }
  int patch_size() const { return 27 * in_channels; }  // one im2col row
  int64_t kernel_size() const { return int64_t{27} * in_channels * out_channels; }
  // Multiply-adds x 2 for one sample, counting the products with the zero padding, which is what
  // the GEMM performs.
  double Flops() const { return 2.0 * positions() * patch_size() * out_channels; }
  // The same without the products with the padding: along a dimension of n cells, 3n - 2
  // (cell, neighbour) pairs are inside. 4.22 of the paper's 6.66 MFLOP a sample.
  double InBoundsFlops() const {
    auto pairs = [](int n) { return 3.0 * n - 2; };
    return 2.0 * pairs(levels) * pairs(rows) * pairs(cols) * in_channels * out_channels;
  }
};

// Cross-correlation, as in every deep-learning framework:
//   out[p][o] = bias[o] + sum_{dl,dr,dc in {-1,0,1}} sum_i in[p + (dl,dr,dc)][i] * K[dl+1][dr+1][dc+1][i][o]
// where positions outside the volume read 0. The kernel K is stored [3][3][3][in][out] (the
// "DHWIO" layout), which is also the matrix [27*in][out] that multiplies an im2col row.
//
// Implementation, in float, on the SIMD path kernels.h chooses (AVX-512 or AVX2): each output
// position sums over its in-bounds neighbours only, in register tiles (internal/conv_kernels.h),
// so nothing multiplies the zero padding (6.66 MFLOP a sample on the paper's network with it,
// 4.22 without); the input gradient runs the same kernel over the flipped, transposed kernel,
// and the kernel gradient sums over the in-bounds pairs of each offset. On the portable path
// (and in double): im2col (one row of 27*in values per output position) and one GEMM per chunk
// of samples, the chunk sized so that the im2col buffer stays in the L2 cache; Backward
// recomputes the im2col rows instead of keeping them, for the same reason.
template <typename T>
class Conv3d {
 public:
  // Precondition: every field of `shape` is positive.
  explicit Conv3d(const Conv3dShape& shape);

  const Conv3dShape& shape() const { return shape_; }
  int64_t input_size() const { return int64_t{shape_.positions()} * shape_.in_channels; }
  int64_t output_size() const { return int64_t{shape_.positions()} * shape_.out_channels; }
  // Elements of scratch that Forward and Backward need for `batch` samples (bounded whatever the
  // batch: one chunk of im2col rows and their gradients).
  int64_t ScratchSize(int batch) const;

  // output[batch][positions][out] from input[batch][positions][in]; with `relu`, max(0, .) of it
  // (fused into the SIMD kernels' stores). Preconditions: batch >= 0, scratch holds
  // ScratchSize(batch) elements, no buffer overlaps another.
  void Forward(const T* input, int batch, const T* kernel, const T* bias, T* output, T* scratch,
               bool relu = false) const;

  // The same result as Forward (up to rounding) computed directly, per output position, from the
  // non-zero inputs only: it skips the zero padding (half the products on a 3x3x5 volume) and the
  // zeros a ReLU or an empty cell leaves (about half of the rest), and reads the kernel from L2.
  // Measured on the paper's second convolution with half its inputs zero: 1.7 times as fast as
  // im2col + GEMM at any batch size (it is bound by reading kernel rows from L2). Its speed
  // depends on the data, though: with no zeros at all it would be slower than the GEMM.
  // `index_scratch` holds IndexScratchSize() ints.
  void ForwardSparse(const T* input, int batch, const T* kernel, const T* bias, T* output,
                     int* index_scratch) const;
  int64_t IndexScratchSize() const;

  // Given dL/d(output), writes dL/d(kernel), dL/d(bias) and, unless grad_input is null (the first
  // layer does not need it), dL/d(input). `input` is the one Forward saw; `scratch` as for
  // Forward.
  void Backward(const T* input, const T* grad_output, int batch, const T* kernel, T* grad_kernel,
                T* grad_bias, T* grad_input, T* scratch) const;

 private:
  int ChunkSamples(int batch) const;
  // Writes the im2col rows of `n` samples: row (s, p) = the 27 neighbour channel vectors of p.
  void Im2col(const T* input, int n, T* cols) const;
  // The adjoint of Im2col: adds each row's pieces back onto the positions they came from.
  void Col2im(const T* cols, int n, T* grad_input) const;

  Conv3dShape shape_;
  int chunk_samples_ = 1;
  // The SIMD kernels' view of the tables below (internal/conv_kernels.h).
  internal::ConvPlan Plan() const;

  // For output position p and kernel offset k (= (dl+1)*9 + (dr+1)*3 + dc+1): the input position
  // it reads, or -1 for padding. positions x 27 entries.
  std::vector<int> neighbours_;
  // Positions grouped by their set of in-bounds offsets, and each group's offsets; for each
  // offset, the positions that read an input through it (ConvPlan's fields of those names).
  std::vector<int> class_position_begin_, class_positions_, class_offset_begin_, class_offsets_;
  std::vector<int> offset_position_begin_, offset_positions_;
};

// y[batch][out] = x[batch][in] * W[in][out] + b. W is row-major [in][out].
template <typename T>
class Dense {
 public:
  // Precondition: in, out >= 1.
  Dense(int in, int out) : in_(in), out_(out) {}

  int in() const { return in_; }
  int out() const { return out_; }
  int64_t kernel_size() const { return int64_t{in_} * out_; }
  double Flops() const { return 2.0 * in_ * out_; }  // one sample

  void Forward(const T* input, int batch, const T* kernel, const T* bias, T* output) const;
  // The same (up to rounding), one sample at a time, reading only the rows of W whose input is
  // non-zero (after a ReLU about half). For one sample the product is a matrix-vector product
  // that streams W from memory (2.9 MB for the paper's first dense layer, beyond L2), so skipping
  // rows saves time; from about 8 samples on the GEMM, reading W once, wins.
  void ForwardSparse(const T* input, int batch, const T* kernel, const T* bias, T* output) const;
  // Writes dL/dW, dL/db and, unless grad_input is null, dL/dx.
  void Backward(const T* input, const T* grad_output, int batch, const T* kernel, T* grad_kernel,
                T* grad_bias, T* grad_input) const;

 private:
  int in_;
  int out_;
};

// x = max(x, 0) in place, over n elements.
template <typename T>
void ReluForward(T* x, int64_t n);
// grad *= (output > 0), where output is what ReluForward produced. At 0 the derivative is taken
// as 0.
template <typename T>
void ReluBackward(const T* output, T* grad, int64_t n);

// Inverted dropout at training time: each element is kept with probability 1 - rate and then
// scaled by 1 / (1 - rate), so that inference needs no rescaling (and no dropout at all).
//
// DropoutMask draws the mask: keep[i] = 1 for kept elements, 0 for dropped ones. It uses the raw
// engine output (not std::bernoulli_distribution, which differs between standard libraries), one
// 32-bit half of a draw per element, so a seed gives the same mask everywhere. The mask is drawn
// apart from applying it so that a minibatch split across threads gets the same mask as one
// thread would. Precondition: 0 <= rate < 1; rate 0 keeps everything and draws nothing.
void DropoutMask(int64_t n, float rate, std::mt19937_64& rng, uint8_t* keep);
// x[i] *= keep[i] / (1 - rate). This is the forward pass and, applied to the gradient, also the
// backward pass (the layer is linear in x for a fixed mask).
template <typename T>
void DropoutApply(const uint8_t* keep, float rate, T* x, int64_t n);

// Softmax cross-entropy over `classes` logits per sample.
//
// valid_masks, when not null, holds batch x classes bytes; 0 marks an action that is not valid in
// that sample's state. The softmax then runs over the valid actions only: invalid ones get
// probability exactly 0 and no gradient. That is the masked softmax used at inference to ban
// invalid actions; training on demonstrations normally passes null (the paper's plain softmax),
// which also teaches the net which actions are invalid.
//
// Writes probs[batch][classes] and returns the SUM over samples of -log probs[target] (callers
// divide by their batch; summing lets a batch split across threads add exact partial sums).
// Precondition: 0 <= targets[i] < classes. A target that its mask marks invalid has probability 0
// and contributes +infinity; a row whose mask has no valid action gets all-zero probabilities.
template <typename T>
T SoftmaxCrossEntropyForward(const T* logits, int batch, int classes, const int* targets,
                             const uint8_t* valid_masks, T* probs);
// grad_logits = scale * (probs - onehot(target)), e.g. scale = 1 / batch for the mean loss.
template <typename T>
void SoftmaxCrossEntropyBackward(const T* probs, int batch, int classes, const int* targets,
                                 T scale, T* grad_logits);

// probs = softmax(logits) over one row of n values (over the valid ones only when valid_mask is
// not null; invalid ones get 0, and an all-invalid mask gives all zeros). probs may equal logits.
template <typename T>
void Softmax(const T* logits, int n, const uint8_t* valid_mask, T* probs);

}  // namespace robotteam::nn
