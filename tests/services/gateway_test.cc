// The RobotGateway through real gRPC channels: a real store, a real predictor serving a small
// trained model, and the gateway over the simulated team. With ROBOTTEAM_TEST_ROBOT_CELL=remote
// (ctest runs the suite both ways) the team's robots are driven over the RobotCell protocol, in a
// robot simulator service on its own loopback port, instead of in process.
#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <condition_variable>
#include <filesystem>
#include <future>
#include <mutex>
#include <set>
#include <thread>

#include "clients/tablet/tablet_client.h"
#include "core/robots/geometry.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "services/common/convert.h"
#include "services/gateway/camera_map.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/job_log.h"
#include "services/gateway/team_control.h"
#include "services/robotsim/remote_cell.h"
#include "services/robotsim/robotsim_service.h"
#include "tests/services/service_fixtures.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace v1 = robotteam::v1;

class GatewayServer {
 public:
  GatewayServer(const std::string& store_address, const std::string& predictor_address,
                const std::string& data_dir, bool camera = false,
                robots::SupplyMode supply = robots::SupplyMode::kAutomatic)
      : store_({.address = store_address}),
        sink_(store_),
        planner_({.address = predictor_address}, std::chrono::seconds(5)) {
    robots::TeamConfig config{.seed = 3};
    config.supply.mode = supply;
    std::unique_ptr<robots::RobotCell> cell;  // nullptr: simulated in process
    if (const char* mode = std::getenv("ROBOTTEAM_TEST_ROBOT_CELL"); mode && std::string(mode) == "remote") {
      cell_host_ = std::make_unique<server::ServiceHost>("robotsim", server::ServerOptions{});
      cell_service_ = std::make_unique<robotsim::RobotSimService>(config.timing, config.arm,
                                                                  cell_host_->authorizer());
      cell_host_->AddService(cell_service_.get(), v1::RobotCell::service_full_name());
      if (Status s = cell_host_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
      cell = std::make_unique<robotsim::RemoteCell>(server::ChannelOptions{.address = cell_host_->address()});
    }
    auto executor = robots::TeamExecutor::Create(config, std::move(cell));
    if (!executor.ok()) throw std::runtime_error(executor.status().ToString());
    if (camera) {
      auto map = gateway::CameraMap::Create(WorkspaceSpec::Default(), {});
      if (!map.ok()) throw std::runtime_error(map.status().ToString());
      camera_ = std::move(*map);
    }
    team_ = std::make_unique<gateway::TeamControl>(
        gateway::TeamControlOptions{.speed = 5000, .tick = std::chrono::milliseconds(5),
                                    .data_dir = data_dir},
        std::move(*executor), &planner_, &sink_, camera_.get());
    if (Status s = team_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
    host_ = std::make_unique<server::ServiceHost>("gateway", server::ServerOptions{});
    service_ = std::make_unique<gateway::GatewayService>(*team_, host_->authorizer());
    host_->AddService(service_.get(), v1::RobotGateway::service_full_name());
    host_->OnShutdown([this] { team_->Shutdown(); });
    if (Status s = host_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
    stub_ = v1::RobotGateway::NewStub(
        grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials()));
  }
  ~GatewayServer() {
    host_->Shutdown();
    if (cell_host_) cell_host_->Shutdown();
  }

  v1::RobotGateway::Stub& stub() { return *stub_; }

  grpc::Status Build(const std::string& grid, v1::Job* job, const std::string& request_id = "") {
    grpc::ClientContext ctx;
    v1::BuildRequest request;
    request.set_grid(grid);
    request.set_client_request_id(request_id);
    return stub_->Build(&ctx, request, job);
  }
  // The job's events to its end (poses included).
  std::vector<v1::JobEvent> Follow(const std::string& job) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::StreamJobEventsRequest request;
    request.set_name(job);
    request.set_include_poses(true);
    auto reader = stub_->StreamJobEvents(&ctx, request);
    std::vector<v1::JobEvent> events;
    v1::JobEvent e;
    while (reader->Read(&e)) events.push_back(e);
    grpc::Status s = reader->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return events;
  }
  v1::Job Get(const std::string& name) {
    grpc::ClientContext ctx;
    v1::GetJobRequest request;
    request.set_name(name);
    v1::Job job;
    EXPECT_TRUE(stub_->GetJob(&ctx, request, &job).ok());
    return job;
  }
  v1::TeamStatus TeamState() {
    grpc::ClientContext ctx;
    v1::TeamStatus status;
    EXPECT_TRUE(stub_->GetStatus(&ctx, {}, &status).ok());
    return status;
  }
  grpc::Status Reset(std::map<std::string, int> material = {}) {
    grpc::ClientContext ctx;
    v1::ResetWorkspaceRequest request;
    for (const auto& [k, v] : material) (*request.mutable_material())[k] = v;
    v1::TeamStatus status;
    return stub_->ResetWorkspace(&ctx, request, &status);
  }
  grpc::Status Restock(std::map<std::string, int> material, v1::TeamStatus* status) {
    grpc::ClientContext ctx;
    v1::RestockRequest request;
    for (const auto& [k, v] : material) (*request.mutable_material())[k] = v;
    return stub_->Restock(&ctx, request, status);
  }
  grpc::Status EmergencyStop(bool clear = false) {
    grpc::ClientContext ctx;
    v1::TeamStatus status;
    return clear ? stub_->ClearEmergencyStop(&ctx, {}, &status)
                 : stub_->EmergencyStop(&ctx, {}, &status);
  }
  // Polls GetStatus until `done` holds or 60 s pass; returns the last status.
  template <typename Pred>
  v1::TeamStatus WaitForStatus(Pred done) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    v1::TeamStatus st = TeamState();
    while (!done(st) && std::chrono::steady_clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
      st = TeamState();
    }
    return st;
  }
  grpc::Status Fault(const std::string& robot, v1::InjectFaultRequest::When when) {
    grpc::ClientContext ctx;
    v1::InjectFaultRequest request;
    request.set_robot(robot);
    request.set_when(when);
    v1::TeamStatus status;
    return stub_->InjectFault(&ctx, request, &status);
  }

