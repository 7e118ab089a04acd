// gateway: the RobotGateway service over the robot team (core/robots), simulated in process or
// driven in another process over the RobotCell protocol (--robot-cell), planning through the
// predictor and recording manual builds in the store.
//
//   gateway --store 127.0.0.1:50051 --predictor 127.0.0.1:50053 --listen 127.0.0.1:50054
//           [--robot-cell 127.0.0.1:50055]
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <map>

#include "services/common/service_main.h"
#include "services/common/store_client.h"
#include "services/gateway/camera_map.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/team_control.h"
#include "services/robotsim/remote_cell.h"

namespace robotteam {
namespace {

class Gateway : public server::Service {
 public:
  void AddFlags(server::ServiceFlags& flags) override {
    flags.AddPeer("store", "Demonstration store", &store_options_);
    flags.AddPeer("predictor", "Predictor", &predictor_options_);
    flags.AddPeer("robot-cell",
                  "Robot cell in another process (robotsim, or a bridge to hardware); empty: the "
                  "team is simulated in this process;",
                  &cell_options_);
    flags.Add("tls-ca-out", store_options_.tls_ca_file,
              "CA bundle to verify the store and predictor (TLS)");
    flags.Add("speed", team_options_.speed, "Simulated seconds per wall-clock second")
        ->check(CLI::Range(0.1, 100000.0))
        ->capture_default_str();
    flags.Add("seed", team_options_.layout_seed, "Seed of the material layout")
        ->capture_default_str();
    flags.Add("data-dir", team_options_.data_dir, "Manual sessions (created if missing)")
        ->capture_default_str();
    flags.Add("fault", faults_,
              "Fail this mobile robot at its first task (mobile-1, mobile-2); for drills");
    flags.Add("camera", camera_,
              "Where the map comes from: sim (frames rendered from the simulation), none (the "
              "simulation's ground truth), or an OpenCV VideoCapture device, file or URL")
        ->capture_default_str();
    flags.Add("calibration", camera_options_.calibration,
              "OpenCV YAML calibration of a real camera");
    flags.Add("supply", supply_,
              "Who refills the material area during a build: automatic (the simulated supply) or "
              "operator (rtctl restock, as in a real cell)")
        ->check(CLI::IsMember({"automatic", "operator"}))
        ->capture_default_str();
  }

  server::StartResult Setup(server::ServiceHost& host) override {
    predictor_options_.tls_ca_file = store_options_.tls_ca_file;
    StatusOr<std::unique_ptr<robots::TeamExecutor>> executor = MakeTeam();
    if (!executor.ok()) return server::StartError{"cannot set up the robot team", executor.status()};
    for (const std::string& robot : faults_) {
      const int index = robot == "mobile-1" || robot == "robots/mobile-1"   ? 0
                        : robot == "mobile-2" || robot == "robots/mobile-2" ? 1
                                                                            : -1;
      if (Status s = (*executor)->InjectFault(index, robots::FaultTiming::kAtNextTask); !s.ok()) {
        return server::StartError{"--fault " + robot, s, 2};
      }
    }
    if (camera_ != "none") {
      if (camera_ != "sim") camera_options_.device = camera_;
      StatusOr<std::unique_ptr<gateway::CameraMap>> created =
          gateway::CameraMap::Create(WorkspaceSpec::Default(), camera_options_);
      if (!created.ok()) return server::StartError{"--camera " + camera_, created.status()};
      camera_map_ = std::move(*created);
    }
    store_ = std::make_unique<server::StoreClient>(store_options_);
    sink_ = std::make_unique<gateway::StoreSink>(*store_);
    planner_ = std::make_unique<gateway::PredictorPlanSource>(predictor_options_);
    team_ = std::make_unique<gateway::TeamControl>(team_options_, std::move(*executor),
                                                   planner_.get(), sink_.get(), camera_map_.get());
    if (Status s = team_->Start(); !s.ok()) return server::StartError{"cannot start", s};
    service_ = std::make_unique<gateway::GatewayService>(*team_, host.authorizer());
    host.AddService(service_.get(), v1::RobotGateway::service_full_name());
    host.metrics().AddGauges("robotteam_gateway_builds", "Builds kept, by state", "state",
                             [team = team_.get()] { return BuildsByState(*team); });
    host.metrics().AddGauges("robotteam_gateway_robots", "Robots, by state", "state",
                             [team = team_.get()] { return RobotsByState(*team); });
    host.OnShutdown([team = team_.get()] { team->Shutdown(); });
    return std::nullopt;
  }

  void Serving(server::ServiceHost&) override {
    spdlog::info("store {}, predictor {}, simulated at {}x", store_options_.address,
                 predictor_options_.address, team_options_.speed);
  }

 private:
  // Every state is reported, 0 included, so that an alert on FAILED or FAULT has a series
  // before the first one happens.
  static std::map<std::string, double> BuildsByState(const gateway::TeamControl& team) {
    std::map<std::string, double> by_state = server::ZeroPerValue(v1::Job::State_descriptor());
    server::ForEachListed(
        [&](int64_t after, int limit, int64_t* next) { return team.ListJobs(after, limit, next); },
        [&](const v1::Job& j) {
          ++by_state[v1::Job::State_Name(j.state())];
          return true;
        });
    return by_state;
  }
  static std::map<std::string, double> RobotsByState(const gateway::TeamControl& team) {
    std::map<std::string, double> by_state = server::ZeroPerValue(v1::Robot::State_descriptor());
    const v1::TeamStatus status = team.GetStatus();
    for (const v1::Robot& r : status.robots()) ++by_state[v1::Robot::State_Name(r.state())];
    return by_state;
  }

  StatusOr<std::unique_ptr<robots::TeamExecutor>> MakeTeam() const {
    robots::TeamConfig config;
    config.seed = team_options_.layout_seed;
    config.supply.mode =
        supply_ == "operator" ? robots::SupplyMode::kOperator : robots::SupplyMode::kAutomatic;
    std::unique_ptr<robots::RobotCell> cell;  // nullptr: simulated in process
    if (!cell_options_.address.empty()) cell = std::make_unique<robotsim::RemoteCell>(cell_options_);
    return robots::TeamExecutor::Create(config, std::move(cell));
  }

  server::ChannelOptions store_options_{.address = "127.0.0.1:50051"};
  server::ChannelOptions predictor_options_{.address = "127.0.0.1:50053"};
  server::ChannelOptions cell_options_;
  gateway::TeamControlOptions team_options_;
  std::vector<std::string> faults_;
  std::string camera_ = "sim";
  std::string supply_ = "automatic";
  gateway::CameraMapOptions camera_options_;
  std::unique_ptr<gateway::CameraMap> camera_map_;
  std::unique_ptr<server::StoreClient> store_;
  std::unique_ptr<gateway::StoreSink> sink_;
  std::unique_ptr<gateway::PredictorPlanSource> planner_;
  std::unique_ptr<gateway::TeamControl> team_;
  std::unique_ptr<gateway::GatewayService> service_;
};

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) {
  robotteam::Gateway service;
  return robotteam::server::RunService(
      argc, argv,
      {.name = "gateway",
       .env_prefix = "GATEWAY",
       .description =
           "gateway: the robot team (simulated), its jobs, manual mode and the workspace map",
       .default_listen = "127.0.0.1:50054"},
      service);
}
