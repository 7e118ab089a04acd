// Submission of the simulator's demonstrations to the demonstration store over gRPC, behind the
// Submitter interface of simulator_app.h (so that header and its tests need no gRPC).
//
//   Submitter submit = MakeStoreSubmitter({.address = "127.0.0.1:50051", .token = token});
//   StatusOr<std::string> name = submit(demo, session.RequestId(demo));   // "demonstrations/17"
//
// Each call is one SubmitDemonstration with the given client_request_id, source as in `demo`
// (SIMULATOR), and the options' deadline. Errors are the store's status as StoreClient
// translates it ("UNAVAILABLE: SubmitDemonstration: ..."). The returned function is
// thread-safe (gRPC's channel is).
#pragma once

#include <chrono>
#include <string>

#include "clients/simulator/simulator_app.h"

namespace robotteam::simulator {

struct StoreOptions {
  std::string address = "127.0.0.1:50051";
  std::string token;   // bearer token (a demonstrator's or better)
  std::string tls_ca;  // PEM CA bundle: use TLS and verify the store against it
  std::chrono::milliseconds timeout = std::chrono::seconds(5);
};

Submitter MakeStoreSubmitter(const StoreOptions& options);

}  // namespace robotteam::simulator
