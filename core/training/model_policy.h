// A trained model as it is served and evaluated: the mean of its networks (one, or an ensemble)
// and, when the model has one, the strategy mixture around them (strategy_mixture.h).
//
//   ModelPolicy policy(std::move(network_policies), fitted_mixture);   // nullopt: networks alone
//   policy.Distribution(state, {.history = actions_so_far}, /*masked=*/true, probs.data());
//
// The mixture reads the networks in place, so a ModelPolicy is neither copied nor moved: make
// it where it is used (a function may return one as a temporary). Thread-safe as its parts.
#pragma once

#include <optional>
#include <vector>

#include "core/training/policy.h"
#include "core/training/strategy_mixture.h"

namespace robotteam::training {

class ModelPolicy final : public NextActionPolicy {
 public:
  // Preconditions: at least one network; the mixture, when given, Validate()s.
  ModelPolicy(std::vector<NetworkPolicy> networks, std::optional<StrategyMixture> mixture)
      : networks_(std::move(networks)) {
    if (mixture) mixture_.emplace(&networks_, std::move(*mixture));
  }
  ModelPolicy(const ModelPolicy&) = delete;
  ModelPolicy& operator=(const ModelPolicy&) = delete;

  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override {
    if (mixture_) return mixture_->Distribution(state, context, masked, probs);
    networks_.Distribution(state, context, masked, probs);
  }
  void Distributions(std::span<const PolicyQuery> queries, float* probs) const override {
    if (mixture_) return NextActionPolicy::Distributions(queries, probs);
    networks_.Distributions(queries, probs);
  }
  const EnsemblePolicy& networks() const { return networks_; }
  // Null when the model has no mixture.
  const StrategyMixturePolicy* mixture() const { return mixture_ ? &*mixture_ : nullptr; }

 private:
  const EnsemblePolicy networks_;
  std::optional<StrategyMixturePolicy> mixture_;
};

}  // namespace robotteam::training
