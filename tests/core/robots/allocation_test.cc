#include "core/robots/allocation.h"

#include <algorithm>
#include <functional>
#include <limits>
#include <random>
#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

TEST(RobotsAllocationTest, EveryStepGetsAFetchAndAPlaceInPlanOrder) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const ArmKinematics arm;
  for (uint64_t seed = 0; seed < 50; ++seed) {
    std::mt19937_64 rng(seed);
    const Structure s = RandomValidStructure(spec, rng, 0.45);
    const std::vector<Action> plan = RandomValidOrder(s, rng);
    const std::vector<BlockInfo> blocks = *GenerateMaterialLayout({12, 12}, seed);
    if (!CheckInventory(s, {12, 12}).ok()) continue;
    StatusOr<TaskPlan> tp = AllocateTasks(spec, plan, blocks, {RobotHome(0), RobotHome(1)}, arm);
    ASSERT_TRUE(tp.ok()) << tp.status().ToString();
    ASSERT_EQ(tp->tasks.size(), 2 * plan.size());
    std::set<int> used;
    for (size_t i = 0; i < plan.size(); ++i) {
      const Task& f = tp->tasks[2 * i];
      const Task& p = tp->tasks[2 * i + 1];
      EXPECT_EQ(f.kind, TaskKind::kFetch);
      EXPECT_EQ(p.kind, TaskKind::kPlace);
      EXPECT_EQ(f.step, static_cast<int>(i));
      EXPECT_EQ(p.action, plan[i]);
      EXPECT_EQ(p.robot, kArmRobot);
      EXPECT_TRUE(used.insert(f.block_id).second);  // each block once
      const auto it = std::find_if(blocks.begin(), blocks.end(), [&](const BlockInfo& b) { return b.id == f.block_id; });
      ASSERT_NE(it, blocks.end());
      EXPECT_EQ(it->type, plan[i].block);
    }
    const ScheduleEstimate& e = tp->estimate;
    // The estimate is one schedule; the bound holds for every one. The bound's arm part leaves
    // out the wrist roll (the block's yaw in the slot is not known before the run).
    EXPECT_GE(e.makespan + 1e-9, e.lower_bound);
    EXPECT_GE(e.lower_bound, 0.8 * e.arm_busy);
    EXPECT_NEAR(e.arm_idle, e.makespan - e.arm_busy, 1e-9);
    // Both robots work when there is more than one step.
    if (plan.size() >= 4) {
      std::set<int> robots;
      for (const Task& t : tp->tasks) {
        if (t.kind == TaskKind::kFetch) robots.insert(t.robot);
      }
      EXPECT_EQ(robots.size(), 2u);
    }
  }
}

TEST(RobotsAllocationTest, MissingBlockTypeIsFailedPrecondition) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const Structure s = *Structure::ParseValid(spec, "xxxxx/xxxxx/xxxxx");
  std::mt19937_64 rng(1);
  const std::vector<BlockInfo> blocks = *GenerateMaterialLayout({12, 12}, 1);
  StatusOr<TaskPlan> tp = AllocateTasks(spec, RandomValidOrder(s, rng), blocks,
                                        {RobotHome(0), RobotHome(1)}, ArmKinematics());
  ASSERT_FALSE(tp.ok());
  EXPECT_EQ(tp.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(tp.status().message(), HasSubstr("CUBE needed 15, available 12 (short by 3)"));
}

TEST(RobotsAllocationTest, InvalidPlansNameTheStep) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const std::vector<BlockInfo> blocks = *GenerateMaterialLayout({12, 12}, 1);
  const std::vector<Action> floating = {Action{Cell{1, 0, 0}, 0}};
  EXPECT_THAT(PlanTarget(spec, floating).status().message(), HasSubstr("step 0"));
  const std::vector<Action> twice = {Action{Cell{0, 0, 0}, 0}, Action{Cell{0, 0, 0}, 1}};
  EXPECT_THAT(PlanTarget(spec, twice).status().message(), HasSubstr("step 1"));
  EXPECT_EQ(AllocateTasks(spec, {}, blocks, {RobotHome(0), RobotHome(1)}, ArmKinematics()).status().code(),
            StatusCode::kInvalidArgument);
}

