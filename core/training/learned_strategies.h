// Strategies learned from the demonstrations: K networks, each specialised on the
// demonstrations it explains best, found by hard EM over whole demonstrations. People differ by
// strategy, and the best any predictor can do from the order so far (the ceilings of
// docs/evaluation.md) is a posterior over their strategies; the simple ordering rules are such
// strategies only for people who keep to a rule. Learned, they are strategies of the strategy
// mixture (strategy_mixture.h) beside the rules or instead of them.
//
//   StatusOr<LearnedStrategies> learned = LearnStrategies(spec, training_demos, best_options,
//       best.model.flat_parameters(), {.strategies = 4}, nullptr);
//   if (!learned.ok()) return learned.status();
//   std::vector<NetworkPolicy> strategies;
//   for (const TrainingOutcome& n : learned->networks) strategies.emplace_back(n.model, n.input);
//   // ... their pointers to FitStrategyMixture, and to ModelPolicy with the fitted mixture.
//
// The steps:
// - initialisation: the demonstrations clustered (k-means, seeded) by how often each of the 96
//   ordering rules (ordering_rules.h) takes the demonstrated action: which rule explains a
//   demonstration best is a cheap first guess at its strategy;
// - M-step: each network trained (Train, training.h) on its cluster's demonstrations, started
//   from `start` (a network trained on all of them): a cluster holds a K-th of the data, too
//   little to learn a network from scratch, enough to specialise one;
// - E-step: each demonstration moved to the network under which its whole sequence is most
//   likely (its log-likelihood plus the log of the cluster's share); a network left with almost
//   none is given the demonstrations worst explained, so that none is wasted.
// With a strategy embedding (StrategyLearningOptions::embedding_dim), the K strategies are one
// network instead, trained on every demonstration with its cluster as the person of a person
// embedding (training.h), the strategies being its rows: every strategy then learns from all
// the data what they share, and only its embedding row from its cluster.
// Hard assignments, since a demonstration's likelihood under one network is usually many nats
// above the others' (soft responsibilities would be nearly 0 or 1 anyway) and Train weighs
// every example alike.
//
// Deterministic for the same inputs and seeds (Train's guarantee). Runs on the calling thread
// plus the network options' threads - 1.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <span>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/training/policy.h"
#include "core/training/training.h"

namespace robotteam::training {

struct StrategyLearningOptions {
  int strategies = 4;  // K, at least 2
  // E-steps, each followed by an M-step (0: the initial clusters' networks), and each network's
  // epochs per M-step (laid over the network options). 4 and 6 validated best of 2-4 and 4-6 on
  // the crowd (docs/results.md).
  int iterations = 4;
  int epochs = 6;
  uint64_t seed = 1;   // of the initial clustering
  // 0: K networks of their own, each started from `start`. Otherwise one network with a
  // strategy embedding of this size (`start` unused: the first M-step trains it for the
  // network options' epochs, later ones for `epochs` from the last).
  int embedding_dim = 0;
};

// A learned strategy as a policy: its network, asked as the strategy's person (its row of a
// strategy embedding; empty: a network of its own, asked as it is). The model must outlive it.
class StrategyPolicy final : public NextActionPolicy {
 public:
  StrategyPolicy(const nn::Model& model, ModelInput input, std::string person)
      : network_(model, std::move(input)), person_(std::move(person)) {}
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
  void Distributions(std::span<const PolicyQuery> queries, float* probs) const override;
  const std::string& person() const { return person_; }
  const NetworkPolicy& network() const { return network_; }

 private:
  NetworkPolicy network_;
  std::string person_;
};

// Learned strategies as a model holds and serves them: networks, and per strategy the network it
// is and the person it is asked as (empty: a network of its own; otherwise a row of that
// network's strategy embedding, one of its input's demonstrators).
struct StrategyNetworks {
  struct Strategy {
    int network = 0;
    std::string person;
  };
  std::vector<TrainedNetwork> networks;
  std::vector<Strategy> strategies;

  bool empty() const { return strategies.empty(); }
  // Per strategy, its policy; they read `networks`, which must stay where they are.
  std::vector<StrategyPolicy> Policies() const;
  // OK, or INVALID_ARGUMENT naming the strategy ("strategies[2]: network 5 of 1", "strategies[0]:
  // person \"x\" is not a row of network 0's embedding").
  Status Validate() const;
};

struct LearnedStrategies {
  // K, each fed as the network options say; or one, with a strategy embedding.
  std::vector<TrainingOutcome> networks;
  // Per strategy, the person its network is asked as: "strategy 1".. with an embedding, else
  // empty.
  std::vector<std::string> persons;
  std::vector<int> assignment;  // per demonstration, its strategy
  // Per strategy, its policy; they read `networks`, which must stay where they are.
  std::vector<StrategyPolicy> Policies() const;
  // Per E-step: the mean log-likelihood per state of the demonstrations under the networks
  // they were assigned to, and how many demonstrations moved.
  std::vector<double> mean_log_likelihood;
  std::vector<int> moved;

  // The strategies as a model holds them (the networks moved there).
  StrategyNetworks TakeNetworks() &&;
};

// Called with the strategy's index and each epoch's report; returns false to cancel.
using StrategyProgress = std::function<bool(int strategy, const EpochReport&)>;

// The EM above. `network` (without a person embedding) gives every network's shape, input and training (epochs from
// `options`); `start`, when not empty, their starting weights (TrainingOptions::
// initial_parameters). INVALID_ARGUMENT naming the option ("strategies: 1 is not at least 2",
// "embedding_dim: ...": a person embedding's rows would differ between clusters), for fewer
// demonstrations than strategies, or naming the demonstration that does not replay; Train's
// errors prefixed "strategy K: "; CANCELLED when `progress` said stop.
StatusOr<LearnedStrategies> LearnStrategies(const WorkspaceSpec& spec,
                                            const std::vector<Demonstration>& demonstrations,
                                            const TrainingOptions& network,
                                            std::span<const float> start,
                                            const StrategyLearningOptions& options,
                                            const StrategyProgress& progress);

// The initialisation: each demonstration's cluster in 0..k-1. INVALID_ARGUMENT for k < 1, fewer
// demonstrations than k, or naming the demonstration that does not replay.
StatusOr<std::vector<int>> ClusterByRules(const std::vector<Demonstration>& demonstrations, int k,
                                          uint64_t seed);

// log P(demonstration | policy), [demonstration][policy]: the sum over its steps of the log of
// the policy's masked probability of the demonstrated action, each at least 1e-6 (the floor the
// strategy mixture applies). INVALID_ARGUMENT naming the demonstration that does not replay.
StatusOr<std::vector<std::vector<double>>> SequenceLogLikelihoods(
    std::span<const NextActionPolicy* const> policies,
    const std::vector<Demonstration>& demonstrations);

// The E-step on log-likelihoods (as above) given the current assignment (its cluster shares are
// the prior) and each demonstration's number of states: the new assignment. A cluster left with
// fewer than max(1, n / (4k)) demonstrations takes, from the clusters with more, those
// demonstrations explained worst per state.
std::vector<int> AssignDemonstrations(const std::vector<std::vector<double>>& log_likelihoods,
                                      const std::vector<int>& current,
                                      const std::vector<int>& states);

}  // namespace robotteam::training
