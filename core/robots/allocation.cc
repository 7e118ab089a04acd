#include "core/robots/allocation.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/state.h"
#include "core/structure.h"

namespace robotteam::robots {

const char* TaskKindName(TaskKind k) { return k == TaskKind::kFetch ? "FETCH" : "PLACE"; }

namespace {

// Travel from pose a to pose b: turn to face b, drive straight, turn to b's heading.
double TravelTime(const Pose2& a, const Pose2& b, const RobotLimits& l) {
  const double d = Distance(a.position(), b.position());
  const double dir = d > 1e-9 ? std::atan2(b.y - a.y, b.x - a.x) : a.theta;
  const double turns = std::abs(WrapAngle(dir - a.theta)) + std::abs(WrapAngle(b.theta - dir));
  return d / l.max_linear + turns / l.max_angular;
}

Pose2 PreDropPose(const DropSlot& s) { return PreGripPose(s.position, s.approach_heading); }

}  // namespace

double EstimateFetchTime(const Pose2& from, Vec2 block, double heading, const DropSlot& slot,
                         const AllocationTimes& times) {
  const RobotLimits& l = times.limits;
  const Pose2 pre = PreGripPose(block, heading);
  const Pose2 drop = PreDropPose(slot);
  const double dock = 2 * kDockDistance / l.max_linear;  // in and back out
  return TravelTime(from, pre, l) + dock + times.grip_time + TravelTime(pre, drop, l) + dock +
         times.release_time;
}

StatusOr<Structure> PlanTarget(const WorkspaceSpec& spec, const std::vector<Action>& plan) {
  if (plan.empty()) return Status::InvalidArgument("the plan has no steps");
  Structure target(spec);
  for (size_t i = 0; i < plan.size(); ++i) {
    const Action& a = plan[i];
    if (!spec.Contains(a.cell) || !spec.IsValidBlock(a.block)) {
      return Status::InvalidArgument("step " + std::to_string(i) + ": " + spec.Describe(a) +
                                     ": outside the workspace or unknown block type");
    }
    if (target.BlockAt(a.cell).has_value()) {
      return Status::InvalidArgument("step " + std::to_string(i) + ": " + spec.Describe(a) +
                                     ": the cell is already filled by an earlier step");
    }
    target.Set(a.cell, a.block);
  }
  State state(target);
  for (size_t i = 0; i < plan.size(); ++i) {
    Status s = state.Apply(plan[i]);
    if (!s.ok()) return s.WithContext("step " + std::to_string(i));
  }
  return target;
}

StatusOr<TaskPlan> AllocateTasks(const WorkspaceSpec& spec, const std::vector<Action>& plan,
                                 std::span<const BlockInfo> material,
                                 const std::array<Pose2, kRobotCount>& robots,
                                 const ArmKinematics& arm, const AllocationTimes& times) {
  StatusOr<Structure> target = PlanTarget(spec, plan);
  if (!target.ok()) return target.status();
  RT_RETURN_IF_ERROR(CheckInventory(*target, CountAvailable(material, spec.type_count())));

  const std::span<const DropSlot> slots = UnloadingSlots();
  std::vector<bool> used(material.size(), false);
  std::array<Pose2, kRobotCount> at = robots;
  std::array<double, kRobotCount> free_at{};
  double fetch_work = 0.0;
  TaskPlan out;
  ScheduleEstimate& est = out.estimate;
  est.first_delivery = std::numeric_limits<double>::infinity();
  JointAngles arm_at = arm.Ready();
  double arm_free = 0.0;
  double last_place = 0.0;
  std::vector<double> slot_free(slots.size(), 0.0);  // when the arm has taken the slot's block

  for (size_t i = 0; i < plan.size(); ++i) {
    const Action& a = plan[i];
    const size_t slot = i % slots.size();
    int best_robot = -1;
    size_t best_block = 0;
    double best_done = std::numeric_limits<double>::infinity(), best_fetch = 0.0, best_h = 0.0;
    for (int r = 0; r < kRobotCount; ++r) {
      // The robot's nearest free block of the type.
      size_t pick = material.size();
      double pick_d = std::numeric_limits<double>::infinity();
      for (size_t b = 0; b < material.size(); ++b) {
        if (used[b] || material[b].type != a.block) continue;
        const double d = Distance(material[b].pose.position(), at[static_cast<size_t>(r)].position());
        if (d < pick_d) pick_d = d, pick = b;
      }
      if (pick == material.size()) continue;  // cannot happen after CheckInventory
      const Vec2 p = material[pick].pose.position();
      const double h = GripHeadingFor(p, at[static_cast<size_t>(r)].position());
      const double fetch = EstimateFetchTime(at[static_cast<size_t>(r)], p, h, slots[slot], times);
      // The drop waits for the slot to be emptied by the arm.
      const double done = std::max(free_at[static_cast<size_t>(r)] + fetch, slot_free[slot]);
      if (done < best_done) {
        best_done = done, best_robot = r, best_block = pick, best_fetch = fetch, best_h = h;
      }
    }
    if (best_robot < 0) return Status::Internal("no robot could fetch step " + std::to_string(i));
    used[best_block] = true;
    fetch_work += best_fetch;
    free_at[static_cast<size_t>(best_robot)] = best_done;
    at[static_cast<size_t>(best_robot)] = PreGripPose(slots[slot].position, slots[slot].approach_heading);
    (void)best_h;
    est.first_delivery = std::min(est.first_delivery, best_done);

    StatusOr<std::vector<ArmWaypoint>> motion =
        PlanPlacement(arm, arm_at, slots[slot], material[best_block].pose.theta,
                      spec.BlockName(a.block) == "CUBE", a.cell);
    if (!motion.ok()) return motion.status().WithContext("step " + std::to_string(i));
    const double place = MotionTime(arm, *motion);
    const double start = std::max(arm_free, best_done);
    // The block leaves the slot at the end of the "grip" and "lift" legs.
    slot_free[slot] = start + (*motion)[0].duration + (*motion)[1].duration + (*motion)[2].duration;
    arm_free = start + place;
    arm_at = motion->back().target;
    est.arm_busy += place;
    last_place = place;

    Task fetch;
    fetch.index = static_cast<int>(out.tasks.size());
    fetch.kind = TaskKind::kFetch;
    fetch.step = static_cast<int>(i);
    fetch.action = a;
    fetch.robot = best_robot;
    fetch.block_id = material[best_block].id;
    fetch.slot = static_cast<int>(slot);
    out.tasks.push_back(fetch);
    Task place_task = fetch;
    place_task.index = fetch.index + 1;
    place_task.kind = TaskKind::kPlace;
    place_task.robot = kArmRobot;
    out.tasks.push_back(place_task);
  }
  est.makespan = arm_free;
  est.arm_idle = est.makespan - est.arm_busy;
  est.lower_bound = std::max(est.first_delivery + est.arm_busy, fetch_work / kRobotCount + last_place);
  return out;
}

}  // namespace robotteam::robots
