// The next-action network: a stack of 3x3x3 convolutions with ReLU, then a head that turns the
// last volume into one logit per action, trained with softmax cross-entropy. Two heads:
// - kDense, the paper's: dense layers with ReLU (and optional dropout) over the whole flattened
//   volume, then a dense layer with one logit per action. It can learn any function of the
//   state, and so it also learns the positions of its training structures.
// - kPerCell: the same dense layers applied to each cell's feature vector alone (1x1x1
//   convolutions, weights shared by every cell), ending in one logit per block type at that cell.
//   A cell is scored from what the convolutions saw around it, so what it learns carries over
//   to structures it has not seen; with `global_context` every convolution's output is followed
//   by its mean over all cells (appended as as many channels again), so that each cell's score
//   can also depend on the whole construction (how far along it is, which levels are done).
//
//   nn::Architecture arch = nn::Architecture::ForWorkspace(WorkspaceSpec::Default());
//   StatusOr<nn::Model> model = nn::Model::Create(arch, /*seed=*/42);
//   if (!model.ok()) return model.status();
//   model->set_threads(2);
//
//   nn::Adam adam({.learning_rate = 1e-3});
//   std::mt19937_64 rng(7);                       // dropout draws
//   double loss = model->TrainStep(inputs, targets, /*batch=*/64, adam, rng);  // mean, pre-update
//
//   std::vector<float> x(model->input_size()), probs(model->output_size());
//   state.Encode(x.data());
//   std::vector<uint8_t> valid = state.ValidActionMask();
//   model->Probabilities(x.data(), valid.data(), probs.data());   // 0 on invalid actions
//
// Inputs are State::Encode's layout, [input_channels][levels][rows][cols] per sample (the block
// types first; extra channels, such as history, after them); outputs are indexed like action ids
// (block * cell_count + cell). A model with an embedding also takes one row index per sample
// (`persons`; null means row 0 for every sample, and an index outside [0, embedding_rows) is
// read as row 0, so a caller's bad index cannot read out of bounds). The model computes in T: BasicModel<float> (Model) trains and
// serves; BasicModel<double> exists for the finite-difference gradient checks.
//
// Speed: the convolutions run on the SIMD kernels that kernels.h chooses for the CPU (AVX-512 or
// AVX2; im2col + Eigen GEMM on the portable path); inference on small batches (and on the
// portable path at any size) uses the layers' sparse paths instead, which skip zero padding and
// zero activations (see layers.h). So a state's logits alone and in a large batch, or in
// training, differ in the last bits. Buffers are allocated
// for the largest batch seen and then reused, so after warm-up neither a training step nor a
// forward pass allocates (glibc would otherwise hand out fresh, page-faulting mappings for the
// large ones).
//
// Reproducibility: a training step splits its minibatch into threads() contiguous shards (shard
// i on thread i, the first batch % threads shards one sample larger), each computing its
// gradient sum; they are added in shard order and dropout masks are drawn for the whole batch
// before the split. So the weights after N steps are bit-identical for the same seed, data and
// thread count; another thread count changes only the rounding.
//
// Thread-safety: const methods (Forward, Probabilities, Loss, Parameters, ...) may run
// concurrently from any number of threads on one model: each thread uses its own thread_local
// scratch (shared by all models of that scalar type); a large batch borrows the model's other
// threads only when they are idle.
// Non-const methods (TrainStep, ComputeGradients, SetParameters, set_threads,
// mutable_flat_parameters) need exclusive access, including from the const ones.
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "core/nn/layers.h"
#include "core/nn/optimizer.h"
#include "core/nn/tensor.h"
#include "core/nn/thread_pool.h"
#include "core/status.h"
#include "core/workspace.h"

