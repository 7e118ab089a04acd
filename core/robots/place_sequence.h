// The place sequence: the arm's part of a PLACE task, from a block waiting in its unloading slot
// to the block in its construction cell, one leg of PlanPlacement at a time (above the slot,
// down, magnet on, up, over the cell, down, magnet off, retreat).
//
// Phases: kIdle (no placement: in a run, it starts the next step's as soon as that step's block
// has been delivered, strictly in plan order) -> kMoving (a leg's joint move) -> kSwitchingMagnet
// (a leg that ends with the magnet switched: on, the block rides on the arm and its slot is free;
// off, the block is in its cell) -> kMoving (the next leg) ... -> kIdle. Every event of the
// placement (TASK_STARTED, BLOCK_PICKED by the arm, BLOCK_PLACED, TASK_FINISHED; TASK_FAILED when
// no placement can be planned, which fails the run) is emitted here; the last placement of a run
// ends it SUCCEEDED.
//
// Contract: a part of TeamExecutor, ticked once a simulation step while a run or a manual
// command is in progress; deterministic. It owns the arm's progress (plan, leg, block) and its
// busy time; it writes the block it moves (world), the construction, its PLACE task's state and
// the executor's next placement.
#pragma once

#include <optional>
#include <vector>

#include "core/robots/arm.h"
#include "core/robots/sim_drivers.h"
#include "core/workspace.h"

namespace robotteam::robots {

class TeamExecutor;
struct Task;
struct TeamEvent;
enum class EventKind;

enum class PlacePhase { kIdle, kMoving, kSwitchingMagnet };

class PlaceSequence {
 public:
  explicit PlaceSequence(TeamExecutor& team) : team_(team) {}

  // No placement, no block (a new layout). The busy time stays until ResetBusy.
  void Reset();
  // Manual mode: places block `block` at `cell` by `plan` (already checked), no task.
  void StartManual(int block, const Cell& cell, std::vector<ArmWaypoint> plan);
  void Tick();
  // The run was cancelled or stopped: the arm holds where it is, no placement goes on.
  void Abandon() { phase_ = PlacePhase::kIdle; }

  PlacePhase phase() const { return phase_; }
  // The PLACE task in progress, -1 none (or a manual placement).
  int task() const { return phase_ != PlacePhase::kIdle && task_ >= 0 ? task_ : -1; }
  double busy() const { return busy_; }  // seconds the arm has moved since ResetBusy
  void ResetBusy() { busy_ = 0.0; }
  double last_place_end() const { return last_place_end_; }  // when the last block was placed

 private:
  // kIdle: the next step's placement once its block has been delivered.
  void StartNext(const JointAngles& joints);
  // A leg is done: switch the magnet it ends with, or go on.
  void Picked(BlockState* b, const Task* t);
  void Placed(BlockState* b, const Task* t);
  void NextLeg(BlockState* b, const Task* t, const JointAngles& joints);
  TeamEvent Event(EventKind k, const BlockState* b, const Task* t) const;

  TeamExecutor& team_;
  PlacePhase phase_ = PlacePhase::kIdle;
  int task_ = -1;  // the PLACE task, -1 manual
  size_t leg_ = 0;
  std::vector<ArmWaypoint> plan_;
  int block_ = -1;
  std::optional<Cell> manual_cell_;
  double busy_ = 0.0;
  double last_place_end_ = 0.0;
};

}  // namespace robotteam::robots
