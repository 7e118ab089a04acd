// The material area's places and supply, restocking, and what a run leaves behind when it ends.
#include <random>
#include <regex>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "tests/core/robots/event_recorder.h"
#include "core/robots/team.h"

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

using testing::Recorder;

std::unique_ptr<TeamExecutor> MakeTeam(TeamConfig cfg) {
  StatusOr<std::unique_ptr<TeamExecutor>> t = TeamExecutor::Create(std::move(cfg));
  EXPECT_TRUE(t.ok()) << t.status().ToString();
  return std::move(*t);
}

std::vector<Action> Plan(const std::string& grid, uint64_t seed, Structure* out) {
  StatusOr<Structure> s = Structure::ParseValid(WorkspaceSpec::Default(), grid);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  *out = *s;
  std::mt19937_64 rng(seed);
  return RandomValidOrder(*s, rng);
}

int InArea(const TeamStatus& st, BlockArea area) {
  return static_cast<int>(std::count_if(st.blocks.begin(), st.blocks.end(),
                                        [&](const BlockState& b) { return b.area == area; }));
}

constexpr int kCube = 0, kCylinder = 1;

// The structure of issue-sized demand: 28 cylinders (the default area holds 12, beside 12 cubes
// it does not need). The automatic supply takes cubes away to make room and refills with
// cylinders; the build ends with the construction equal to the structure, no operator involved.
TEST(RobotsMaterialTest, TwentyEightCylindersBuildWithTheAutomaticSupply) {
  Structure target;
  const std::vector<Action> plan =
      Plan("ooooo/ooooo/ooooo|ooooo/ooooo/ooo..", 3, &target);
  ASSERT_EQ(CountByType(target)[kCylinder], 28);
  auto team = MakeTeam(TeamConfig{.seed = 2});
  Recorder rec;
  rec.Attach(*team);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  EXPECT_EQ(team->Snapshot().material_shortfall[kCylinder], 16);
  const Status s = team->RunToEnd(4 * 3600);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(team->construction(), target);
  EXPECT_EQ(rec.Count(EventKind::kBlockPlaced), 28);
  // 16 cylinders came from the supply, which only acts while the run lacks them.
  EXPECT_EQ(rec.Restocked(kCylinder, true), 16);
  EXPECT_EQ(rec.Restocked(kCube, true), 0);
  EXPECT_GE(rec.Restocked(kCube, false), 1);  // cubes made room
  EXPECT_EQ(rec.Restocked(kCylinder, false), 0);
  const TeamStatus st = team->Snapshot();
  EXPECT_EQ(st.material_wait, "");
  EXPECT_EQ(st.material_shortfall, (std::vector<int>{0, 0}));
  EXPECT_EQ(InArea(st, BlockArea::kConstruction), 28);
  EXPECT_EQ(team->report().placed, 28);
  EXPECT_EQ(team->report().total, 28);
}

// A full workspace: 45 blocks of a random valid structure in a random order, on the default
// world (24 blocks in the area).
TEST(RobotsMaterialTest, FullFortyFiveBlockStructureBuilds) {
  std::mt19937_64 rng(4);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 1.0);
  ASSERT_EQ(target.block_count(), 45);
  const std::vector<Action> plan = RandomValidOrder(target, rng);
  auto team = MakeTeam(TeamConfig{.seed = 4});
  Recorder rec;
  rec.Attach(*team);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  const Status s = team->RunToEnd(4 * 3600);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(team->construction(), target);
  EXPECT_EQ(rec.Count(EventKind::kBlockPlaced), 45);
  const std::vector<int> need = CountByType(target);
  EXPECT_EQ(rec.Restocked(kCube, true), std::max(need[kCube] - 12, 0));
  EXPECT_EQ(rec.Restocked(kCylinder, true), std::max(need[kCylinder] - 12, 0));
}

