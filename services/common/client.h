// Channels and call contexts for talking to robotteam services (used by services calling each
// other, by rtctl and by tests).
//
//   ChannelOptions options{.address = "127.0.0.1:50051", .token = "s3cr3t"};
//   auto channel = MakeChannel(options);
//   auto stub = robotteam::v1::DemonstrationStore::NewStub(channel);
//   grpc::ClientContext context;
//   PrepareContext(&context, options, std::chrono::seconds(5));  // every call has a deadline
//
// Retries: a channel from MakeChannel sends a call again when it fails with UNAVAILABLE (the
// server could not be reached, went away with the call in flight, or a balancer in front of
// replicas had none to give it), for the methods that are safe to send twice only
// (MethodRetries below): kRetryPolicy.max_attempts attempts in all, 100 ms, 200 ms and 400 ms
// apart (each +-20%, never more than 1 s), always within the call's deadline. The caller sees the
// last attempt's status. A streaming call is retried only until its first response arrives,
// and a request larger than gRPC's retry buffer (256 KiB) is sent once.
// Every other status, and every status of the other methods, comes back at once.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <span>
#include <string>
#include <string_view>

namespace robotteam::server {

struct ChannelOptions {
  std::string address;
  // Sent as "authorization: Bearer TOKEN" when not empty.
  std::string token;
  // PEM CA bundle: when set, the channel uses TLS and verifies the server against it.
  std::string tls_ca_file;
  // PEM client certificate and key, for servers that require one.
  std::string tls_cert_file;
  std::string tls_key_file;
  // TLS: the name the server's certificate carries, if not the address's host.
  std::string tls_server_name;
  int max_message_bytes = 8 << 20;
};

// A channel to options.address, with the retry policy above. Files that cannot be read make it
// fail on first use with UNAVAILABLE (and are logged), never crash.
std::shared_ptr<grpc::Channel> MakeChannel(const ChannelOptions& options);

// Sets the deadline and the bearer token on a call.
void PrepareContext(grpc::ClientContext* context, const ChannelOptions& options,
                    std::chrono::milliseconds timeout);

// Whether a method may be sent twice, and why.
enum class Retry {
  // Reads, lists, watches and streams of reads, predictions, plans, evaluations, health.
  kNoSideEffects,
  // A repeated request finds what the first one did and answers the same: a create whose
  // request names the result (a workspace's id and spec, a structure's grid), a cancel (an
  // ended job is returned unchanged).
  kSameResult,
  // The request's client_request_id makes a repeat return the first result. A MakeChannel
  // channel gives a request without one a fresh id ("rt-auto-" and 32 hex digits) before its
  // first attempt, so that its retries share it; a caller that sends the same request again
  // itself must set one (rtctl's --request-id).
  kIdempotencyKey,
  // Never retried: it could act twice, or answer a repeat differently (deletes, model uploads
  // and promotions, batch imports, robot commands, the emergency stop and its clearing).
  kNever,
};

struct MethodRetry {
  // "robotteam.v1.DemonstrationStore/GetWorkspace".
  std::string_view method;
  Retry retry;
};

// Every method of robotteam.v1's services and of grpc.health.v1.Health (a test checks this
// against the proto descriptors), once each.
std::span<const MethodRetry> MethodRetries();

struct RetryPolicy {
  int max_attempts = 4;  // the first attempt included; gRPC caps it at 5
  std::chrono::milliseconds initial_backoff{100};
  std::chrono::milliseconds max_backoff{1000};
  double backoff_multiplier = 2;
};
inline constexpr RetryPolicy kRetryPolicy;

// The gRPC service config (JSON) MakeChannel installs: kRetryPolicy on UNAVAILABLE for every
// method MethodRetries does not mark kNever.
const std::string& RetryServiceConfig();

}  // namespace robotteam::server
