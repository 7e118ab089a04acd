// A next-action policy: anything that gives a distribution over the next placement, so that a
// trained network, a trivial rule and an oracle are evaluated by the same code.
//
//   NetworkPolicy net(model, input);                // a trained nn::Model and what it is fed
//   std::vector<float> probs(spec.action_count());
//   net.Distribution(state, {.history = actions_so_far, .person = "p07"}, /*masked=*/true,
//                    probs.data());
//
// Implementations must be safe to call from several threads at once when const.
#pragma once

#include <span>
#include <string_view>
#include <vector>

#include "core/nn/model.h"
#include "core/state.h"
#include "core/training/model_input.h"

namespace robotteam::training {

// What a policy may know besides the state. A policy uses what it can and ignores the rest.
struct PolicyContext {
  std::span<const int> history;  // the action ids placed so far, in order
  std::string_view person;       // who is building; empty: unknown
};

// One state of a batch, with what Distribution takes besides it. The state must outlive the call.
struct PolicyQuery {
  const State* state = nullptr;
  PolicyContext context;
  bool masked = true;
};

class NextActionPolicy {
 public:
  virtual ~NextActionPolicy() = default;
  // Fills probs[0 .. action_count()) with P(action | state, context). masked: invalid actions
  // get exactly 0 and the rest sum to 1 (when any action is valid); otherwise the policy's raw
  // distribution over all actions.
  virtual void Distribution(const State& state, const PolicyContext& context, bool masked,
                            float* probs) const = 0;
  // Distribution for each query, into probs[i * action_count() ..] (the queries' states share
  // one workspace). This default asks Distribution in turn; a network runs one forward pass.
  virtual void Distributions(std::span<const PolicyQuery> queries, float* probs) const;
};

// A trained network and what it is fed: one member of a model as it is stored and served.
struct TrainedNetwork {
  nn::Model model;
  ModelInput input;
};

// A trained network, fed as `input` says (the state; the history if it is history-aware; the
// person's embedding row if it has one). The model must outlive the policy and take `input` for
// the states' workspace (ModelInput::CheckArchitecture).
class NetworkPolicy final : public NextActionPolicy {
 public:
  explicit NetworkPolicy(const nn::Model& model, ModelInput input = {})
      : model_(model), input_(std::move(input)) {}
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
  void Distributions(std::span<const PolicyQuery> queries, float* probs) const override;
  const ModelInput& input() const { return input_; }
  const nn::Model& model() const { return model_; }

 private:
  const nn::Model& model_;
  const ModelInput input_;
};

// Several networks' distributions averaged: an ensemble of networks trained on the same data,
// which carries over to unseen structures better than any one of them (docs/results.md). With
// one member it is exactly that member. The members' models must outlive the policy; at least
// one member.
class EnsemblePolicy final : public NextActionPolicy {
 public:
  explicit EnsemblePolicy(std::vector<NetworkPolicy> members) : members_(std::move(members)) {}
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
  void Distributions(std::span<const PolicyQuery> queries, float* probs) const override;
  const std::vector<NetworkPolicy>& members() const { return members_; }

 private:
  const std::vector<NetworkPolicy> members_;
};

// The simple ordering rules, "bottom-up row by row" among them, are in ordering_rules.h.

// Uniform over the valid actions (masked or not: it never proposes an invalid one).
class UniformValidPolicy final : public NextActionPolicy {
 public:
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
};

}  // namespace robotteam::training