namespace robotteam::nn {

enum class Head { kDense, kPerCell };

// The shape of the network; part of a training config and of a model artifact.
struct Architecture {
  std::vector<int> conv_channels{32, 64};  // output channels of each 3x3x3 convolution
  // Width of each hidden dense layer: over the whole volume (kDense) or per cell (kPerCell).
  std::vector<int> dense_units{256};
  Head head = Head::kDense;
  // After each convolution's ReLU, its channel means over all positions appended to every
  // position (the next layer then reads twice the channels).
  bool global_context = false;
  // Dropout rate after each hidden dense layer's ReLU, at training time only (not after the
  // convolutions, where neighbouring cells carry the same information). 0 disables it.
  float dropout = 0;
  int input_channels = 0;  // block types plus any extra channels
  int levels = 0;
  int rows = 0;
  int cols = 0;
  int outputs = 0;  // logits: one per action
  // A learned per-person embedding: `embedding_rows` vectors of `embedding_dim` values; each
  // sample names its row, whose vector is broadcast to every cell as embedding_dim extra input
  // channels of the first layer (after the caller's input_channels). Both 0: no embedding.
  int embedding_rows = 0;
  int embedding_dim = 0;

  // The paper's network for a workspace: input channels = block types (+ extra), outputs = all
  // actions (90 for the default workspace, 135 with three block types).
  static Architecture ForWorkspace(const WorkspaceSpec& spec, int extra_input_channels = 0);

  // OK, or INVALID_ARGUMENT naming the field: "conv_channels[1]: 0 is not in 1..4096",
  // "dropout: 1 is not in [0, 1)", "levels: 0 is not in 1..64", "outputs: 91 is not a multiple
  // of the 45 positions" (a per-cell head), ...; also when the network would exceed 2^28
  // parameters.
  Status Validate() const;
  // The number of parameters (weights, biases, the embedding table), computed from the shape
  // alone, so that a caller can check what it was given before building the network.
  // Precondition: Validate() is OK (the fields are in range, so the count cannot overflow).
  int64_t ParameterCount() const;

  // "input 2x3x3x5, conv 32-64, dense 256, dropout 0, outputs 90" (", embedding 51x8" when
  // there is one); a per-cell head: "input 9x3x3x5, conv 32-32-32 + context, per-cell 32,
  // dropout 0, outputs 90".
  std::string ToString() const;
  // The layers alone, without the sizes the input and workspace fill in: "conv 32-64, dense
  // 256, dropout 0".
  std::string LayersToString() const;

  friend bool operator==(const Architecture&, const Architecture&) = default;
};

template <typename T>
class BasicModel {
 public:
  using Scalar = T;

  // Validates `arch` and initializes the weights: He initialization (normal with standard
  // deviation sqrt(2 / fan_in), fan_in = 27 * in_channels for a convolution and the input width
  // for a dense layer, the output layer included), drawn from a std::mt19937_64 seeded with
  // `seed` through core/generate.h's portable UniformDouble; biases 0. The same seed gives the
  // same weights on every platform. Errors: those of Architecture::Validate.
  static StatusOr<BasicModel> Create(const Architecture& arch, uint64_t seed);

  // Copies carry the architecture, weights and thread count; not the scratch buffers.
  BasicModel(const BasicModel& other);
  BasicModel& operator=(const BasicModel& other);
  BasicModel(BasicModel&&) noexcept;
  BasicModel& operator=(BasicModel&&) noexcept;
  ~BasicModel();

  const Architecture& architecture() const { return arch_; }
  int input_size() const { return input_size_; }    // input_channels * levels * rows * cols
  int output_size() const { return arch_.outputs; }

  // Threads for TrainStep/ComputeGradients (clamped to >= 1; default 1), and for inference on
  // batches of more than one chunk of 64 states (Forward, Probabilities, Loss): their chunks are
  // spread over the threads when no other call is using them, else computed on the calling
  // thread. A chunk is computed the same way on any thread, so the results do not depend on
  // the thread count.
  void set_threads(int threads);
  int threads() const { return threads_; }

