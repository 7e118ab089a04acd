// Allocation and scheduling: a plan (placements in order) becomes robot tasks.
//
//   StatusOr<TaskPlan> tp = AllocateTasks(spec, plan, blocks, {RobotHome(0), RobotHome(1)}, arm);
//   if (!tp.ok()) return tp.status();  // FAILED_PRECONDITION when a block type is short
//   for (const Task& t : tp->tasks) ...  // FETCH i (robot r: block b -> slot s), PLACE i
//   tp->estimate.makespan; tp->estimate.arm_idle; tp->estimate.lower_bound;
//
// Every plan step i yields two tasks: FETCH (a mobile robot drives to a block of the step's type,
// grips it, carries it to an unloading slot and drops it) and PLACE (the arm takes it from the
// slot into the step's cell). Rule (greedy, earliest delivery): steps are taken in plan order;
// for each, every robot's candidate is its nearest free block of the right type (straight-line
// distance from where the robot will be); the robot that would deliver first gets it (ties: the
// lower robot index). Slots go round-robin (step i uses slot i mod 3), so while the arm places
// step i the robots are already fetching i+1 and i+2: the pipeline. Placements are strictly in
// plan order. The estimate uses straight-line travel at the speed limits plus turns, docking,
// gripping and the arm's own motion model (arm.h); the executor (team.h) measures the real thing.
// Pure functions: safe from any thread.
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "core/robots/arm.h"
#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/status.h"
#include "core/workspace.h"

namespace robotteam::robots {

enum class TaskKind { kFetch, kPlace };
const char* TaskKindName(TaskKind k);  // "FETCH", "PLACE"

inline constexpr int kArmRobot = kRobotCount;  // the arm's index where a robot index is expected

struct Task {
  int index = 0;       // position in TaskPlan::tasks
  TaskKind kind = TaskKind::kFetch;
  int step = 0;        // plan step
  Action action;
  int robot = 0;       // mobile robot for FETCH; kArmRobot for PLACE
  int block_id = -1;   // the block the allocation chose (the executor may substitute one of the
                       // same type if this one is gone, e.g. stuck on a failed robot)
  int slot = 0;        // unloading slot index
};

// Times in seconds from the start of the run.
struct ScheduleEstimate {
  double makespan = 0.0;     // the last placement's end
  double arm_busy = 0.0;     // sum of the arm's placement motions
  double arm_idle = 0.0;     // makespan - arm_busy: waiting for blocks (before the first too)
  double lower_bound = 0.0;  // MakespanLowerBound over the allocation's material
  double first_delivery = 0.0;
};

struct TaskPlan {
  std::vector<Task> tasks;  // FETCH and PLACE per step: 2i is FETCH of step i, 2i+1 its PLACE
  ScheduleEstimate estimate;
};

struct AllocationTimes {
  RobotLimits limits;
  double grip_time = 1.0;     // closing the gripper and lifting (s)
  double release_time = 0.5;  // setting the block down and opening (s)
};

// Estimated seconds for a robot at `from` to fetch the block at `block` (gripped facing
// `heading`) and drop it at `slot`, ending backed out at the slot's pre-drop pose.
double EstimateFetchTime(const Pose2& from, Vec2 block, double heading, const DropSlot& slot,
                         const AllocationTimes& times);

// Allocates and estimates. INVALID_ARGUMENT when the plan is not a valid build order on `spec`
// ("step 3: CUBE at (level 1, ...): nothing beneath it yet") or is empty; FAILED_PRECONDITION
// when `material` lacks blocks of a type (CheckInventory's message), before anything is assigned.
[[nodiscard]] StatusOr<TaskPlan> AllocateTasks(const WorkspaceSpec& spec,
                                               const std::vector<Action>& plan,
                                               std::span<const BlockInfo> material,
                                               const std::array<Pose2, kRobotCount>& robots,
                                               const ArmKinematics& arm,
                                               const AllocationTimes& times = {});

// ---------------------------------------------------------------------------------------------
// A proven lower bound on the makespan (run start to the last block placed) of every execution
// of a plan by the team, whatever the allocation, the order of fetches, the traffic or the
// supply (the argument: docs/robots.md, "A lower bound on the makespan"). It rests on the cell's
// rules: a robot either turns in place (at most limits.max_angular) or drives straight (at most
// limits.max_linear), never both at once (the navigator's segments); it ends each drive within
// nav.goal_tolerance and nav.heading_tolerance of its goal; it grips facing +-y (GripHeadingFor)
// and drops facing the slot's approach heading, docking the last kDockDistance straight in and
// back out, in grip_time and release_time; the arm places in plan order by PlanPlacement's legs,
// each taking at least its slowest joint's time (wrist roll aside) plus the settle time, a magnet
// switch magnet_time.

// Least seconds a robot spends from `from` (its pose; or, with from_slot >= 0, docked in at that
// slot after a release, backing out first) until it has released a block gripped at `block` in
// slot `slot`: path length over max_linear, turning over max_angular, grip and release.
double FetchLowerBound(const Pose2& from, int from_slot, Vec2 block, int slot,
                       const AllocationTimes& times, const NavParams& nav = {});

// The arm's part of placing a block from slot `slot` into `cell`, the arm coming from `from`
// (the previous placement's retreat pose, or where it stands at the start).
struct PlacementBound {
  double approach = 0.0;        // to above the slot and down to the grip pose, magnet still off
  double after_delivery = 0.0;  // magnet on, lift, over to the cell, down, magnet off (placed)
  double retreat = 0.0;         // up again from the cell
  JointAngles retreat_pose;     // where the next placement comes from
};
[[nodiscard]] StatusOr<PlacementBound> PlacementLowerBound(const ArmKinematics& arm,
                                                           const JointAngles& from,
                                                           const DropSlot& slot, const Cell& cell);

// The bound for `plan`: `sources[t]` are the positions a block of type t may be gripped from
// during the run (its blocks in the area, and the places the supply may put one); `robots` the
// robots' poses and `arm_start` the arm's joints at the start. INVALID_ARGUMENT for a plan whose
// cell the arm cannot reach; FAILED_PRECONDITION when a step's type has no source.
[[nodiscard]] StatusOr<double> MakespanLowerBound(const std::vector<Action>& plan,
                                                  const std::vector<std::vector<Vec2>>& sources,
                                                  const std::array<Pose2, kRobotCount>& robots,
                                                  const ArmKinematics& arm,
                                                  const JointAngles& arm_start,
                                                  const AllocationTimes& times = {});

// The structure a plan builds (every action's block in its cell). INVALID_ARGUMENT when the plan
// is not a valid complete build order of that structure, naming the step.
[[nodiscard]] StatusOr<Structure> PlanTarget(const WorkspaceSpec& spec,
                                             const std::vector<Action>& plan);

}  // namespace robotteam::robots
