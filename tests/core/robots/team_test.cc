#include "core/robots/team.h"

#include <algorithm>
#include <map>
#include <random>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "tests/core/robots/event_recorder.h"

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

using testing::Recorder;

std::unique_ptr<TeamExecutor> MakeTeam(uint64_t seed) {
  StatusOr<std::unique_ptr<TeamExecutor>> t = TeamExecutor::Create(TeamConfig{.seed = seed});
  EXPECT_TRUE(t.ok()) << t.status().ToString();
  return std::move(*t);
}

// A random plan that the default inventory covers, of about `blocks` blocks.
std::vector<Action> RandomPlan(uint64_t seed, double fill, Structure* out = nullptr) {
  std::mt19937_64 rng(seed);
  for (;;) {
    Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, fill);
    if (!CheckInventory(s, DefaultBlockCounts()).ok()) continue;
    if (out) *out = s;
    return RandomValidOrder(s, rng);
  }
}

// Event-stream invariants shared by the tests.
void CheckEventOrder(const std::vector<TeamEvent>& ev, double pose_period) {
  std::map<int, int> started, ended;  // task -> event index
  int last_placed_step = -1;
  double last_pose_time = -1;
  double prev_time = 0;
  for (size_t i = 0; i < ev.size(); ++i) {
    const TeamEvent& e = ev[i];
    EXPECT_GE(e.time + 1e-9, prev_time);
    prev_time = e.time;
    switch (e.kind) {
      case EventKind::kTaskStarted: EXPECT_TRUE(started.emplace(e.task, static_cast<int>(i)).second); break;
      case EventKind::kTaskFinished:
      case EventKind::kTaskFailed:
        EXPECT_TRUE(started.count(e.task)) << Describe(e);
        EXPECT_TRUE(ended.emplace(e.task, static_cast<int>(i)).second) << Describe(e);
        break;
      case EventKind::kBlockPlaced:
        EXPECT_EQ(e.step, last_placed_step + 1) << "placements in plan order";
        last_placed_step = e.step;
        break;
      case EventKind::kRobotPose:
        if (e.robot == 0) {
          if (last_pose_time >= 0) {
            EXPECT_NEAR(e.time - last_pose_time, pose_period, 1e-6);
          }
          last_pose_time = e.time;
        }
        break;
      default: break;
    }
  }
}

TEST(RobotsTeamTest, RandomPlansBuildTheirStructure) {
  for (uint64_t seed : {2u, 3u, 5u}) {
    auto team = MakeTeam(seed);
    Recorder rec;
    rec.Attach(*team);
    Structure target;
    const std::vector<Action> plan = RandomPlan(seed, 0.4, &target);
    ASSERT_TRUE(team->StartPlan(plan).ok());
    const Status s = team->RunToEnd(3600);
    ASSERT_TRUE(s.ok()) << s.ToString();
    EXPECT_EQ(team->construction(), target);
    EXPECT_EQ(rec.Count(EventKind::kBlockPlaced), static_cast<int>(plan.size()));
    EXPECT_EQ(rec.Count(EventKind::kBlockDelivered), static_cast<int>(plan.size()));
    EXPECT_EQ(rec.Count(EventKind::kTaskFinished), static_cast<int>(2 * plan.size()));
    EXPECT_EQ(rec.Count(EventKind::kRunFinished), 1);
    CheckEventOrder(rec.events, 0.2);
    const RunReport& r = team->report();
    EXPECT_EQ(r.state, RunState::kSucceeded);
    EXPECT_GT(r.makespan, 0);
    EXPECT_GE(r.makespan + 1e-6, r.arm_busy);
    EXPECT_NEAR(r.arm_idle, r.makespan - r.arm_busy, 1e-6);
    // The proven bound (allocation.h) holds for the real run.
    EXPECT_GT(r.estimate.lower_bound, 0.4 * r.makespan);
    EXPECT_LE(r.estimate.lower_bound, r.makespan);
    const TeamStatus st = team->Snapshot();
    EXPECT_EQ(st.placed, static_cast<int>(plan.size()));
    for (const RobotStatus& rs : st.robots) EXPECT_LT(rs.battery, 1.0);
    int in_construction = 0;
    for (const BlockState& b : st.blocks) {
      if (b.area == BlockArea::kConstruction) {
        ++in_construction;
        ASSERT_TRUE(b.cell.has_value());
        EXPECT_EQ(target.BlockAt(*b.cell), b.type);
      }
    }
    EXPECT_EQ(in_construction, static_cast<int>(plan.size()));
  }
}

