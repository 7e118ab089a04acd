// The RobotCell protocol: a team run on robots in another process (the robot simulator, in this
// process on a loopback port or as the real robotsim binary) must be exactly the run on the
// simulated cell in process, and a cell that dies stops the team.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "core/generate.h"
#include "core/robots/team.h"
#include "services/common/client.h"
#include "services/robotsim/cell_wire.h"
#include "services/robotsim/remote_cell.h"
#include "services/robotsim/robotsim_service.h"
#include "tests/util/service_process.h"
#include "tests/util/temp_dir.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace v1 = robotteam::v1;

// The robot simulator's service on an ephemeral loopback port.
class SimServer {
 public:
  SimServer() {
    service_ = std::make_unique<robotsim::RobotSimService>(robots::SimTiming{}, robots::ArmConfig{},
                                                           host_.authorizer());
    host_.AddService(service_.get(), v1::RobotCell::service_full_name());
    if (Status s = host_.Start(); !s.ok()) throw std::runtime_error(s.ToString());
    stub_ = v1::RobotCell::NewStub(
        grpc::CreateChannel(host_.address(), grpc::InsecureChannelCredentials()));
  }
  ~SimServer() { host_.Shutdown(); }
  std::string address() const { return host_.address(); }
  v1::RobotCell::Stub& stub() { return *stub_; }

 private:
  server::ServiceHost host_{"robotsim", server::ServerOptions{}};
  std::unique_ptr<robotsim::RobotSimService> service_;
  std::unique_ptr<v1::RobotCell::Stub> stub_;
};

// A random plan of about `fill` of the workspace.
std::vector<Action> RandomPlan(uint64_t seed, double fill) {
  std::mt19937_64 rng(seed);
  const Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, fill);
  return RandomValidOrder(s, rng);
}

// Every event of a whole run, as the log lines say them, and the report.
struct TeamRun {
  std::vector<std::string> events;
  robots::RunReport report;
  robots::TeamStatus end;
};

TeamRun BuildOn(std::unique_ptr<robots::RobotCell> cell, const std::vector<Action>& plan,
            int fault_robot = -1) {
  auto team = robots::TeamExecutor::Create(robots::TeamConfig{.seed = 5}, std::move(cell));
  EXPECT_TRUE(team.ok()) << team.status().ToString();
  TeamRun run;
  (*team)->SetEventSink([&](const robots::TeamEvent& e) { run.events.push_back(robots::Describe(e)); });
  EXPECT_TRUE((*team)->StartPlan(plan).ok());
  if (fault_robot >= 0) {
    EXPECT_TRUE((*team)->InjectFault(fault_robot, robots::FaultTiming::kAtNextTask).ok());
  }
  (void)(*team)->RunToEnd(1800);
  while ((*team)->homing()) (*team)->Step(1.0);
  run.report = (*team)->report();
  run.end = (*team)->Snapshot();
  return run;
}

TEST(RobotCellTest, ARunOverTheWireIsExactlyTheRunInProcess) {
  SimServer sim;
  // A full-ish structure that needs the supply (more than the area's 12 of a type), and a
  // robot failing at its next task, so that refills, reassignment and homing all cross too.
  for (const auto& [seed, fill, fault] : std::vector<std::tuple<uint64_t, double, int>>{
           {11, 0.45, -1}, {12, 0.8, 1}}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const std::vector<Action> plan = RandomPlan(seed, fill);
    const TeamRun local = BuildOn(nullptr, plan, fault);
    const TeamRun remote =
        BuildOn(std::make_unique<robotsim::RemoteCell>(server::ChannelOptions{.address = sim.address()}),
                plan, fault);
    EXPECT_EQ(local.report.state, robots::RunState::kSucceeded) << local.report.message;
    EXPECT_EQ(remote.report.state, local.report.state) << remote.report.message;
    EXPECT_EQ(remote.report.placed, static_cast<int>(plan.size()));
    EXPECT_DOUBLE_EQ(remote.report.makespan, local.report.makespan);
    EXPECT_DOUBLE_EQ(remote.report.distance_driven, local.report.distance_driven);
    EXPECT_EQ(remote.report.astar_fallbacks, local.report.astar_fallbacks);
    ASSERT_EQ(remote.events.size(), local.events.size());
    for (size_t i = 0; i < local.events.size(); ++i) ASSERT_EQ(remote.events[i], local.events[i]) << i;
    EXPECT_EQ(remote.end.construction.ToText(), local.end.construction.ToText());
    for (int r = 0; r < robots::kRobotCount; ++r) {
      EXPECT_EQ(remote.end.robots[static_cast<size_t>(r)].state, local.end.robots[static_cast<size_t>(r)].state);
    }
  }
}