 private:
  std::unique_ptr<server::ServiceHost> cell_host_;  // the remote robot cell, when tested
  std::unique_ptr<robotsim::RobotSimService> cell_service_;
  server::StoreClient store_;
  gateway::StoreSink sink_;
  gateway::PredictorPlanSource planner_;
  std::unique_ptr<gateway::CameraMap> camera_;
  std::unique_ptr<gateway::TeamControl> team_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<gateway::GatewayService> service_;
  std::unique_ptr<v1::RobotGateway::Stub> stub_;

 public:
  std::string address() const { return host_->address(); }
};

class GatewayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data_ = store_.SubmitSynthetic(
        {.structures = 16, .test_structures = 12, .demonstrators = 4, .demos_per_structure = 2});
    model_ = testing::TrainAndUpload(client_, data_.train, testing::SmallNetwork(), true);
    ASSERT_TRUE(predictor_.WaitForModel(model_));
    // An unseen structure the default material area (12 of each type) can build.
    for (const auto& s : data_.test_structures) {
      const std::vector<int> counts = robots::CountByType(s.structure);
      if (counts[0] <= 12 && counts[1] <= 12 && s.structure.block_count() >= 6) {
        unseen_ = s.structure.ToText();
        break;
      }
    }
    ASSERT_FALSE(unseen_.empty());
  }

  testing::StoreServer store_;
  server::StoreClient client_{{.address = store_.address(), .max_message_bytes = 64 << 20}};
  testing::PredictorServer predictor_{store_.address()};
  testing::TempDir dir_;
  synth::SynthDataset data_;
  std::string model_;
  std::string unseen_;
};

TEST_F(GatewayTest, BuildOfAnUnseenStructureCompletesWithAnOrderedCompleteEventStream) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  v1::Job job;
  grpc::Status s = gateway.Build(unseen_, &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(job.plan().model(), model_);
  std::vector<v1::JobEvent> events = gateway.Follow(job.name());
  ASSERT_FALSE(events.empty());
  for (size_t i = 0; i < events.size(); ++i) {
    ASSERT_EQ(events[i].sequence(), static_cast<int64_t>(i) + 1);  // no gaps
    if (i > 0) {
      EXPECT_GE(events[i].sim_time_s(), events[i - 1].sim_time_s());
    }
  }
  EXPECT_EQ(events.front().job_state(), v1::Job::RUNNING);
  EXPECT_EQ(events.back().job_state(), v1::Job::SUCCEEDED);
  // Placements in the plan's order; poses reported.
  int placed = 0, poses = 0;
  for (const auto& e : events) {
    if (e.has_robot_pose()) ++poses;
    if (e.has_block() && e.block().kind() == v1::BlockEvent::PLACED) {
      const auto& want = job.plan().steps(placed).action();
      EXPECT_EQ(e.block().action().SerializeAsString(), want.SerializeAsString()) << placed;
      ++placed;
    }
  }
  EXPECT_EQ(placed, job.plan().steps_size());
  EXPECT_GT(poses, 0);

  // The ended job's log, now read back from its file, is the same stream.
  EXPECT_TRUE(std::filesystem::exists(dir_.File("jobs/1.events")));
  std::vector<v1::JobEvent> replayed = gateway.Follow(job.name());
  ASSERT_EQ(replayed.size(), events.size());
  for (size_t i = 0; i < events.size(); ++i) {
    ASSERT_EQ(replayed[i].SerializeAsString(), events[i].SerializeAsString()) << i;
  }

  v1::Job done = gateway.Get(job.name());
  EXPECT_EQ(done.state(), v1::Job::SUCCEEDED) << done.error();
  EXPECT_EQ(done.construction_grid(), unseen_);
  EXPECT_EQ(gateway.TeamState().construction_grid(), unseen_);
  for (const auto& t : done.tasks()) EXPECT_EQ(t.state(), v1::Task::DONE);
  EXPECT_GE(done.report().makespan_s(), done.report().makespan_lower_bound_s());
  EXPECT_GT(done.report().makespan_lower_bound_s(), 0);

  // The area is full now: another build is refused until a reset.
  v1::Job again;
  s = gateway.Build(unseen_, &again);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("ResetWorkspace first"));
  ASSERT_TRUE(gateway.Reset().ok());
  EXPECT_TRUE(gateway.Build(unseen_, &again).ok());
}

TEST_F(GatewayTest, UnreachablePredictorFailsFastWithUnavailableAndNothingMoves) {
  // A port nothing listens on.
  GatewayServer gateway(store_.address(), "127.0.0.1:1", dir_.path());
  const v1::TeamStatus before = gateway.TeamState();
  v1::Job job;
  const auto start = std::chrono::steady_clock::now();
  grpc::Status s = gateway.Build(unseen_, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(), HasSubstr("predictor"));
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(6));
  const v1::TeamStatus after = gateway.TeamState();
  EXPECT_TRUE(after.active_job().empty());
  EXPECT_EQ(after.robots(0).pose().SerializeAsString(), before.robots(0).pose().SerializeAsString());
  EXPECT_EQ(after.construction_grid(), before.construction_grid());
}

// Material events of a job's stream, as "KIND: message".
std::vector<std::string> MaterialEvents(const std::vector<v1::JobEvent>& events) {
  std::vector<std::string> out;
  for (const auto& e : events) {
    if (e.has_material()) {
      out.push_back(v1::MaterialEvent::Kind_Name(e.material().kind()) + ": " +
                    e.material().message());
    }
  }
  return out;
}

