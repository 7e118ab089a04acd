// The RobotGateway gRPC service: the edge between robotteam.v1.RobotGateway and TeamControl,
// plus the production PlanSource (the predictor over gRPC) and DemonstrationSink (the store).
//
//   PredictorPlanSource planner(predictor_channel_options);
//   StoreSink sink(store_client);
//   TeamControl team(options, std::move(executor), &planner, &sink, /*map=*/nullptr);
//   GatewayService service(team, host.authorizer());
//
// Thread safety: the handlers run on many threads; TeamControl serialises what it must.
#pragma once

#include <memory>

#include "robotteam/v1/gateway.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/gateway/team_control.h"

namespace robotteam::gateway {

// Plans from the predictor service; every call has `timeout` as its deadline. An unreachable
// predictor is tried again for up to 4 s (a restart), then fails the Build with UNAVAILABLE
// naming its address (or DEADLINE_EXCEEDED).
class PredictorPlanSource final : public PlanSource {
 public:
  explicit PredictorPlanSource(server::ChannelOptions options,
                               std::chrono::milliseconds timeout = std::chrono::seconds(10));
  StatusOr<v1::Plan> Plan(const v1::PlanRequest& request) override;

 private:
  server::ChannelOptions options_;
  std::chrono::milliseconds timeout_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Predictor::Stub> stub_;
};

class StoreSink final : public DemonstrationSink {
 public:
  explicit StoreSink(const server::StoreClient& store) : store_(store) {}
  StatusOr<std::string> Submit(const v1::SubmitDemonstrationRequest& request) override;

 private:
  const server::StoreClient& store_;
};

class GatewayService final : public v1::RobotGateway::Service {
 public:
  GatewayService(TeamControl& team, const server::Authorizer& auth);

  grpc::Status Build(grpc::ServerContext*, const v1::BuildRequest*, v1::Job*) override;
  grpc::Status ExecutePlan(grpc::ServerContext*, const v1::ExecutePlanRequest*, v1::Job*) override;
  grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest*, v1::Job*) override;
  grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest*,
                        v1::ListJobsResponse*) override;
  grpc::Status StreamJobEvents(grpc::ServerContext*, const v1::StreamJobEventsRequest*,
                               grpc::ServerWriter<v1::JobEvent>*) override;
  grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest*, v1::Job*) override;
  grpc::Status PauseJob(grpc::ServerContext*, const v1::PauseJobRequest*, v1::Job*) override;
  grpc::Status ResumeJob(grpc::ServerContext*, const v1::ResumeJobRequest*, v1::Job*) override;
  grpc::Status EmergencyStop(grpc::ServerContext*, const v1::EmergencyStopRequest*,
                             v1::TeamStatus*) override;
  grpc::Status ClearEmergencyStop(grpc::ServerContext*, const v1::ClearEmergencyStopRequest*,
                                  v1::TeamStatus*) override;
  grpc::Status GetStatus(grpc::ServerContext*, const v1::GetStatusRequest*,
                         v1::TeamStatus*) override;
  grpc::Status GetCameraFrame(grpc::ServerContext*, const v1::GetCameraFrameRequest*,
                              v1::CameraFrame*) override;
  grpc::Status ResetWorkspace(grpc::ServerContext*, const v1::ResetWorkspaceRequest*,
                              v1::TeamStatus*) override;
  grpc::Status Restock(grpc::ServerContext*, const v1::RestockRequest*,
                       v1::TeamStatus*) override;
  grpc::Status InjectFault(grpc::ServerContext*, const v1::InjectFaultRequest*,
                           v1::TeamStatus*) override;
  grpc::Status StartManualSession(grpc::ServerContext*, const v1::StartManualSessionRequest*,
                                  v1::ManualSession*) override;
  grpc::Status SendManualCommand(grpc::ServerContext*, const v1::SendManualCommandRequest*,
                                 v1::ManualSession*) override;
  grpc::Status GetManualSession(grpc::ServerContext*, const v1::GetManualSessionRequest*,
                                v1::ManualSession*) override;
  grpc::Status ListManualSessions(grpc::ServerContext*, const v1::ListManualSessionsRequest*,
                                  v1::ListManualSessionsResponse*) override;
  grpc::Status EndManualSession(grpc::ServerContext*, const v1::EndManualSessionRequest*,
                                v1::ManualSession*) override;

 private:
  TeamControl& team_;
  const server::Authorizer& auth_;
};

}  // namespace robotteam::gateway
