// The bootstrap every robotteam service runs on: flags with environment overrides, logging,
// health, reflection, bearer-token roles, optional TLS, message limits and graceful shutdown.
// A service's main goes through service_main.h (RunService), which puts these pieces together
// in their order; tests use ServiceHost directly:
//
//   server::ServiceHost host("demostore", options);
//   MyService service(host.authorizer());         // handlers call RT_AUTHORIZE first
//   host.AddService(&service, MyService::service_full_name());
//   if (Status s = host.Start(); !s.ok()) { ... }
//   host.Shutdown();                              // or WaitForTerminationSignal(host)
//
// Access rules live in the protos: every method declares `option (robotteam.v1.min_role)`, and
// the host refuses to start a service with a method that does not. gRPC C++ 1.51's server
// interceptors cannot fail a call with a status of their choosing, so each handler opens with
// RT_AUTHORIZE, which looks the method's role up in a table the host built from those options.
// Health (grpc.health.v1) and reflection need no token.
#pragma once

#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "core/status.h"
#include "services/common/auth.h"
#include "services/common/client.h"
#include "services/common/limits.h"
#include "services/common/service_metrics.h"

namespace CLI {
class App;
}

namespace robotteam::server {

struct ServerOptions {
  // HOST:PORT; port 0 picks a free one (see ServiceHost::port()).
  std::string listen = "127.0.0.1:0";
  // `TOKEN ROLE` lines; empty means open development mode (every caller is admin).
  std::string token_file;
  // PEM files; both set means TLS. A client CA also makes the server require client certificates.
  std::string tls_cert_file;
  std::string tls_key_file;
  std::string tls_client_ca_file;
  // Largest message received or sent.
  int max_message_bytes = 8 << 20;
  // "text" or "json" (one JSON object a line).
  std::string log_format = "text";
  // trace, debug, info, warn, error.
  std::string log_level = "info";
  // On SIGTERM, calls in flight get this long to finish before they are cancelled.
  double shutdown_grace_seconds = 10;
  // Streaming calls one client (one connection) may have open at once; see StreamLimiter.
  int max_streams_per_client = 16;
  // HOST:PORT of the Prometheus /metrics endpoint (service_metrics.h); empty: none.
  std::string metrics_listen;
};

// The environment variable that overrides a flag: EnvName("DEMOSTORE", "db") == "ROBOTTEAM_DEMOSTORE_DB".
std::string EnvName(std::string_view service_prefix, std::string_view flag);

// Registers --listen, --token-file, --tls-cert, --tls-key, --tls-client-ca, --max-message-bytes,
// --log-format, --log-level, --shutdown-grace, --max-streams-per-client and --metrics-listen,
// each overridable by EnvName(prefix, flag).
void AddServerFlags(CLI::App& app, std::string_view service_prefix, ServerOptions* options);

// Registers --PEER (the address of a service this one calls, default `peer_options->address`)
// and --PEER-token (the bearer token sent to it), each overridable by EnvName(prefix, flag):
//   AddPeerFlags(app, "GATEWAY", "predictor", "Predictor", &predictor_options);
void AddPeerFlags(CLI::App& app, std::string_view service_prefix, const std::string& peer,
                  const std::string& what, ChannelOptions* peer_options);

// Configures the default spdlog logger (stderr; text or JSON lines). INVALID_ARGUMENT for an
// unknown format or level.
Status InitLogging(std::string_view service_name, std::string_view format, std::string_view level);

// One-to-one translation of status codes at the service edge.
grpc::Status ToGrpc(const Status& status);
Status FromGrpc(const grpc::Status& status);

// Decides who may call what. Immutable once the host has started: any thread may call it.
class Authorizer {
 public:
  // Checks the bearer token of the call against `method`'s role ("robotteam.v1.Trainer",
  // "CreateTrainingJob"). UNAUTHENTICATED without a token or with an unknown one;
  // PERMISSION_DENIED when the role is too low; INTERNAL for a method the host does not know.
  grpc::Status Authorize(const grpc::ServerContextBase& context, std::string_view service,
                         std::string_view method) const;
  // The caller's role (kAdmin in open mode, kNone without a valid token).
  Role CallerRole(const grpc::ServerContextBase& context) const;
  bool open_mode() const { return !tokens_.has_value(); }
  // Admission of a streaming call: a slot of the host's StreamLimiter for the call's peer, or
  // RESOURCE_EXHAUSTED naming max_streams_per_client. Without a host (a bare Authorizer), every
  // stream is admitted.
  StatusOr<StreamLimiter::Slot> AdmitStream(const grpc::ServerContextBase& context,
                                            std::string_view method) const;