  // Inference (no dropout): logits[batch][outputs] for inputs[batch][input_size()]. Large batches
  // run in chunks of 64 samples, so memory stays bounded (and on threads(), see set_threads).
  // Precondition: batch >= 0.
  void Forward(const T* inputs, int batch, T* logits, const int* persons = nullptr) const;

  // The action distribution of one state: softmax over all outputs, or, when valid_mask is not
  // null (output_size() bytes, non-zero = valid, e.g. State::ValidActionMask), over the valid
  // actions only, giving exactly 0 to the others. If no action is valid, all are 0.
  void Probabilities(const T* input, const uint8_t* valid_mask, T* probs, int person = 0) const;
  // The same for a batch; valid_masks is null or batch x outputs bytes.
  void Probabilities(const T* inputs, int batch, const uint8_t* valid_masks, T* probs,
                     const int* persons = nullptr) const;

  // Mean negative log-likelihood of the targets (inference mode), e.g. for validation. With
  // valid_masks (batch x outputs bytes, or null) it is the masked softmax's: +infinity if a
  // target is masked out. NaN if a target is outside [0, outputs).
  double Loss(const T* inputs, const int* targets, int batch,
              const uint8_t* valid_masks = nullptr, const int* persons = nullptr) const;

  // One minibatch step: forward (with dropout drawn from rng), softmax cross-entropy against
  // targets (action ids; with valid_masks, batch x outputs bytes, the masked softmax), backward,
  // then one optimizer update. Returns the mean loss before the update. If batch < 1 or a target
  // is outside [0, outputs), returns NaN and changes nothing (checked first: bad data must not
  // write out of bounds). Draws from rng only when dropout > 0 (one 64-bit draw per two hidden
  // units of each sample).
  double TrainStep(const T* inputs, const int* targets, int batch, BasicOptimizer<T>& optimizer,
                   std::mt19937_64& rng, const uint8_t* valid_masks = nullptr,
                   const int* persons = nullptr);

  // TrainStep without the update: fills flat_gradients() with the gradient of the mean loss and
  // returns that loss. For gradient checks and for callers with their own update.
  double ComputeGradients(const T* inputs, const int* targets, int batch, std::mt19937_64& rng,
                          const uint8_t* valid_masks = nullptr, const int* persons = nullptr);

  // The weights by name, in layer order: conv{i}/kernel [3,3,3,in,out] and conv{i}/bias [out]
  // for each convolution, dense{j}/kernel [in,out] and dense{j}/bias [out] for each hidden dense
  // layer, logits/kernel [in,outputs] and logits/bias [outputs], then embedding [rows,dim] when
  // there is one (initialised to 0: every person starts as the unknown one). A dense layer after
  // the convolutions reads the last volume flattened as [levels][rows][cols][channels]; the
  // first layer's input channels are input_channels then embedding_dim. With global context a
  // convolution after the first reads the previous one's channels then their means. A per-cell
  // head's layers read one cell's channels, and its logits/kernel is [in, outputs / positions]
  // (one column per block type), the logit of action (type t, cell p) being column t at cell p.
  std::vector<NamedTensor> Parameters() const;
  // Replaces every weight; the tensors may come in any order. INVALID_ARGUMENT, leaving the model
  // unchanged, when a tensor is missing, unexpected or given twice, has another shape
  // ("tensor conv0/kernel: shape [3,3,3,2,16] does not match the architecture's [3,3,3,2,32]"),
  // has a value count that does not match its shape, or holds a NaN or infinity.
  Status SetParameters(const std::vector<NamedTensor>& tensors);

  // All weights as one vector, tensors in the order of Parameters(), each row-major. Writing
  // through the mutable view changes the model (tests perturb single weights this way).
  std::span<const T> flat_parameters() const { return params_; }
  std::span<T> mutable_flat_parameters() { return params_; }
  // The gradient computed by the last TrainStep or ComputeGradients, laid out as the weights.
  std::span<const T> flat_gradients() const { return grads_; }

