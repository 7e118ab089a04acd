// The fetch sequence: one mobile robot's part of a FETCH task, from a block lying in the material
// area to the block in an unloading slot, and what the robot does between tasks.
//
// Phases of a fetch: kToPreGrip (drive to the pre-grip pose, and wait there while the other
// robot is over the block) -> kDockIn -> kGripping -> kDockOut -> kChooseSlot (take a usable
// slot in the placement window, or wait for one at home) -> kToPreDrop (drive to the slot's
// pre-drop pose, and wait there while the other robot is in the docking run) -> kDockInDrop ->
// kReleasing -> kDockOutDrop -> done (TASK_FINISHED; the block waits in its slot for the arm).
// A robot holding a later step while an earlier one is its own to fetch (after a fault moved
// tasks to it) sets its block down instead (kPuttingDown) and fetches that step again later.
// Between tasks (kGoingHome): the robot starts its queue's next fetch as soon as the material
// area has a block for it, else waits at home for material or for the lane (see traffic.h).
//
// Contract: a part of TeamExecutor, ticked once a simulation step for each healthy robot, after
// the traffic rule; deterministic. Each phase starts one driver command and moves on when the
// driver reports it done; a command that fails fails the task with the driver's reason (and the
// run, unless it is a manual command), except a drive home while waiting for a slot that finds
// no path (the robot then waits near home). It writes its robot's record, its tasks' states
// and, when a block is delivered, the executor's delivered block of that step.
#pragma once

#include <cstddef>
#include <string>

#include "core/robots/drivers.h"
#include "core/robots/sim_drivers.h"

namespace robotteam::robots {

class TeamExecutor;
struct Task;

enum class FetchPhase {
  kToPreGrip,
  kDockIn,
  kGripping,
  kDockOut,
  kChooseSlot,
  kToPreDrop,
  kDockInDrop,
  kReleasing,
  kDockOutDrop,
  kGoingHome,
  kPuttingDown,
};

class FetchSequence {
 public:
  FetchSequence(TeamExecutor& team, int robot) : team_(team), r_(robot) {}

  // Starts FETCH task `task`: chooses its block (traffic.h) and drives to it. Returns false when
  // it did not start: the robot's pending fault struck (its tasks go to the other robot), no
  // block of the type is left (the run fails), or the first drive could not start (the robot
  // fails).
  bool Start(size_t task);
  // One simulation step of the robot: its fetch's next phase, or, between tasks, the next fetch
  // or the wait at home.
  void Tick();

 private:
  void BetweenTasks();
  // The phase whose command the driver has just finished (fb: its feedback).
  void Advance(Task& t, const MobileFeedback& fb);
  // At the pre-grip / pre-drop pose: whether it must wait before docking in.
  bool AtPreGrip(const BlockState& b);
  void ChooseSlot(Task& t, const MobileFeedback& fb);
  void PutDown(const Task& t);
  bool AtPreDrop(const MobileFeedback& fb);
  void Finish(const Task& t, const BlockState* b);
  // Fails the task with `why` (and the run, unless in manual mode).
  void FailTask(const Task& t, const std::string& why);
  // A command's outcome: one that could not start fails the task.
  void Check(const Task& t, const Status& s);

  TeamExecutor& team_;
  int r_;
};

}  // namespace robotteam::robots
