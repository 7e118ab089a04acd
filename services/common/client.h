// Channels and call contexts for talking to robotteam services (used by services calling each
// other, by rtctl and by tests).
//
//   ChannelOptions options{.address = "127.0.0.1:50051", .token = "s3cr3t"};
//   auto channel = MakeChannel(options);
//   auto stub = robotteam::v1::DemonstrationStore::NewStub(channel);
//   grpc::ClientContext context;
//   PrepareContext(&context, options, std::chrono::seconds(5));  // every call has a deadline
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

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

// A channel to options.address. Files that cannot be read make it fail on first use with
// UNAVAILABLE (and are logged), never crash.
std::shared_ptr<grpc::Channel> MakeChannel(const ChannelOptions& options);

// Sets the deadline and the bearer token on a call.
void PrepareContext(grpc::ClientContext* context, const ChannelOptions& options,
                    std::chrono::milliseconds timeout);

}  // namespace robotteam::server
