// Replaying demonstrations (Algorithm 1 of the paper): from the empty state, apply each action in
// order and record (state before the action, action) pairs for training.
//
//   StatusOr<std::vector<StateActionPair>> pairs = Replay(demo);
//   if (!pairs.ok()) return pairs.status();   // "step 3: CUBE at (level 0, row 1, col 2): ..."
//
//   // Without materialising the pairs:
//   Status s = ReplayDemonstration(demo, [&](const State& before, int action_id, int step) {
//     before.Encode(batch_row(step));
//   });
//
// Stateless functions; safe to call from any thread.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "core/demonstration.h"
#include "core/state.h"
#include "core/status.h"

namespace robotteam {

struct StateActionPair {
  std::vector<int8_t> state;  // State::Encoding() before the action
  int action = 0;             // action id in the structure's workspace
  friend bool operator==(const StateActionPair&, const StateActionPair&) = default;
};

// Replays `d` from the empty state, calling visit(state_before, action_id, step) for each action
// (steps numbered from 1) before applying it. The checks, in this order, each INVALID_ARGUMENT:
//   structure invalid        -> "structure: <reason of Structure::Validate>"
//   no actions               -> "the demonstration has no actions"
//   an action is not valid   -> "step 3: CUBE at (level 0, row 1, col 2): the cell is
//                                already filled"
//   actions end too early    -> "after step 12 the structure is incomplete: 3 blocks
//                                missing, first CUBE at (level 1, row 0, col 0)"
// On an invalid step, visit has been called for the steps before it only.
Status ReplayDemonstration(const Demonstration& d,
                           const std::function<void(const State&, int action_id, int step)>& visit);

// The (state, action) pairs of `d`, one per action, or the error of ReplayDemonstration.
StatusOr<std::vector<StateActionPair>> Replay(const Demonstration& d);

// OK when the structure is valid and the replay succeeds (the same errors as above).
Status ValidateDemonstration(const Demonstration& d);

}  // namespace robotteam
