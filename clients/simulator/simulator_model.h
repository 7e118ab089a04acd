// The simulator's session: the rules of one data-collection sitting, with no window and no RPC.
//
//   const WorkspaceSpec& spec = WorkspaceSpec::Default();
//   StatusOr<std::vector<Target>> targets = ReadTargets(in, spec, "structures.jsonl");
//   Session session(spec, *targets, /*material=*/std::nullopt);   // builds targets[0]
//   session.SelectBlock(*spec.BlockByName("CUBE"));
//   Status placed = session.Place(Cell{0, 0, 0});    // refused: State::Check's message, or
//                                                    // "no CUBE left in the material area"
//   session.Undo();                                  // takes the last placement back
//   StatusOr<Demonstration> d = session.Finished("alice");   // only a complete build
//   std::string id = session.RequestId(*d);          // same build, same id: retries are safe
//   session.MarkStored("demonstrations/17");
//
//   session.EnterDesign();                           // clicks now edit the target itself
//   session.ToggleDesignCell(Cell{0, 1, 2});
//   Status started = session.StartBuilding();        // Structure::Validate decides
//
// A Session is always in one of two modes. In build mode it holds a valid target, the
// placements made so far (each accepted by State::Check when it was made) and the material
// area's initial layout: how many blocks of each type lie there. In design mode it holds a draft
// target that need not be valid; StartBuilding validates it. Every refused call returns
// INVALID_ARGUMENT or FAILED_PRECONDITION with a message meant for the person at the screen and
// leaves the session unchanged. A Session is a plain value, not thread-safe.
#pragma once

#include <cstdint>
#include <istream>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/demonstration.h"
#include "core/state.h"
#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::simulator {

// A structure a person may be asked to build, with the data set's label for it (may be empty).
struct Target {
  std::string label;
  Structure structure;
};

// Reads targets, one a line: either a bare grid in the text form or a JSON object with a "grid"
// string and an optional "structure_id" string (so interchange JSONL files work as they are).
// Blank lines and lines starting with '#' are skipped; a grid seen before is skipped too (a
// demonstrations file names each structure many times). Every grid must be a valid structure.
// Errors are INVALID_ARGUMENT "NAME: line 3: ..." where NAME is `source_name`; a source with no
// grid at all is INVALID_ARGUMENT "NAME: no structures".
StatusOr<std::vector<Target>> ReadTargets(std::istream& in, const WorkspaceSpec& spec,
                                          std::string_view source_name);
// The same from a file; INVALID_ARGUMENT "cannot read PATH" if it cannot be opened.
StatusOr<std::vector<Target>> ReadTargetsFile(const std::string& path, const WorkspaceSpec& spec);

// Parses a material layout "10,6": one non-negative count per block type, in the spec's order
// (cubes, cylinders for the default workspace), each at most Session::kMaxMaterial. Errors:
// "material \"10\": expected 2 counts (CUBE,CYLINDER)", "material \"a,3\": \"a\" is not a
// count from 0 to 99".
StatusOr<std::vector<int>> ParseMaterial(const WorkspaceSpec& spec, std::string_view text);

enum class Mode { kDesign, kBuild };

class Session {
 public:
  static constexpr int kMaxMaterial = 99;

  // Builds targets[0] when there is one, otherwise starts in design mode with an empty draft.
  // `material` (one count per block type, see ParseMaterial) fixes the material layout; without
  // it the material area holds exactly what the current target needs, following the target
  // until the person adjusts it. Precondition: every target is valid and on `spec`, and
  // `material`, if given, has spec.type_count() entries in 0..kMaxMaterial.
  Session(WorkspaceSpec spec, std::vector<Target> targets,
          std::optional<std::vector<int>> material);

  const WorkspaceSpec& spec() const { return spec_; }
  Mode mode() const { return mode_; }

  // ---- targets
  const std::vector<Target>& targets() const { return targets_; }
  // The index into targets() being built, or -1 for a designed target (and in design mode).
  int target_index() const { return target_index_; }
  // The label of what is being built ("" when it has none, "designed" for a designed one).
  const std::string& target_label() const { return target_label_; }
  // In build mode the target; in design mode the draft.
  const Structure& target() const { return mode_ == Mode::kBuild ? state_.target() : draft_; }
  // Builds targets()[index] from scratch (leaving design mode). FAILED_PRECONDITION when there
  // are no targets; the index wraps around, so Next and Previous cycle.
  Status SelectTarget(int index);
  Status NextTarget() { return SelectTarget(target_index_ + 1); }
  Status PreviousTarget() { return SelectTarget(target_index_ < 0 ? -1 : target_index_ - 1); }