TEST(RobotsTeamTest, SameSeedSameRun) {
  std::vector<std::string> runs[2];
  for (auto& out : runs) {
    auto team = MakeTeam(9);
    team->SetEventSink([&](const TeamEvent& e) {
      if (e.kind != EventKind::kRobotPose) out.push_back(Describe(e));
    });
    ASSERT_TRUE(team->StartPlan(RandomPlan(9, 0.3)).ok());
    // Paced in uneven wall-clock slices: the fixed step keeps it deterministic.
    for (int i = 0; team->run_state() == RunState::kRunning && i < 100000; ++i) team->Step(0.013 * (1 + i % 7));
  }
  EXPECT_EQ(runs[0], runs[1]);
}

// A block type the area lacks: material_test.cc (the supply, or a refusal without room).

TEST(RobotsTeamTest, FaultMidTaskIsReassignedAndTheBuildCompletes) {
  auto team = MakeTeam(5);
  Recorder rec;
  rec.Attach(*team);
  Structure target;
  const std::vector<Action> plan = RandomPlan(5, 0.4, &target);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  // Run until mobile-1 has picked a block, then fail it while it carries it.
  for (int i = 0; i < 100000 && rec.Count(EventKind::kBlockPicked) == 0; ++i) team->Step(0.05);
  const int held = team->Snapshot().robots[0].held_block >= 0 ? 0 : 1;
  ASSERT_TRUE(team->InjectFault(held, FaultTiming::kNow).ok());
  const int stuck = team->Snapshot().robots[static_cast<size_t>(held)].held_block;
  EXPECT_GE(stuck, 0);
  ASSERT_TRUE(team->RunToEnd(3600).ok()) << team->report().message;
  EXPECT_EQ(team->construction(), target);
  EXPECT_GE(team->report().reassigned_tasks, 1);
  EXPECT_GE(rec.Count(EventKind::kTaskReassigned), 1);
  EXPECT_EQ(rec.Count(EventKind::kRobotFault), 1);
  const TeamStatus st = team->Snapshot();
  EXPECT_EQ(st.robots[static_cast<size_t>(held)].state, RobotState::kFault);
  EXPECT_EQ(st.robots[static_cast<size_t>(held)].held_block, stuck);  // still on the robot
  CheckEventOrder(rec.events, 0.2);
}

TEST(RobotsTeamTest, FaultAtNextTaskIsReassigned) {
  auto team = MakeTeam(6);
  Structure target;
  const std::vector<Action> plan = RandomPlan(6, 0.35, &target);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  ASSERT_TRUE(team->InjectFault(1, FaultTiming::kAtNextTask).ok());
  ASSERT_TRUE(team->RunToEnd(3600).ok()) << team->report().message;
  EXPECT_EQ(team->construction(), target);
  EXPECT_EQ(team->Snapshot().robots[1].state, RobotState::kFault);
}

TEST(RobotsTeamTest, BothRobotsFailingFailsTheRunWithTheExactConstruction) {
  auto team = MakeTeam(7);
  Recorder rec;
  rec.Attach(*team);
  const std::vector<Action> plan = RandomPlan(7, 0.5);
  ASSERT_GE(plan.size(), 6u);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  for (int i = 0; i < 100000 && rec.Count(EventKind::kBlockPlaced) < 2; ++i) team->Step(0.05);
  ASSERT_TRUE(team->InjectFault(0, FaultTiming::kNow).ok());
  team->Step(3.0);
  ASSERT_TRUE(team->InjectFault(1, FaultTiming::kNow).ok());
  const Status s = team->RunToEnd(600);
  EXPECT_EQ(team->run_state(), RunState::kFailed);
  EXPECT_THAT(team->report().message, HasSubstr("both mobile robots failed"));
  EXPECT_THAT(team->report().message, HasSubstr("blocks placed"));
  EXPECT_FALSE(s.ok());
  // The construction is exactly the first placed steps of the plan.
  Structure expect(WorkspaceSpec::Default());
  const int placed = rec.Count(EventKind::kBlockPlaced);
  for (int i = 0; i < placed; ++i) expect.Set(plan[static_cast<size_t>(i)].cell, plan[static_cast<size_t>(i)].block);
  EXPECT_EQ(team->construction(), expect);
  EXPECT_LT(placed, static_cast<int>(plan.size()));
}