// A type the area lacks is no refusal in the simulation: the build waits, visibly, for the
// automatic supply, which refills a free place, and completes with no operator.
TEST_F(GatewayTest, AMissingBlockTypeComesFromTheSupplyAndTheBuildCompletes) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  ASSERT_TRUE(gateway.Reset({{"CUBE", 12}, {"CYLINDER", 0}}).ok());
  v1::TeamStatus st = gateway.TeamState();
  EXPECT_EQ(st.material().available().at("CYLINDER"), 0);
  EXPECT_EQ(st.material().free_places(), 12);
  EXPECT_EQ(st.material().supply(), v1::MaterialStatus::AUTOMATIC);
  v1::Job job;
  grpc::Status s = gateway.Build("xo.../...../.....", &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const std::vector<v1::JobEvent> events = gateway.Follow(job.name());
  const v1::Job done = gateway.Get(job.name());
  EXPECT_EQ(done.state(), v1::Job::SUCCEEDED) << done.error();
  EXPECT_EQ(done.construction_grid(), "xo.../...../.....");
  EXPECT_EQ(done.waiting_for(), "");
  EXPECT_THAT(MaterialEvents(events),
              ::testing::ElementsAre("WAITING: waiting for 1 CYLINDER",
                                     "RESTOCKED: supply: restocked 1 CYLINDER",
                                     ::testing::StartsWith("WAIT_OVER: material for mobile-")));
  for (const auto& e : events) {
    if (e.has_material() && e.material().kind() == v1::MaterialEvent::WAITING) {
      EXPECT_EQ(e.material().blocks().at("CYLINDER"), 1);
    }
  }
}

// The issue-sized structure: 28 cylinders where the area holds 12 (beside 12 cubes). Over gRPC,
// as `rtctl build GRID --wait` does it, with no operator; then both mobile robots go home and
// are idle (they used to stay busy, away from home, until a reset).
TEST_F(GatewayTest, TwentyEightCylindersBuildAndTheRobotsGoHomeIdle) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  const std::string grid = "ooooo/ooooo/ooooo|ooooo/ooooo/ooo..";
  v1::Job job;
  grpc::Status s = gateway.Build(grid, &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  gateway.Follow(job.name());
  const v1::Job done = gateway.Get(job.name());
  ASSERT_EQ(done.state(), v1::Job::SUCCEEDED) << done.error();
  EXPECT_EQ(done.construction_grid(), grid);
  EXPECT_EQ(done.report().placed(), 28);
  EXPECT_EQ(done.report().total(), 28);
  EXPECT_GT(done.report().makespan_lower_bound_s(), 0);
  const v1::TeamStatus st = gateway.WaitForStatus([](const v1::TeamStatus& t) {
    return t.robots(0).state() == v1::Robot::IDLE && t.robots(1).state() == v1::Robot::IDLE;
  });
  for (int r = 0; r < 2; ++r) {
    SCOPED_TRACE(r);
    EXPECT_EQ(st.robots(r).state(), v1::Robot::IDLE);
    EXPECT_EQ(st.robots(r).current_task(), "");
    const robots::Pose2 home = robots::RobotHome(r);
    EXPECT_LE(std::hypot(st.robots(r).pose().x() - home.x, st.robots(r).pose().y() - home.y),
              0.201);
  }
}

