#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>

#include "clients/rtctl/rtctl.h"
#include "services/common/convert.h"
#include "services/common/server.h"

namespace robotteam::rtctl {

int ExitCodeFor(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return kOk;
    case StatusCode::kUnavailable:
    case StatusCode::kDeadlineExceeded: return kUnreachable;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange: return kInvalid;
    case StatusCode::kNotFound: return kNotFound;
    case StatusCode::kUnauthenticated:
    case StatusCode::kPermissionDenied: return kDenied;
    default: return kFailed;
  }
}

Failure Fail(const Status& s, std::string_view what) {
  return {ExitCodeFor(s.code()), std::string(what) + ": " + s.ToString()};
}
Failure Fail(const grpc::Status& s, std::string_view what) {
  return Fail(server::FromGrpc(s), what);
}
Status FromGrpcStatus(const grpc::Status& s) { return server::FromGrpc(s); }

std::string ToJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(message, &out, options);
  return out;
}

bool PrintedAsJson(const Client& client, const google::protobuf::Message& message) {
  if (!client.globals().json) return false;
  printf("%s\n", ToJson(message).c_str());
  return true;
}

std::string ModelName(const std::string& version) {
  return version.rfind("models/", 0) == 0 ? version : "models/" + version;
}

server::ChannelOptions Client::Options(const std::string& address) const {
  return {.address = address, .token = g_.token, .tls_ca_file = g_.tls_ca,
          .max_message_bytes = 64 << 20};
}
std::unique_ptr<v1::DemonstrationStore::Stub> Client::Store() const {
  return v1::DemonstrationStore::NewStub(server::MakeChannel(Options(g_.store)));
}
void Client::Prepare(grpc::ClientContext* ctx, const std::string& address, double timeout_s) const {
  server::PrepareContext(ctx, Options(address),
                         std::chrono::milliseconds(static_cast<int64_t>(
                             1000 * (timeout_s > 0 ? timeout_s : g_.timeout_s))));
}
StatusOr<WorkspaceSpec> Client::Spec(const std::string& workspace) const {
  v1::GetWorkspaceRequest request;
  request.set_name(workspace);
  v1::Workspace w;
  RT_RETURN_IF_ERROR(CallStatus(&v1::DemonstrationStore::Stub::GetWorkspace, request, &w));
  return convert::SpecFromProto(w.spec());
}

Progress::Progress(std::string label, int64_t every)
    : label_(std::move(label)), every_(every), tty_(isatty(STDERR_FILENO) != 0) {}

void Progress::Update(int64_t done) {
  if (tty_) {
    fprintf(stderr, "\r%s: %lld", label_.c_str(), static_cast<long long>(done));
  } else if (done % every_ == 0) {
    fprintf(stderr, "%s: %lld\n", label_.c_str(), static_cast<long long>(done));
  }
}

void Progress::Bar(double fraction, const std::string& text) {
  fraction = std::clamp(fraction, 0.0, 1.0);
  if (!tty_) {
    if (text != last_line_) fprintf(stderr, "%s: %s\n", label_.c_str(), text.c_str());
    last_line_ = text;
    return;
  }
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth + 0.5);
  fprintf(stderr, "\r\033[K%s [%s%s] %3.0f%% %s", label_.c_str(), std::string(filled, '#').c_str(),
          std::string(kWidth - filled, '.').c_str(), 100 * fraction, text.c_str());
  fflush(stderr);
}

void Progress::Done() {
  if (tty_) fprintf(stderr, "\n");
}

void Runner::Bind(CLI::App* cmd, std::function<Result()> run) {
  cmd->callback([this, run = std::move(run)] {
    action = [this, run] { failure = run(); };
  });
}

}  // namespace robotteam::rtctl