  int64_t parameter_count() const { return static_cast<int64_t>(params_.size()); }
  // FLOPs (multiply-adds x 2) of one sample's forward pass, counting the convolutions' products
  // with the zero padding, since the GEMMs perform them, and not the bias additions: 6.65 M for
  // the paper-sized net (6.66 M with the bias additions).
  double ForwardFlops() const;
  // The same for one sample's forward plus backward pass: each layer's backward costs twice its
  // forward (weight gradient and input gradient), except the first layer's, which needs no input
  // gradient.
  double TrainingFlops() const;

 private:
  struct TensorInfo {
    std::string name;
    std::vector<int64_t> shape;
    int64_t offset = 0;  // into params_
    int64_t size = 0;
    int fan_in = 0;  // > 0 for kernels (He init), 0 for biases
  };
  struct Buffers;  // per-thread activations, gradients and scratch
  struct Runtime;  // training buffers

  BasicModel() = default;
  void Build(const Architecture& arch);
  const T* Kernel(int layer) const { return params_.data() + tensors_[2 * layer].offset; }
  const T* Bias(int layer) const { return params_.data() + tensors_[2 * layer + 1].offset; }
  static Buffers& InferenceBuffers();
  // Calls fn(k, first sample, samples, buffers) for each chunk k of an inference batch, on the
  // pool's threads when it is idle (each with its own InferenceBuffers), else on this one.
  template <typename Fn>
  void ForEachInferenceChunk(int batch, const Fn& fn) const;
  bool TargetsInRange(const int* targets, int batch) const;
  void ReserveBuffers(Buffers& buf, int batch, bool training) const;
  // Forward pass of n samples into `logits` (which may be buf's own). Training uses the GEMM
  // paths and applies the dropout masks `keep` (null: none); inference uses the sparse paths for
  // small batches.
  void ForwardPass(const T* inputs, const int* persons, int n, Buffers& buf, bool training,
                   const uint8_t* const* keep, T* logits) const;
  int PersonRow(const int* persons, int s) const;
  // One shard of a training step: forward, loss, backward into `grads` (the sum over the shard
  // of each sample's gradient times `scale`). Returns the shard's summed loss.
  T ShardGradients(const T* inputs, const int* persons, const int* targets, const uint8_t* masks,
                   int n, const uint8_t* const* keep, T scale, Buffers& buf, T* grads) const;
  // Computes every shard's gradient; afterwards, shard 0's is in grads_ and the others in the
  // runtime's buffers, not yet added (TrainStep adds them while it updates).
  double ShardedGradients(const T* inputs, const int* targets, int batch, std::mt19937_64& rng,
                          const uint8_t* valid_masks, const int* persons);
  // grads_[begin, end) += the other shards' gradients, in shard order.
  void ReduceGradients(int64_t begin, int64_t end);
  Runtime& runtime();

  Architecture arch_;
  int positions_ = 0;
  int input_size_ = 0;
  int x0_channels_ = 0;  // input_channels + embedding_dim
  int rows_per_sample_ = 1;  // rows a dense layer sees per sample: positions for a per-cell head
  // The volume the head reads: the last convolution's output, or its context-extended copy.
  const T* HeadInput(const Buffers& buf) const;
  std::vector<Conv3d<T>> convs_;
  std::vector<Dense<T>> denses_;  // hidden layers, then the output layer
  std::vector<TensorInfo> tensors_;
  std::vector<T> params_;
  std::vector<T> grads_;
  int threads_ = 1;
  std::unique_ptr<ThreadPool> pool_;  // threads_ - 1 workers; null for one thread
  int shards_used_ = 1;  // shards of the last ShardedGradients
  std::unique_ptr<Runtime> runtime_;  // created on the first training step
};

using Model = BasicModel<float>;

extern template class BasicModel<float>;
extern template class BasicModel<double>;

}  // namespace robotteam::nn