TEST(RobotsTeamTest, EmergencyStopStopsEverythingAndLatches) {
  auto team = MakeTeam(8);
  Recorder rec;
  rec.Attach(*team);
  ASSERT_TRUE(team->StartPlan(RandomPlan(8, 0.4)).ok());
  for (int i = 0; i < 100000 && rec.Count(EventKind::kBlockPicked) < 2; ++i) team->Step(0.05);
  team->EmergencyStop();
  EXPECT_EQ(team->run_state(), RunState::kAborted);
  const TeamStatus a = team->Snapshot();
  team->Step(10.0);
  const TeamStatus b = team->Snapshot();
  EXPECT_EQ(a.time, b.time);  // latched: nothing advances
  for (int r = 0; r < kRobotCount; ++r) {
    EXPECT_EQ(a.robots[r].pose, b.robots[r].pose);
    EXPECT_EQ(b.robots[r].state, RobotState::kStopped);
  }
  EXPECT_TRUE(b.estop_latched);
  EXPECT_EQ(rec.Count(EventKind::kEmergencyStop), 1);
  // Held blocks stay held; placed stay placed.
  for (const BlockState& blk : b.blocks) {
    if (blk.area == BlockArea::kCarried && blk.carrier < kRobotCount) {
      EXPECT_EQ(b.robots[static_cast<size_t>(blk.carrier)].held_block, blk.id);
    }
  }
  EXPECT_EQ(team->StartPlan(RandomPlan(8, 0.4)).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(team->ManualFetch(0, 0).status().code(), StatusCode::kFailedPrecondition);
  team->ClearEmergencyStop();
  team->Step(1.0);
  EXPECT_GT(team->Snapshot().time, b.time);
}

TEST(RobotsTeamTest, CancelEndsTheRunAndCancelsRemainingTasks) {
  auto team = MakeTeam(10);
  Recorder rec;
  rec.Attach(*team);
  const std::vector<Action> plan = RandomPlan(10, 0.4);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  team->RunUntil(20.0);
  team->Cancel();
  EXPECT_EQ(team->run_state(), RunState::kCancelled);
  EXPECT_GT(rec.Count(EventKind::kTaskCancelled), 0);
  const double t = team->time();
  team->Step(5.0);
  EXPECT_EQ(team->Snapshot().robots[0].pose, team->Snapshot().robots[0].pose);
  EXPECT_GT(team->time(), t);  // time still runs; nothing is scheduled
  EXPECT_EQ(team->StartPlan(plan).code(), team->construction().empty() ? StatusCode::kOk : StatusCode::kFailedPrecondition);
}

// The events that end task `task`: TASK_FINISHED, TASK_FAILED or TASK_CANCELLED.
int Endings(const Recorder& rec, int task) {
  return static_cast<int>(std::count_if(rec.events.begin(), rec.events.end(), [&](const TeamEvent& e) {
    return e.task == task && (e.kind == EventKind::kTaskFinished || e.kind == EventKind::kTaskFailed ||
                              e.kind == EventKind::kTaskCancelled);
  }));
}

// Each TASK_CANCELLED event ends its task (no other event ends it), names that task's kind, step,
// action and robot, and carries `message`. Returns how many there were.
int ExpectCancellations(const TeamExecutor& team, const Recorder& rec, const std::string& message) {
  int cancelled = 0;
  for (const TeamEvent& e : rec.events) {
    if (e.kind != EventKind::kTaskCancelled) continue;
    ++cancelled;
    const Task& t = team.tasks().at(static_cast<size_t>(e.task));
    EXPECT_EQ(Endings(rec, e.task), 1) << Describe(e);
    EXPECT_EQ(e.task_kind, t.kind);
    EXPECT_EQ(e.step, t.step);
    EXPECT_EQ(e.action, t.action);
    EXPECT_EQ(e.robot, t.robot);
    EXPECT_EQ(e.message, message);
  }
  return cancelled;
}

// A team that has started a random plan, its events recorded.
struct Running {
  std::unique_ptr<TeamExecutor> team;
  Recorder rec;  // attached: Running must stay where it is
  std::vector<Action> plan;
};
std::unique_ptr<Running> Started(uint64_t seed, double fill) {
  auto r = std::make_unique<Running>();
  r->team = MakeTeam(seed);
  r->rec.Attach(*r->team);
  r->plan = RandomPlan(seed, fill);
  EXPECT_TRUE(r->team->StartPlan(r->plan).ok());
  return r;
}
// The same, stepped until its first block is placed.
std::unique_ptr<Running> AfterFirstPlacement(uint64_t seed, double fill) {
  std::unique_ptr<Running> r = Started(seed, fill);
  for (int i = 0; i < 100000 && r->rec.Count(EventKind::kBlockPlaced) < 1; ++i) r->team->Step(0.05);
  return r;
}

std::string PlacedOf(const TeamExecutor& team, size_t steps) {
  return std::to_string(team.construction().block_count()) + " of " + std::to_string(steps) +
         " blocks placed";
}

// Cancel and EmergencyStop (no fault, so no task was moved): every task ends exactly once,
// finished or cancelled by the stop; no robot keeps a task and the arm no placement.
TEST(RobotsTeamTest, CancelAndEmergencyStopEndEveryOpenTaskOnceAndSayWhatWasPlaced) {
  for (bool estop : {false, true}) {
    SCOPED_TRACE(estop ? "emergency stop" : "cancel");
    std::unique_ptr<Running> run = AfterFirstPlacement(11, 0.4);
    TeamExecutor& team = *run->team;
    team.RunUntil(team.time() + 4.0);  // mid-way through more fetches and a placement
    if (estop) {
      team.EmergencyStop();
    } else {
      team.Cancel();
    }
    EXPECT_GE(team.construction().block_count(), 1);
    EXPECT_EQ(team.report().message,
              (estop ? "emergency stop: " : "cancelled: ") + PlacedOf(team, run->plan.size()));
    EXPECT_EQ(team.report().placed, team.construction().block_count());
    EXPECT_GT(ExpectCancellations(team, run->rec, estop ? "emergency stop" : ""), 0);
    for (const Task& t : team.tasks()) EXPECT_EQ(Endings(run->rec, t.index), 1) << "task " << t.index;
    const TeamStatus st = team.Snapshot();
    for (const RobotStatus& rs : st.robots) EXPECT_EQ(rs.task, -1);
    EXPECT_EQ(st.arm_task, -1);
    EXPECT_EQ(run->rec.Count(EventKind::kRunFinished), 1);
  }
}

TEST(RobotsTeamTest, BothRobotsFailedCancelsTheQueuedTasksAndNamesBothReasons) {
  std::unique_ptr<Running> run = AfterFirstPlacement(7, 0.5);
  TeamExecutor& team = *run->team;
  ASSERT_TRUE(team.InjectFault(0, FaultTiming::kNow).ok());
  const std::string first = "injected fault at t=" + Fixed(team.time(), 2);
  team.Step(2.0);
  ASSERT_TRUE(team.InjectFault(1, FaultTiming::kNow).ok());
  const std::string second = "injected fault at t=" + Fixed(team.time(), 2);
  EXPECT_EQ(team.run_state(), RunState::kFailed);
  EXPECT_EQ(team.report().message, "both mobile robots failed (mobile-1: " + first + "; mobile-2: " +
                                       second + "); " + PlacedOf(team, run->plan.size()));
  // Every task still queued when the second robot failed was cancelled, once, without a message.
  EXPECT_GT(ExpectCancellations(team, run->rec, ""), 0);
}

// The fetch and place sequences' contracts (fetch_sequence.h, place_sequence.h), from the events:
// each FETCH task started, picked, delivered and finished, in that order, by one robot with one
// block; each PLACE task started, the arm picked that block, placed it, finished.
TEST(RobotsTeamTest, FetchAndPlaceSequencesRunTheirPhasesInOrder) {
  std::unique_ptr<Running> run = Started(4, 0.35);
  const TeamExecutor& team = *run->team;
  ASSERT_TRUE(run->team->RunToEnd(3600).ok()) << team.report().message;
  for (const Task& t : team.tasks()) {
    SCOPED_TRACE("task " + std::to_string(t.index));
    std::vector<EventKind> kinds;
    int robot = -2, block = -2;
    for (const TeamEvent& e : run->rec.events) {
      if (e.task != t.index || e.kind == EventKind::kRobotPose) continue;
      kinds.push_back(e.kind);
      if (robot == -2) robot = e.robot, block = e.block_id;
      EXPECT_EQ(e.robot, robot);
      EXPECT_EQ(e.block_id, block);
      EXPECT_EQ(e.task_kind, t.kind);
      EXPECT_EQ(e.step, t.step);
    }
    const std::vector<EventKind> expect =
        t.kind == TaskKind::kFetch
            ? std::vector<EventKind>{EventKind::kTaskStarted, EventKind::kBlockPicked,
                                     EventKind::kBlockDelivered, EventKind::kTaskFinished}
            : std::vector<EventKind>{EventKind::kTaskStarted, EventKind::kBlockPicked,
                                     EventKind::kBlockPlaced, EventKind::kTaskFinished};
    EXPECT_EQ(kinds, expect);
    EXPECT_EQ(robot, t.kind == TaskKind::kFetch ? t.robot : kArmRobot);
  }
  // The arm took each step's block from the slot it was delivered to.
  for (size_t i = 0; i < run->plan.size(); ++i) {
    const Task& fetch = team.tasks()[2 * i];
    const Task& place = team.tasks()[2 * i + 1];
    EXPECT_EQ(place.slot, fetch.slot) << "step " << i;
  }
}

TEST(RobotsTeamTest, PauseHoldsTime) {
  auto team = MakeTeam(11);
  ASSERT_TRUE(team->StartPlan(RandomPlan(11, 0.3)).ok());
  team->Step(3.0);
  team->Pause();
  const double t = team->time();
  const Pose2 p = team->Snapshot().robots[0].pose;
  team->Step(5.0);
  EXPECT_EQ(team->time(), t);
  EXPECT_EQ(team->Snapshot().robots[0].pose, p);
  team->Resume();
  team->Step(1.0);
  EXPECT_GT(team->time(), t);
}

TEST(RobotsTeamTest, ManualFetchAndPlace) {
  auto team = MakeTeam(12);
  Recorder rec;
  rec.Attach(*team);
  StatusOr<int> a = team->ManualFetch(0, 0);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  StatusOr<int> b = team->ManualFetch(1, 1);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  // Unsupported cell: the core rules' message.
  const Status bad = team->ManualPlace(Cell{1, 0, 0});
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.message(), HasSubstr("nothing beneath it yet"));
  EXPECT_EQ(team->ManualPlace(Cell{3, 0, 0}).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(team->ManualPlace(Cell{0, 1, 2}).ok());  // the older block: the cube
  EXPECT_EQ(team->construction().BlockAt(Cell{0, 1, 2}), 0);
  EXPECT_THAT(team->ManualPlace(Cell{0, 1, 2}).message(), HasSubstr("already filled"));
  ASSERT_TRUE(team->ManualPlace(Cell{1, 1, 2}).ok());
  EXPECT_EQ(team->construction().BlockAt(Cell{1, 1, 2}), 1);
  EXPECT_EQ(team->ManualPlace(Cell{0, 0, 0}).code(), StatusCode::kFailedPrecondition);  // none waiting
  EXPECT_EQ(rec.Count(EventKind::kBlockPlaced), 2);
  // Reset puts everything back.
  ASSERT_TRUE(team->Reset(13).ok());
  const TeamStatus st = team->Snapshot();
  EXPECT_TRUE(st.construction.empty());
  EXPECT_EQ(st.time, 0.0);
  for (const BlockState& blk : st.blocks) EXPECT_EQ(blk.area, BlockArea::kMaterial);
}

TEST(RobotsTeamTest, ManualFetchRunsOutOfATypeClearly) {
  TeamConfig cfg;
  cfg.block_counts = {1, 3};
  auto team = std::move(*TeamExecutor::Create(cfg));
  ASSERT_TRUE(team->ManualFetch(0, 0).ok());
  StatusOr<int> none = team->ManualFetch(1, 0);
  EXPECT_EQ(none.status().code(), StatusCode::kNotFound);
  EXPECT_THAT(none.status().message(), HasSubstr("no CUBE left"));
  EXPECT_EQ(team->InjectFault(3, FaultTiming::kNow).code(), StatusCode::kInvalidArgument);
}


// Plan for `grid`: the cells in `first` (level, row, col) in that order, then the remaining
// blocks bottom-up in row-major order.
std::vector<Action> OrderedPlan(const std::string& grid, const std::vector<Cell>& first, Structure* out) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  StatusOr<Structure> s = Structure::ParseValid(spec, grid);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  *out = *s;
  std::vector<Action> plan;
  for (const Cell& c : first) plan.push_back(Action{c, *s->BlockAt(c)});
  for (int l = 0; l < spec.levels(); ++l) {
    for (int r = 0; r < spec.rows(); ++r) {
      for (int c = 0; c < spec.cols(); ++c) {
        const Cell cell{l, r, c};
        if (!s->BlockAt(cell) || std::find(first.begin(), first.end(), cell) != first.end()) continue;
        plan.push_back(Action{cell, *s->BlockAt(cell)});
      }
    }
  }
  return plan;
}

