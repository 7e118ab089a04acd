// Planning a whole build as a person would: the sequence of placements that builds a structure,
// chosen by a next-action policy, with only valid actions; and scoring a given sequence.
//
//   training::NetworkPolicy policy(model);
//   StatusOr<PlanResult> plan = Plan(policy, structure, {.beam_width = 8, .deadline = d});
//   if (!plan.ok()) return plan.status();   // INVALID_ARGUMENT (structure), DEADLINE_EXCEEDED
//   for (size_t i = 0; i < plan->actions.size(); ++i) Place(plan->actions[i]);  // always valid
//
//   StatusOr<PlanScore> score = ScorePlan(policy, structure, actions);  // "step 4: ..." if invalid
//
// The guarantee: every plan returned builds exactly `structure`, each step valid under the
// support rules of core/state.h, whatever the policy says (a policy that gives no valid action
// any mass gets the first valid one). Probabilities are the policy's masked distribution (over
// the valid actions). Stateless functions over a const policy; safe from any thread.
#pragma once

#include <chrono>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/state.h"
#include "core/status.h"
#include "core/structure.h"
#include "core/training/policy.h"

namespace robotteam::planning {

struct PlanOptions {
  // 1: greedy (the most probable valid action each step); more: beam search for the most
  // probable whole sequence, keeping this many partial plans (1..64).
  int beam_width = 1;
  // Checked between steps; DEADLINE_EXCEEDED when it has passed.
  std::optional<std::chrono::steady_clock::time_point> deadline;
  // Who the plan is for (a personalised policy plans as that person would; empty: unknown).
  std::string person;
  // Beam search keeps one partial plan per construction: under a state-only policy two orders
  // reaching the same construction have the same future. A history-aware policy's futures
  // differ, so its caller turns this off (the beam then spends slots on reorderings).
  bool merge_equal_states = true;
};

struct PlanResult {
  std::vector<int> actions;          // action ids in placement order
  std::vector<double> probabilities;  // each step's probability in the state before it
  double log_likelihood = 0;          // sum of the steps' log probabilities
};

// INVALID_ARGUMENT with the structure's own reason (core/structure.h Validate) when it cannot be
// built; an empty structure gives an empty plan.
[[nodiscard]] StatusOr<PlanResult> Plan(const training::NextActionPolicy& policy,
                                        const Structure& structure, const PlanOptions& options);

struct StepScore {
  int action = 0;
  double probability = 0;  // in the masked distribution
  int rank = 0;            // 1 = the policy's first choice among the valid actions
};
struct PlanScore {
  std::vector<StepScore> steps;
  double log_likelihood = 0;
  double top1_fraction = 0;
};

// Scores `actions` (ids) as a build of `structure`. INVALID_ARGUMENT naming the first invalid
// step ("step 3: CUBE at (level 1, row 0, col 0): ...") or an incomplete build ("after step 12
// the structure is incomplete: ...").
[[nodiscard]] StatusOr<PlanScore> ScorePlan(const training::NextActionPolicy& policy,
                                            const Structure& structure,
                                            const std::vector<int>& actions,
                                            std::string_view person = {});

// The state after placing `built` toward `target`: each built block must be one the target
// has, of the same type, and stand on level 0 or on a built block. INVALID_ARGUMENT naming the
// first cell that breaks this ("built: CUBE at (level 1, row 0, col 2): nothing beneath it").
[[nodiscard]] StatusOr<State> StateFromBuilt(const Structure& target, const Structure& built);

}  // namespace robotteam::planning
