// robotsim: the robot simulator as a process of its own. It serves the RobotCell protocol
// (robotcell.proto) over a simulated cell, two mobile robots and the arm, so that a gateway
// started with --robot-cell ADDRESS drives robots in another process exactly as it drives the
// ones it simulates itself; a driver bridging to real hardware serves the same protocol.
//
//   robotsim --listen 127.0.0.1:50055
//   gateway --robot-cell 127.0.0.1:50055 ...
#include <CLI/CLI.hpp>
#include <memory>

#include "services/common/service_main.h"
#include "services/robotsim/robotsim_service.h"

namespace robotteam {
namespace {

class RobotSim : public server::Service {
 public:
  void AddFlags(server::ServiceFlags&) override {}

  server::StartResult Setup(server::ServiceHost& host) override {
    service_ = std::make_unique<robotsim::RobotSimService>(robots::SimTiming{}, robots::ArmConfig{},
                                                           host.authorizer());
    host.AddService(service_.get(), v1::RobotCell::service_full_name());
    return std::nullopt;
  }

 private:
  std::unique_ptr<robotsim::RobotSimService> service_;
};

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) {
  robotteam::RobotSim service;
  return robotteam::server::RunService(
      argc, argv,
      {.name = "robotsim",
       .env_prefix = "ROBOTSIM",
       .description = "robotsim: a simulated robot cell (two mobile robots, the arm) that a "
                      "gateway drives over the RobotCell protocol",
       .default_listen = "127.0.0.1:50055"},
      service);
}