// A real cell's operator: the build waits for material until `Restock`, which checks its input;
// with the stop latched Restock and ResetWorkspace are refused and change nothing.
TEST_F(GatewayTest, AnOperatorRestocksAWaitingBuildAndBadRestocksChangeNothing) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path(), false,
                        robots::SupplyMode::kOperator);
  ASSERT_TRUE(gateway.Reset({{"CUBE", 12}, {"CYLINDER", 0}}).ok());
  v1::Job job;
  grpc::Status s = gateway.Build("xo.../...../.....", &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  v1::TeamStatus st = gateway.WaitForStatus(
      [](const v1::TeamStatus& t) { return !t.material().waiting_for().empty(); });
  EXPECT_EQ(st.material().waiting_for(), "waiting for 1 CYLINDER");
  EXPECT_EQ(st.material().shortfall().at("CYLINDER"), 1);
  EXPECT_EQ(st.material().supply(), v1::MaterialStatus::OPERATOR);
  EXPECT_EQ(gateway.Get(job.name()).waiting_for(), "waiting for 1 CYLINDER");
  EXPECT_EQ(gateway.Get(job.name()).state(), v1::Job::RUNNING);

  v1::TeamStatus out;
  s = gateway.Restock({{"PRISM", 1}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "material: unknown block type \"PRISM\"");
  s = gateway.Restock({{"CYLINDER", -1}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "material: CYLINDER: count -1 is negative");
  s = gateway.Restock({{"CYLINDER", 60}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("material: 60 blocks are more than the material area holds: "));
  s = gateway.Restock({}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "material: required");
  EXPECT_EQ(gateway.TeamState().material().available().at("CYLINDER"), 0);

  s = gateway.Restock({{"CYLINDER", 2}}, &out);
  ASSERT_TRUE(s.ok()) << s.error_message();
  // The waiting robot may already have gripped one of the two (the team runs on meanwhile).
  EXPECT_GE(out.material().available().at("CYLINDER"), 1);
  const std::vector<v1::JobEvent> events = gateway.Follow(job.name());
  const v1::Job done = gateway.Get(job.name());
  EXPECT_EQ(done.state(), v1::Job::SUCCEEDED) << done.error();
  EXPECT_EQ(done.waiting_for(), "");
  EXPECT_THAT(MaterialEvents(events),
              ::testing::ElementsAre("WAITING: waiting for 1 CYLINDER",
                                     "RESTOCKED: operator: restocked 2 CYLINDER",
                                     ::testing::StartsWith("WAIT_OVER: material for mobile-")));

  // The stop latched: Restock and ResetWorkspace say to clear it first, and nothing changes.
  ASSERT_TRUE(gateway.EmergencyStop().ok());
  const v1::TeamStatus before = gateway.TeamState();
  s = gateway.Restock({{"CUBE", 1}}, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(s.error_message(),
            "Restock: the emergency stop is latched; clear it first (ClearEmergencyStop); "
            "nothing was restocked");
  s = gateway.Reset();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(s.error_message(),
            "ResetWorkspace: the emergency stop is latched; clear it first (ClearEmergencyStop); "
            "nothing was reset");
  s = gateway.Reset({{"CUBE", 3}});
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  const v1::TeamStatus after = gateway.TeamState();
  EXPECT_EQ(after.construction_grid(), before.construction_grid());
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(after.material(), before.material()))
      << after.material().ShortDebugString() << " vs " << before.material().ShortDebugString();
  EXPECT_TRUE(after.emergency_stopped());
  ASSERT_TRUE(gateway.EmergencyStop(/*clear=*/true).ok());
  EXPECT_TRUE(gateway.Reset().ok());
}

TEST_F(GatewayTest, ARobotFailingMidTaskHandsItsTaskToTheOtherAndTheBuildCompletes) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  ASSERT_TRUE(gateway.Fault("robots/mobile-1", v1::InjectFaultRequest::NEXT_TASK).ok());
  v1::Job job;
  ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
  gateway.Follow(job.name());
  v1::Job done = gateway.Get(job.name());
  EXPECT_EQ(done.state(), v1::Job::SUCCEEDED) << done.error();
  EXPECT_EQ(done.construction_grid(), unseen_);
  EXPECT_GE(done.report().reassigned_tasks(), 1);
  EXPECT_EQ(gateway.TeamState().robots(0).state(), v1::Robot::FAULT);
}

TEST_F(GatewayTest, BothRobotsFailingFailsTheJobWithTheReasonAndTheExactConstruction) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  ASSERT_TRUE(gateway.Fault("robots/mobile-1", v1::InjectFaultRequest::NEXT_TASK).ok());
  ASSERT_TRUE(gateway.Fault("robots/mobile-2", v1::InjectFaultRequest::NEXT_TASK).ok());
  v1::Job job;
  ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
  std::vector<v1::JobEvent> events = gateway.Follow(job.name());
  v1::Job done = gateway.Get(job.name());
  EXPECT_EQ(done.state(), v1::Job::FAILED);
  EXPECT_FALSE(done.error().empty());
  EXPECT_EQ(done.construction_grid(), gateway.TeamState().construction_grid());
  EXPECT_EQ(events.back().construction_grid(), done.construction_grid());
  EXPECT_EQ(gateway.Fault("robots/arm", v1::InjectFaultRequest::NOW).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(GatewayTest, EmergencyStopAbortsLatchesAndRefusesUntilCleared) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  v1::Job job;
  ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
  {
    grpc::ClientContext ctx;
    v1::EmergencyStopRequest request;
    request.set_reason("drill");
    v1::TeamStatus status;
    ASSERT_TRUE(gateway.stub().EmergencyStop(&ctx, request, &status).ok());
    EXPECT_TRUE(status.emergency_stopped());
  }
  gateway.Follow(job.name());
  v1::Job stopped = gateway.Get(job.name());
  EXPECT_EQ(stopped.state(), v1::Job::ABORTED);
  v1::TeamStatus status = gateway.TeamState();
  EXPECT_TRUE(status.emergency_stopped());
  EXPECT_EQ(stopped.construction_grid(), status.construction_grid());
  for (const auto& r : status.robots()) EXPECT_NE(r.state(), v1::Robot::BUSY) << r.name();
  // An aborted job reports what it placed, with no bound of the whole structure beside it.
  const int placed = static_cast<int>(std::count_if(
      stopped.construction_grid().begin(), stopped.construction_grid().end(),
      [](char c) { return c != '.' && c != '/' && c != '|'; }));
  EXPECT_EQ(stopped.report().placed(), placed);
  EXPECT_EQ(stopped.report().total(), stopped.plan().steps_size());
  EXPECT_EQ(stopped.report().makespan_lower_bound_s(), 0);
  EXPECT_EQ(stopped.error(), "emergency stop: " + std::to_string(placed) + " of " +
                                 std::to_string(stopped.plan().steps_size()) + " blocks placed");
  grpc::Status s = gateway.Reset();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("clear it first"));
  v1::Job refused;
  s = gateway.Build(unseen_, &refused);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(s.error_message(), HasSubstr("emergency stop is latched"));
  grpc::ClientContext ctx;
  ASSERT_TRUE(gateway.stub().ClearEmergencyStop(&ctx, {}, &status).ok());
  EXPECT_FALSE(status.emergency_stopped());
  ASSERT_TRUE(gateway.Reset().ok());
  EXPECT_TRUE(gateway.Build(unseen_, &refused).ok());
}

TEST_F(GatewayTest, CancelAnswersAtOnceAlsoForAnEndedJobAndRetriesAreIdempotent) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  v1::Job job, retry;
  ASSERT_TRUE(gateway.Build(unseen_, &job, "tablet-42").ok());
  ASSERT_TRUE(gateway.Build(unseen_, &retry, "tablet-42").ok());
  EXPECT_EQ(job.name(), retry.name());
  grpc::ClientContext ctx;
  v1::CancelJobRequest cancel;
  cancel.set_name(job.name());
  v1::Job out;
  ASSERT_TRUE(gateway.stub().CancelJob(&ctx, cancel, &out).ok());
  EXPECT_TRUE(out.state() == v1::Job::CANCELLED || out.state() == v1::Job::SUCCEEDED);
  grpc::ClientContext again;
  v1::Job unchanged;
  ASSERT_TRUE(gateway.stub().CancelJob(&again, cancel, &unchanged).ok());
  EXPECT_EQ(unchanged.state(), out.state());
  grpc::ClientContext missing;
  cancel.set_name("jobs/99");
  EXPECT_EQ(gateway.stub().CancelJob(&missing, cancel, &out).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(GatewayTest, ExecutePlanNamesTheBadStepAndNothingMoves) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  // A tower built top first: the structure is fine, the order is not.
  v1::ExecutePlanRequest request;
  auto* top = request.mutable_plan()->add_steps();
  top->mutable_action()->set_level(1);
  top->mutable_action()->set_block("CUBE");
  request.mutable_plan()->add_steps()->mutable_action()->set_block("CUBE");
  grpc::ClientContext ctx;
  v1::Job job;
  grpc::Status s = gateway.stub().ExecutePlan(&ctx, request, &job);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("plan: step 1: CUBE at (level 1, row 0, col 0)"));
  EXPECT_TRUE(gateway.TeamState().active_job().empty());
}

