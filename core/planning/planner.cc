#include "core/planning/planner.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

namespace robotteam::planning {
namespace {

// log(0) would poison a sequence's score; a probability that underflowed is counted as the
// smallest positive float instead.
double SafeLog(double p) { return std::log(std::max(p, 1e-45)); }

// The policy's masked distribution, made usable: if it gives the valid actions no mass at all,
// they share it evenly (so the plan still goes on with valid actions only).
void MaskedDistribution(const training::NextActionPolicy& policy, const State& state,
                        const training::PolicyContext& context, std::vector<float>& probs,
                        std::vector<int>& valid) {
  policy.Distribution(state, context, /*masked=*/true, probs.data());
  valid.clear();
  state.AppendValidActionIds(&valid);
  double mass = 0;
  for (int a : valid) mass += probs[a];
  if (mass > 0) return;
  for (int a : valid) probs[a] = 1.0f / static_cast<float>(valid.size());
}

struct Partial {
  State state;
  std::vector<int> actions;
  std::vector<double> probabilities;
  double log_likelihood = 0;
};

struct Candidate {
  int parent = 0;
  int action = 0;
  double probability = 0;
  double log_likelihood = 0;
};

}  // namespace

StatusOr<PlanResult> Plan(const training::NextActionPolicy& policy, const Structure& structure,
                          const PlanOptions& options) {
  if (options.beam_width < 1 || options.beam_width > 64) {
    return Status::InvalidArgument("beam_width: " + std::to_string(options.beam_width) +
                                   " is outside 1..64");
  }
  RT_RETURN_IF_ERROR(structure.Validate().WithContext("structure"));
  const int n = structure.spec().action_count();
  std::vector<Partial> beams{Partial{.state = State(structure)}};
  std::vector<float> probs(n);
  std::vector<int> valid;
  std::vector<Candidate> candidates;
  for (int step = 0; step < structure.block_count(); ++step) {
    if (options.deadline && std::chrono::steady_clock::now() > *options.deadline) {
      return Status::DeadlineExceeded("planning stopped at step " + std::to_string(step + 1) +
                                      " of " + std::to_string(structure.block_count()) +
                                      ": the deadline passed");
    }
    candidates.clear();
    for (size_t b = 0; b < beams.size(); ++b) {
      MaskedDistribution(policy, beams[b].state,
                         {.history = beams[b].actions, .person = options.person}, probs, valid);
      for (int a : valid) {
        candidates.push_back({.parent = static_cast<int>(b), .action = a,
                              .probability = probs[a],
                              .log_likelihood = beams[b].log_likelihood + SafeLog(probs[a])});
      }
    }
    // Best first; ties broken by beam, then action id, so the plan is deterministic.
    std::sort(candidates.begin(), candidates.end(), [](const Candidate& x, const Candidate& y) {
      if (x.log_likelihood != y.log_likelihood) return x.log_likelihood > y.log_likelihood;
      if (x.parent != y.parent) return x.parent < y.parent;
      return x.action < y.action;
    });
    // Keep the best `beam_width` candidates, one per construction unless the options say
    // otherwise (see PlanOptions::merge_equal_states).
    std::vector<Partial> next;
    std::map<std::vector<int8_t>, int> seen;
    for (const Candidate& c : candidates) {
      if (static_cast<int>(next.size()) == options.beam_width) break;
      State state = beams[c.parent].state;
      state.ApplyUnchecked(c.action);
      std::vector<int8_t> key(state.built().cells().begin(), state.built().cells().end());
      if (options.beam_width > 1 && options.merge_equal_states &&
          !seen.emplace(std::move(key), 0).second) {
        continue;
      }
      Partial p{.state = std::move(state), .actions = beams[c.parent].actions,
                .probabilities = beams[c.parent].probabilities,
                .log_likelihood = c.log_likelihood};
      p.actions.push_back(c.action);
      p.probabilities.push_back(c.probability);
      next.push_back(std::move(p));
    }
    beams = std::move(next);
  }
  Partial& best = beams.front();
  if (!best.state.IsComplete()) {
    return Status::Internal("the plan does not complete the structure");  // unreachable
  }
  return PlanResult{.actions = std::move(best.actions),
                    .probabilities = std::move(best.probabilities),
                    .log_likelihood = best.log_likelihood};
}

StatusOr<PlanScore> ScorePlan(const training::NextActionPolicy& policy, const Structure& structure,
                              const std::vector<int>& actions, std::string_view person) {
  RT_RETURN_IF_ERROR(structure.Validate().WithContext("structure"));
  const WorkspaceSpec& spec = structure.spec();
  const int n = spec.action_count();
  State state(structure);
  std::vector<float> probs(n);
  std::vector<int> valid;
  PlanScore score;
  int firsts = 0;
  for (size_t i = 0; i < actions.size(); ++i) {
    const std::string step = "step " + std::to_string(i + 1);
    const int a = actions[i];
    if (a < 0 || a >= n) {
      return Status::InvalidArgument(step + ": action id " + std::to_string(a) +
                                     " is outside 0.." + std::to_string(n - 1));
    }
    RT_RETURN_IF_ERROR(state.Check(spec.ActionAt(a)).WithContext(step));
    MaskedDistribution(policy, state,
                       {.history = std::span<const int>(actions.data(), i), .person = person},
                       probs, valid);
    int rank = 1;
    for (int v : valid) rank += probs[v] > probs[a] ? 1 : 0;
    firsts += rank == 1 ? 1 : 0;
    score.steps.push_back({.action = a, .probability = probs[a], .rank = rank});
    score.log_likelihood += SafeLog(probs[a]);
    state.ApplyUnchecked(a);
  }
  if (!state.IsComplete()) {
    return Status::InvalidArgument("after step " + std::to_string(actions.size()) +
                                   " the structure is incomplete: " +
                                   std::to_string(state.remaining_count()) + " blocks missing");
  }
  score.top1_fraction = actions.empty() ? 0 : static_cast<double>(firsts) / actions.size();
  return score;
}

StatusOr<State> StateFromBuilt(const Structure& target, const Structure& built) {
  if (!(built.spec() == target.spec())) {
    return Status::InvalidArgument("built: another workspace than the structure's");
  }
  State state(target);
  const WorkspaceSpec& spec = target.spec();
  // Cell index order is level-major, so every block's support is placed before it.
  for (int cell = 0; cell < spec.cell_count(); ++cell) {
    std::optional<int> block = built.BlockAtIndex(cell);
    if (!block) continue;
    const Action a{spec.CellAt(cell), *block};
    RT_RETURN_IF_ERROR(state.Apply(a).WithContext("built"));
  }
  return state;
}

}  // namespace robotteam::planning
