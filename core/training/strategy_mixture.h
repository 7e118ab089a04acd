// A mixture of building strategies whose weights follow the order so far: the simple ordering
// rules (ordering_rules.h), each with a slip rate, and the trained networks as one more
// strategy. People keep to a strategy, so the actions already taken say which one a person
// follows: the posterior over strategies is filtered along the build's history (a hidden Markov
// model whose strategy may switch between steps), and the next action's distribution is the
// posterior's mixture of the strategies' distributions. For models that read the history; the
// trainer keeps it only when it beats the networks alone on held-out structures.
//
// Learned strategies (learned_strategies.h) are further networks, each specialised on the
// demonstrations it explains best; given to the policy they are strategies of the mixture too,
// sharing learned_prior evenly, beside the rules or instead of them (no rules, and the networks'
// and learned priors summing to 1).
//
//   StatusOr<FittedMixture> fit = FitStrategyMixture(networks, validation_demonstrations);
//   if (!fit.ok()) return fit.status();
//   if (fit->better) {
//     StrategyMixturePolicy mixture(&networks, fit->mixture);
//     mixture.Distribution(state, {.history = actions_so_far}, /*masked=*/true, probs.data());
//   }
//
// A rule's distribution: 1 - slip on its choice, plus slip spread evenly over the valid actions.
// Each thread keeps the posterior after every prefix it has seen lately (at most 4,096, about
// 3 MB), so asking one step after the last filters one step; the answer is the same as
// filtering the whole order. Safe to call from several threads at once (the network policy
// must be too).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/training/ordering_rules.h"
#include "core/training/policy.h"

namespace robotteam::training {

struct StrategyMixture {
  std::vector<OrderingRule> rules;  // sharing the rules' prior mass evenly
  double slip = 0.25;               // in (0, 1]: a rule's chance of any valid action but its own
  double switch_rate = 0.05;        // in [0, 1): chance of a fresh draw from the prior per step
  double network_prior = 0.7;       // in [0, 1]: the networks' prior weight
  // In [0, 1], with network_prior at most 1: the learned strategies' prior weight, shared
  // evenly among them (0 when the policy has none); the rules share what is left.
  double learned_prior = 0;

  // OK, or INVALID_ARGUMENT naming the field out of range ("slip: 0 is not in (0, 1]").
  Status Validate() const;
};

class StrategyMixturePolicy final : public NextActionPolicy {
 public:
  // `network` may be null (the rules alone); it and the learned strategies must outlive the
  // policy. Precondition: mixture.Validate() is OK. Without learned strategies their prior is
  // taken as 0; the strategies present share the prior mass in proportion.
  StrategyMixturePolicy(const NextActionPolicy* network, StrategyMixture mixture,
                        std::vector<const NextActionPolicy*> learned = {});
  // context.history must replay validly from the empty state of state's target to `state`.
  // Invalid actions get no mass beyond what the network gives them (none when masked).
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
  const StrategyMixture& mixture() const { return mixture_; }

 private:
  const NextActionPolicy* network_;
  StrategyMixture mixture_;
  const std::vector<const NextActionPolicy*> learned_;
  const uint64_t id_;  // this policy's, for the prefix cache (strategy_mixture.cc)
};

struct FittedMixture {
  StrategyMixture mixture;   // every rule of the family, with the best slip, switch and prior
  double top1 = 0;           // the mixture's teacher-forced top-1 on the demonstrations
  double network_top1 = 0;   // the network's alone on the same states
  // With learned strategies: the best mixture of the rules and networks alone (learned_prior
  // 0), so that what the learned strategies add can be told; otherwise top1.
  double without_learned_top1 = 0;
  // top1 at least kMixtureMargin above network_top1: a gain within the noise of a few hundred
  // validation states is not worth the mixture's cost, nor its risk on unseen structures.
  bool better = false;
};

inline constexpr double kMixtureMargin = 0.01;

// The mixture of every ordering rule around `network` whose slip, switch rate and network prior
// (a small grid) give the best teacher-forced top-1 on `demonstrations`, which should be
// held-out ones: a network's own training demonstrations flatter it. With learned strategies,
// the grid also weighs their prior, with the rules beside them or none. INVALID_ARGUMENT for an
// empty set, or naming the demonstration and step that does not replay.
StatusOr<FittedMixture> FitStrategyMixture(const NextActionPolicy& network,
                                           const std::vector<Demonstration>& demonstrations,
                                           std::span<const NextActionPolicy* const> learned = {});

}  // namespace robotteam::training