void ExpectBuilds(uint64_t seed, const std::vector<Action>& plan, const Structure& target) {
  auto team = MakeTeam(seed);
  ASSERT_TRUE(team->StartPlan(plan).ok());
  const Status st = team->RunToEnd(3600);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(team->construction(), target);
  EXPECT_EQ(team->Snapshot().placed, static_cast<int>(plan.size()));
  EXPECT_EQ(team->report().state, RunState::kSucceeded);
}

// Reproduction from the gateway (default seed 1): the 11th FETCH (mobile-2) used to fail at
// t = 151 s "blocked by the other robot for 60 s".
TEST(RobotsTeamTest, MutualBlockingAtUnloadingAreaIsResolved) {
  Structure target;
  const std::vector<Action> plan =
      OrderedPlan("...../xxoxx/ooooo|...../.ooo./xx.xx|...../..x../.....",
                  {{0, 2, 0}, {0, 2, 1}, {0, 2, 2}, {1, 2, 0}, {0, 1, 0}, {0, 1, 1}, {0, 1, 4},
                   {1, 2, 1}, {1, 1, 1}, {0, 1, 2}, {1, 1, 2}},
                  &target);
  ExpectBuilds(1, plan, target);
}

// A fresh team (seed 1) given the bottom-up row-major order of this structure used to end with
// both robots holding each other up until one failed after 60 s.
TEST(RobotsTeamTest, MutualBlockingInBottomUpRowMajorOrderIsResolved) {
  Structure target;
  const std::vector<Action> plan = OrderedPlan("x..xo/.o.xx/xxo.x|x..o./...xx/oxo..|...../...o./x.o..", {}, &target);
  ExpectBuilds(1, plan, target);
}

