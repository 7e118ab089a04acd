#include "core/training/evaluation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include "core/replay.h"

namespace robotteam::training {
namespace {

// Where `target` stands in probs: `above` actions are more probable, `tied` (itself included)
// equally probable. Ties are split evenly: the target is in the top k with probability
// clamp((k - above) / tied, 0, 1), so a rule that cannot tell actions apart gets no credit for
// an arbitrary order.
struct Standing {
  int above = 0;
  int tied = 0;
  double InTopK(int k) const {
    return std::clamp(static_cast<double>(k - above) / static_cast<double>(tied), 0.0, 1.0);
  }
};

Standing StandingOf(const std::vector<float>& probs, int target) {
  Standing s;
  const float p = probs[target];
  for (float q : probs) {
    s.above += q > p ? 1 : 0;
    s.tied += q == p ? 1 : 0;
  }
  return s;
}

int ArgMax(const std::vector<float>& probs) {
  return static_cast<int>(std::max_element(probs.begin(), probs.end()) - probs.begin());
}

}  // namespace

std::vector<int> GreedyRollout(const NextActionPolicy& policy, const Structure& structure,
                               bool masked, bool* complete, std::string_view person) {
  State state(structure);
  std::vector<int> history;
  std::vector<float> probs(structure.spec().action_count());
  while (!state.IsComplete()) {
    policy.Distribution(state, {.history = history, .person = person}, masked, probs.data());
    int action = ArgMax(probs);
    if (masked && !state.CanApply(action)) {
      // The policy gave no valid action any mass: fall back to the first valid one.
      std::vector<int> valid = state.ValidActionIds();
      if (valid.empty()) break;
      action = valid.front();
    }
    if (!state.CanApply(action)) break;
    state.ApplyUnchecked(action);
    history.push_back(action);
  }
  *complete = state.IsComplete();
  return history;
}

StatusOr<EvaluationResult> Evaluate(const NextActionPolicy& policy,
                                    const std::vector<Demonstration>& demonstrations) {
  EvaluationResult result;
  std::array<double, 5> hits{};
  double nll_sum = 0;
  std::map<std::string, size_t> index_of;  // grid -> per_structure index
  std::vector<const Structure*> structures;

  for (size_t d = 0; d < demonstrations.size(); ++d) {
    const Demonstration& demo = demonstrations[d];
    const std::string grid = demo.structure.ToText();
    auto [it, inserted] = index_of.emplace(grid, result.per_structure.size());
    if (inserted) {
      result.per_structure.push_back({.grid = grid});
      structures.push_back(&demo.structure);
    }
    StructureResult& sr = result.per_structure[it->second];
    ++sr.demonstrations;

    std::vector<float> probs(demo.structure.spec().action_count());
    std::vector<int> history;
    bool all_correct = true;
    Status replayed = ReplayDemonstration(demo, [&](const State& state, int action, int) {
      policy.Distribution(state, {.history = history, .person = demo.demonstrator},
                          /*masked=*/true, probs.data());
      const Standing standing = StandingOf(probs, action);
      for (int k = 0; k < 5; ++k) hits[k] += standing.InTopK(k + 1);
      nll_sum -= std::log(std::max(static_cast<double>(probs[action]), 1e-30));
      ++sr.states;
      const bool correct = standing.above == 0 && standing.tied == 1;
      sr.states_correct += correct ? 1 : 0;
      all_correct = all_correct && correct;
      history.push_back(action);
    });
    if (!replayed.ok()) {
      return replayed.WithContext("demonstration " + std::to_string(d));
    }
    result.states += static_cast<int64_t>(demo.actions.size());
    ++result.demonstrations;
    result.demonstrations_all_correct += all_correct ? 1 : 0;
  }

  for (size_t s = 0; s < result.per_structure.size(); ++s) {
    StructureResult& sr = result.per_structure[s];
    GreedyRollout(policy, *structures[s], true, &sr.rollout_complete_masked);
    GreedyRollout(policy, *structures[s], false, &sr.rollout_complete_unmasked);
    const double fraction = sr.states > 0 ? static_cast<double>(sr.states_correct) /
                                                static_cast<double>(sr.states)
                                          : 0.0;
    result.structures_all_correct += sr.states > 0 && sr.states_correct == sr.states ? 1 : 0;
    result.structures_over_75 += fraction > 0.75 ? 1 : 0;
    result.rollout_complete_masked += sr.rollout_complete_masked ? 1 : 0;
    result.rollout_complete_unmasked += sr.rollout_complete_unmasked ? 1 : 0;
  }
  result.structures = static_cast<int>(result.per_structure.size());
  if (result.states > 0) {
    for (int k = 0; k < 5; ++k) {
      result.top_k[k] = hits[k] / static_cast<double>(result.states);
    }
    result.nll = nll_sum / static_cast<double>(result.states);
  }
  return result;
}

StatusOr<EvaluationWithBaselines> EvaluateWithBaselines(
    const NextActionPolicy& policy, const std::vector<Demonstration>& demonstrations,
    const std::optional<OrderingRule>& fitted_rule) {
  EvaluationWithBaselines out;
  RT_ASSIGN_OR_RETURN(out.model, Evaluate(policy, demonstrations));
  RT_ASSIGN_OR_RETURN(out.baselines.row_major,
                      Evaluate(OrderingRulePolicy(OrderingRule::RowMajor()), demonstrations));
  RT_ASSIGN_OR_RETURN(out.baselines.uniform_valid,
                      Evaluate(UniformValidPolicy(), demonstrations));
  if (fitted_rule) {
    out.baselines.best_rule = fitted_rule;
    RT_ASSIGN_OR_RETURN(out.baselines.best_rule_result,
                        Evaluate(OrderingRulePolicy(*fitted_rule), demonstrations));
  }
  return out;
}

}  // namespace robotteam::training