// A real cell: nobody refills the area but an operator. The build waits, visibly, and goes on
// when the operator restocks; bad restocks change nothing.
TEST(RobotsMaterialTest, OperatorSupplyWaitsVisiblyUntilRestocked) {
  Structure target;
  const std::vector<Action> plan = Plan("xxxxx/xxxxx/xxxxx", 5, &target);
  TeamConfig cfg{.seed = 5};
  cfg.supply.mode = SupplyMode::kOperator;
  auto team = MakeTeam(cfg);
  Recorder rec;
  rec.Attach(*team);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  for (int i = 0; i < 200000 && rec.Count(EventKind::kMaterialWait) == 0; ++i) team->Step(0.05);
  ASSERT_EQ(rec.Count(EventKind::kMaterialWait), 1);
  const TeamEvent wait = *std::find_if(rec.events.begin(), rec.events.end(), [](const TeamEvent& e) {
    return e.kind == EventKind::kMaterialWait;
  });
  // 15 cubes, 12 in the area: whatever was gripped so far, 3 are missing.
  EXPECT_EQ(wait.message, "waiting for 3 CUBE");
  EXPECT_EQ(wait.counts, (std::vector<int>{3, 0}));
  team->Step(30.0);  // it keeps waiting: nobody else refills
  TeamStatus st = team->Snapshot();
  EXPECT_EQ(st.run, RunState::kRunning);
  EXPECT_EQ(st.material_wait, "waiting for 3 CUBE");
  EXPECT_EQ(st.material_shortfall, (std::vector<int>{3, 0}));
  EXPECT_EQ(st.supply, SupplyMode::kOperator);
  EXPECT_EQ(rec.Restocked(kCube, true), 0);
  const int blocks = static_cast<int>(st.blocks.size());
  ASSERT_GE(st.material_free_places, 3);

  Status bad = team->Restock({-1, 0});
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "CUBE: count -1 is negative");
  bad = team->Restock({1});
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "counts: 1 entries for 2 block types");
  bad = team->Restock({0, 0});
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "counts: no blocks to restock");
  bad = team->Restock({st.material_free_places, 1});
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), HasSubstr("blocks are more than the material area holds: " +
                                       std::to_string(st.material_free_places) + " free places"));
  EXPECT_EQ(static_cast<int>(team->Snapshot().blocks.size()), blocks);  // nothing changed

  ASSERT_TRUE(team->Restock({3, 0}).ok());
  EXPECT_EQ(rec.Restocked(kCube, true), 3);
  EXPECT_EQ(static_cast<int>(team->Snapshot().blocks.size()), blocks + 3);
  const Status s = team->RunToEnd(3600);
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(team->construction(), target);
  EXPECT_EQ(rec.Count(EventKind::kMaterialWaitOver), rec.Count(EventKind::kMaterialWait));
  EXPECT_GT(team->report().material_wait, 30.0);
  EXPECT_EQ(team->Snapshot().material_wait, "");
}

// Operator supply and an area of cylinders only: a cube structure could never be restocked (no
// free place, and taking no block frees one), so it is refused before anything moves.
TEST(RobotsMaterialTest, OperatorSupplyWithoutRoomRefusesBeforeAnythingMoves) {
  TeamConfig cfg{.seed = 4};
  cfg.block_counts = {0, 24};
  cfg.supply.mode = SupplyMode::kOperator;
  auto team = MakeTeam(cfg);
  Recorder rec;
  rec.Attach(*team);
  Structure target;
  const TeamStatus before = team->Snapshot();
  const Status st = team->StartPlan(Plan("xxxxx/xxxxx/xxxxx", 1, &target));
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(st.message(),
            "material area lacks blocks: CUBE needed 15, available 0 (short by 15); the material "
            "area has no free place to restock and no block the plan uses");
  team->Step(5.0);
  const TeamStatus after = team->Snapshot();
  for (int r = 0; r < kRobotCount; ++r) EXPECT_EQ(after.robots[r].pose, before.robots[r].pose);
  EXPECT_EQ(rec.Count(EventKind::kTaskStarted), 0);
  EXPECT_EQ(team->run_state(), RunState::kIdle);
}