// A fresh team (seed 1) given this structure in any of the 30 orders (of 90) that place the
// cube first used to fail FETCH step 4 "blocked by the other robot for 60 s": mobile-2, carrying
// and going home to wait for a slot, stopped facing -150 deg in mobile-1's docking run into slot 2
// and could only get out of the way backward into the strip between the keep-out and the table
// edge, facing 180 deg, which no parking candidate offered. All 30 fail the same way (the same
// fetches); two of them here, as each order takes about 3 s of lattice searches in a Release
// build, all 90 about two minutes (docs/robots.md, "Collision avoidance between the two robots").
TEST(RobotsTeamTest, MutualBlockingAtHomeNextToTheSlot2DockingRunIsResolved) {
  const std::string grid = "...../..oxo/.....|...../..ooo/.....";
  for (const std::vector<Cell>& first :
       {std::vector<Cell>{{0, 1, 3}},  // the cube, then bottom-up row-major
        std::vector<Cell>{{0, 1, 3}, {0, 1, 4}, {1, 1, 4}, {0, 1, 2}, {1, 1, 2}}}) {
    Structure target;
    const std::vector<Action> plan = OrderedPlan(grid, first, &target);
    ASSERT_EQ(plan.size(), 6u);
    ExpectBuilds(1, plan, target);
  }
}