TEST_F(GatewayTest, ManualSessionRecordsPlacementsAndSubmitsTheCompleteBuild) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  auto command = [&](const std::string& session, auto fill, v1::ManualSession* out) {
    grpc::ClientContext ctx;
    v1::SendManualCommandRequest request;
    request.set_session(session);
    fill(request);
    return gateway.stub().SendManualCommand(&ctx, request, out);
  };
  auto fetch = [](const char* block) {
    return [block](v1::SendManualCommandRequest& r) { r.mutable_fetch()->set_block(block); };
  };
  auto place = [](int level, int row, int col) {
    return [=](v1::SendManualCommandRequest& r) {
      r.mutable_place()->set_level(level);
      r.mutable_place()->set_row(row);
      r.mutable_place()->set_col(col);
    };
  };
  v1::ManualSession session;
  {
    grpc::ClientContext ctx;
    v1::StartManualSessionRequest request;
    request.set_grid("xo.../...../.....|x..../...../.....");
    request.set_demonstrator("p07");
    ASSERT_TRUE(gateway.stub().StartManualSession(&ctx, request, &session).ok());
  }
  v1::ManualSession out;
  ASSERT_TRUE(command(session.name(), fetch("CUBE"), &out).ok());
  // The cube cannot go on level 1 yet: refused with the rule, nothing placed.
  grpc::Status s = command(session.name(), place(1, 0, 0), &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("place:"));
  ASSERT_TRUE(command(session.name(), place(0, 0, 0), &out).ok()) << out.last_message();
  ASSERT_TRUE(command(session.name(), fetch("CUBE"), &out).ok());
  ASSERT_TRUE(command(session.name(), place(1, 0, 0), &out).ok());
  ASSERT_TRUE(command(session.name(), fetch("CYLINDER"), &out).ok());
  ASSERT_TRUE(command(session.name(), place(0, 0, 1), &out).ok());
  EXPECT_EQ(out.state(), v1::ManualSession::SUBMITTED) << out.last_message();
  ASSERT_FALSE(out.demonstration().empty());
  EXPECT_EQ(out.actions_size(), 3);

  grpc::ClientContext ctx;
  v1::GetDemonstrationRequest get;
  get.set_name(out.demonstration());
  v1::Demonstration stored;
  ASSERT_TRUE(client_.stub().GetDemonstration(&ctx, get, &stored).ok());
  EXPECT_EQ(stored.source(), v1::AR_TABLET);
  EXPECT_EQ(stored.demonstrator(), "p07");
  EXPECT_EQ(stored.actions_size(), 3);
  EXPECT_EQ(stored.actions(1).level(), 1);
}

TEST_F(GatewayTest, AnEndedJobsLogIsResumableFromItsFileAndAnUnreadableOneIsDataLoss) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  v1::Job job;
  ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
  const std::vector<v1::JobEvent> all = gateway.Follow(job.name());
  ASSERT_GT(all.size(), 3u);
  ASSERT_EQ(gateway.Get(job.name()).state(), v1::Job::SUCCEEDED);

  auto stream = [&](int64_t after, std::vector<v1::JobEvent>* events) {
    grpc::ClientContext ctx;
    v1::StreamJobEventsRequest request;
    request.set_name(job.name());
    request.set_after_sequence(after);
    auto reader = gateway.stub().StreamJobEvents(&ctx, request);
    v1::JobEvent e;
    while (reader->Read(&e)) events->push_back(e);
    return reader->Finish();
  };
  // Resuming after the third event (poses left out) gives the rest of the non-pose events.
  std::vector<v1::JobEvent> rest;
  ASSERT_TRUE(stream(3, &rest).ok());
  std::vector<int64_t> want;
  for (const auto& e : all) {
    if (e.sequence() > 3 && !e.has_robot_pose()) want.push_back(e.sequence());
  }
  std::vector<int64_t> got;
  for (const auto& e : rest) got.push_back(e.sequence());
  EXPECT_EQ(got, want);

  // A damaged file: the stream fails naming it, and nothing is made up.
  const std::string log = dir_.File("jobs/1.events");
  std::filesystem::resize_file(log, std::filesystem::file_size(log) - 5);
  std::vector<v1::JobEvent> none;
  grpc::Status s = stream(0, &none);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_THAT(s.error_message(), HasSubstr(log));
  EXPECT_THAT(s.error_message(), HasSubstr("truncated"));
  EXPECT_TRUE(none.empty());
}

TEST_F(GatewayTest, ARestartClearsTheJobLogsOfTheEarlierRun) {
  {
    GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
    v1::Job job;
    ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
    gateway.Follow(job.name());
    ASSERT_TRUE(std::filesystem::exists(dir_.File("jobs/1.events")));
  }
  // The restarted gateway numbers its jobs from 1 again: jobs/1 must not be the old log.
  GatewayServer restarted(store_.address(), predictor_.address(), dir_.path());
  EXPECT_FALSE(std::filesystem::exists(dir_.File("jobs/1.events")));
}

TEST_F(GatewayTest, AnUnfinishedSessionBecomesADraftThatSurvivesARestartAndIsNeverSubmitted) {
  std::string name;
  {
    GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
    grpc::ClientContext ctx;
    v1::StartManualSessionRequest request;
    request.set_grid("xx.../...../.....");
    request.set_demonstrator("p03");
    v1::ManualSession session;
    ASSERT_TRUE(gateway.stub().StartManualSession(&ctx, request, &session).ok());
    name = session.name();
    grpc::ClientContext fetch_ctx;
    v1::SendManualCommandRequest fetch;
    fetch.set_session(name);
    fetch.mutable_fetch()->set_block("CUBE");
    ASSERT_TRUE(gateway.stub().SendManualCommand(&fetch_ctx, fetch, &session).ok());
    grpc::ClientContext place_ctx;
    v1::SendManualCommandRequest place;
    place.set_session(name);
    place.mutable_place()->set_col(1);
    ASSERT_TRUE(gateway.stub().SendManualCommand(&place_ctx, place, &session).ok());
    grpc::ClientContext end_ctx;
    v1::EndManualSessionRequest end;
    end.set_name(name);
    ASSERT_TRUE(gateway.stub().EndManualSession(&end_ctx, end, &session).ok());
    EXPECT_EQ(session.state(), v1::ManualSession::DRAFT);
  }
  GatewayServer restarted(store_.address(), predictor_.address(), dir_.path());
  grpc::ClientContext ctx;
  v1::GetManualSessionRequest get;
  get.set_name(name);
  v1::ManualSession draft;
  ASSERT_TRUE(restarted.stub().GetManualSession(&ctx, get, &draft).ok());
  EXPECT_EQ(draft.state(), v1::ManualSession::DRAFT);
  EXPECT_EQ(draft.actions_size(), 1);
  EXPECT_TRUE(draft.demonstration().empty());
  grpc::ClientContext list_ctx;
  v1::ListDemonstrationsRequest list;
  list.mutable_filter()->add_sources(v1::AR_TABLET);
  v1::ListDemonstrationsResponse demos;
  ASSERT_TRUE(client_.stub().ListDemonstrations(&list_ctx, list, &demos).ok());
  EXPECT_EQ(demos.demonstrations_size(), 0);
}