// The cell the bound reasons about, concretely: robots drive straight between the actual poses
// (home, pre-grip poses at either grip heading, pre-drop poses) at full speed and turn in place
// no more than the headings require; the arm places in plan order, each placement's approach
// after the previous one's retreat, the rest after its block's delivery. Its best schedule over
// every robot, block, grip heading and slot choice and every order of each robot's fetches, by
// brute force; any real run is at least this long.
double BestRelaxedSchedule(const std::vector<Action>& plan,
                           const std::vector<std::vector<Vec2>>& sources,
                           const std::array<Pose2, kRobotCount>& robots, const ArmKinematics& arm,
                           const AllocationTimes& times) {
  const std::span<const DropSlot> slots = UnloadingSlots();
  const size_t n = plan.size(), ns = slots.size();
  std::vector<std::vector<PlacementBound>> place(n);
  JointAngles prev = arm.Ready();
  for (size_t i = 0; i < n; ++i) {
    for (size_t s = 0; s < ns; ++s) place[i].push_back(*PlacementLowerBound(arm, prev, slots[s], plan[i].cell));
    prev = place[i][0].retreat_pose;
  }
  auto turn = [](double a, double b) { return std::abs(WrapAngle(a - b)); };
  // One trip: from pose `from` (or docked in at slot from_slot) to the release of block `b`,
  // gripped facing `h`, in slot `s`.
  auto trip = [&](const Pose2& from, int from_slot, Vec2 b, double h, size_t s) {
    Pose2 start = from;
    double length = 0.0;
    if (from_slot >= 0) {
      const DropSlot& at = slots[static_cast<size_t>(from_slot)];
      start = PreGripPose(at.position, at.approach_heading);
      length += kDockDistance;
    }
    const Pose2 pre = PreGripPose(b, h);
    const Pose2 drop = PreGripPose(slots[s].position, slots[s].approach_heading);
    length += Distance(start.position(), pre.position()) + 2 * kDockDistance +
              Distance(pre.position(), drop.position()) + kDockDistance;
    return length / times.limits.max_linear +
           (turn(start.theta, h) + turn(h, drop.theta)) / times.limits.max_angular +
           times.grip_time + times.release_time;
  };
  double best = std::numeric_limits<double>::infinity();
  std::vector<int> robot(n), slot(n), block(n), heading(n);
  std::vector<double> delivered(n);
  // Robot r's best order of its steps is searched by permutation (n is at most 3).
  auto robots_done = [&]() {
    std::array<std::vector<size_t>, kRobotCount> mine;
    for (size_t i = 0; i < n; ++i) mine[static_cast<size_t>(robot[i])].push_back(i);
    std::array<std::vector<std::vector<double>>, kRobotCount> options;  // delivery times per order
    for (int r = 0; r < kRobotCount; ++r) {
      std::vector<size_t>& steps = mine[static_cast<size_t>(r)];
      std::sort(steps.begin(), steps.end());
      do {
        std::vector<double> d(n, -1.0);
        double t = 0.0;
        int from_slot = -1;
        for (size_t i : steps) {
          const Vec2 b = sources[static_cast<size_t>(plan[i].block)][static_cast<size_t>(block[i])];
          t += trip(robots[static_cast<size_t>(r)], from_slot, b, heading[i] ? kPi / 2 : -kPi / 2,
                    static_cast<size_t>(slot[i]));
          d[i] = t;
          from_slot = slot[i];
        }
        options[static_cast<size_t>(r)].push_back(d);
      } while (std::next_permutation(steps.begin(), steps.end()));
    }
    for (const auto& d0 : options[0]) {
      for (const auto& d1 : options[1]) {
        double free = 0.0, end = 0.0;
        for (size_t i = 0; i < n; ++i) {
          const PlacementBound& p = place[i][static_cast<size_t>(slot[i])];
          end = std::max(free + p.approach, std::max(d0[i], d1[i])) + p.after_delivery;
          free = end + p.retreat;
        }
        best = std::min(best, end);
      }
    }
  };
  // Every choice per step: robot, slot, block (distinct within a type), grip heading.
  std::function<void(size_t)> choose = [&](size_t i) {
    if (i == n) return robots_done();
    const size_t type = static_cast<size_t>(plan[i].block);
    for (robot[i] = 0; robot[i] < kRobotCount; ++robot[i]) {
      for (slot[i] = 0; slot[i] < static_cast<int>(ns); ++slot[i]) {
        for (block[i] = 0; block[i] < static_cast<int>(sources[type].size()); ++block[i]) {
          bool taken = false;
          for (size_t j = 0; j < i; ++j) taken = taken || (plan[j].block == plan[i].block && block[j] == block[i]);
          if (taken) continue;
          for (heading[i] = 0; heading[i] < 2; ++heading[i]) choose(i + 1);
        }
      }
    }
  };
  choose(0);
  return best;
}

// The makespan bound against the brute-force optimum of the cell it reasons about, on small
// random cases: never above it, and not trivially small. (tests/core/robots/team_test.cc checks
// it against simulated runs.)
TEST(RobotsAllocationTest, TheMakespanBoundIsAtMostTheBruteForceOptimum) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const ArmKinematics arm;
  const AllocationTimes times;
  const std::array<Pose2, kRobotCount> homes{RobotHome(0), RobotHome(1)};
  int cases = 0;
  for (uint64_t seed = 1; cases < 12; ++seed) {
    std::mt19937_64 rng(seed);
    const Structure target = RandomValidStructure(spec, rng, 0.1);
    // Four cases of one step, eight of two or three.
    if (target.block_count() != 1 && cases < 4) continue;
    if ((target.block_count() < 2 || target.block_count() > 3) && cases >= 4) continue;
    ++cases;
    SCOPED_TRACE(target.ToText());
    const std::vector<Action> plan = RandomValidOrder(target, rng);
    // Three blocks of each type from a random layout (a short list keeps the search small).
    const std::vector<BlockInfo> layout = *GenerateMaterialLayout(DefaultBlockCounts(), seed);
    std::vector<std::vector<Vec2>> sources(2);
    for (const BlockInfo& b : layout) {
      if (sources[static_cast<size_t>(b.type)].size() < 3) sources[static_cast<size_t>(b.type)].push_back(b.pose.position());
    }
    StatusOr<double> bound = MakespanLowerBound(plan, sources, homes, arm, arm.Ready(), times);
    ASSERT_TRUE(bound.ok()) << bound.status().ToString();
    const double best = BestRelaxedSchedule(plan, sources, homes, arm, times);
    EXPECT_LE(*bound, best + 1e-9) << plan.size() << " steps";
    EXPECT_GE(*bound, (plan.size() == 1 ? 0.98 : 0.7) * best) << plan.size() << " steps";
  }
}

TEST(RobotsAllocationTest, TheMakespanBoundNamesAStepWithoutSource) {
  const ArmKinematics arm;
  const std::vector<Action> plan{{Cell{0, 0, 0}, 1}};
  StatusOr<double> bound = MakespanLowerBound(plan, {{Vec2{0.5, 0.6}}, {}},
                                              {RobotHome(0), RobotHome(1)}, arm, arm.Ready());
  EXPECT_EQ(bound.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(bound.status().message(), HasSubstr("step 0: no block of its type"));
}

}  // namespace
}  // namespace robotteam::robots
