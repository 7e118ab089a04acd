#include "core/replay.h"

#include <string>
#include <utility>

namespace robotteam {

Status ReplayDemonstration(
    const Demonstration& d,
    const std::function<void(const State&, int action_id, int step)>& visit) {
  if (Status s = d.structure.Validate(); !s.ok()) return s.WithContext("structure");
  if (d.actions.empty()) return Status::InvalidArgument("the demonstration has no actions");
  State state(d.structure);
  const WorkspaceSpec& spec = d.structure.spec();
  int step = 0;
  for (const Action& a : d.actions) {
    ++step;
    if (Status s = state.Check(a); !s.ok()) return s.WithContext("step " + std::to_string(step));
    const int id = spec.ActionId(a);
    if (visit) visit(state, id, step);
    state.ApplyUnchecked(id);
  }
  if (!state.IsComplete()) {
    const auto target = d.structure.cells();
    const auto built = state.built().cells();
    int first = 0;
    while (target[static_cast<size_t>(first)] == Structure::kEmpty ||
           built[static_cast<size_t>(first)] != Structure::kEmpty) {
      ++first;
    }
    const int missing = state.remaining_count();
    return Status::InvalidArgument(
        "after step " + std::to_string(step) + " the structure is incomplete: " +
        std::to_string(missing) + (missing == 1 ? " block" : " blocks") + " missing, first " +
        spec.Describe(Action{spec.CellAt(first), target[static_cast<size_t>(first)]}));
  }
  return Status::Ok();
}

StatusOr<std::vector<StateActionPair>> Replay(const Demonstration& d) {
  std::vector<StateActionPair> pairs;
  pairs.reserve(d.actions.size());
  RT_RETURN_IF_ERROR(ReplayDemonstration(d, [&pairs](const State& before, int action_id, int) {
    pairs.push_back(StateActionPair{before.Encoding(), action_id});
  }));
  return pairs;
}

Status ValidateDemonstration(const Demonstration& d) { return ReplayDemonstration(d, nullptr); }

}  // namespace robotteam
