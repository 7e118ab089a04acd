// A next-action policy: anything that gives a distribution over the next placement, so that a
// trained network, a trivial rule and an oracle are evaluated by the same code.
//
//   NetworkPolicy net(model);                       // a trained nn::Model, state-only input
//   std::vector<float> probs(spec.action_count());
//   net.Distribution(state, history, /*masked=*/true, probs.data());
//
// Implementations must be safe to call from several threads at once when const.
#pragma once

#include <span>
#include <vector>

#include "core/nn/model.h"
#include "core/state.h"

namespace robotteam::training {

class NextActionPolicy {
 public:
  virtual ~NextActionPolicy() = default;
  // Fills probs[0 .. action_count()) with P(action | state, history); `history` holds the
  // action ids placed so far, in order. masked: invalid actions get exactly 0 and the rest sum
  // to 1 (when any action is valid); otherwise the policy's raw distribution over all actions.
  virtual void Distribution(const State& state, std::span<const int> history, bool masked,
                            float* probs) const = 0;
};

// The paper's network over the state alone (State::Encode as its input). The model must outlive
// the policy and have input_size() == action_count() of the states it is given.
class NetworkPolicy final : public NextActionPolicy {
 public:
  explicit NetworkPolicy(const nn::Model& model) : model_(model) {}
  void Distribution(const State& state, std::span<const int> history, bool masked,
                    float* probs) const override;

 private:
  const nn::Model& model_;
};

// The first valid action in bottom-up, row-major cell order (then block type order): the
// trivial "bottom-up row by row" rule of design.md. Probability 1 on that action.
class RowMajorPolicy final : public NextActionPolicy {
 public:
  void Distribution(const State& state, std::span<const int> history, bool masked,
                    float* probs) const override;
};

// Uniform over the valid actions (masked or not: it never proposes an invalid one).
class UniformValidPolicy final : public NextActionPolicy {
 public:
  void Distribution(const State& state, std::span<const int> history, bool masked,
                    float* probs) const override;
};

}  // namespace robotteam::training
