#include "core/nn/model.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <type_traits>
#include <utility>

#include <Eigen/Core>

#include "core/generate.h"
#include "core/nn/internal/kernel_choice.h"
#include "core/nn/thread_pool.h"

namespace robotteam::nn {
namespace {

constexpr int kMaxExtent = 64;
constexpr int kMaxChannels = 4096;
constexpr int kMaxUnits = 65536;
constexpr int kMaxOutputs = 1 << 20;
constexpr int kMaxEmbeddingDim = 256;
constexpr int64_t kMaxParameters = int64_t{1} << 28;
// Inference runs in chunks of this many samples: big enough for efficient GEMMs, small enough
// that a thread's scratch stays a few MB whatever batch a caller passes.
constexpr int kInferenceChunk = 64;
// Inference uses the convolutions' sparse path (1.7 times the GEMM's speed on the paper-sized
// net with half its activations zero) on the portable path, and on the SIMD paths up to this
// batch size: in smaller batches, the SIMD kernels' tiles of output rows (which group the
// positions of a border class across samples) are mostly empty; at 256 they run 1.2 to 1.9
// times as fast as the sparse path. The dense layers' sparse path serves up to
// kSparseDenseMaxBatch (the measured crossover). Training always uses the dense paths, whose
// speed does not depend on the data.
constexpr int kSparseConvMaxBatch = 8;
constexpr int kSparseDenseMaxBatch = 4;

// Whether Conv3d<T>::Forward runs on the SIMD kernels (kernels.h).
template <typename T>
bool SimdConvolutions() {
  return std::is_same_v<T, float> && internal::ActiveConvKernels() != nullptr;
}

Status CheckRange(const std::string& field, double value, double lo, double hi) {
  if (value >= lo && value <= hi) return Status::Ok();
  auto fmt = [](double v) {
    std::string s = std::to_string(v);
    s.erase(s.find_last_not_of('0') + 1);
    if (!s.empty() && s.back() == '.') s.pop_back();
    return s;
  };
  return Status::InvalidArgument(field + ": " + fmt(value) + " is not in " + fmt(lo) + ".." +
                                 fmt(hi));
}

template <typename V>
void Grow(V& v, int64_t n) {
  if (static_cast<int64_t>(v.size()) < n) v.resize(static_cast<size_t>(n));
}

// A standard normal draw from the raw engine (Box-Muller on core/generate.h's UniformDouble), so
// that a seed names the same weights with every standard library.
double StandardNormal(std::mt19937_64& rng) {
  const double u1 = 1.0 - UniformDouble(rng);  // in (0, 1]: log is finite
  const double u2 = UniformDouble(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::string Join(const std::vector<int>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) {
    if (i > 0) s += '-';
    s += std::to_string(v[i]);
  }
  return s.empty() ? "none" : s;
}

// Appends to each position of each sample the channel means over the sample's positions:
// out[s][p] = (in[s][p][0..c), mean_p' in[s][p'][0..c)).
template <typename T>
void AppendContext(const T* in, int n, int positions, int c, T* out) {
  for (int s = 0; s < n; ++s) {
    const T* x = in + int64_t{s} * positions * c;
    T* y = out + int64_t{s} * positions * 2 * c;
    T* mean = y + c;  // computed into the first position's context slot, then copied
    std::fill(mean, mean + c, T(0));
    for (int p = 0; p < positions; ++p) {
      for (int k = 0; k < c; ++k) mean[k] += x[p * c + k];
    }
    for (int k = 0; k < c; ++k) mean[k] /= static_cast<T>(positions);
    for (int p = 0; p < positions; ++p) {
      std::copy(x + p * c, x + (p + 1) * c, y + p * 2 * c);
      if (p > 0) std::copy(mean, mean + c, y + p * 2 * c + c);
    }
  }
}

// The adjoint of AppendContext: grad_in[s][p][k] = grad_out[s][p][k] + (1 / positions) *
// sum_p' grad_out[s][p'][c + k].
template <typename T>
void AppendContextBackward(const T* grad_out, int n, int positions, int c, T* grad_in) {
  // Channel by channel, so that a training step allocates nothing (see model.h).
  for (int s = 0; s < n; ++s) {
    const T* g = grad_out + int64_t{s} * positions * 2 * c;
    T* d = grad_in + int64_t{s} * positions * c;
    for (int k = 0; k < c; ++k) {
      T mean = 0;
      for (int p = 0; p < positions; ++p) mean += g[p * 2 * c + c + k];
      mean /= static_cast<T>(positions);
      for (int p = 0; p < positions; ++p) d[p * c + k] = g[p * 2 * c + k] + mean;
    }
  }
}

}  // namespace

Architecture Architecture::ForWorkspace(const WorkspaceSpec& spec, int extra_input_channels) {
  Architecture a;
  a.input_channels = spec.type_count() + extra_input_channels;
  a.levels = spec.levels();
  a.rows = spec.rows();
  a.cols = spec.cols();
  a.outputs = spec.action_count();
  return a;
}

Status Architecture::Validate() const {
  RT_RETURN_IF_ERROR(CheckRange("input_channels", input_channels, 1, kMaxChannels));
  RT_RETURN_IF_ERROR(CheckRange("levels", levels, 1, kMaxExtent));
  RT_RETURN_IF_ERROR(CheckRange("rows", rows, 1, kMaxExtent));
  RT_RETURN_IF_ERROR(CheckRange("cols", cols, 1, kMaxExtent));
  RT_RETURN_IF_ERROR(CheckRange("outputs", outputs, 1, kMaxOutputs));
  if (embedding_rows != 0 || embedding_dim != 0) {
    RT_RETURN_IF_ERROR(CheckRange("embedding_rows", embedding_rows, 1, kMaxUnits));
    RT_RETURN_IF_ERROR(CheckRange("embedding_dim", embedding_dim, 1, kMaxEmbeddingDim));
  }
  for (size_t i = 0; i < conv_channels.size(); ++i) {
    RT_RETURN_IF_ERROR(CheckRange("conv_channels[" + std::to_string(i) + "]", conv_channels[i],
                                  1, kMaxChannels));
  }
  for (size_t i = 0; i < dense_units.size(); ++i) {
    RT_RETURN_IF_ERROR(
        CheckRange("dense_units[" + std::to_string(i) + "]", dense_units[i], 1, kMaxUnits));
  }
  const int64_t positions = int64_t{levels} * rows * cols;
  if (head == Head::kPerCell && outputs % positions != 0) {
    return Status::InvalidArgument("outputs: " + std::to_string(outputs) +
                                   " is not a multiple of the " + std::to_string(positions) +
                                   " positions (a per-cell head scores each block type at each "
                                   "cell)");
  }
  if (!(dropout >= 0 && dropout < 1)) {  // also rejects NaN
    return Status::InvalidArgument("dropout: " + std::to_string(dropout) + " is not in [0, 1)");
  }
  const int64_t params = ParameterCount();
  if (params > kMaxParameters) {
    return Status::InvalidArgument("the network would have " + std::to_string(params) +
                                   " parameters, more than " + std::to_string(kMaxParameters));
  }
  return Status::Ok();
}

int64_t Architecture::ParameterCount() const {
  const int64_t positions = int64_t{levels} * rows * cols;
  int64_t params = int64_t{embedding_rows} * embedding_dim;
  int64_t width = input_channels + embedding_dim;
  for (int c : conv_channels) {
    params += 27 * width * c + c;
    width = global_context ? 2 * c : c;
  }
  if (head == Head::kDense) width *= positions;
  for (int u : dense_units) {
    params += width * u + u;
    width = u;
  }
  const int64_t last = head == Head::kPerCell ? outputs / positions : outputs;
  params += width * last + last;
  return params;
}

std::string Architecture::LayersToString() const {
  std::string d = std::to_string(dropout);
  d.erase(d.find_last_not_of('0') + 1);
  if (d.back() == '.') d.pop_back();
  return "conv " + Join(conv_channels) + (global_context ? " + context" : "") +
         (head == Head::kPerCell ? ", per-cell " : ", dense ") + Join(dense_units) +
         ", dropout " + d;
}

std::string Architecture::ToString() const {
  return "input " + std::to_string(input_channels) + "x" + std::to_string(levels) + "x" +
         std::to_string(rows) + "x" + std::to_string(cols) + ", " + LayersToString() +
         ", outputs " + std::to_string(outputs) +
         (embedding_dim > 0 ? ", embedding " + std::to_string(embedding_rows) + "x" +
                                  std::to_string(embedding_dim)
                            : "");
}

// Activations of every layer (kept for the backward pass), gradient ping-pong buffers and the
// convolutions' scratch, for up to `capacity` samples. Grown, never shrunk.
template <typename T>
struct BasicModel<T>::Buffers {
  std::vector<T> x0;  // the input transposed to channels-last, embedding channels appended
  std::vector<std::vector<T>> conv_out;
  std::vector<std::vector<T>> context_out;  // conv_out with the channel means appended
  std::vector<T> cell_logits;               // a per-cell head's [sample][position][type]
  std::vector<std::vector<T>> dense_out;
  std::vector<T> logits;
  std::vector<T> probs;
  std::vector<T> grad_a;
  std::vector<T> grad_b;
  std::vector<T> scratch;
  std::vector<int> index_scratch;  // the convolutions' sparse path
};

template <typename T>
struct BasicModel<T>::Runtime {
  std::vector<Buffers> shards;
  std::vector<std::vector<T>> shard_grads;  // shards 1.. (shard 0 writes grads_ directly)
  std::vector<std::vector<uint8_t>> keep;   // dropout masks, per hidden dense layer
  std::vector<std::vector<const uint8_t*>> shard_keep;  // per shard: its part of each mask
  std::vector<double> shard_loss;
};

template <typename T>
StatusOr<BasicModel<T>> BasicModel<T>::Create(const Architecture& arch, uint64_t seed) {
  RT_RETURN_IF_ERROR(arch.Validate());
  BasicModel m;
  m.Build(arch);
  std::mt19937_64 rng(seed);
  for (const TensorInfo& t : m.tensors_) {
    if (t.fan_in == 0) continue;  // biases stay 0
    const double stddev = std::sqrt(2.0 / t.fan_in);
    T* p = m.params_.data() + t.offset;
    for (int64_t i = 0; i < t.size; ++i) p[i] = static_cast<T>(stddev * StandardNormal(rng));
  }
  return m;
}

template <typename T>
void BasicModel<T>::Build(const Architecture& arch) {
  arch_ = arch;
  positions_ = arch.levels * arch.rows * arch.cols;
  input_size_ = arch.input_channels * positions_;
  x0_channels_ = arch.input_channels + arch.embedding_dim;
  rows_per_sample_ = arch.head == Head::kPerCell ? positions_ : 1;
  int64_t offset = 0;
  auto add = [&](std::string name, std::vector<int64_t> shape, int fan_in) {
    TensorInfo t{std::move(name), std::move(shape), offset, 0, fan_in};
    t.size = ShapeElementCount(t.shape);
    offset += t.size;
    tensors_.push_back(std::move(t));
  };
  int width = x0_channels_;
  for (size_t i = 0; i < arch.conv_channels.size(); ++i) {
    const int out = arch.conv_channels[i];
    convs_.emplace_back(Conv3dShape{width, out, arch.levels, arch.rows, arch.cols});
    const std::string n = "conv" + std::to_string(i);
    add(n + "/kernel", {3, 3, 3, width, out}, 27 * width);
    add(n + "/bias", {out}, 0);
    width = arch.global_context ? 2 * out : out;
  }
  if (arch.head == Head::kDense) width *= positions_;
  for (size_t j = 0; j <= arch.dense_units.size(); ++j) {
    const bool last = j == arch.dense_units.size();
    const int out = last ? arch.outputs / rows_per_sample_ : arch.dense_units[j];
    denses_.emplace_back(width, out);
    const std::string n = last ? "logits" : "dense" + std::to_string(j);
    add(n + "/kernel", {width, out}, width);
    add(n + "/bias", {out}, 0);
    width = out;
  }
  if (arch.embedding_dim > 0) add("embedding", {arch.embedding_rows, arch.embedding_dim}, 0);
  params_.assign(static_cast<size_t>(offset), T(0));
  grads_.assign(static_cast<size_t>(offset), T(0));
}

template <typename T>
BasicModel<T>::BasicModel(const BasicModel& o)
    : arch_(o.arch_),
      positions_(o.positions_),
      input_size_(o.input_size_),
      x0_channels_(o.x0_channels_),
      rows_per_sample_(o.rows_per_sample_),
      convs_(o.convs_),
      denses_(o.denses_),
      tensors_(o.tensors_),
      params_(o.params_),
      grads_(o.grads_.size(), T(0)) {
  set_threads(o.threads_);  // its own threads: a copy may train beside the original
}

template <typename T>
BasicModel<T>& BasicModel<T>::operator=(const BasicModel& o) {
  if (this != &o) *this = BasicModel(o);
  return *this;
}

template <typename T>
BasicModel<T>::BasicModel(BasicModel&&) noexcept = default;
template <typename T>
BasicModel<T>& BasicModel<T>::operator=(BasicModel&&) noexcept = default;
template <typename T>
BasicModel<T>::~BasicModel() = default;

template <typename T>
void BasicModel<T>::set_threads(int threads) {
  threads = std::max(threads, 1);
  if (threads == threads_) return;
  threads_ = threads;
  pool_ = threads > 1 ? std::make_unique<ThreadPool>(threads) : nullptr;
  runtime_.reset();  // rebuilt for the new thread count on the next step
}

template <typename T>
typename BasicModel<T>::Runtime& BasicModel<T>::runtime() {
  if (!runtime_) {
    runtime_ = std::make_unique<Runtime>();
    runtime_->shards.resize(static_cast<size_t>(threads_));
    runtime_->shard_grads.resize(static_cast<size_t>(threads_ - 1));
    runtime_->keep.resize(arch_.dense_units.size());
    runtime_->shard_keep.assign(static_cast<size_t>(threads_),
                                std::vector<const uint8_t*>(arch_.dense_units.size()));
    runtime_->shard_loss.resize(static_cast<size_t>(threads_));
  }
  return *runtime_;
}

template <typename T>
void BasicModel<T>::ReserveBuffers(Buffers& buf, int batch, bool training) const {
  const int64_t n = batch;
  const int64_t x0_size = int64_t{x0_channels_} * positions_;
  Grow(buf.x0, n * x0_size);
  if (buf.conv_out.size() < convs_.size()) buf.conv_out.resize(convs_.size());
  if (arch_.global_context && buf.context_out.size() < convs_.size()) {
    buf.context_out.resize(convs_.size());
  }
  if (buf.dense_out.size() + 1 < denses_.size()) buf.dense_out.resize(denses_.size() - 1);
  int64_t widest = x0_size;
  int64_t scratch = 0;
  int64_t index_scratch = 0;
  const int64_t rows = rows_per_sample_;
  for (size_t i = 0; i < convs_.size(); ++i) {
    Grow(buf.conv_out[i], n * convs_[i].output_size());
    widest = std::max(widest, convs_[i].output_size());
    if (arch_.global_context) {
      Grow(buf.context_out[i], 2 * n * convs_[i].output_size());
      widest = std::max(widest, 2 * convs_[i].output_size());
    }
    scratch = std::max(scratch, convs_[i].ScratchSize(batch));
    index_scratch = std::max(index_scratch, convs_[i].IndexScratchSize());
  }
  if (!training) Grow(buf.index_scratch, index_scratch);
  for (size_t j = 0; j + 1 < denses_.size(); ++j) {
    Grow(buf.dense_out[j], n * rows * denses_[j].out());
    widest = std::max<int64_t>(widest, rows * denses_[j].out());
  }
  if (rows > 1) Grow(buf.cell_logits, n * arch_.outputs);
  Grow(buf.scratch, scratch);
  Grow(buf.logits, n * arch_.outputs);
  Grow(buf.probs, n * arch_.outputs);
  if (training) {
    widest = std::max<int64_t>(widest, arch_.outputs);
    Grow(buf.grad_a, n * widest);
    Grow(buf.grad_b, n * widest);
  }
}

template <typename T>
int BasicModel<T>::PersonRow(const int* persons, int s) const {
  if (persons == nullptr) return 0;
  const int row = persons[s];
  return row >= 0 && row < arch_.embedding_rows ? row : 0;
}

template <typename T>
const T* BasicModel<T>::HeadInput(const Buffers& buf) const {
  if (convs_.empty()) return buf.x0.data();
  return arch_.global_context ? buf.context_out.back().data() : buf.conv_out.back().data();
}

template <typename T>
void BasicModel<T>::ForwardPass(const T* inputs, const int* persons, int n, Buffers& buf,
                                bool training, const uint8_t* const* keep, T* logits) const {
  const bool sparse_conv = !training && (n <= kSparseConvMaxBatch || !SimdConvolutions<T>());
  const int rows = n * rows_per_sample_;  // the dense layers' batch
  const bool sparse_dense = !training && rows <= kSparseDenseMaxBatch;
  // [channels][positions] -> [positions][channels], per sample, then the sample's embedding
  // row in the last channels of every position.
  const int ci = arch_.input_channels;
  const int cx = x0_channels_;
  const int dim = arch_.embedding_dim;
  const int P = positions_;
  const T* embedding = dim > 0 ? params_.data() + tensors_.back().offset : nullptr;
  for (int s = 0; s < n; ++s) {
    const T* in = inputs + int64_t{s} * input_size_;
    T* out = buf.x0.data() + int64_t{s} * P * cx;
    for (int c = 0; c < ci; ++c) {
      for (int p = 0; p < P; ++p) out[p * cx + c] = in[c * P + p];
    }
    if (dim == 0) continue;
    const T* e = embedding + int64_t{PersonRow(persons, s)} * dim;
    for (int p = 0; p < P; ++p) std::copy(e, e + dim, out + p * cx + ci);
  }
  const T* a = buf.x0.data();
  for (size_t i = 0; i < convs_.size(); ++i) {
    T* y = buf.conv_out[i].data();
    const int layer = static_cast<int>(i);
    if (sparse_conv) {
      convs_[i].ForwardSparse(a, n, Kernel(layer), Bias(layer), y, buf.index_scratch.data());
    } else {
      convs_[i].Forward(a, n, Kernel(layer), Bias(layer), y, buf.scratch.data(), /*relu=*/true);
    }
    if (sparse_conv) ReluForward(y, n * convs_[i].output_size());
    a = y;
    if (arch_.global_context) {
      AppendContext(y, n, P, convs_[i].shape().out_channels, buf.context_out[i].data());
      a = buf.context_out[i].data();
    }
  }
  const int first_dense = static_cast<int>(convs_.size());
  for (size_t j = 0; j + 1 < denses_.size(); ++j) {
    T* y = buf.dense_out[j].data();
    const int layer = first_dense + static_cast<int>(j);
    if (sparse_dense) {
      denses_[j].ForwardSparse(a, rows, Kernel(layer), Bias(layer), y);
    } else {
      denses_[j].Forward(a, rows, Kernel(layer), Bias(layer), y);
    }
    const int64_t count = int64_t{rows} * denses_[j].out();
    ReluForward(y, count);
    if (keep != nullptr && arch_.dropout > 0) DropoutApply(keep[j], arch_.dropout, y, count);
    a = y;
  }
  const int out_layer = first_dense + static_cast<int>(denses_.size()) - 1;
  T* out = rows_per_sample_ > 1 ? buf.cell_logits.data() : logits;
  if (sparse_dense) {
    denses_.back().ForwardSparse(a, rows, Kernel(out_layer), Bias(out_layer), out);
  } else {
    denses_.back().Forward(a, rows, Kernel(out_layer), Bias(out_layer), out);
  }
  if (rows_per_sample_ > 1) {
    // [sample][position][type] -> [sample][type][position]: action ids are type * cells + cell.
    const int types = denses_.back().out();
    for (int s = 0; s < n; ++s) {
      const T* from = out + int64_t{s} * P * types;
      T* to = logits + int64_t{s} * arch_.outputs;
      for (int p = 0; p < P; ++p) {
        for (int t = 0; t < types; ++t) to[t * P + p] = from[p * types + t];
      }
    }
  }
}

template <typename T>
typename BasicModel<T>::Buffers& BasicModel<T>::InferenceBuffers() {
  // One per thread (and scalar type), shared by every model: that is what makes the const
  // methods safe to call concurrently without locks, and it is grown only to the largest model.
  static thread_local Buffers buf;
  return buf;
}

template <typename T>
template <typename Fn>
void BasicModel<T>::ForEachInferenceChunk(int batch, const Fn& fn) const {
  const int chunks = (batch + kInferenceChunk - 1) / kInferenceChunk;
  // Chunk k on thread k % threads; fn(k, ...) writes only what belongs to chunk k.
  auto run = [&](int thread, int threads) {
    Buffers& buf = InferenceBuffers();
    for (int k = thread; k < chunks; k += threads) {
      const int s0 = k * kInferenceChunk;
      const int n = std::min(kInferenceChunk, batch - s0);
      ReserveBuffers(buf, n, /*training=*/false);
      fn(k, s0, n, buf);
    }
  };
  const int threads = pool_ ? std::min(pool_->size(), chunks) : 1;
  if (threads > 1 && pool_->TryRun(threads, [&](int i) { run(i, threads); })) return;
  run(0, 1);
}

template <typename T>
void BasicModel<T>::Forward(const T* inputs, int batch, T* logits, const int* persons) const {
  ForEachInferenceChunk(batch, [&](int, int s0, int n, Buffers& buf) {
    ForwardPass(inputs + int64_t{s0} * input_size_, persons ? persons + s0 : nullptr, n, buf,
                /*training=*/false, nullptr, logits + int64_t{s0} * arch_.outputs);
  });
}

template <typename T>
void BasicModel<T>::Probabilities(const T* input, const uint8_t* valid_mask, T* probs,
                                  int person) const {
  Probabilities(input, 1, valid_mask, probs, &person);
}

template <typename T>
void BasicModel<T>::Probabilities(const T* inputs, int batch, const uint8_t* valid_masks,
                                  T* probs, const int* persons) const {
  Forward(inputs, batch, probs, persons);
  const int o = arch_.outputs;
  for (int s = 0; s < batch; ++s) {
    T* row = probs + int64_t{s} * o;
    Softmax(row, o, valid_masks ? valid_masks + int64_t{s} * o : nullptr, row);
  }
}

template <typename T>
bool BasicModel<T>::TargetsInRange(const int* targets, int batch) const {
  for (int i = 0; i < batch; ++i) {
    if (targets[i] < 0 || targets[i] >= arch_.outputs) return false;
  }
  return true;
}

template <typename T>
double BasicModel<T>::Loss(const T* inputs, const int* targets, int batch,
                           const uint8_t* valid_masks, const int* persons) const {
  if (!TargetsInRange(targets, batch)) return std::numeric_limits<double>::quiet_NaN();
  const int o = arch_.outputs;
  // Each chunk's sum, added in chunk order below: the same total on any number of threads.
  std::vector<double> chunk_loss(static_cast<size_t>((batch + kInferenceChunk - 1) / kInferenceChunk));
  ForEachInferenceChunk(batch, [&](int k, int s0, int n, Buffers& buf) {
    ForwardPass(inputs + int64_t{s0} * input_size_, persons ? persons + s0 : nullptr, n, buf,
                /*training=*/false, nullptr, buf.logits.data());
    chunk_loss[static_cast<size_t>(k)] = SoftmaxCrossEntropyForward(
        buf.logits.data(), n, o, targets + s0,
        valid_masks ? valid_masks + int64_t{s0} * o : nullptr, buf.probs.data());
  });
  double total = 0;
  for (double l : chunk_loss) total += l;
  return batch > 0 ? total / batch : 0.0;
}

template <typename T>
T BasicModel<T>::ShardGradients(const T* inputs, const int* persons, const int* targets,
                                const uint8_t* masks, int n, const uint8_t* const* keep, T scale,
                                Buffers& buf, T* grads) const {
  ForwardPass(inputs, persons, n, buf, /*training=*/true, keep, buf.logits.data());
  const int o = arch_.outputs;
  const T loss =
      SoftmaxCrossEntropyForward(buf.logits.data(), n, o, targets, masks, buf.probs.data());
  T* g = buf.grad_a.data();      // dL/d(output of the layer being undone)
  T* other = buf.grad_b.data();  // receives dL/d(its input)
  SoftmaxCrossEntropyBackward(buf.probs.data(), n, o, targets, scale, g);
  const int P = positions_;
  const int rows = n * rows_per_sample_;
  if (rows_per_sample_ > 1) {  // back to the head's [sample][position][type]
    const int types = denses_.back().out();
    for (int s = 0; s < n; ++s) {
      const T* from = g + int64_t{s} * o;
      T* to = other + int64_t{s} * P * types;
      for (int p = 0; p < P; ++p) {
        for (int t = 0; t < types; ++t) to[p * types + t] = from[t * P + p];
      }
    }
    std::swap(g, other);
  }
  // dL/d(conv i's ReLU output) from dL/d(what the next layer read), in g.
  auto undo_context = [&](int i) {
    if (!arch_.global_context) return;
    AppendContextBackward(g, n, P, convs_[i].shape().out_channels, other);
    std::swap(g, other);
  };

  auto grad_of = [&](int layer, int which) { return grads + tensors_[2 * layer + which].offset; };
  const int first_dense = static_cast<int>(convs_.size());
  // The first layer's input gradient is needed only to learn the embedding.
  const bool embedding = arch_.embedding_dim > 0;
  for (int j = static_cast<int>(denses_.size()) - 1; j >= 0; --j) {
    const int layer = first_dense + j;
    const T* in = j > 0 ? buf.dense_out[j - 1].data() : HeadInput(buf);
    const bool need_input_grad = j > 0 || !convs_.empty() || embedding;
    denses_[j].Backward(in, g, rows, Kernel(layer), grad_of(layer, 0), grad_of(layer, 1),
                        need_input_grad ? other : nullptr);
    if (!need_input_grad) break;
    std::swap(g, other);
    if (j == 0 && convs_.empty()) break;  // g is dL/dx0
    if (j > 0) {
      const int64_t count = int64_t{rows} * denses_[j - 1].out();
      if (keep != nullptr && arch_.dropout > 0) DropoutApply(keep[j - 1], arch_.dropout, g, count);
      // Where dropout zeroed the stored output the gradient is already 0, so the post-dropout
      // values give the ReLU's mask.
      ReluBackward(buf.dense_out[j - 1].data(), g, count);
    } else {
      undo_context(static_cast<int>(convs_.size()) - 1);
      ReluBackward(buf.conv_out.back().data(), g, int64_t{n} * convs_.back().output_size());
    }
  }
  for (int i = static_cast<int>(convs_.size()) - 1; i >= 0; --i) {
    const T* in = i == 0 ? buf.x0.data()
                         : (arch_.global_context ? buf.context_out[i - 1].data()
                                                 : buf.conv_out[i - 1].data());
    convs_[i].Backward(in, g, n, Kernel(i), grad_of(i, 0), grad_of(i, 1),
                       i > 0 || embedding ? other : nullptr, buf.scratch.data());
    if (i == 0) {
      std::swap(g, other);  // g is dL/dx0
      break;
    }
    std::swap(g, other);
    undo_context(i - 1);
    ReluBackward(buf.conv_out[i - 1].data(), g, int64_t{n} * convs_[i - 1].output_size());
  }
  if (embedding) {
    // Each sample's row gets the sum over cells of the gradient of its broadcast channels.
    const int ci = arch_.input_channels, cx = x0_channels_, dim = arch_.embedding_dim;
    T* ge = grads + tensors_.back().offset;
    std::fill(ge, ge + tensors_.back().size, T(0));  // the layers write theirs; this one adds
    for (int s = 0; s < n; ++s) {
      T* row = ge + int64_t{PersonRow(persons, s)} * dim;
      const T* gs = g + int64_t{s} * positions_ * cx;
      for (int p = 0; p < positions_; ++p) {
        for (int k = 0; k < dim; ++k) row[k] += gs[p * cx + ci + k];
      }
    }
  }
  return loss;
}

template <typename T>
double BasicModel<T>::ShardedGradients(const T* inputs, const int* targets, int batch,
                                       std::mt19937_64& rng, const uint8_t* valid_masks,
                                       const int* persons) {
  assert(batch >= 1);
  Runtime& rt = runtime();
  // Dropout masks for the whole batch, drawn here in sample order so they do not depend on the
  // split.
  const bool dropout = arch_.dropout > 0;
  if (dropout) {
    for (size_t j = 0; j < rt.keep.size(); ++j) {
      const int64_t count = int64_t{batch} * rows_per_sample_ * arch_.dense_units[j];
      Grow(rt.keep[j], count);
      DropoutMask(count, arch_.dropout, rng, rt.keep[j].data());
    }
  }
  const int shards = std::min(threads_, batch);
  shards_used_ = shards;
  const T scale = T(1) / static_cast<T>(batch);
  const int o = arch_.outputs;
  auto work = [&](int s) {
    // Contiguous shards, the first batch % shards one sample larger.
    const int base = batch / shards, extra = batch % shards;
    const int begin = s * base + std::min(s, extra);
    const int n = base + (s < extra ? 1 : 0);
    Buffers& buf = rt.shards[static_cast<size_t>(s)];
    ReserveBuffers(buf, n, /*training=*/true);
    T* grads = grads_.data();
    if (s > 0) {
      std::vector<T>& g = rt.shard_grads[static_cast<size_t>(s - 1)];
      Grow(g, parameter_count());
      grads = g.data();
    }
    std::vector<const uint8_t*>& keep = rt.shard_keep[static_cast<size_t>(s)];
    for (size_t j = 0; j < keep.size(); ++j) {
      keep[j] = dropout ? rt.keep[j].data() +
                              int64_t{begin} * rows_per_sample_ * arch_.dense_units[j]
                        : nullptr;
    }
    rt.shard_loss[static_cast<size_t>(s)] = static_cast<double>(ShardGradients(
        inputs + int64_t{begin} * input_size_, persons ? persons + begin : nullptr, targets + begin,
        valid_masks ? valid_masks + int64_t{begin} * o : nullptr, n, dropout ? keep.data() : nullptr,
        scale, buf, grads));
  };
  if (shards == 1) {
    work(0);
  } else {
    pool_->Run(shards, work);
  }
  double loss = 0;
  for (int s = 0; s < shards; ++s) loss += rt.shard_loss[static_cast<size_t>(s)];
  return loss / batch;
}

template <typename T>
void BasicModel<T>::ReduceGradients(int64_t begin, int64_t end) {
  if (shards_used_ <= 1) return;
  Runtime& rt = *runtime_;
  Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>> out(grads_.data() + begin, end - begin);
  for (int s = 1; s < shards_used_; ++s) {
    const T* g = rt.shard_grads[static_cast<size_t>(s - 1)].data();
    out += Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>(g + begin, end - begin);
  }
}

template <typename T>
double BasicModel<T>::ComputeGradients(const T* inputs, const int* targets, int batch,
                                       std::mt19937_64& rng, const uint8_t* valid_masks,
                                       const int* persons) {
  if (batch < 1 || !TargetsInRange(targets, batch)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const double loss = ShardedGradients(inputs, targets, batch, rng, valid_masks, persons);
  ReduceGradients(0, parameter_count());
  shards_used_ = 1;
  return loss;
}

template <typename T>
double BasicModel<T>::TrainStep(const T* inputs, const int* targets, int batch,
                                BasicOptimizer<T>& optimizer, std::mt19937_64& rng,
                                const uint8_t* valid_masks, const int* persons) {
  if (batch < 1 || !TargetsInRange(targets, batch)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const double loss = ShardedGradients(inputs, targets, batch, rng, valid_masks, persons);
  const int64_t count = parameter_count();
  optimizer.BeginStep(count);
  // Each thread adds up and applies its own range of parameters; ranges are multiples of 16
  // elements (a cache line of floats) so that threads never write the same line.
  const int parts = threads_;
  const int64_t per = ((count + parts - 1) / parts + 15) / 16 * 16;
  auto update = [&](int t) {
    const int64_t begin = std::min(count, t * per);
    const int64_t end = std::min(count, begin + per);
    ReduceGradients(begin, end);
    optimizer.Update(params_.data(), grads_.data(), begin, end);
  };
  if (parts == 1) {
    update(0);
  } else {
    pool_->Run(parts, update);
  }
  shards_used_ = 1;
  return loss;
}

template <typename T>
std::vector<NamedTensor> BasicModel<T>::Parameters() const {
  std::vector<NamedTensor> out;
  out.reserve(tensors_.size());
  for (const TensorInfo& t : tensors_) {
    NamedTensor nt{t.name, t.shape, {}};
    nt.values.resize(static_cast<size_t>(t.size));
    for (int64_t i = 0; i < t.size; ++i) {
      nt.values[static_cast<size_t>(i)] = static_cast<float>(params_[static_cast<size_t>(t.offset + i)]);
    }
    out.push_back(std::move(nt));
  }
  return out;
}

template <typename T>
Status BasicModel<T>::SetParameters(const std::vector<NamedTensor>& tensors) {
  std::map<std::string, const NamedTensor*, std::less<>> given;
  for (const NamedTensor& t : tensors) {
    if (!given.emplace(t.name, &t).second) {
      return Status::InvalidArgument("tensor " + t.name + " is given twice");
    }
  }
  for (const TensorInfo& info : tensors_) {
    auto it = given.find(info.name);
    if (it == given.end()) {
      return Status::InvalidArgument("tensor " + info.name + " (shape " +
                                     ShapeToString(info.shape) + ") is missing");
    }
    const NamedTensor& t = *it->second;
    if (t.shape != info.shape) {
      return Status::InvalidArgument("tensor " + info.name + ": shape " + ShapeToString(t.shape) +
                                     " does not match the architecture's " +
                                     ShapeToString(info.shape));
    }
    if (static_cast<int64_t>(t.values.size()) != info.size) {
      return Status::InvalidArgument("tensor " + info.name + ": " +
                                     std::to_string(t.values.size()) + " values for shape " +
                                     ShapeToString(t.shape) + " (" + std::to_string(info.size) +
                                     " expected)");
    }
    for (size_t i = 0; i < t.values.size(); ++i) {
      if (!std::isfinite(t.values[i])) {
        return Status::InvalidArgument("tensor " + info.name + ": value " + std::to_string(i) +
                                       " is not finite");
      }
    }
    given.erase(it);
  }
  if (!given.empty()) {
    return Status::InvalidArgument("unexpected tensor " + given.begin()->first +
                                   " (not part of " + arch_.ToString() + ")");
  }
  for (const NamedTensor& t : tensors) {
    for (const TensorInfo& info : tensors_) {
      if (info.name != t.name) continue;
      std::copy(t.values.begin(), t.values.end(), params_.begin() + info.offset);
    }
  }
  return Status::Ok();
}

template <typename T>
double BasicModel<T>::ForwardFlops() const {
  double f = 0;
  for (const Conv3d<T>& c : convs_) f += c.shape().Flops();
  for (const Dense<T>& d : denses_) f += d.Flops() * rows_per_sample_;
  return f;
}

template <typename T>
double BasicModel<T>::TrainingFlops() const {
  const double first = convs_.empty() ? denses_.front().Flops() * rows_per_sample_
                                      : convs_.front().shape().Flops();
  return 3 * ForwardFlops() - first;
}

template class BasicModel<float>;
template class BasicModel<double>;

}  // namespace robotteam::nn