TEST(RobotCellTest, DriverRefusalsCrossTheWireAsTheDriverSaidThem) {
  SimServer sim;
  robotsim::RemoteCell cell({.address = sim.address()});
  robots::BlockState b;
  b.id = 7;
  b.pose = {0.3, 0.2, 0.0};
  ASSERT_TRUE(cell.Reset({b}, robots::ArmKinematics().Ready()).ok());
  ASSERT_EQ(cell.world().blocks.size(), 1u);
  EXPECT_TRUE(cell.world().map.HasBlock(7));
  const Status release = cell.mobile(0).Release();
  EXPECT_EQ(release.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(release.message(), HasSubstr("holds no block"));
  robots::JointAngles beyond = robots::ArmKinematics().Ready();
  beyond.q[0] = 100.0;  // radians: far outside the base's limits
  EXPECT_EQ(cell.arm().MoveTo(beyond, 1.0).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(cell.Health().ok()) << "a refusal is not a lost cell";
  // The executor's own changes reach the cell's world.
  b.area = robots::BlockArea::kConstruction;
  b.cell = Cell{0, 1, 2};
  cell.UpdateBlock(b);
  EXPECT_FALSE(cell.world().map.HasBlock(7));
  EXPECT_EQ(cell.world().blocks[0].cell, (Cell{0, 1, 2}));
  cell.RemoveBlock(7);
  EXPECT_TRUE(cell.world().blocks.empty());
}

TEST(RobotCellTest, BadRequestsAreRefusedNamingTheField) {
  SimServer sim;
  auto call = [&](auto invoke) {
    grpc::ClientContext ctx;
    return invoke(&ctx);
  };
  v1::CommandReply reply;
  v1::CellState state;
  v1::MobileCommand bad_robot;
  bad_robot.set_robot(5);
  bad_robot.mutable_stop();
  grpc::Status s = call([&](grpc::ClientContext* c) { return sim.stub().CommandMobile(c, bad_robot, &reply); });
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("robot: 5 is not a mobile robot"));

  v1::MobileCommand empty;
  s = call([&](grpc::ClientContext* c) { return sim.stub().CommandMobile(c, empty, &reply); });
  EXPECT_THAT(s.error_message(), HasSubstr("command: required"));

  v1::ArmCommand short_joints;
  short_joints.mutable_move_to()->add_joints(0.0);
  s = call([&](grpc::ClientContext* c) { return sim.stub().CommandArm(c, short_joints, &reply); });
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("move_to.joints: 1 joints, expected 5"));

  v1::AdvanceRequest zero;
  s = call([&](grpc::ClientContext* c) { return sim.stub().Advance(c, zero, &state); });
  EXPECT_THAT(s.error_message(), HasSubstr("dt: "));

  v1::ResetCellRequest placed;
  v1::CellBlock* b = placed.add_blocks();
  b->set_id(3);
  b->set_area(v1::CELL_BLOCK_AREA_CONSTRUCTION);
  robotsim::JointsToProto(robots::ArmKinematics().Ready(), placed.mutable_arm_ready());
  s = call([&](grpc::ClientContext* c) { return sim.stub().ResetCell(c, placed, &state); });
  EXPECT_THAT(s.error_message(), HasSubstr("blocks[0]: block 3 is in the construction area"));

  v1::ResetCellRequest bad_area;
  bad_area.add_blocks()->set_area(static_cast<v1::CellBlockArea>(9));
  robotsim::JointsToProto(robots::ArmKinematics().Ready(), bad_area.mutable_arm_ready());
  s = call([&](grpc::ClientContext* c) { return sim.stub().ResetCell(c, bad_area, &state); });
  EXPECT_THAT(s.error_message(), HasSubstr("blocks[0].area: unknown area 9"));

  v1::BlockChange nothing;
  s = call([&](grpc::ClientContext* c) { return sim.stub().ChangeBlock(c, nothing, &state); });
  EXPECT_THAT(s.error_message(), HasSubstr("change: required"));
}