 private:
  friend class ServiceHost;
  StreamLimiter* streams_ = nullptr;  // the host's; thread-safe
  std::optional<TokenTable> tokens_;
  std::unordered_map<std::string, Role> method_roles_;  // "pkg.Service/Method" -> role
};

// Opens a handler: returns the authorization failure, if any, from the enclosing method.
#define RT_AUTHORIZE(authorizer, context, service_class, method)                             \
  do {                                                                                       \
    ::grpc::Status rt_auth_ = (authorizer).Authorize(*(context),                             \
                                                     service_class::service_full_name(), \
                                                     method);                                \
    if (!rt_auth_.ok()) return rt_auth_;                                                     \
  } while (false)

// Opens a streaming handler, after RT_AUTHORIZE: holds one of the caller's stream slots until
// the handler returns, or returns RESOURCE_EXHAUSTED when the caller holds them all.
#define RT_ADMIT_STREAM(authorizer, context, method)                                   \
  auto rt_stream_slot_ = (authorizer).AdmitStream(*(context), method);                 \
  if (!rt_stream_slot_.ok()) return ::robotteam::server::ToGrpc(rt_stream_slot_.status())

// In a handler: evaluates a StatusOr expression; on failure returns its status translated to
// gRPC, otherwise binds `lhs` to the value.
#define RT_ASSIGN_OR_RETURN_GRPC(lhs, expr)                                     \
  auto lhs##_or = (expr);                                                       \
  if (!lhs##_or.ok()) return ::robotteam::server::ToGrpc(lhs##_or.status());    \
  auto& lhs = *lhs##_or

class ServiceHost {
 public:
  ServiceHost(std::string name, ServerOptions options);
  ~ServiceHost();  // shuts down if still running
  ServiceHost(const ServiceHost&) = delete;
  ServiceHost& operator=(const ServiceHost&) = delete;

  // Before Start. The service must outlive the host. `full_name` is the proto service name
  // (Service::service_full_name()).
  void AddService(grpc::Service* service, std::string_view full_name);
  // Called once when shutdown begins, before in-flight calls are drained: ends long-lived
  // streams (watches, event streams) so that they do not hold the drain to its deadline.
  void OnShutdown(std::function<void()> hook);

  // Loads the token file, checks every method declares a role, binds and starts serving.
  // Errors: INVALID_ARGUMENT (bad option or file), FAILED_PRECONDITION (a method without a
  // role), UNAVAILABLE (the address cannot be bound). Every added service starts SERVING in
  // health, unless SetServing said otherwise before Start.
  [[nodiscard]] Status Start();

  // The port actually bound (useful with port 0); 0 before Start.
  int port() const { return port_; }
  // "host:port" with the bound port.
  std::string address() const;
  const Authorizer& authorizer() const { return authorizer_; }
  // The service's Prometheus metrics: every RPC is counted; add gauges before Start. Served
  // only with ServerOptions::metrics_listen.
  ServiceMetrics& metrics() { return *metrics_; }
  // The open streaming calls per client (RT_ADMIT_STREAM counts them here).
  const StreamLimiter& streams() const { return *streams_; }
  // Health status of one service (its full name) and of the server as a whole ("").
  void SetServing(std::string_view service, bool serving);
  grpc::Server* server() { return server_.get(); }

  // Runs the shutdown hooks, stops accepting calls, lets in-flight ones finish within the grace
  // period, then cancels the rest. Idempotent; safe from any thread but a handler's own.
  void Shutdown();
  // Blocks until the server has shut down.
  void Wait();

 private:
  std::string name_;
  ServerOptions options_;
  std::unique_ptr<StreamLimiter> streams_;
  std::unique_ptr<ServiceMetrics> metrics_;
  Authorizer authorizer_;
  std::vector<std::pair<grpc::Service*, std::string>> services_;
  std::vector<std::function<void()>> shutdown_hooks_;
  std::unordered_map<std::string, bool> initial_serving_;
  std::unique_ptr<grpc::Server> server_;
  std::once_flag shutdown_once_;
  int port_ = 0;
};

// Blocks SIGINT and SIGTERM in this thread and every thread started after it, so that only
// WaitForTerminationSignal receives them. Call first thing in main.
void BlockTerminationSignals();
// Caps glibc's malloc at one arena per core (at least two) unless MALLOC_ARENA_MAX is set, and
// returns the cap in force (0: left to MALLOC_ARENA_MAX). Without it, each of a service's many
// gRPC threads may get an arena of its own (up to eight per core), and every arena keeps the free
// memory of its own high-water mark: under steady load the heap in use stays flat while resident
// memory creeps up (docs/reliability.md, "Load and soak"). Call first thing in main, before
// threads start: glibc fixes the limit when it makes its second arena.
int LimitMallocArenas();
// Turns off abseil's lock-order (deadlock) checking, which Debian's abseil leaves on: it is built
// without NDEBUG, so every absl::Mutex that gRPC takes, on every call, is recorded in one
// process-wide graph of lock orders behind one global lock (docs/benchmarks.md, "Predictor").
// Call first thing in main, before gRPC starts its threads.
void DisableLockOrderChecking();
// Waits for SIGINT or SIGTERM, logs it, shuts the host down gracefully and returns the signal.
int WaitForTerminationSignal(ServiceHost& host);

}  // namespace robotteam::server
