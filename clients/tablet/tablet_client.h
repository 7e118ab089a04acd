// The AR tablet's client logic (the Android app itself is out of scope): what a person does on
// the tablet, as calls to the robot gateway.
//
//   TabletClient tablet({.address = "127.0.0.1:50054", .token = token});
//   StatusOr<v1::ManualSession> s = tablet.StartManual("xx.../...../.....", "p07");
//   tablet.Fetch(s->name(), "CUBE");                  // a mobile robot brings a cube
//   tablet.Place(s->name(), Cell{0, 0, 0});           // the arm puts it down; recorded
//   ...                                               // complete: stored as a demonstration
//
//   // Autonomous mode: send the final structure and watch the team build it.
//   StatusOr<v1::Job> job = tablet.Build(grid, [](const v1::JobEvent& e) { Draw(e); });
//
// Every call has the options' deadline (Build's watch lasts until the job ends). Errors are the
// gateway's status, translated (INVALID_ARGUMENT with the rule broken, FAILED_PRECONDITION, ...).
// Thread-compatible: one TabletClient per thread, or external locking.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "core/status.h"
#include "core/workspace.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "services/common/client.h"

namespace robotteam::tablet {

class TabletClient {
 public:
  explicit TabletClient(server::ChannelOptions options,
                        std::chrono::milliseconds timeout = std::chrono::seconds(30));

  // Manual mode.
  [[nodiscard]] StatusOr<v1::ManualSession> StartManual(const std::string& grid,
                                                        const std::string& demonstrator);
  // `robot` "" lets the gateway choose.
  [[nodiscard]] StatusOr<v1::ManualSession> Fetch(const std::string& session,
                                                  const std::string& block,
                                                  const std::string& robot = "");
  [[nodiscard]] StatusOr<v1::ManualSession> Place(const std::string& session, const Cell& cell);
  [[nodiscard]] StatusOr<v1::ManualSession> End(const std::string& session);

  // Autonomous mode: asks the gateway to build `grid` (planned by the predictor) and calls
  // `on_event` for each event of the job until it ends; returns the ended job.
  [[nodiscard]] StatusOr<v1::Job> Build(const std::string& grid,
                                        const std::function<void(const v1::JobEvent&)>& on_event,
                                        const std::string& demonstrator = "");
  [[nodiscard]] StatusOr<v1::TeamStatus> Status();

 private:
  void Prepare(grpc::ClientContext* ctx) const;

  server::ChannelOptions options_;
  std::chrono::milliseconds timeout_;
  std::unique_ptr<v1::RobotGateway::Stub> stub_;
};

}  // namespace robotteam::tablet
