// What every rtctl command shares: the global flags, the clients of the four services, failures
// and their exit codes, JSON output, and progress display.
//
//   struct ThingFlags { std::string name; bool wait = false; };
//   Result DoThing(const Client& client, const ThingFlags& f) {
//     v1::GetThingRequest request;
//     request.set_name(f.name);
//     v1::Thing thing;
//     if (Result r = client.Call(&v1::Things::Stub::GetThing, request, &thing, f.name)) return r;
//     ...
//   }
//   void AddMyCommands(CLI::App& app, Runner& run) {
//     ThingFlags& f = run.KeepFlags<ThingFlags>();             // CLI11 writes into it
//     auto* cmd = app.add_subcommand("thing", "Does the thing");
//     cmd->add_option("name", f.name)->required();
//     run.Bind(cmd, [&run, &f] { return DoThing(run.client, f); });   // std::optional<Failure>
//   }
//
// Exit codes (also in `rtctl --help`): 0 success; 1 the service refused or failed the request;
// 2 usage error; 3 a service could not be reached (UNAVAILABLE or deadline); 4 invalid input
// (a bad file or argument: INVALID_ARGUMENT); 5 not found; 6 permission (UNAUTHENTICATED or
// PERMISSION_DENIED).
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "core/status.h"
#include "core/workspace.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/common/client.h"

namespace CLI {
class App;
}

namespace robotteam::rtctl {

namespace v1 = robotteam::v1;

enum ExitCode { kOk = 0, kFailed = 1, kUsage = 2, kUnreachable = 3, kInvalid = 4, kNotFound = 5,
                kDenied = 6 };

struct Globals {
  std::string store = "127.0.0.1:50051";
  std::string trainer = "127.0.0.1:50052";
  std::string predictor = "127.0.0.1:50053";
  std::string gateway = "127.0.0.1:50054";
  std::string token;
  std::string tls_ca;
  bool json = false;
  double timeout_s = 30;
};

// A command's failure: what to print and which exit code it means.
struct Failure {
  int code;
  std::string message;
};
using Result = std::optional<Failure>;

int ExitCodeFor(StatusCode code);
Failure Fail(const Status& s, std::string_view what);
Failure Fail(const grpc::Status& s, std::string_view what);
// server::FromGrpc, here so that this header needs only client.h.
Status FromGrpcStatus(const grpc::Status& s);

// The proto3 JSON mapping with the protos' field names and every field printed.
std::string ToJson(const google::protobuf::Message& message);

// "7", "models/7" or "production" -> "models/7" / "models/production".
std::string ModelName(const std::string& version);

class Client {
 public:
  explicit Client(const Globals& g) : g_(g) {}

  server::ChannelOptions Options(const std::string& address) const;
  // The store's stub, for the one client-streaming call (import); unary calls go through Call.
  std::unique_ptr<v1::DemonstrationStore::Stub> Store() const;
  // Token and deadline (the --timeout unless timeout_s is given) on a call to `address`; for
  // streaming calls, whose context lives as long as the stream. Unary calls go through Call.
  void Prepare(grpc::ClientContext* ctx, const std::string& address, double timeout_s = 0) const;

  // One unary call, to the service whose stub `method` belongs to, with the token and the
  // deadline (--timeout unless timeout_s is given). A failure reads "<what>: CODE: message" and
  // carries the code's exit status (Fail):
  //   v1::TrainingJob job;
  //   if (Result r = client.Call(&v1::Trainer::Stub::GetTrainingJob, request, &job, name)) return r;
  template <typename Stub, typename Request, typename Response>
  Result Call(grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
              const std::type_identity_t<Request>& request, Response* response,
              std::string_view what, double timeout_s = 0) const;
  // The same call, returning its status as it came back, for callers that act on the code.
  template <typename Stub, typename Request, typename Response>
  Status CallStatus(grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
                    const std::type_identity_t<Request>& request, Response* response,
                    double timeout_s = 0) const;

