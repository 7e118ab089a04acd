// gateway: the RobotGateway service over the simulated robot team (core/robots), planning
// through the predictor and recording manual builds in the store.
//
//   gateway --store 127.0.0.1:50051 --predictor 127.0.0.1:50053 --listen 127.0.0.1:50054
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/gateway/camera_map.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/team_control.h"

int main(int argc, char** argv) {
  using namespace robotteam;
  server::BlockTerminationSignals();
  server::LimitMallocArenas();

  CLI::App app{"gateway: the robot team (simulated), its jobs, manual mode and the workspace map"};
  server::ServerOptions options;
  options.listen = "127.0.0.1:50054";
  server::AddServerFlags(app, "GATEWAY", &options);
  server::ChannelOptions store_options{.address = "127.0.0.1:50051"};
  server::ChannelOptions predictor_options{.address = "127.0.0.1:50053"};
  gateway::TeamControlOptions team_options;
  std::vector<std::string> faults;
  std::string camera = "sim";
  gateway::CameraMapOptions camera_options;
  server::AddPeerFlags(app, "GATEWAY", "store", "Demonstration store", &store_options);
  server::AddPeerFlags(app, "GATEWAY", "predictor", "Predictor", &predictor_options);
  app.add_option("--tls-ca-out", store_options.tls_ca_file,
                 "CA bundle to verify the store and predictor (TLS)")
      ->envname(server::EnvName("GATEWAY", "tls_ca_out"));
  app.add_option("--speed", team_options.speed, "Simulated seconds per wall-clock second")
      ->envname(server::EnvName("GATEWAY", "speed"))->check(CLI::Range(0.1, 100000.0))
      ->capture_default_str();
  app.add_option("--seed", team_options.layout_seed, "Seed of the material layout")
      ->envname(server::EnvName("GATEWAY", "seed"))->capture_default_str();
  app.add_option("--data-dir", team_options.data_dir, "Manual sessions (created if missing)")
      ->envname(server::EnvName("GATEWAY", "data_dir"))->capture_default_str();
  app.add_option("--fault", faults,
                 "Fail this mobile robot at its first task (mobile-1, mobile-2); for drills")
      ->envname(server::EnvName("GATEWAY", "fault"));
  app.add_option("--camera", camera,
                 "Where the map comes from: sim (frames rendered from the simulation), none (the "
                 "simulation's ground truth), or an OpenCV VideoCapture device, file or URL")
      ->envname(server::EnvName("GATEWAY", "camera"))->capture_default_str();
  app.add_option("--calibration", camera_options.calibration,
                 "OpenCV YAML calibration of a real camera")
      ->envname(server::EnvName("GATEWAY", "calibration"));
  std::string supply = "automatic";
  app.add_option("--supply", supply,
                 "Who refills the material area during a build: automatic (the simulated "
                 "supply) or operator (rtctl restock, as in a real cell)")
      ->envname(server::EnvName("GATEWAY", "supply"))
      ->check(CLI::IsMember({"automatic", "operator"}))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  predictor_options.tls_ca_file = store_options.tls_ca_file;

  if (Status s = server::InitLogging("gateway", options.log_format, options.log_level); !s.ok()) {
    fprintf(stderr, "gateway: %s\n", s.ToString().c_str());
    return 2;
  }
  robots::TeamConfig team_config;
  team_config.seed = team_options.layout_seed;
  team_config.supply.mode =
      supply == "operator" ? robots::SupplyMode::kOperator : robots::SupplyMode::kAutomatic;
  StatusOr<std::unique_ptr<robots::TeamExecutor>> executor = robots::TeamExecutor::Create(team_config);
  if (!executor.ok()) {
    spdlog::error("cannot set up the robot team: {}", executor.status().ToString());
    return 1;
  }
  for (const std::string& robot : faults) {
    const int index = robot == "mobile-1" || robot == "robots/mobile-1" ? 0
                      : robot == "mobile-2" || robot == "robots/mobile-2" ? 1 : -1;
    if (Status s = (*executor)->InjectFault(index, robots::FaultTiming::kAtNextTask); !s.ok()) {
      spdlog::error("--fault {}: {}", robot, s.ToString());
      return 2;
    }
  }
  server::StoreClient store(store_options);
  gateway::StoreSink sink(store);
  gateway::PredictorPlanSource planner(predictor_options);
  std::unique_ptr<gateway::CameraMap> camera_map;
  if (camera != "none") {
    if (camera != "sim") camera_options.device = camera;
    StatusOr<std::unique_ptr<gateway::CameraMap>> created =
        gateway::CameraMap::Create(WorkspaceSpec::Default(), camera_options);
    if (!created.ok()) {
      spdlog::error("--camera {}: {}", camera, created.status().ToString());
      return 1;
    }
    camera_map = std::move(*created);
  }
  gateway::TeamControl team(team_options, std::move(*executor), &planner, &sink, camera_map.get());
  if (Status s = team.Start(); !s.ok()) {
    spdlog::error("cannot start: {}", s.ToString());
    return 1;
  }
  server::ServiceHost host("gateway", options);
  gateway::GatewayService service(team, host.authorizer());
  host.AddService(&service, v1::RobotGateway::service_full_name());
  host.OnShutdown([&team] { team.Shutdown(); });
  if (Status s = host.Start(); !s.ok()) {
    spdlog::error("cannot start: {}", s.ToString());
    return 1;
  }
  spdlog::info("store {}, predictor {}, simulated at {}x", store_options.address,
               predictor_options.address, team_options.speed);
  server::WaitForTerminationSignal(host);
  return 0;
}
