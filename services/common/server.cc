#include "services/common/server.h"

#include <absl/synchronization/mutex.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/security/server_credentials.h>
#include <malloc.h>
#include <signal.h>
#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "grpc/health/v1/health.pb.h"
#include "robotteam/v1/common.pb.h"

namespace robotteam::server {
namespace {

StatusOr<std::string> ReadFile(const std::string& path, std::string_view what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::InvalidArgument("cannot read " + std::string(what) + " " + path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The message with JSON string escaping, for JSON-lines logs.
class JsonEscapedMessage : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&,
              spdlog::memory_buf_t& dest) override {
    static constexpr char kHex[] = "0123456789abcdef";
    for (char c : msg.payload) {
      switch (c) {
        case '"': dest.append(std::string_view("\\\"")); break;
        case '\\': dest.append(std::string_view("\\\\")); break;
        case '\n': dest.append(std::string_view("\\n")); break;
        case '\r': dest.append(std::string_view("\\r")); break;
        case '\t': dest.append(std::string_view("\\t")); break;
        default:
          if (static_cast<unsigned char>(c) < 0x20) {
            const char esc[] = {'\\', 'u', '0', '0', kHex[(c >> 4) & 0xf], kHex[c & 0xf]};
            dest.append(esc, esc + sizeof esc);
          } else {
            dest.push_back(c);
          }
      }
    }
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<JsonEscapedMessage>();
  }
};

std::string MethodKey(std::string_view service, std::string_view method) {
  std::string key(service);
  key += '/';
  key += method;
  return key;
}

bool IsLoopbackHost(std::string_view host) {
  return host == "127.0.0.1" || host == "localhost" || host == "[::1]" || host == "::1" ||
         host.substr(0, 4) == "127.";
}

}  // namespace

std::string EnvName(std::string_view service_prefix, std::string_view flag) {
  std::string name = "ROBOTTEAM_";
  name += service_prefix;
  name += '_';
  for (char c : flag) name += c == '-' ? '_' : static_cast<char>(std::toupper(c));
  return name;
}

void AddServerFlags(CLI::App& app, std::string_view prefix, ServerOptions* o) {
  auto env = [&](std::string_view flag) { return EnvName(prefix, flag); };
  app.add_option("--listen", o->listen, "Address to serve on, HOST:PORT")
      ->envname(env("listen"))
      ->capture_default_str();
  app.add_option("--token-file", o->token_file,
                 "File of `TOKEN ROLE` lines; without it every caller is admin (development)")
      ->envname(env("token-file"));
  app.add_option("--tls-cert", o->tls_cert_file, "PEM certificate chain; with --tls-key: TLS")
      ->envname(env("tls-cert"));
  app.add_option("--tls-key", o->tls_key_file, "PEM private key")->envname(env("tls-key"));
  app.add_option("--tls-client-ca", o->tls_client_ca_file,
                 "PEM CA bundle; when set, clients must present a certificate it signed")
      ->envname(env("tls-client-ca"));
  app.add_option("--max-message-bytes", o->max_message_bytes,
                 "Largest message received or sent")
      ->envname(env("max-message-bytes"))
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app.add_option("--log-format", o->log_format, "text or json")
      ->envname(env("log-format"))
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
  app.add_option("--log-level", o->log_level, "trace, debug, info, warn or error")
      ->envname(env("log-level"))
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  app.add_option("--shutdown-grace", o->shutdown_grace_seconds,
                 "Seconds in-flight calls get to finish on SIGTERM")
      ->envname(env("shutdown-grace"))
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  app.add_option("--max-streams-per-client", o->max_streams_per_client,
                 "Streaming calls one client connection may have open at once")
      ->envname(env("max-streams-per-client"))
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--metrics-listen", o->metrics_listen,
                 "HOST:PORT to serve Prometheus metrics on (/metrics); off when empty")
      ->envname(env("metrics-listen"));
}

void AddPeerFlags(CLI::App& app, std::string_view prefix, const std::string& peer,
                  const std::string& what, ChannelOptions* o) {
  app.add_option("--" + peer, o->address, what + " address")
      ->envname(EnvName(prefix, peer))
      ->capture_default_str();
  app.add_option("--" + peer + "-token", o->token, "Bearer token for the " + peer)
      ->envname(EnvName(prefix, peer + "-token"));
}