  // ---- the block type the next click places (or, in design mode, paints)
  int current_block() const { return current_block_; }
  // Precondition: spec().IsValidBlock(block).
  void SelectBlock(int block) { current_block_ = block; }
  // Cycles through the spec's block types.
  void NextBlock() { current_block_ = (current_block_ + 1) % spec_.type_count(); }

  // ---- build mode
  const State& state() const { return state_; }
  const std::vector<Action>& placements() const { return placements_; }
  // Places a block of current_block() on `cell`. Refused (INVALID_ARGUMENT) with State::Check's
  // message when the rules forbid it, or with "no CYLINDER left in the material area (all 4
  // used)" when the material area has none of that type left. FAILED_PRECONDITION in design
  // mode or once the build has been stored (Reset starts it again).
  Status Place(const Cell& cell);
  // Takes the last placement back. FAILED_PRECONDITION "nothing to undo" when there is none,
  // and in design mode.
  Status Undo();
  // Clears every placement of the current target (a fresh attempt; a new request id).
  // FAILED_PRECONDITION in design mode.
  Status Reset();
  // The 1-based step at which `cell` was filled, or 0 when it is empty.
  int StepAt(const Cell& cell) const;

  // ---- the material area
  // How many blocks of `block` lie in the material area at the start / are still there.
  int material_total(int block) const { return material_[static_cast<size_t>(block)]; }
  int material_left(int block) const;
  // Changes the initial count of `block` by `delta`, within 0..kMaxMaterial. Refused with
  // FAILED_PRECONDITION once a block has been placed ("the material layout is fixed once
  // building has started: undo every placement or reset to change it") and INVALID_ARGUMENT at
  // the limits ("the material area holds at most 99 CUBE").
  Status AdjustMaterial(int block, int delta);
  // "" when the material area holds enough of each type for the target; otherwise what is
  // short, e.g. "the material area has 2 CYLINDER, the target needs 4".
  std::string MaterialShortfall() const;

  // ---- design mode
  // Enters design mode with the current target as the draft (placements are dropped).
  void EnterDesign();
  // Paints `cell` with current_block(); a cell that already has that type is cleared. Refused
  // (FAILED_PRECONDITION) outside design mode, INVALID_ARGUMENT outside the workspace.
  Status ToggleDesignCell(const Cell& cell);
  // Empties the draft. FAILED_PRECONDITION outside design mode.
  Status ClearDesign();
  // Validates the draft (Structure::Validate: at least one block, each one supported) and, if
  // it is valid, builds it as a target labelled "designed". FAILED_PRECONDITION outside design
  // mode; Validate's INVALID_ARGUMENT otherwise.
  Status StartBuilding();

  // ---- submission
  bool complete() const { return mode_ == Mode::kBuild && state_.IsComplete(); }
  // The demonstration of the finished build: target, label, `demonstrator`, source SIMULATOR,
  // placements in order. FAILED_PRECONDITION when not complete ("the build is not complete: 3 of
  // 16 blocks placed") or already stored ("already stored as demonstrations/17; reset to build
  // it again"); INVALID_ARGUMENT when `demonstrator` is empty.
  StatusOr<Demonstration> Finished(const std::string& demonstrator) const;
  // The client_request_id for submitting `d`: the same for the same attempt and the same
  // demonstration, so a retry after a lost reply stores nothing twice; different after Reset
  // or a new target, so building the same thing again is a new demonstration. At most 128
  // characters.
  std::string RequestId(const Demonstration& d) const;
  // Records that the store holds this build under `name` ("demonstrations/17").
  void MarkStored(std::string name) { stored_name_ = std::move(name); }
  // The stored demonstration's name, or "" while this attempt is not stored.
  const std::string& stored_name() const { return stored_name_; }

 private:
  // Starts a fresh attempt on `target`.
  void Build(Structure target, int index, std::string label);
  // When the person has not chosen a layout, the material follows the target's needs.
  void FollowTargetMaterial();

  WorkspaceSpec spec_;
  std::vector<Target> targets_;
  Mode mode_ = Mode::kBuild;
  int target_index_ = -1;
  std::string target_label_;
  Structure draft_;
  State state_;
  std::vector<Action> placements_;
  int current_block_ = 0;
  std::vector<int> material_;     // initial count per block type
  bool material_chosen_ = false;  // by flag or by adjusting; otherwise it follows the target
  std::string session_nonce_;     // random per process: ids of two sittings never collide
  int attempt_ = 0;               // bumped by every fresh attempt
  std::string stored_name_;
};

}  // namespace robotteam::simulator
