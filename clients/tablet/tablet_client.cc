#include "clients/tablet/tablet_client.h"

#include "services/common/server.h"

namespace robotteam::tablet {
namespace {

template <typename T>
StatusOr<T> Result(const grpc::Status& s, T&& value, const char* call) {
  if (!s.ok()) return server::FromGrpc(s).WithContext(call);
  return std::move(value);
}

}  // namespace

TabletClient::TabletClient(server::ChannelOptions options, std::chrono::milliseconds timeout)
    : options_(std::move(options)),
      timeout_(timeout),
      stub_(v1::RobotGateway::NewStub(server::MakeChannel(options_))) {}

void TabletClient::Prepare(grpc::ClientContext* ctx) const {
  server::PrepareContext(ctx, options_, timeout_);
}

StatusOr<v1::ManualSession> TabletClient::StartManual(const std::string& grid,
                                                      const std::string& demonstrator) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::StartManualSessionRequest request;
  request.set_grid(grid);
  request.set_demonstrator(demonstrator);
  v1::ManualSession out;
  const grpc::Status status = stub_->StartManualSession(&ctx, request, &out);
  return Result(status, std::move(out), "StartManualSession");
}

StatusOr<v1::ManualSession> TabletClient::Fetch(const std::string& session,
                                                const std::string& block,
                                                const std::string& robot) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::SendManualCommandRequest request;
  request.set_session(session);
  request.mutable_fetch()->set_block(block);
  request.mutable_fetch()->set_robot(robot);
  v1::ManualSession out;
  const grpc::Status status = stub_->SendManualCommand(&ctx, request, &out);
  return Result(status, std::move(out), "fetch");
}

StatusOr<v1::ManualSession> TabletClient::Place(const std::string& session, const Cell& cell) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::SendManualCommandRequest request;
  request.set_session(session);
  request.mutable_place()->set_level(cell.level);
  request.mutable_place()->set_row(cell.row);
  request.mutable_place()->set_col(cell.col);
  v1::ManualSession out;
  const grpc::Status status = stub_->SendManualCommand(&ctx, request, &out);
  return Result(status, std::move(out), "place");
}

StatusOr<v1::ManualSession> TabletClient::End(const std::string& session) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::EndManualSessionRequest request;
  request.set_name(session);
  v1::ManualSession out;
  const grpc::Status status = stub_->EndManualSession(&ctx, request, &out);
  return Result(status, std::move(out), "EndManualSession");
}

StatusOr<v1::Job> TabletClient::Build(const std::string& grid,
                                      const std::function<void(const v1::JobEvent&)>& on_event,
                                      const std::string& demonstrator) {
  v1::Job job;
  {
    grpc::ClientContext ctx;
    Prepare(&ctx);
    v1::BuildRequest request;
    request.set_grid(grid);
    request.set_demonstrator(demonstrator);
    grpc::Status s = stub_->Build(&ctx, request, &job);
    if (!s.ok()) return server::FromGrpc(s).WithContext("Build");
  }
  grpc::ClientContext ctx;
  server::PrepareContext(&ctx, options_, std::chrono::hours(24));
  v1::StreamJobEventsRequest request;
  request.set_name(job.name());
  auto reader = stub_->StreamJobEvents(&ctx, request);
  v1::JobEvent event;
  while (reader->Read(&event)) {
    if (on_event) on_event(event);
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return server::FromGrpc(s).WithContext("StreamJobEvents");
  grpc::ClientContext get_ctx;
  Prepare(&get_ctx);
  v1::GetJobRequest get;
  get.set_name(job.name());
  v1::Job done;
  const grpc::Status status = stub_->GetJob(&get_ctx, get, &done);
  return Result(status, std::move(done), "GetJob");
}

StatusOr<v1::TeamStatus> TabletClient::Status() {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::TeamStatus out;
  const grpc::Status status = stub_->GetStatus(&ctx, {}, &out);
  return Result(status, std::move(out), "GetStatus");
}

}  // namespace robotteam::tablet