Status InitLogging(std::string_view service_name, std::string_view format,
                   std::string_view level) {
  spdlog::level::level_enum lvl = spdlog::level::from_str(std::string(level));
  if (lvl == spdlog::level::off && level != "off") {
    return Status::InvalidArgument("unknown log level \"" + std::string(level) + "\"");
  }
  spdlog::drop(std::string(service_name));
  auto logger = spdlog::stderr_logger_mt(std::string(service_name));
  if (format == "json") {
    auto formatter = std::make_unique<spdlog::pattern_formatter>();
    formatter->add_flag<JsonEscapedMessage>('*').set_pattern(
        "{\"time\":\"%Y-%m-%dT%H:%M:%S.%e%z\",\"level\":\"%l\",\"service\":\"" +
        std::string(service_name) + "\",\"thread\":%t,\"msg\":\"%*\"}");
    logger->set_formatter(std::move(formatter));
  } else if (format == "text") {
    logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ " + std::string(service_name) + " %v");
  } else {
    return Status::InvalidArgument("unknown log format \"" + std::string(format) +
                                   "\" (expected text or json)");
  }
  logger->set_level(lvl);
  logger->flush_on(spdlog::level::info);
  spdlog::set_default_logger(std::move(logger));
  return Status::Ok();
}

grpc::Status ToGrpc(const Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), status.message());
}

Status FromGrpc(const grpc::Status& status) {
  if (status.ok()) return Status::Ok();
  return Status(static_cast<StatusCode>(status.error_code()), status.error_message());
}

Role Authorizer::CallerRole(const grpc::ServerContextBase& context) const {
  if (!tokens_) return Role::kAdmin;
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) return Role::kNone;
  std::string_view value(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  if (value.substr(0, kBearer.size()) != kBearer) return Role::kNone;
  return tokens_->RoleOf(value.substr(kBearer.size()));
}

grpc::Status Authorizer::Authorize(const grpc::ServerContextBase& context,
                                   std::string_view service, std::string_view method) const {
  auto it = method_roles_.find(MethodKey(service, method));
  if (it == method_roles_.end()) {
    return grpc::Status(grpc::StatusCode::INTERNAL,
                        "no access rule for " + MethodKey(service, method));
  }
  if (!tokens_) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  auto header = metadata.find("authorization");
  if (header == metadata.end()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "missing token: send metadata \"authorization: Bearer TOKEN\"");
  }
  Role role = CallerRole(context);
  if (role == Role::kNone) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "unknown or malformed bearer token");
  }
  return ToGrpc(CheckRole(role, it->second).WithContext(MethodKey(service, method)));
}

StatusOr<StreamLimiter::Slot> Authorizer::AdmitStream(const grpc::ServerContextBase& context,
                                                      std::string_view method) const {
  if (streams_ == nullptr) return StreamLimiter::Slot();
  return streams_->Acquire(context.peer(), method);
}

ServiceHost::ServiceHost(std::string name, ServerOptions options)
    : name_(std::move(name)),
      options_(std::move(options)),
      streams_(std::make_unique<StreamLimiter>(options_.max_streams_per_client)),
      metrics_(std::make_unique<ServiceMetrics>(name_)) {
  authorizer_.streams_ = streams_.get();
}

ServiceHost::~ServiceHost() {
  if (server_) {
    Shutdown();
    server_->Wait();
  }
}

void ServiceHost::AddService(grpc::Service* service, std::string_view full_name) {
  services_.emplace_back(service, std::string(full_name));
}

void ServiceHost::OnShutdown(std::function<void()> hook) {
  shutdown_hooks_.push_back(std::move(hook));
}

void ServiceHost::SetServing(std::string_view service, bool serving) {
  if (!server_) {
    initial_serving_[std::string(service)] = serving;
    return;
  }
  server_->GetHealthCheckService()->SetServingStatus(std::string(service), serving);
}

std::string ServiceHost::address() const {
  const std::string& listen = options_.listen;
  return listen.substr(0, listen.rfind(':')) + ":" + std::to_string(port_);
}

