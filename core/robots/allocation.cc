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

double FetchLowerBound(const Pose2& from, int from_slot, Vec2 block, int slot,
                       const AllocationTimes& times, const NavParams& nav) {
  const std::span<const DropSlot> slots = UnloadingSlots();
  const DropSlot& to = slots[static_cast<size_t>(slot)];
  Pose2 start = from;
  double back = 0.0;  // backing out of the slot it released into
  double tol = nav.heading_tolerance;  // how far from its goal heading a drive may end
  if (from_slot >= 0) {
    const DropSlot& at = slots[static_cast<size_t>(from_slot)];
    start = PreDropPose(at);
    back = kDockDistance;
    tol = 2 * nav.heading_tolerance;  // it faced the slot within the tolerance
  }
  const Pose2 drop = PreDropPose(to);
  double best = std::numeric_limits<double>::infinity();
  // A block is gripped facing +y or -y (GripHeadingFor), from the pre-grip pose that heading
  // gives; a drive ends within goal_tolerance of its goal, so it may be that much shorter.
  for (double h : {kPi / 2, -kPi / 2}) {
    const Pose2 pre = PreGripPose(block, h);
    const double length =
        back + std::max(0.0, Distance(start.position(), pre.position()) - nav.goal_tolerance) +
        2 * kDockDistance +
        std::max(0.0, Distance(pre.position(), drop.position()) - nav.goal_tolerance) +
        kDockDistance;
    const double turn = std::max(0.0, std::abs(WrapAngle(h - start.theta)) - tol) +
                        std::max(0.0, std::abs(WrapAngle(drop.theta - h)) - 2 * nav.heading_tolerance);
    best = std::min(best, length / times.limits.max_linear + turn / times.limits.max_angular);
  }
  return best + times.grip_time + times.release_time;
}

namespace {

// A synchronised move's least time: the slowest joint but the wrist roll (the block's yaw, which
// the bound does not know), plus the settle time when anything moves.
double MoveLowerBound(const ArmKinematics& arm, const JointAngles& a, const JointAngles& b) {
  double t = 0.0;
  for (size_t j = 0; j < static_cast<size_t>(ArmJoint::kWristRoll); ++j) {
    t = std::max(t, std::abs(b.q[j] - a.q[j]) / arm.config().max_speed[j]);
  }
  return t > 0 ? t + arm.config().settle_time : 0.0;
}

}  // namespace

StatusOr<PlacementBound> PlacementLowerBound(const ArmKinematics& arm, const JointAngles& from,
                                             const DropSlot& slot, const Cell& cell) {
  // PlanPlacement's legs; the joints but the roll depend on the tip's position only.
  StatusOr<Vec3> top = CellTop(cell);
  if (!top.ok()) return top.status();
  const Vec3 s{slot.position.x, slot.position.y, kBlockSize};
  const Vec3 tips[] = {{s.x, s.y, s.z + kArmApproach}, s, {s.x, s.y, kArmTravelHeight},
                       {top->x, top->y, kArmTravelHeight}, *top,
                       {top->x, top->y, top->z + kArmApproach}};
  JointAngles q[6];
  for (int k = 0; k < 6; ++k) {
    StatusOr<JointAngles> ik = arm.Inverse(tips[k], 0.0, 0.0);
    if (!ik.ok()) return ik.status().WithContext("placement into " + DescribeCell(cell));
    q[k] = *ik;
  }
  const double magnet = arm.config().magnet_time;
  PlacementBound b;
  b.approach = MoveLowerBound(arm, from, q[0]) + MoveLowerBound(arm, q[0], q[1]);
  b.after_delivery = magnet + MoveLowerBound(arm, q[1], q[2]) + MoveLowerBound(arm, q[2], q[3]) +
                     MoveLowerBound(arm, q[3], q[4]) + magnet;
  b.retreat = MoveLowerBound(arm, q[4], q[5]);
  b.retreat_pose = q[5];
  return b;
}