// Fewer blocks than the area's capacity leave free places an operator can fill.
TEST(RobotsMaterialTest, ASmallLayoutLeavesFreePlacesToRestock) {
  TeamConfig cfg{.seed = 6};
  cfg.block_counts = {2, 1};
  auto team = MakeTeam(cfg);
  TeamStatus st = team->Snapshot();
  EXPECT_EQ(st.material_available, (std::vector<int>{2, 1}));
  EXPECT_EQ(st.material_free_places, kMaterialCapacity - 3);
  ASSERT_TRUE(team->Restock({10, 11}).ok());
  st = team->Snapshot();
  EXPECT_EQ(st.material_available, (std::vector<int>{12, 12}));
  EXPECT_EQ(st.material_free_places, 0);
  // Marker ids stay unique.
  std::vector<int> ids;
  for (const BlockState& b : st.blocks) ids.push_back(b.id);
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end());
  const Status full = team->Restock({1, 0});
  EXPECT_EQ(full.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(full.message(),
            "counts: 1 blocks are more than the material area holds: 0 free places (24 places, "
            "24 hold blocks)");
  // The default layout is untouched by the places: 24 blocks, ids 10..33.
  auto standard = MakeTeam(TeamConfig{.seed = 6});
  EXPECT_EQ(standard->Snapshot().material_free_places, 0);
  EXPECT_EQ(standard->Snapshot().blocks.back().id, kFirstBlockMarkerId + 23);
}

// Restock and Reset with the stop latched: FAILED_PRECONDITION saying to clear it first, and
// nothing changes (the partial construction stays, no block is added).
TEST(RobotsMaterialTest, RestockAndResetRefuseWhileTheStopIsLatched) {
  Structure target;
  const std::vector<Action> plan = Plan("xxoxx/...../.....|x..../...../.....", 7, &target);
  auto team = MakeTeam(TeamConfig{.seed = 7});
  Recorder rec;
  rec.Attach(*team);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  for (int i = 0; i < 200000 && rec.Count(EventKind::kBlockPlaced) < 1; ++i) team->Step(0.05);
  team->EmergencyStop();
  const TeamStatus before = team->Snapshot();
  ASSERT_EQ(before.placed, 1);

  const Status reset = team->Reset(8);
  EXPECT_EQ(reset.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(reset.message(), "the emergency stop is latched; clear it first (nothing was reset)");
  const Status restock = team->Restock({1, 0});
  EXPECT_EQ(restock.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(restock.message(),
            "the emergency stop is latched; clear it first (nothing was restocked)");
  const TeamStatus after = team->Snapshot();
  EXPECT_EQ(after.construction, before.construction);
  EXPECT_EQ(after.blocks.size(), before.blocks.size());
  EXPECT_EQ(after.time, before.time);
  for (int r = 0; r < kRobotCount; ++r) {
    EXPECT_EQ(after.robots[r].state, RobotState::kStopped);
    EXPECT_EQ(after.robots[r].pose, before.robots[r].pose);
  }
  EXPECT_TRUE(after.estop_latched);

  // The aborted run reports what it placed, of how many.
  const RunReport& r = team->report();
  EXPECT_EQ(r.state, RunState::kAborted);
  EXPECT_EQ(r.placed, 1);
  EXPECT_EQ(r.total, static_cast<int>(plan.size()));
  EXPECT_EQ(r.message, "emergency stop: 1 of " + std::to_string(plan.size()) + " blocks placed");

  team->ClearEmergencyStop();
  ASSERT_TRUE(team->Reset(8).ok());
  EXPECT_TRUE(team->construction().empty());
}

// After a build succeeds both mobile robots drive home and are idle there (they used to stay
// busy away from home with no task).
TEST(RobotsMaterialTest, RobotsGoHomeAndIdleAfterABuildSucceeds) {
  for (uint64_t seed : {3u, 9u}) {
    SCOPED_TRACE(seed);
    std::mt19937_64 rng(seed);
    Structure target;
    do {
      target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3);
    } while (!CheckInventory(target, DefaultBlockCounts()).ok());
    auto team = MakeTeam(TeamConfig{.seed = seed});
    ASSERT_TRUE(team->StartPlan(RandomValidOrder(target, rng)).ok());
    ASSERT_TRUE(team->RunToEnd(3600).ok()) << team->report().message;
    team->RunUntil(team->time() + 300);
    const TeamStatus st = team->Snapshot();
    for (int r = 0; r < kRobotCount; ++r) {
      SCOPED_TRACE(r);
      EXPECT_EQ(st.robots[r].state, RobotState::kIdle);
      EXPECT_EQ(st.robots[r].task, -1);
      // Home, or the pose at most 20 cm short of it where home is unreachable.
      EXPECT_LE(Distance(st.robots[r].pose.position(), RobotHome(r).position()), 0.201);
    }
  }
}

}  // namespace
}  // namespace robotteam::robots