// robots_benchmark's random builds (fill 0.3, layout and build seed alike) 113, 200 and 238 used
// to fail "FETCH step ...: goal (1.400, 1.014, 0.0 deg) unreachable from (0.731, 0.381, 67.5 deg):
// no collision-free path on the 2 cm x 45 degree lattice" (seed 200; 113 and 238 alike). A robot
// carrying a block in a material lane was sent home (to wait for a slot, or by ResolveDeadlock's
// plain rule to make way). Home is a tight pose (the keep-out corner lets it turn only about 20
// deg there), so the lattice, anchored at the robot's position, connects it only from some
// anchors, and that trip's NOT_FOUND failed the build. Now a failed trip home while waiting for a
// slot makes it wait a few cm short of home instead, and a parking trip found unreachable resumes
// the drive it interrupted.
TEST(RobotsTeamTest, UnreachableHomeWhileCarryingDoesNotFailTheBuild) {
  for (uint64_t seed : {113u, 200u, 238u}) {
    SCOPED_TRACE(seed);
    std::mt19937_64 rng(seed);  // exactly as robots_benchmark's builds
    const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3);
    const std::vector<Action> plan = RandomValidOrder(target, rng);
    ExpectBuilds(seed, plan, target);
  }
}

// robots_benchmark's random build 94 (fill 0.3, layout and build seed alike) used to fail "FETCH
// step 3 (mobile-2): blocked by the other robot for 60 s on the way to (0.916, 0.895, -90.0 deg)":
// mobile-1, carrying, drove its lifted block over the block mobile-2 was docking in to grip (a
// lifted block clears lying ones), mobile-2 lifted it into mobile-1's block, and neither could
// move. Now a robot docking in to grip reserves the block's footprint, and waits at the pre-grip
// pose while the other robot's body is over it.
TEST(RobotsTeamTest, ABlockIsNotLiftedIntoTheOtherRobotsCarriedBlock) {
  std::mt19937_64 rng(94);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3);
  const std::vector<Action> plan = RandomValidOrder(target, rng);
  ExpectBuilds(94, plan, target);
}