StatusOr<double> MakespanLowerBound(const std::vector<Action>& plan,
                                    const std::vector<std::vector<Vec2>>& sources,
                                    const std::array<Pose2, kRobotCount>& robots,
                                    const ArmKinematics& arm, const JointAngles& arm_start,
                                    const AllocationTimes& times) {
  const std::span<const DropSlot> slots = UnloadingSlots();
  const size_t n = plan.size(), ns = slots.size();
  if (n == 0) return 0.0;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  // Per step and slot: the robots' least time from the start to the delivery (h), the least
  // time a robot spends on the step from its previous release or the start (c, over all slots),
  // and the arm's parts (the approach depends on the previous cell, the rest on this one).
  std::vector<std::vector<double>> h(n, std::vector<double>(ns, kInf));
  std::vector<std::vector<double>> approach(n, std::vector<double>(ns)), after(n, std::vector<double>(ns));
  std::vector<double> c(n, kInf), retreat(n, 0.0);
  JointAngles prev = arm_start;
  for (size_t i = 0; i < n; ++i) {
    const size_t type = static_cast<size_t>(plan[i].block);
    if (type >= sources.size() || sources[type].empty()) {
      return Status::FailedPrecondition("step " + std::to_string(i) +
                                        ": no block of its type can be gripped");
    }
    JointAngles next;
    for (size_t s = 0; s < ns; ++s) {
      StatusOr<PlacementBound> p = PlacementLowerBound(arm, prev, slots[s], plan[i].cell);
      if (!p.ok()) return p.status().WithContext("step " + std::to_string(i));
      approach[i][s] = p->approach;
      after[i][s] = p->after_delivery;
      retreat[i] = p->retreat;  // the same from every slot
      next = p->retreat_pose;
      for (const Vec2& b : sources[type]) {
        for (const Pose2& r : robots) {
          const double t = FetchLowerBound(r, -1, b, static_cast<int>(s), times);
          h[i][s] = std::min(h[i][s], t);
          c[i] = std::min(c[i], t);
        }
        for (size_t from = 0; from < ns; ++from) {
          c[i] = std::min(c[i], FetchLowerBound({}, static_cast<int>(from), b, static_cast<int>(s), times));
        }
      }
    }
    prev = next;
  }
  // 1. The arm's chain: placement i ends no earlier than max(the arm back from placement i - 1
  // and at the slot, the block delivered) plus what follows the delivery.
  double free = 0.0, chain = 0.0;
  for (size_t i = 0; i < n; ++i) {
    double end = kInf;
    for (size_t s = 0; s < ns; ++s) end = std::min(end, std::max(free + approach[i][s], h[i][s]) + after[i][s]);
    chain = end;
    free = end + retreat[i];
  }
  // 2. The robots' work: steps 0..k are all delivered no earlier than half their summed least
  // fetch times (two robots), nor than any one's least time from the start; then at least the
  // placements from k on remain.
  std::vector<double> min_after(n, kInf), min_step(n, kInf), rest(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    for (size_t s = 0; s < ns; ++s) {
      min_after[i] = std::min(min_after[i], after[i][s]);
      min_step[i] = std::min(min_step[i], approach[i][s] + after[i][s]);
    }
  }
  // rest[k]: the arm's least time for the steps after k, each after the previous one's retreat.
  for (size_t k = n - 1; k-- > 0;) rest[k] = rest[k + 1] + retreat[k] + min_step[k + 1];
  double bound = chain, work = 0.0, first = 0.0;
  for (size_t k = 0; k < n; ++k) {
    work += c[k];
    first = std::max(first, *std::min_element(h[k].begin(), h[k].end()));
    const double delivered = std::max(work / kRobotCount, first);
    bound = std::max(bound, delivered + min_after[k] + rest[k]);
  }
  return bound;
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
  TaskPlan out;
  ScheduleEstimate& est = out.estimate;
  est.first_delivery = std::numeric_limits<double>::infinity();
  JointAngles arm_at = arm.Ready();
  double arm_free = 0.0;
  std::vector<double> slot_free(slots.size(), 0.0);  // when the arm has taken the slot's block

  for (size_t i = 0; i < plan.size(); ++i) {
    const Action& a = plan[i];
    const size_t slot = i % slots.size();
    int best_robot = -1;
    size_t best_block = 0;
    double best_done = std::numeric_limits<double>::infinity(), best_h = 0.0;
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
        best_done = done, best_robot = r, best_block = pick, best_h = h;
      }
    }
    if (best_robot < 0) return Status::Internal("no robot could fetch step " + std::to_string(i));
    used[best_block] = true;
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
  std::vector<std::vector<Vec2>> sources(static_cast<size_t>(spec.type_count()));
  for (const BlockInfo& b : material) {
    if (b.type >= 0 && b.type < spec.type_count()) sources[static_cast<size_t>(b.type)].push_back(b.pose.position());
  }
  StatusOr<double> bound = MakespanLowerBound(plan, sources, robots, arm, arm.Ready(), times);
  if (!bound.ok()) return bound.status();
  est.lower_bound = *bound;
  return out;
}

}  // namespace robotteam::robots
