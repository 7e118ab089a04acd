#include "core/robots/allocation.h"

#include <algorithm>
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
    EXPECT_GE(e.makespan + 1e-9, e.lower_bound);
    EXPECT_GE(e.lower_bound, e.arm_busy);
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

}  // namespace
}  // namespace robotteam::robots
