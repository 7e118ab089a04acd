// The paper's evaluation, plus what it lacks, for any policy on any set of demonstrations.
//
//   EvaluationResult r = Evaluate(NetworkPolicy(model), test_demonstrations);
//   printf("top-1 %.3f, %d of %d structures fully right\n", r.top_k[0], r.structures_all_correct,
//          r.structures);
//
// Definitions (docs/evaluation.md):
// - Teacher forcing: each demonstration is replayed; at every state the policy is given the
//   demonstration's own prefix as the history and its demonstrator as the person, and its masked
//   distribution (only valid actions, as the predictor serves) ranks the actions, and the
//   demonstrated action counts for top-k if it is among the k most probable; ties are split
//   evenly (with t actions tied where the top-k boundary falls, each gets the same fraction of
//   credit), so a rule that cannot tell actions apart gets no credit for an arbitrary order.
//   top_k[k-1] is the mean over all states of all demonstrations.
// - Per structure (demonstrations grouped by their structure): the fraction of its states whose
//   demonstrated action was the policy's unique top-1; all-correct when that is 1, over-75 when
//   above 0.75.
// - Roll-outs, once per distinct structure, for an unknown person: greedy from the empty state;
//   masked takes the most
//   probable valid action each step (it always completes a valid structure); unmasked takes the
//   most probable action of the raw distribution and stops at the first invalid one.
// - nll: the mean over states of -log P(demonstrated action) under the masked distribution.
// - Per demonstration: all-correct when every one of its states' demonstrated action was the
//   policy's unique top-1 (a whole sequence right, counted per demonstration).
//
// EvaluateWithBaselines is what every caller that reports a model uses (the trainer, rtctl
// eval, the experiments): the model and the simple rules on the same demonstrations, one error
// policy for all.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/training/ordering_rules.h"
#include "core/training/policy.h"

namespace robotteam::training {

struct StructureResult {
  std::string grid;
  int64_t demonstrations = 0;
  int64_t states = 0;
  int64_t states_correct = 0;  // top-1
  bool rollout_complete_masked = false;
  bool rollout_complete_unmasked = false;
};

struct EvaluationResult {
  int64_t states = 0;
  std::array<double, 5> top_k{};  // fractions, top-1 .. top-5
  int demonstrations = 0;
  int demonstrations_all_correct = 0;
  int structures = 0;
  int structures_all_correct = 0;
  int structures_over_75 = 0;
  int rollout_complete_masked = 0;
  int rollout_complete_unmasked = 0;
  double nll = 0;
  std::vector<StructureResult> per_structure;  // in order of first appearance
};

// Evaluates `policy` on `demonstrations` (each must be valid: INVALID_ARGUMENT naming the
// demonstration's index and step otherwise). An empty set gives an all-zero result.
StatusOr<EvaluationResult> Evaluate(const NextActionPolicy& policy,
                                    const std::vector<Demonstration>& demonstrations);

// The simple rules' figures on the demonstrations a model was evaluated on.
struct Baselines {
  EvaluationResult row_major;      // bottom-up, row by row
  EvaluationResult uniform_valid;  // no preference at all
  // The rule fitted on the model's training data (FitOrderingRule), when one was given.
  std::optional<OrderingRule> best_rule;
  EvaluationResult best_rule_result;
};

struct EvaluationWithBaselines {
  EvaluationResult model;
  Baselines baselines;
};

// Evaluate(policy) and the baselines on the same demonstrations, with `fitted_rule` as the best
// rule (none: the best rule's figures are left out). Errors: those of Evaluate, whichever policy
// meets them first (every policy replays the same demonstrations).
StatusOr<EvaluationWithBaselines> EvaluateWithBaselines(
    const NextActionPolicy& policy, const std::vector<Demonstration>& demonstrations,
    const std::optional<OrderingRule>& fitted_rule);

// A greedy roll-out from the empty state, for `person` (empty: unknown). Returns the action ids
// taken; *complete tells whether they built the structure. Masked, it always completes a valid
// structure (if the policy gives no valid action any mass, the first valid action is taken).
std::vector<int> GreedyRollout(const NextActionPolicy& policy, const Structure& structure,
                               bool masked, bool* complete, std::string_view person = {});

}  // namespace robotteam::training
