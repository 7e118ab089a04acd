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

void NetworkPolicy::Distributions(std::span<const PolicyQuery> queries, float* probs) const {
  if (queries.empty()) return;
  const size_t in = static_cast<size_t>(model_.input_size());
  const size_t out = static_cast<size_t>(queries[0].state->spec().action_count());
  thread_local std::vector<float> x;
  thread_local std::vector<uint8_t> masks;
  thread_local std::vector<int> persons;
  x.resize(queries.size() * in);
  masks.assign(queries.size() * out, 1);  // all ones: the raw softmax
  persons.resize(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) {
    const PolicyQuery& q = queries[i];
    input_.Encode(*q.state, q.context.history, x.data() + i * in);
    if (q.masked) q.state->FillValidActionMask(masks.data() + i * out);
    persons[i] = input_.PersonRow(q.context.person);
  }
  model_.Probabilities(x.data(), static_cast<int>(queries.size()), masks.data(), probs,
                       persons.data());
}

void NextActionPolicy::Distributions(std::span<const PolicyQuery> queries, float* probs) const {
  for (size_t i = 0; i < queries.size(); ++i) {
    const PolicyQuery& q = queries[i];
    const size_t out = static_cast<size_t>(q.state->spec().action_count());
    Distribution(*q.state, q.context, q.masked, probs + i * out);
  }
}

void EnsemblePolicy::Distribution(const State& state, const PolicyContext& context, bool masked,
                                  float* probs) const {
  if (members_.size() == 1) return members_[0].Distribution(state, context, masked, probs);
  const PolicyQuery query{.state = &state, .context = context, .masked = masked};
  Distributions(std::span(&query, 1), probs);
}

void EnsemblePolicy::Distributions(std::span<const PolicyQuery> queries, float* probs) const {
  if (members_.size() == 1 || queries.empty()) return members_[0].Distributions(queries, probs);
  const size_t n = queries.size() * static_cast<size_t>(queries[0].state->spec().action_count());
  thread_local std::vector<float> member;
  member.resize(n);
  std::fill(probs, probs + n, 0.0f);
  const float weight = 1.0f / static_cast<float>(members_.size());
  for (const NetworkPolicy& m : members_) {
    m.Distributions(queries, member.data());
    for (size_t j = 0; j < n; ++j) probs[j] += weight * member[j];
  }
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
