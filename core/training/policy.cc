#include "core/training/policy.h"

#include <algorithm>

namespace robotteam::training {

void NetworkPolicy::Distribution(const State& state, const PolicyContext& context, bool masked,
                                 float* probs) const {
  thread_local std::vector<float> x;
  thread_local std::vector<uint8_t> mask;
  x.resize(model_.input_size());
  input_.Encode(state, context.history, x.data());
  const int person = input_.PersonRow(context.person);
  if (!masked) {
    model_.Probabilities(x.data(), nullptr, probs, person);
    return;
  }
  mask.resize(state.spec().action_count());
  state.FillValidActionMask(mask.data());
  model_.Probabilities(x.data(), mask.data(), probs, person);
}

void UniformValidPolicy::Distribution(const State& state, const PolicyContext&, bool,
                                      float* probs) const {
  const int n = state.spec().action_count();
  int valid = 0;
  for (int id = 0; id < n; ++id) valid += state.CanApply(id) ? 1 : 0;
  for (int id = 0; id < n; ++id) {
    probs[id] = valid > 0 && state.CanApply(id) ? 1.0f / static_cast<float>(valid) : 0.0f;
  }
}

}  // namespace robotteam::training
