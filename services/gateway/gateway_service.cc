#include "services/gateway/gateway_service.h"

#include <thread>

#include "services/common/convert.h"

namespace robotteam::gateway {
namespace {

using server::ToGrpc;

// Page size and token of a List call; INVALID_ARGUMENT naming the field.
Status PageOf(int page_size, const std::string& token, int* limit, int64_t* after) {
  RT_RETURN_IF_ERROR(server::ValidatePageSize("page_size", page_size));
  *limit = server::EffectivePageSize(page_size);
  StatusOr<int64_t> parsed = convert::ParsePageToken(token);
  if (!parsed.ok()) return parsed.status();
  *after = *parsed;
  return Status::Ok();
}

// Copies a StatusOr's value into *out or returns its error.
template <typename T>
grpc::Status Answer(StatusOr<T> result, T* out) {
  if (!result.ok()) return ToGrpc(result.status());
  *out = std::move(*result);
  return grpc::Status::OK;
}

}  // namespace

PredictorPlanSource::PredictorPlanSource(server::ChannelOptions options,
                                         std::chrono::milliseconds timeout)
    : options_(std::move(options)),
      timeout_(timeout),
      channel_(server::MakeChannel(options_)),
      stub_(v1::Predictor::NewStub(channel_)) {}

StatusOr<v1::Plan> PredictorPlanSource::Plan(const v1::PlanRequest& request) {
  // A predictor restarting is unreachable for a moment: a Plan is read-only, so it is tried
  // again for up to kRetryWindow (within the deadline) before the Build fails; nothing has
  // moved by then. The retries wait for the channel to connect (wait_for_ready) until the
  // window ends, after resetting its reconnect backoff so that it tries at once.
  constexpr auto kRetryWindow = std::chrono::milliseconds(4000);
  constexpr auto kRetryPause = std::chrono::milliseconds(250);
  const auto start = std::chrono::system_clock::now();
  const auto deadline = start + timeout_;
  const auto window_end = std::min(deadline, start + kRetryWindow);
  Status unreachable;
  for (int attempt = 0;; ++attempt) {
    grpc::ClientContext ctx;
    server::PrepareContext(&ctx, options_, timeout_);
    ctx.set_deadline(attempt == 0 ? deadline : window_end);
    ctx.set_wait_for_ready(attempt > 0);
    v1::PlanResponse response;
    grpc::Status s = stub_->Plan(&ctx, request, &response);
    if (s.ok()) return response.plan();
    const auto now = std::chrono::system_clock::now();
    const bool waited_out = attempt > 0 && s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
    if (s.error_code() == grpc::StatusCode::UNAVAILABLE) unreachable = server::FromGrpc(s);
    if ((s.error_code() != grpc::StatusCode::UNAVAILABLE && !waited_out) ||
        now + kRetryPause >= window_end) {
      if (unreachable.ok()) return server::FromGrpc(s);
      const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(now - start).count();
      return unreachable.WithContext("Plan at " + options_.address + " (unreachable for " +
                                     std::to_string(ms) + " ms)");
    }
    std::this_thread::sleep_for(kRetryPause);
    grpc::experimental::ChannelResetConnectionBackoff(channel_.get());
  }
}

StatusOr<std::string> StoreSink::Submit(const v1::SubmitDemonstrationRequest& request) {
  StatusOr<v1::Demonstration> stored = store_.SubmitDemonstration(request);
  if (!stored.ok()) return stored.status();
  return stored->name();
}

GatewayService::GatewayService(TeamControl& team, const server::Authorizer& auth)
    : team_(team), auth_(auth) {}

grpc::Status GatewayService::Build(grpc::ServerContext* ctx, const v1::BuildRequest* request,
                                   v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "Build");
  return Answer(team_.Build(*request), out);
}

grpc::Status GatewayService::ExecutePlan(grpc::ServerContext* ctx,
                                         const v1::ExecutePlanRequest* request, v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ExecutePlan");
  return Answer(team_.ExecutePlan(*request), out);
}

grpc::Status GatewayService::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* request,
                                    v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "GetJob");
  return Answer(team_.GetJob(request->name()), out);
}

grpc::Status GatewayService::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* request,
                                      v1::ListJobsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ListJobs");
  int limit = 0;
  int64_t after = 0, next = 0;
  if (Status s = PageOf(request->page_size(), request->page_token(), &limit, &after); !s.ok()) {
    return ToGrpc(s);
  }
  for (auto& job : team_.ListJobs(after, limit, &next)) *out->add_jobs() = std::move(job);
  out->set_next_page_token(convert::MakePageToken(next));
  return grpc::Status::OK;
}