Status ServiceHost::Start() {
  // Access rules from the protos.
  const auto* pool = google::protobuf::DescriptorPool::generated_pool();
  for (const auto& [service, full_name] : services_) {
    const auto* descriptor = pool->FindServiceByName(full_name);
    if (descriptor == nullptr) {
      return Status::FailedPrecondition("service " + full_name + " has no descriptor");
    }
    for (int i = 0; i < descriptor->method_count(); ++i) {
      const auto* method = descriptor->method(i);
      auto role = method->options().GetExtension(robotteam::v1::min_role);
      if (role == robotteam::v1::ROLE_UNSPECIFIED) {
        return Status::FailedPrecondition("method " + method->full_name() +
                                          " declares no (robotteam.v1.min_role)");
      }
      authorizer_.method_roles_[MethodKey(full_name, method->name())] = static_cast<Role>(role);
    }
  }
  if (!options_.token_file.empty()) {
    StatusOr<TokenTable> tokens = TokenTable::Load(options_.token_file);
    if (!tokens.ok()) return tokens.status().WithContext("--token-file");
    if (tokens->size() == 0) {
      return Status::InvalidArgument("--token-file " + options_.token_file + " has no tokens");
    }
    authorizer_.tokens_ = std::move(*tokens);
  } else {
    spdlog::warn("no --token-file: open development mode, every caller is admin");
  }

  const std::string& listen = options_.listen;
  size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == listen.size()) {
    return Status::InvalidArgument("--listen \"" + listen + "\" is not HOST:PORT");
  }
  const std::string host = listen.substr(0, colon);

  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (!options_.tls_cert_file.empty() || !options_.tls_key_file.empty()) {
    if (options_.tls_cert_file.empty() || options_.tls_key_file.empty()) {
      return Status::InvalidArgument("TLS needs both --tls-cert and --tls-key");
    }
    grpc::SslServerCredentialsOptions ssl;
    StatusOr<std::string> cert = ReadFile(options_.tls_cert_file, "--tls-cert");
    if (!cert.ok()) return cert.status();
    StatusOr<std::string> key = ReadFile(options_.tls_key_file, "--tls-key");
    if (!key.ok()) return key.status();
    ssl.pem_key_cert_pairs.push_back({*key, *cert});
    if (!options_.tls_client_ca_file.empty()) {
      StatusOr<std::string> ca = ReadFile(options_.tls_client_ca_file, "--tls-client-ca");
      if (!ca.ok()) return ca.status();
      ssl.pem_root_certs = *ca;
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    credentials = grpc::SslServerCredentials(ssl);
  } else {
    credentials = grpc::InsecureServerCredentials();
    if (!IsLoopbackHost(host)) {
      spdlog::warn("serving on {} without TLS: tokens cross the network in clear text", host);
    }
  }

  // The health service's descriptors must be in the pool for reflection to describe it.
  (void)grpc::health::v1::HealthCheckRequest::descriptor();
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();

  // Metrics first: a taken metrics port fails the start before anything serves.
  if (!options_.metrics_listen.empty()) {
    RT_RETURN_IF_ERROR(metrics_->Serve(options_.metrics_listen));
    spdlog::info("{} metrics on http://{}:{}/metrics", name_,
                 options_.metrics_listen.substr(0, options_.metrics_listen.rfind(':')),
                 metrics_->port());
  }

  grpc::ServerBuilder builder;
  builder.AddListeningPort(listen, credentials, &port_);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> counting;
  counting.push_back(metrics_->InterceptorFactory());
  builder.experimental().SetInterceptorCreators(std::move(counting));
  builder.SetMaxReceiveMessageSize(options_.max_message_bytes);
  builder.SetMaxSendMessageSize(options_.max_message_bytes);
  // gRPC sets SO_REUSEPORT by default, which lets a second server silently share a port.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  for (const auto& entry : services_) builder.RegisterService(entry.first);
  server_ = builder.BuildAndStart();
  if (!server_ || port_ == 0) {
    server_.reset();
    port_ = 0;
    return Status::Unavailable("cannot listen on " + listen);
  }
  auto* health = server_->GetHealthCheckService();
  health->SetServingStatus("", true);
  for (const auto& entry : services_) health->SetServingStatus(entry.second, true);
  for (const auto& [service, serving] : initial_serving_) {
    health->SetServingStatus(service, serving);
  }
  spdlog::info("{} serving on {} ({}, {})", name_, address(),
               options_.tls_cert_file.empty() ? "plaintext" : "TLS",
               authorizer_.open_mode() ? "open mode" : "token auth");
  return Status::Ok();
}

void ServiceHost::Shutdown() {
  if (!server_) return;
  std::call_once(shutdown_once_, [this] {
    spdlog::info("{} shutting down: draining calls for up to {} s", name_,
                 options_.shutdown_grace_seconds);
    server_->GetHealthCheckService()->Shutdown();
    for (auto& hook : shutdown_hooks_) hook();
    auto deadline = std::chrono::system_clock::now() +
                    std::chrono::milliseconds(
                        static_cast<int64_t>(options_.shutdown_grace_seconds * 1000));
    server_->Shutdown(deadline);
    spdlog::info("{} stopped", name_);
  });
}

void ServiceHost::Wait() {
  if (server_) server_->Wait();
}

void BlockTerminationSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

int LimitMallocArenas() {
  if (std::getenv("MALLOC_ARENA_MAX") != nullptr) return 0;  // glibc has applied the user's
  const int arenas = std::max(2, static_cast<int>(std::thread::hardware_concurrency()));
  mallopt(M_ARENA_MAX, arenas);
  return arenas;
}

void DisableLockOrderChecking() {
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
}

int WaitForTerminationSignal(ServiceHost& host) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  int signal = 0;
  sigwait(&set, &signal);
  spdlog::info("received {}", signal == SIGTERM ? "SIGTERM" : "SIGINT");
  host.Shutdown();
  host.Wait();
  return signal;
}

}  // namespace robotteam::server