TEST_F(GatewayTest, TabletClientBuildsByHandAndWatchesAnAutonomousBuild) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path());
  tablet::TabletClient tablet({.address = gateway.address()});
  auto session = tablet.StartManual("xx.../...../.....", "p11");
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  auto fetched = tablet.Fetch(session->name(), "CUBE");
  ASSERT_TRUE(fetched.ok()) << fetched.status().ToString();
  auto refused = tablet.Place(session->name(), Cell{1, 0, 0});
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(tablet.Place(session->name(), Cell{0, 0, 1}).ok());
  ASSERT_TRUE(tablet.Fetch(session->name(), "CUBE", "robots/mobile-2").ok());
  auto done = tablet.Place(session->name(), Cell{0, 0, 0});
  ASSERT_TRUE(done.ok()) << done.status().ToString();
  EXPECT_EQ(done->state(), v1::ManualSession::SUBMITTED);

  ASSERT_TRUE(gateway.Reset().ok());
  int placed = 0;
  auto job = tablet.Build(unseen_, [&](const v1::JobEvent& e) {
    if (e.has_block() && e.block().kind() == v1::BlockEvent::PLACED) ++placed;
  });
  ASSERT_TRUE(job.ok()) << job.status().ToString();
  EXPECT_EQ(job->state(), v1::Job::SUCCEEDED) << job->error();
  EXPECT_EQ(placed, job->plan().steps_size());
  EXPECT_EQ(job->construction_grid(), unseen_);
}

TEST_F(GatewayTest, TheMapComesFromCameraFramesAndShowsTheBuiltStructure) {
  GatewayServer gateway(store_.address(), predictor_.address(), dir_.path(), /*camera=*/true);
  v1::Job job;
  ASSERT_TRUE(gateway.Build(unseen_, &job).ok());
  gateway.Follow(job.name());
  ASSERT_EQ(gateway.Get(job.name()).state(), v1::Job::SUCCEEDED);
  // Wait for a frame taken after the last placement.
  v1::TeamStatus status;
  std::set<std::string> seen_cells;
  auto built = Structure::ParseValid(WorkspaceSpec::Default(), unseen_);
  ASSERT_TRUE(built.ok());
  std::set<std::string> want;  // each column's top block: what the camera can see
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  for (int row = 0; row < spec.rows(); ++row) {
    for (int col = 0; col < spec.cols(); ++col) {
      for (int level = spec.levels() - 1; level >= 0; --level) {
        if (auto b = built->BlockAt({level, row, col})) {
          want.insert(std::to_string(level) + "," + std::to_string(row) + "," + std::to_string(col));
          break;
        }
      }
    }
  }
  // A frame is rendered and localised every 0.2 s or so; under ThreadSanitizer one takes about
  // 30 s, so the wait there is ten times as long.
#if defined(__SANITIZE_THREAD__)
  constexpr int kWaitSteps = 12000;
#else
  constexpr int kWaitSteps = 1200;
#endif
  for (int i = 0; i < kWaitSteps && seen_cells != want; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
    status = gateway.TeamState();
    seen_cells.clear();
    for (const auto& b : status.map().blocks()) {
      if (b.area() == v1::MapBlock::CONSTRUCTION && !b.stale() && b.has_placed_at()) {
        seen_cells.insert(std::to_string(b.placed_at().level()) + "," +
                          std::to_string(b.placed_at().row()) + "," +
                          std::to_string(b.placed_at().col()));
      }
    }
  }
  EXPECT_EQ(seen_cells, want);
  EXPECT_GT(status.map().frames(), 0);
  EXPECT_EQ(status.map().frames_rejected(), 0) << status.map().last_rejection();

  grpc::ClientContext ctx;
  v1::GetCameraFrameRequest request;
  request.set_annotate(true);
  v1::CameraFrame frame;
  ASSERT_TRUE(gateway.stub().GetCameraFrame(&ctx, request, &frame).ok());
  EXPECT_EQ(frame.width(), 1280);
  EXPECT_EQ(frame.png().substr(1, 3), "PNG");
}

// A gate a call passes only while it is open: a camera frame or a store call that takes as long
// as the test wants.
class Gate {
 public:
  void Close() {
    std::lock_guard lock(mu_);
    closed_ = true;
  }
  void Open() {
    {
      std::lock_guard lock(mu_);
      closed_ = false;
    }
    changed_.notify_all();
  }
  bool WaitUntilOneIsHeld(std::chrono::seconds limit) {
    std::unique_lock lock(mu_);
    return changed_.wait_for(lock, limit, [this] { return held_ > 0; });
  }
  void Pass() {
    std::unique_lock lock(mu_);
    ++held_;
    changed_.notify_all();
    changed_.wait(lock, [this] { return !closed_; });
    --held_;
  }

 private:
  std::mutex mu_;
  std::condition_variable changed_;
  bool closed_ = false;
  int held_ = 0;
};

// A MapSource whose Update passes a gate.
class GatedMap final : public gateway::MapSource {
 public:
  void Close() { gate_.Close(); }
  void Open() { gate_.Open(); }
  bool WaitUntilOneIsHeld(std::chrono::seconds limit) { return gate_.WaitUntilOneIsHeld(limit); }
  void Update(const robots::TeamStatus&, v1::WorkspaceMap* map) override {
    gate_.Pass();
    map->set_frames(map->frames() + 1);
  }
  StatusOr<v1::CameraFrame> Frame(const robots::TeamStatus&, bool) override {
    return Status::Unimplemented("no frames");
  }

 private:
  Gate gate_;
};

// A store whose Submit passes a gate. TeamControl submits a completed manual session under its
// state lock, so a closed gate holds that lock as long as the test wants.
class GatedSink final : public gateway::DemonstrationSink {
 public:
  Gate gate;
  StatusOr<std::string> Submit(const v1::SubmitDemonstrationRequest&) override {
    gate.Pass();
    return std::string("demonstrations/1");
  }
};

