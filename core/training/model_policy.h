// A trained model as it is served and evaluated: the mean of its networks (one, or an ensemble)
// and, when the model has one, the strategy mixture around them (strategy_mixture.h), with the
// model's learned strategies (learned_strategies.h) as strategies of the mixture.
//
//   ModelPolicy policy(std::move(network_policies), fitted_mixture);   // nullopt: networks alone
//   ModelPolicy learned(std::move(network_policies), fitted_mixture, std::move(strategies));
//   policy.Distribution(state, {.history = actions_so_far}, /*masked=*/true, probs.data());
//
// The mixture reads the networks in place, so a ModelPolicy is neither copied nor moved: make
// it where it is used (a function may return one as a temporary). Thread-safe as its parts.
#pragma once

#include <optional>
#include <vector>

#include "core/training/learned_strategies.h"
#include "core/training/policy.h"
#include "core/training/strategy_mixture.h"

namespace robotteam::training {

class ModelPolicy final : public NextActionPolicy {
 public:
  // Preconditions: at least one network; the mixture, when given, Validate()s. The learned
  // strategies are read only through the mixture (none without one).
  ModelPolicy(std::vector<NetworkPolicy> networks, std::optional<StrategyMixture> mixture,
              std::vector<StrategyPolicy> learned = {})
      : networks_(std::move(networks)), learned_(std::move(learned)) {
    std::vector<const NextActionPolicy*> strategies;
    for (const StrategyPolicy& s : learned_) strategies.push_back(&s);
    if (mixture) mixture_.emplace(&networks_, std::move(*mixture), std::move(strategies));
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
  const std::vector<StrategyPolicy>& learned() const { return learned_; }
  // Null when the model has no mixture.
  const StrategyMixturePolicy* mixture() const { return mixture_ ? &*mixture_ : nullptr; }

 private:
  const EnsemblePolicy networks_;
  const std::vector<StrategyPolicy> learned_;
  std::optional<StrategyMixturePolicy> mixture_;
};

}  // namespace robotteam::training