grpc::Status GatewayService::StreamJobEvents(grpc::ServerContext* ctx,
                                             const v1::StreamJobEventsRequest* request,
                                             grpc::ServerWriter<v1::JobEvent>* writer) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "StreamJobEvents");
  RT_ADMIT_STREAM(auth_, ctx, "StreamJobEvents");
  if (request->after_sequence() < 0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "after_sequence: negative");
  }
  if (StatusOr<v1::Job> job = team_.GetJob(request->name()); !job.ok()) {
    return ToGrpc(job.status());
  }
  int64_t after = request->after_sequence();
  std::vector<v1::JobEvent> events;
  while (true) {
    // Wake at least every 200 ms to notice a client that went away.
    StatusOr<bool> more = team_.WaitForEvents(
        request->name(), after, &events,
        std::chrono::steady_clock::now() + std::chrono::milliseconds(200));
    if (!more.ok()) return ToGrpc(more.status());
    for (const v1::JobEvent& e : events) {
      after = e.sequence();
      if (e.has_robot_pose() && !request->include_poses()) continue;
      if (!writer->Write(e)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    }
    if (!*more) return grpc::Status::OK;
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  }
}

grpc::Status GatewayService::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* request,
                                       v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "CancelJob");
  return Answer(team_.Cancel(request->name()), out);
}

grpc::Status GatewayService::PauseJob(grpc::ServerContext* ctx, const v1::PauseJobRequest* request,
                                      v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "PauseJob");
  return Answer(team_.Pause(request->name()), out);
}

grpc::Status GatewayService::ResumeJob(grpc::ServerContext* ctx, const v1::ResumeJobRequest* request,
                                       v1::Job* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ResumeJob");
  return Answer(team_.Resume(request->name()), out);
}

grpc::Status GatewayService::EmergencyStop(grpc::ServerContext* ctx,
                                           const v1::EmergencyStopRequest* request,
                                           v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "EmergencyStop");
  *out = team_.EmergencyStop(request->reason());
  return grpc::Status::OK;
}

grpc::Status GatewayService::ClearEmergencyStop(grpc::ServerContext* ctx,
                                                const v1::ClearEmergencyStopRequest*,
                                                v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ClearEmergencyStop");
  *out = team_.ClearEmergencyStop();
  return grpc::Status::OK;
}

grpc::Status GatewayService::GetStatus(grpc::ServerContext* ctx, const v1::GetStatusRequest*,
                                       v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "GetStatus");
  *out = team_.GetStatus();
  return grpc::Status::OK;
}

grpc::Status GatewayService::GetCameraFrame(grpc::ServerContext* ctx,
                                            const v1::GetCameraFrameRequest* request,
                                            v1::CameraFrame* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "GetCameraFrame");
  return Answer(team_.CameraFrame(request->annotate()), out);
}

grpc::Status GatewayService::ResetWorkspace(grpc::ServerContext* ctx,
                                            const v1::ResetWorkspaceRequest* request,
                                            v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ResetWorkspace");
  return Answer(team_.ResetWorkspace(*request), out);
}

grpc::Status GatewayService::Restock(grpc::ServerContext* ctx, const v1::RestockRequest* request,
                                     v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "Restock");
  return Answer(team_.Restock(*request), out);
}

grpc::Status GatewayService::InjectFault(grpc::ServerContext* ctx,
                                         const v1::InjectFaultRequest* request,
                                         v1::TeamStatus* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "InjectFault");
  return Answer(team_.InjectFault(*request), out);
}

grpc::Status GatewayService::StartManualSession(grpc::ServerContext* ctx,
                                                const v1::StartManualSessionRequest* request,
                                                v1::ManualSession* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "StartManualSession");
  return Answer(team_.StartManualSession(*request), out);
}

grpc::Status GatewayService::SendManualCommand(grpc::ServerContext* ctx,
                                               const v1::SendManualCommandRequest* request,
                                               v1::ManualSession* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "SendManualCommand");
  return Answer(team_.SendManualCommand(*request), out);
}

grpc::Status GatewayService::GetManualSession(grpc::ServerContext* ctx,
                                              const v1::GetManualSessionRequest* request,
                                              v1::ManualSession* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "GetManualSession");
  return Answer(team_.GetManualSession(request->name()), out);
}

grpc::Status GatewayService::ListManualSessions(grpc::ServerContext* ctx,
                                                const v1::ListManualSessionsRequest* request,
                                                v1::ListManualSessionsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "ListManualSessions");
  int limit = 0;
  int64_t after = 0, next = 0;
  if (Status s = PageOf(request->page_size(), request->page_token(), &limit, &after); !s.ok()) {
    return ToGrpc(s);
  }
  for (auto& s : team_.ListManualSessions(after, limit, &next)) *out->add_sessions() = std::move(s);
  out->set_next_page_token(convert::MakePageToken(next));
  return grpc::Status::OK;
}

grpc::Status GatewayService::EndManualSession(grpc::ServerContext* ctx,
                                              const v1::EndManualSessionRequest* request,
                                              v1::ManualSession* out) {
  RT_AUTHORIZE(auth_, ctx, v1::RobotGateway, "EndManualSession");
  return Answer(team_.EndManualSession(request->name()), out);
}

}  // namespace robotteam::gateway