TEST(RobotCellTest, AStateFromAnotherBuildIsRefusedNamingTheField) {
  v1::CellState state;
  EXPECT_THAT(robotsim::CellStateFromProto(state).status().message(),
              HasSubstr("0 mobile feedbacks and 0 robot bodies, expected 2"));
  for (int r = 0; r < robots::kRobotCount; ++r) {
    state.add_mobile();
    state.add_robots();
  }
  robotsim::JointsToProto(robots::ArmKinematics().Ready(), state.mutable_arm()->mutable_joints());
  state.add_obstacle_ids(40);
  EXPECT_THAT(robotsim::CellStateFromProto(state).status().message(),
              HasSubstr("obstacle_ids[0]: block 40 is not in blocks"));
}

// The robot simulator as a process of its own, killed in the middle of a build.
TEST(RobotCellTest, ACellProcessThatDiesStopsTheTeamAndTheRunFailsNamingTheRobots) {
  testing::TempDir dir;
  testing::ServiceProcess sim(ROBOTSIM_BINARY, {}, dir.File("robotsim.log"));
  ASSERT_TRUE(sim.Start()) << "robotsim did not start";
  auto team = robots::TeamExecutor::Create(
      robots::TeamConfig{.seed = 5},
      std::make_unique<robotsim::RemoteCell>(server::ChannelOptions{.address = sim.address()}));
  ASSERT_TRUE(team.ok()) << team.status().ToString();
  robots::TeamExecutor& t = **team;
  std::vector<std::string> events;
  t.SetEventSink([&](const robots::TeamEvent& e) { events.push_back(robots::Describe(e)); });
  const std::vector<Action> plan = RandomPlan(21, 0.4);
  ASSERT_TRUE(t.StartPlan(plan).ok());
  // Until two blocks are placed, then the process goes away.
  while (t.run_state() == robots::RunState::kRunning && t.construction().block_count() < 2) t.Step(0.5);
  ASSERT_EQ(t.run_state(), robots::RunState::kRunning);
  const std::string built = t.construction().ToText();
  sim.Signal(SIGKILL);
  for (int i = 0; i < 20 && t.run_state() == robots::RunState::kRunning; ++i) t.Step(0.5);

  EXPECT_EQ(t.run_state(), robots::RunState::kFailed);
  EXPECT_THAT(t.report().message, HasSubstr("robot cell lost: mobile-1, mobile-2 and the arm: the robot cell at " +
                                            sim.address() + " does not answer"));
  EXPECT_THAT(t.report().message, HasSubstr("2 of " + std::to_string(plan.size()) + " blocks placed"));
  EXPECT_EQ(t.report().placed, 2);
  EXPECT_EQ(t.construction().ToText(), built) << "nothing is reported placed that was not";
  EXPECT_TRUE(t.estop_latched()) << "the team stops as at an emergency stop";
  EXPECT_THAT(events.back(), HasSubstr("RUN_FINISHED: FAILED: robot cell lost"));
  EXPECT_EQ(std::count_if(events.begin(), events.end(),
                          [](const std::string& e) { return e.find("EMERGENCY_STOP") != std::string::npos; }),
            1);

  // Back again: clearing the stop and resetting finds the cell where it was.
  ASSERT_TRUE(sim.Start());
  t.ClearEmergencyStop();
  const Status reset = t.Reset(5);
  ASSERT_TRUE(reset.ok()) << reset.ToString();
  EXPECT_TRUE(t.construction().empty());
  ASSERT_TRUE(t.StartPlan(plan).ok());
  EXPECT_TRUE(t.RunToEnd(1800).ok()) << t.report().message;
}

TEST(RobotCellTest, ATeamCannotStartOnACellThatDoesNotAnswer) {
  // A port nothing listens on: bind one, then let it go.
  auto gone = std::make_unique<SimServer>();
  const std::string address = gone->address();
  gone.reset();
  auto team = robots::TeamExecutor::Create(
      robots::TeamConfig{.seed = 5},
      std::make_unique<robotsim::RemoteCell>(server::ChannelOptions{.address = address}));
  ASSERT_FALSE(team.ok());
  EXPECT_EQ(team.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(team.status().message(), HasSubstr("the robot cell at " + address + " does not answer"));
}

}  // namespace
}  // namespace robotteam