// robots_benchmark's random build 251 at fill 0.45 used to fail "FETCH step 5 (mobile-1): blocked
// by the other robot for 60 s on the way to (1.400, 0.186, 0.0 deg)": in the standoff the plain
// rule kept sending home a robot already driving home, so the parking search never ran.
TEST(RobotsTeamTest, TheTrafficRuleDoesNotSendHomeARobotAlreadyDrivingHome) {
  std::mt19937_64 rng(251);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.45);
  const std::vector<Action> plan = RandomValidOrder(target, rng);
  ExpectBuilds(251, plan, target);
}

// robots_benchmark's random builds 184 at fill 0.3 and 1 at fill 0.7 used to fail "blocked by
// the other robot for 60 s on the way to (1.400, 0.186, 0.0 deg)": both robots in one material
// lane, 20-30 cm apart along it, each facing along y, neither able to turn in place past the
// other. Now a robot holds the lane of its fetch until it has gripped and left it, and the other
// takes a block from the other lane or waits at home.
TEST(RobotsTeamTest, TwoRobotsNeverMeetInAMaterialLane) {
  for (const auto& [seed, fill] : {std::pair<uint64_t, double>{184, 0.3}, {1, 0.7}}) {
    SCOPED_TRACE(seed);
    std::mt19937_64 rng(seed);  // exactly as robots_benchmark's builds
    const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, fill);
    const std::vector<Action> plan = RandomValidOrder(target, rng);
    ExpectBuilds(seed, plan, target);
  }
}

// robots_benchmark's random build 3 at fill 0.45, with the lane rule, used to fail "FETCH step 3
// (mobile-2): blocked by the other robot for 60 s on the way to (1.400, 1.014, 0.0 deg)": mobile-2,
// carrying and driving home to wait for a slot, stopped near home in slot 2's approach, and
// mobile-1 kept driving to slot 2, the only way mobile-2 could get out. Now a robot held up by the
// other robot standing in its slot's approach switches to a usable slot whose approach is clear.
TEST(RobotsTeamTest, ACarryingRobotSwitchesToASlotWhoseApproachIsClear) {
  std::mt19937_64 rng(3);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.45);
  const std::vector<Action> plan = RandomValidOrder(target, rng);
  ExpectBuilds(3, plan, target);
}

}  // namespace
}  // namespace robotteam::robots
