// Optimizers: Adam (with decoupled weight decay, i.e. AdamW, or classic L2) and SGD with
// momentum, over a model's flat parameter vector.
//
//   nn::Adam adam({.learning_rate = 1e-3, .weight_decay = 1e-4});
//   for (...) {
//     double loss = model.TrainStep(inputs, targets, batch, adam, rng);
//   }
//   adam.set_learning_rate(5e-4);   // e.g. a schedule between epochs
//
// The model calls BeginStep once per step and then Update on disjoint ranges of its parameters,
// one range per thread. Every update rule here is elementwise, so the result does not depend on
// how the parameters were split, only on the gradients. Weight decay applies to every parameter,
// biases included (they are 0.3 % of the paper-sized net; separating them is not worth an API).
//
// State (moments, velocities) is sized on the first step; a step with a different parameter
// count resets it, so one optimizer must not be shared between models. Thread-safety: not
// thread-safe by itself; Update may run concurrently only on disjoint ranges, as the model does.
#pragma once

#include <cstdint>
#include <vector>

namespace robotteam::nn {

template <typename T>
class BasicOptimizer {
 public:
  virtual ~BasicOptimizer() = default;

  // Starts one step over `parameter_count` parameters: advances the step counter and sizes the
  // state (zeroed) if it is new or of another size.
  virtual void BeginStep(int64_t parameter_count) = 0;
  // Updates params[i] for i in [begin, end) from grads[i] (both pointers are to element 0 of the
  // whole parameter vector). May be called concurrently on disjoint ranges.
  virtual void Update(T* params, const T* grads, int64_t begin, int64_t end) = 0;

  virtual double learning_rate() const = 0;
  virtual void set_learning_rate(double lr) = 0;
  // Steps begun so far.
  virtual int64_t step() const = 0;
};

enum class WeightDecay {
  // AdamW (Loshchilov & Hutter): p -= lr * weight_decay * p, separately from the adaptive step.
  // Decay then acts the same on every weight, whatever its gradient scale.
  kDecoupled,
  // Classic L2: weight_decay * p is added to the gradient before the moments, so it is rescaled
  // by Adam like any gradient (weak on weights with large gradients).
  kL2,
};

struct AdamOptions {
  double learning_rate = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double epsilon = 1e-8;
  double weight_decay = 0;
  WeightDecay decay_mode = WeightDecay::kDecoupled;
};

// Adam with bias correction (Kingma & Ba):
//   g' = g (+ wd * p for kL2)
//   m = b1 m + (1 - b1) g';  v = b2 v + (1 - b2) g'^2
//   p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)  (+ lr * wd * p for kDecoupled)
template <typename T>
class BasicAdam final : public BasicOptimizer<T> {
 public:
  explicit BasicAdam(const AdamOptions& options = {}) : options_(options) {}

  void BeginStep(int64_t parameter_count) override;
  void Update(T* params, const T* grads, int64_t begin, int64_t end) override;
  double learning_rate() const override { return options_.learning_rate; }
  void set_learning_rate(double lr) override { options_.learning_rate = lr; }
  int64_t step() const override { return step_; }
  const AdamOptions& options() const { return options_; }

 private:
  AdamOptions options_;
  int64_t step_ = 0;
  T correction1_ = 1;  // 1 / (1 - beta1^t), set by BeginStep
  T correction2_ = 1;  // 1 / (1 - beta2^t)
  std::vector<T> m_;
  std::vector<T> v_;
};

struct SgdOptions {
  double learning_rate = 0.01;
  double momentum = 0.9;
  double weight_decay = 0;  // L2: added to the gradient
  bool nesterov = false;
};

// SGD with (heavy-ball or Nesterov) momentum, as PyTorch defines it:
//   g' = g + wd * p;  u = momentum * u + g';  p -= lr * (nesterov ? g' + momentum * u : u)
template <typename T>
class BasicSgd final : public BasicOptimizer<T> {
 public:
  explicit BasicSgd(const SgdOptions& options = {}) : options_(options) {}

  void BeginStep(int64_t parameter_count) override;
  void Update(T* params, const T* grads, int64_t begin, int64_t end) override;
  double learning_rate() const override { return options_.learning_rate; }
  void set_learning_rate(double lr) override { options_.learning_rate = lr; }
  int64_t step() const override { return step_; }
  const SgdOptions& options() const { return options_; }

 private:
  SgdOptions options_;
  int64_t step_ = 0;
  std::vector<T> velocity_;
};

using Optimizer = BasicOptimizer<float>;
using Adam = BasicAdam<float>;
using Sgd = BasicSgd<float>;

extern template class BasicAdam<float>;
extern template class BasicAdam<double>;
extern template class BasicSgd<float>;
extern template class BasicSgd<double>;

}  // namespace robotteam::nn