  // Opens a server-streaming call (a progress or event stream) the same way; `ctx` must outlive
  // the reader, whose Finish gives the stream's status.
  template <typename Stub, typename Request, typename Response>
  std::unique_ptr<grpc::ClientReader<Response>> OpenStream(
      std::unique_ptr<grpc::ClientReader<Response>> (Stub::*method)(grpc::ClientContext*,
                                                                    const Request&),
      grpc::ClientContext* ctx, const std::type_identity_t<Request>& request,
      double timeout_s) const {
    const std::string& address = AddressOf<Stub>();
    Prepare(ctx, address, timeout_s);
    // The call holds the channel; the stub may go once it has started.
    return (Stub(server::MakeChannel(Options(address))).*method)(ctx, request);
  }

  StatusOr<WorkspaceSpec> Spec(const std::string& workspace) const;
  const Globals& globals() const { return g_; }

 private:
  template <typename Stub>
  const std::string& AddressOf() const {
    if constexpr (std::is_same_v<Stub, v1::DemonstrationStore::Stub>) {
      return g_.store;
    } else if constexpr (std::is_same_v<Stub, v1::Trainer::Stub>) {
      return g_.trainer;
    } else if constexpr (std::is_same_v<Stub, v1::Predictor::Stub>) {
      return g_.predictor;
    } else {
      static_assert(std::is_same_v<Stub, v1::RobotGateway::Stub>, "not a robotteam service");
      return g_.gateway;
    }
  }

  const Globals& g_;
};

template <typename Stub, typename Request, typename Response>
Status Client::CallStatus(
    grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
    const std::type_identity_t<Request>& request, Response* response, double timeout_s) const {
  const std::string& address = AddressOf<Stub>();
  grpc::ClientContext ctx;
  Prepare(&ctx, address, timeout_s);
  Stub stub(server::MakeChannel(Options(address)));
  return FromGrpcStatus((stub.*method)(&ctx, request, response));
}

template <typename Stub, typename Request, typename Response>
Result Client::Call(grpc::Status (Stub::*method)(grpc::ClientContext*, const Request&, Response*),
                    const std::type_identity_t<Request>& request, Response* response,
                    std::string_view what, double timeout_s) const {
  if (Status s = CallStatus(method, request, response, timeout_s); !s.ok()) return Fail(s, what);
  return std::nullopt;
}

// Under --json, prints `message` as one line of JSON (ToJson) and returns true; otherwise returns
// false, for the caller to print it for people.
bool PrintedAsJson(const Client& client, const google::protobuf::Message& message);

// Progress on stderr: a bar or counter rewritten in place on a terminal, plain lines otherwise.
class Progress {
 public:
  // `every`: on a non-terminal, print a line every that many items (Update) or on each Line.
  Progress(std::string label, int64_t every);
  void Update(int64_t done);
  // A fraction in [0, 1] with a status text: a bar on a terminal, a line elsewhere.
  void Bar(double fraction, const std::string& text);
  void Done();
  bool tty() const { return tty_; }

 private:
  std::string label_;
  int64_t every_;
  bool tty_;
  std::string last_line_;
};

// Ties subcommands to the one action that runs after parsing.
struct Runner {
  explicit Runner(const Client& c) : client(c) {}
  const Client& client;
  std::function<void()> action;
  Result failure;
  void Bind(CLI::App* cmd, std::function<Result()> run);

  // A command's flags, kept as long as the runner: CLI11 writes them while it parses, the bound
  // action reads them after.
  template <typename Flags>
  Flags& KeepFlags() {
    auto flags = std::make_shared<Flags>();
    kept_flags_.push_back(flags);
    return *flags;
  }

 private:
  std::vector<std::shared_ptr<void>> kept_flags_;
};

void AddStoreCommands(CLI::App& app, Runner& run);
void AddTrainerCommands(CLI::App& app, Runner& run);
void AddPredictorCommands(CLI::App& app, Runner& run);
void AddGatewayCommands(CLI::App& app, Runner& run);
void AddCameraCommands(CLI::App& app, Runner& run);

}  // namespace robotteam::rtctl
