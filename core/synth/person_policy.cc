#include "core/synth/person_policy.h"

#include <algorithm>

#include "core/generate.h"

namespace robotteam::synth {
namespace {

// An index drawn from weights w(0 .. n-1) summing to 1 (one UniformDouble); the last index takes
// any rounding remainder.
template <typename Weight>
int Draw(int n, Weight w, std::mt19937_64& rng) {
  const double u = UniformDouble(rng);
  double cumulative = 0;
  for (int i = 0; i + 1 < n; ++i) {
    cumulative += w(i);
    if (u < cumulative) return i;
  }
  return n - 1;
}

}  // namespace

int PersonPolicy::SampleInitialLatent(std::mt19937_64& rng) const {
  const int n = latent_count();
  if (n <= 1) return 0;
  return Draw(n, [&](int z) { return InitialLatent(z); }, rng);
}

int PersonPolicy::SampleTransition(int from, std::mt19937_64& rng) const {
  const int n = latent_count();
  if (n <= 1) return 0;
  return Draw(n, [&](int to) { return LatentTransition(from, to); }, rng);
}

std::vector<Action> PersonPolicy::Demonstrate(const Structure& structure, bool patterned,
                                              std::mt19937_64& rng) const {
  State state(structure);
  std::vector<int> valid;
  std::vector<Action> actions;
  actions.reserve(static_cast<size_t>(structure.block_count()));
  int z = SampleInitialLatent(rng);
  int last = -1;
  while (!state.IsComplete()) {
    valid.clear();
    state.AppendValidActionIds(&valid);
    if (valid.empty()) break;  // only for an invalid structure
    const int id = valid[static_cast<size_t>(SampleAmong(structure, valid, last, patterned, z, rng))];
    state.ApplyUnchecked(id);
    actions.push_back(structure.spec().ActionAt(id));
    last = id;
    z = SampleTransition(z, rng);
  }
  return actions;
}

LatentFilter::LatentFilter(const PersonPolicy& person) : person_(&person) {
  const int n = person.latent_count();
  posterior_.resize(static_cast<size_t>(n));
  for (int z = 0; z < n; ++z) posterior_[static_cast<size_t>(z)] = person.InitialLatent(z);
}

void LatentFilter::Predict(const Structure& target, std::span<const int> valid,
                           int last_action_id, bool patterned, double* probs) {
  const size_t n = posterior_.size();
  valid_count_ = valid.size();
  emission_.assign(n * valid_count_, 0.0);
  std::fill(probs, probs + target.spec().action_count(), 0.0);
  if (valid.empty()) return;
  for (size_t z = 0; z < n; ++z) {
    person_->LatentActionProbs(target, valid, last_action_id, patterned, static_cast<int>(z),
                               &emission_[z * valid_count_]);
  }
  if (n == 1) {  // exactly the policy, no rounding through a weight of 1
    for (size_t j = 0; j < valid_count_; ++j) probs[valid[j]] = emission_[j];
    return;
  }
  for (size_t z = 0; z < n; ++z) {
    if (posterior_[z] == 0.0) continue;
    for (size_t j = 0; j < valid_count_; ++j) {
      probs[valid[j]] += posterior_[z] * emission_[z * valid_count_ + j];
    }
  }
}

void LatentFilter::Observe(int valid_index) {
  const size_t n = posterior_.size();
  if (n == 1) return;
  std::vector<double> joint(n);
  double sum = 0;
  for (size_t z = 0; z < n; ++z) {
    joint[z] = posterior_[z] * emission_[z * valid_count_ + static_cast<size_t>(valid_index)];
    sum += joint[z];
  }
  if (!(sum > 0.0)) {
    for (size_t z = 0; z < n; ++z) posterior_[z] = person_->InitialLatent(static_cast<int>(z));
    return;
  }
  for (size_t to = 0; to < n; ++to) {
    double p = 0;
    for (size_t from = 0; from < n; ++from) {
      p += joint[from] / sum *
           person_->LatentTransition(static_cast<int>(from), static_cast<int>(to));
    }
    posterior_[to] = p;
  }
}

void PredictNext(const PersonPolicy& person, const State& state, std::span<const int> history,
                 bool patterned, double* probs) {
  const Structure& target = state.target();
  LatentFilter filter(person);
  State replay(target);
  std::vector<int> valid;
  int last = -1;
  for (int id : history) {
    valid.clear();
    replay.AppendValidActionIds(&valid);
    filter.Predict(target, valid, last, patterned, probs);
    const auto it = std::lower_bound(valid.begin(), valid.end(), id);
    filter.Observe(static_cast<int>(it - valid.begin()));
    replay.ApplyUnchecked(id);
    last = id;
  }
  valid.clear();
  state.AppendValidActionIds(&valid);
  filter.Predict(target, valid, last, patterned, probs);
}

}  // namespace robotteam::synth