TEST(TeamControlTest, ResetWorkspaceTakesItsCameraFrameOutsideTheStateLock) {
  testing::TempDir dir;
  auto executor = robots::TeamExecutor::Create(robots::TeamConfig{.seed = 3});
  ASSERT_TRUE(executor.ok()) << executor.status().ToString();
  GatedMap map;
  gateway::TeamControl team({.data_dir = dir.path()}, std::move(*executor), nullptr, nullptr,
                            &map);
  ASSERT_TRUE(team.Start().ok());
  const int64_t frames_before = team.GetStatus().map().frames();

  map.Close();
  std::future<StatusOr<v1::TeamStatus>> reset =
      std::async(std::launch::async, [&] { return team.ResetWorkspace({}); });
  ASSERT_TRUE(map.WaitUntilOneIsHeld(std::chrono::seconds(30)));
  // With the frame held, status calls are answered (before, this waited for the frame).
  std::future<v1::TeamStatus> status =
      std::async(std::launch::async, [&] { return team.GetStatus(); });
  const bool answered = status.wait_for(std::chrono::seconds(30)) == std::future_status::ready;
  map.Open();
  EXPECT_TRUE(answered) << "GetStatus waited for ResetWorkspace's camera frame";
  StatusOr<v1::TeamStatus> after = reset.get();
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_GT(after->map().frames(), frames_before);  // a frame rendered after the reset
  status.get();
}

v1::SendManualCommandRequest FetchCommand(const std::string& session, const std::string& block) {
  v1::SendManualCommandRequest r;
  r.set_session(session);
  r.mutable_fetch()->set_block(block);
  return r;
}
v1::SendManualCommandRequest PlaceCommand(const std::string& session, const Cell& c) {
  v1::SendManualCommandRequest r;
  r.set_session(session);
  r.mutable_place()->set_level(c.level);
  r.mutable_place()->set_row(c.row);
  r.mutable_place()->set_col(c.col);
  return r;
}

// GetStatus answers from the snapshot published after the last step or command, so it does not
// wait while another call holds the state lock (here a store call, held as long as the test
// wants; in the soak it was the pacer's simulation steps, p99 3.2 s).
TEST(TeamControlTest, GetStatusAnswersFromTheSnapshotWhileTheStateLockIsHeld) {
  testing::TempDir dir;
  auto executor = robots::TeamExecutor::Create(robots::TeamConfig{.seed = 3});
  ASSERT_TRUE(executor.ok()) << executor.status().ToString();
  GatedSink store;
  gateway::TeamControl team({.speed = 1000, .tick = std::chrono::milliseconds(5),
                             .data_dir = dir.path()},
                            std::move(*executor), nullptr, &store, nullptr);
  ASSERT_TRUE(team.Start().ok());
  v1::StartManualSessionRequest start;
  start.set_grid("x..../...../.....");
  start.set_demonstrator("p01");
  StatusOr<v1::ManualSession> session = team.StartManualSession(start);
  ASSERT_TRUE(session.ok()) << session.status().ToString();
  StatusOr<v1::ManualSession> fetched =
      team.SendManualCommand(FetchCommand(session->name(), "CUBE"));
  ASSERT_TRUE(fetched.ok()) << fetched.status().ToString();
  const v1::TeamStatus before = team.GetStatus();
  EXPECT_EQ(before.construction_grid(), "...../...../.....");

  // The placement completes the structure: its submission holds the state lock.
  store.gate.Close();
  std::future<StatusOr<v1::ManualSession>> place = std::async(std::launch::async, [&] {
    return team.SendManualCommand(PlaceCommand(session->name(), Cell{0, 0, 0}));
  });
  ASSERT_TRUE(store.gate.WaitUntilOneIsHeld(std::chrono::seconds(30)));
  std::future<v1::TeamStatus> status =
      std::async(std::launch::async, [&] { return team.GetStatus(); });
  // Session reads take the sessions' own lock, not the state lock, either.
  std::future<std::pair<StatusOr<v1::ManualSession>, size_t>> read =
      std::async(std::launch::async, [&] {
        int64_t next = 0;
        return std::make_pair(team.GetManualSession(session->name()),
                              team.ListManualSessions(0, 10, &next).size());
      });
  const bool answered = status.wait_for(std::chrono::seconds(10)) == std::future_status::ready;
  const bool read_answered = read.wait_for(std::chrono::seconds(10)) == std::future_status::ready;
  store.gate.Open();
  ASSERT_TRUE(answered) << "GetStatus waited for the state lock";
  ASSERT_TRUE(read_answered) << "a session read waited for the state lock";
  auto [got, listed] = read.get();
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->state(), v1::ManualSession::ACTIVE);  // as before the unfinished command
  EXPECT_EQ(listed, 1u);
  // What it answered: the state before the unfinished command.
  EXPECT_EQ(status.get().construction_grid(), before.construction_grid());
  StatusOr<v1::ManualSession> placed = place.get();
  ASSERT_TRUE(placed.ok()) << placed.status().ToString();
  EXPECT_EQ(placed->state(), v1::ManualSession::SUBMITTED) << placed->last_message();
  // Once the command has returned, its result is in the snapshot.
  EXPECT_EQ(team.GetStatus().construction_grid(), "x..../...../.....");
}

