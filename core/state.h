// A construction in progress toward a target structure.
//
//   State state(*Structure::ParseValid(spec, "xxxxx/x...x/xxxxx"));
//   Status s = state.Apply(Action{Cell{0, 0, 0}, 0});    // checked: error says why not
//   for (int id : state.ValidActionIds()) { ... }        // exactly the actions Check accepts
//   std::vector<int8_t> x = state.Encoding();            // the model input, [types][L][R][C]
//
// The rules (interchange.md): a block may be placed on a cell that the target fills with a block
// of that type, that is still empty, and that is on level 0 or has the cell beneath it built.
//
// Hot paths (planners, training data) use the id-based calls, which do not allocate:
// CanApply, ApplyUnchecked, FillValidActionMask, Encode. A State is a plain value (copyable, no
// shared mutable state); a const one may be read from any number of threads.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam {

class State {
 public:
  // Nothing built yet. `target` need not be valid; an invalid one simply cannot be completed.
  explicit State(Structure target);

  const Structure& target() const { return target_; }
  const Structure& built() const { return built_; }
  const WorkspaceSpec& spec() const { return target_.spec(); }

  // OK when `a` may be placed next. Otherwise INVALID_ARGUMENT; the message starts with
  // spec().Describe(a) and gives the first failing rule, in this order:
  //   "block type 7 unknown at (level 0, row 0, col 0)"
  //   "CUBE at (level 3, row 0, col 0): outside the 3x3x5 workspace"
  //   "CUBE at (level 0, row 1, col 1): the structure has no block there"
  //   "CUBE at (level 0, row 0, col 0): the structure needs a CYLINDER there"
  //   "CUBE at (level 0, row 0, col 0): the cell is already filled"
  //   "CUBE at (level 1, row 0, col 2): nothing beneath it yet"
  Status Check(const Action& a) const;
  // Whether Check would accept the action with this id; no message, no allocation. Ids outside
  // 0..action_count()-1 are never valid.
  bool CanApply(int action_id) const;

  // Check, then place. On error the state is unchanged.
  Status Apply(const Action& a);
  // Places the block without checking. Precondition: CanApply(action_id). For planners' inner
  // loops, where the action came from the valid-action mask.
  void ApplyUnchecked(int action_id);

  // Whether built() equals target().
  bool IsComplete() const { return placed_ == target_.block_count(); }
  int placed_count() const { return placed_; }
  int remaining_count() const { return target_.block_count() - placed_; }

  // spec().action_count() entries, 1 where the action is valid now (exactly the actions Check
  // accepts), 0 elsewhere.
  std::vector<uint8_t> ValidActionMask() const;
  // The same into out[0 .. action_count()-1].
  void FillValidActionMask(uint8_t* out) const;
  // The ids of the valid actions, ascending.
  std::vector<int> ValidActionIds() const;
  // Appends the ids of the valid actions, ascending, to *out (which is not cleared), so a caller
  // can reuse one buffer.
  void AppendValidActionIds(std::vector<int>* out) const;

  // The model input: type_count*cell_count values laid out [types][levels][rows][cols] (index =
  // action id of the same block and cell): +1 where the target still needs a block of that type,
  // -1 where one of that type has been placed, 0 elsewhere. Writes out[0 .. action_count()-1].
  void Encode(float* out) const;
  void Encode(int8_t* out) const;
  std::vector<int8_t> Encoding() const;

  // Same target and same construction.
  friend bool operator==(const State& a, const State& b) {
    return a.placed_ == b.placed_ && a.built_ == b.built_ && a.target_ == b.target_;
  }

 private:
  // Whether the cell can take its target block now (ignores the block type).
  bool CellReady(int cell_index) const;

  Structure target_;
  Structure built_;
  int placed_ = 0;
};

// State::FillValidActionMask of the state whose Encode() is `encoding` (spec.action_count()
// values), by the same rule: for training data, which keeps encodings only.
void FillValidActionMask(const WorkspaceSpec& spec, std::span<const int8_t> encoding,
                         uint8_t* out);

}  // namespace robotteam
