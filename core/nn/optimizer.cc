#include "core/nn/optimizer.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

namespace robotteam::nn {
namespace {

// Eigen array expressions rather than plain loops: they are vectorized (sqrt included) at any
// optimization level, and the default RelWithDebInfo build is -O2, where GCC 12 barely
// vectorizes.
template <typename T>
using ArrayMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
template <typename T>
using ConstArrayMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>;

}  // namespace

template <typename T>
void BasicAdam<T>::BeginStep(int64_t parameter_count) {
  if (static_cast<int64_t>(m_.size()) != parameter_count) {
    m_.assign(static_cast<size_t>(parameter_count), T(0));
    v_.assign(static_cast<size_t>(parameter_count), T(0));
    step_ = 0;
  }
  ++step_;
  const double t = static_cast<double>(step_);
  correction1_ = static_cast<T>(1.0 / (1.0 - std::pow(options_.beta1, t)));
  correction2_ = static_cast<T>(1.0 / (1.0 - std::pow(options_.beta2, t)));
}

template <typename T>
void BasicAdam<T>::Update(T* params, const T* grads, int64_t begin, int64_t end) {
  const T lr = static_cast<T>(options_.learning_rate);
  const T b1 = static_cast<T>(options_.beta1);
  const T b2 = static_cast<T>(options_.beta2);
  const T eps = static_cast<T>(options_.epsilon);
  const T wd = static_cast<T>(options_.weight_decay);
  const bool l2 = options_.decay_mode == WeightDecay::kL2;
  // Decoupled decay multiplies p by (1 - lr * wd); L2 decay enters the gradient.
  const T shrink = l2 ? T(1) : T(1) - lr * wd;
  const T l2_wd = l2 ? wd : T(0);
  const T c1 = correction1_;
  const T c2 = correction2_;
  const int64_t n = end - begin;
  ArrayMap<T> p(params + begin, n);
  ConstArrayMap<T> grad(grads + begin, n);
  ArrayMap<T> m(m_.data() + begin, n);
  ArrayMap<T> v(v_.data() + begin, n);
  if (l2_wd != T(0)) {
    m = b1 * m + (T(1) - b1) * (grad + l2_wd * p);
    v = b2 * v + (T(1) - b2) * (grad + l2_wd * p).square();
  } else {
    m = b1 * m + (T(1) - b1) * grad;
    v = b2 * v + (T(1) - b2) * grad.square();
  }
  p = shrink * p - (lr * c1) * m / ((v * c2).sqrt() + eps);
}

template <typename T>
void BasicSgd<T>::BeginStep(int64_t parameter_count) {
  if (static_cast<int64_t>(velocity_.size()) != parameter_count) {
    velocity_.assign(static_cast<size_t>(parameter_count), T(0));
    step_ = 0;
  }
  ++step_;
}

template <typename T>
void BasicSgd<T>::Update(T* params, const T* grads, int64_t begin, int64_t end) {
  const T lr = static_cast<T>(options_.learning_rate);
  const T mu = static_cast<T>(options_.momentum);
  const T wd = static_cast<T>(options_.weight_decay);
  const int64_t n = end - begin;
  ArrayMap<T> p(params + begin, n);
  ConstArrayMap<T> grad(grads + begin, n);
  ArrayMap<T> u(velocity_.data() + begin, n);
  u = mu * u + grad + wd * p;
  if (options_.nesterov) {
    p -= lr * (grad + wd * p + mu * u);
  } else {
    p -= lr * u;
  }
}

template class BasicAdam<float>;
template class BasicAdam<double>;
template class BasicSgd<float>;
template class BasicSgd<double>;

}  // namespace robotteam::nn