// The snapshot follows the pacer's steps during a job and each command's result is in the next
// GetStatus; after the job the robots drive home (the pacer steps the homing too) and are IDLE.
TEST(TeamControlTest, TheSnapshotFollowsTheStepsAndEachCommand) {
  testing::TempDir dir;
  auto executor = robots::TeamExecutor::Create(robots::TeamConfig{.seed = 3});
  ASSERT_TRUE(executor.ok()) << executor.status().ToString();
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  gateway::TeamControl team({.speed = 200, .tick = std::chrono::milliseconds(5),
                             .data_dir = dir.path()},
                            std::move(*executor), nullptr, nullptr, nullptr);
  ASSERT_TRUE(team.Start().ok());
  v1::ExecutePlanRequest request;
  for (const Cell& c : {Cell{0, 0, 0}, Cell{0, 0, 1}, Cell{0, 1, 0}, Cell{0, 1, 1}}) {
    convert::ActionToProto(spec, Action{c, *spec.BlockByName("CUBE")},
                           request.mutable_plan()->add_steps()->mutable_action());
  }
  StatusOr<v1::Job> job = team.ExecutePlan(request);
  ASSERT_TRUE(job.ok()) << job.status().ToString();
  EXPECT_EQ(team.GetStatus().active_job(), job->name());
  // Poll while it runs: the robots' poses move from snapshot to snapshot.
  std::set<std::pair<double, double>> poses;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  v1::TeamStatus st = team.GetStatus();
  while (!st.active_job().empty() && std::chrono::steady_clock::now() < until) {
    poses.insert({st.robots(0).pose().x(), st.robots(0).pose().y()});
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    st = team.GetStatus();
  }
  EXPECT_GT(poses.size(), 10u);
  StatusOr<v1::Job> done = team.GetJob(job->name());
  ASSERT_TRUE(done.ok());
  ASSERT_EQ(done->state(), v1::Job::SUCCEEDED) << done->error();
  EXPECT_EQ(team.GetStatus().construction_grid(), "xx.../xx.../.....");
  // Home and idle, within 20 cm of home (where home itself is unreachable).
  bool home = false;
  while (!home && std::chrono::steady_clock::now() < until) {
    st = team.GetStatus();
    home = true;
    for (int r = 0; r < robots::kRobotCount; ++r) {
      const robots::Pose2 h = robots::RobotHome(r);
      home = home && st.robots(r).state() == v1::Robot::IDLE &&
             std::hypot(st.robots(r).pose().x() - h.x, st.robots(r).pose().y() - h.y) <= 0.201;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_TRUE(home) << st.ShortDebugString();

  // Each command's result is in the next GetStatus.
  EXPECT_TRUE(team.EmergencyStop("drill").emergency_stopped());
  EXPECT_TRUE(team.GetStatus().emergency_stopped());
  EXPECT_EQ(team.GetStatus().robots(2).state(), v1::Robot::STOPPED);
  EXPECT_FALSE(team.ClearEmergencyStop().emergency_stopped());
  EXPECT_FALSE(team.GetStatus().emergency_stopped());
  v1::ResetWorkspaceRequest reset;
  (*reset.mutable_material())["CUBE"] = 2;
  ASSERT_TRUE(team.ResetWorkspace(reset).ok());
  EXPECT_EQ(team.GetStatus().construction_grid(), "...../...../.....");
  EXPECT_EQ(team.GetStatus().material().available().at("CUBE"), 2);
  v1::RestockRequest restock;
  (*restock.mutable_material())["CUBE"] = 3;
  ASSERT_TRUE(team.Restock(restock).ok());
  EXPECT_EQ(team.GetStatus().material().available().at("CUBE"), 5);
  v1::InjectFaultRequest fault;
  fault.set_robot("robots/mobile-2");
  ASSERT_TRUE(team.InjectFault(fault).ok());
  EXPECT_EQ(team.GetStatus().robots(1).state(), v1::Robot::FAULT);
}

v1::Job LogJob(const gateway::JobLog& log) {
  v1::Job job;
  job.set_name(log.NextName());
  job.set_state(v1::Job::RUNNING);
  return job;
}

// The job log alone: events numbered from 1 and stamped, a stream resumed after a sequence, an
// ended job's log read back from its file.
TEST(JobLogTest, EventsAreNumberedFromOneAndAnEndedLogIsReadFromItsFile) {
  testing::TempDir dir;
  gateway::JobLog log(dir.path(), /*max_kept=*/10);
  ASSERT_TRUE(log.Open().ok());
  const v1::Job job = LogJob(log);
  ASSERT_EQ(job.name(), "jobs/1");
  ASSERT_TRUE(log.Add(job).ok());
  for (int i = 0; i < 3; ++i) log.Append(job.name(), v1::JobEvent(), "grid " + std::to_string(i));
  std::vector<v1::JobEvent> events;
  StatusOr<bool> more = log.WaitForEvents(job.name(), 1, &events, std::chrono::steady_clock::now());
  ASSERT_TRUE(more.ok());
  EXPECT_TRUE(*more);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].sequence(), 2);
  EXPECT_EQ(events[0].job(), "jobs/1");
  EXPECT_EQ(events[1].construction_grid(), "grid 2");
  EXPECT_GT(events[1].time().seconds(), 0);

  log.End(job.name());
  EXPECT_TRUE(std::filesystem::exists(dir.File("jobs/1.events")));
  log.Append(job.name(), v1::JobEvent(), "late");  // an ended job's log takes no more
  more = log.WaitForEvents(job.name(), 0, &events,
                           std::chrono::steady_clock::now() + std::chrono::hours(1));
  ASSERT_TRUE(more.ok()) << more.status().ToString();
  EXPECT_FALSE(*more);
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[2].sequence(), 3);
}

TEST(JobLogTest, AJobThatCouldNotStartGivesItsIdBackAndOnlyTheNewestAreKept) {
  testing::TempDir dir;
  gateway::JobLog log(dir.path(), /*max_kept=*/2);
  ASSERT_TRUE(log.Open().ok());
  v1::Job failed = LogJob(log);
  ASSERT_TRUE(log.Add(failed).ok());
  log.Discard(failed.name());
  EXPECT_EQ(log.Get(failed.name()).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(log.NextName(), "jobs/1");
  for (int i = 0; i < 3; ++i) {
    v1::Job job = LogJob(log);
    job.add_tasks()->set_index(0);
    ASSERT_TRUE(log.Add(job).ok());
    log.DropOldest(/*active=*/job.name());
  }
  int64_t next = 0;
  std::vector<v1::Job> listed = log.List(0, 10, &next);
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[0].name(), "jobs/3");
  EXPECT_EQ(listed[1].name(), "jobs/2");
  EXPECT_EQ(listed[0].tasks_size(), 0);  // listings leave the tasks to Get
  EXPECT_EQ(log.Get("jobs/3")->tasks_size(), 1);
  EXPECT_EQ(log.Get("jobs/1").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(log.Get("job/3").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace robotteam
