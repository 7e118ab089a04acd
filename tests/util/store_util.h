// A real store from the tests and benchmarks that load, kill or restart it: channels of their
// own, random valid submissions, and a census that checks nothing acknowledged was lost or
// doubled.
//
//   std::mt19937_64 rng(1);
//   v1::SubmitDemonstrationRequest r = RandomSubmission(rng, 0.4, "p01", "key-1");
//   StoreCensus census;
//   grpc::Status s = TakeCensus(store_address, &census);
//   CensusVerdict v = census.Check(acknowledged);   // name -> client_request_id
//   if (v.missing || v.not_once) ...
//
// Header-only; any thread (each call has its own channel).
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <map>
#include <memory>
#include <random>
#include <string>

#include "core/generate.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/convert.h"

namespace robotteam::testing {

// A channel with its own connection, as each device has (not gRPC's shared subchannel pool).
inline std::shared_ptr<grpc::Channel> OwnChannel(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetMaxReceiveMessageSize(64 << 20);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

// A random valid structure of the default workspace (each cell filled with probability about
// `fill`) in a random valid order, by `demonstrator`, as a submission.
inline v1::SubmitDemonstrationRequest RandomSubmission(
    std::mt19937_64& rng, double fill, const std::string& demonstrator,
    const std::string& client_request_id = "", DemoSource source = DemoSource::kSynthetic) {
  Demonstration demo;
  demo.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, fill);
  demo.actions = RandomValidOrder(demo.structure, rng);
  demo.demonstrator = demonstrator;
  demo.source = source;
  v1::SubmitDemonstrationRequest request;
  convert::DemonstrationToProto(demo, request.mutable_demonstration());
  request.set_client_request_id(client_request_id);
  return request;
}

struct CensusVerdict {
  int64_t missing = 0;   // acknowledged names not in the store
  int64_t not_once = 0;  // acknowledged request ids stored other than exactly once
  std::string first_problem;
};

struct StoreCensus {
  int64_t listed = 0;
  std::map<std::string, int> by_name;
  std::map<std::string, int> by_request_id;

  CensusVerdict Check(const std::map<std::string, std::string>& acknowledged) const {
    CensusVerdict v;
    for (const auto& [name, key] : acknowledged) {
      auto n = by_name.find(name);
      auto k = by_request_id.find(key);
      const int times = k == by_request_id.end() ? 0 : k->second;
      if (n == by_name.end()) {
        ++v.missing;
        if (v.first_problem.empty()) v.first_problem = name + " lost";
      }
      if (times != 1) {
        ++v.not_once;
        if (v.first_problem.empty()) {
          v.first_problem = key + " stored " + std::to_string(times) + " times";
        }
      }
    }
    return v;
  }
};

// Lists every demonstration of workspaces/default, page by page (30 s a page). The status of
// the first page that fails.
inline grpc::Status TakeCensus(const std::string& address, StoreCensus* out) {
  *out = {};
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(address));
  std::string token;
  do {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::ListDemonstrationsRequest request;
    request.mutable_filter()->set_workspace("workspaces/default");
    request.set_page_size(1000);
    request.set_page_token(token);
    v1::ListDemonstrationsResponse page;
    if (grpc::Status s = stub->ListDemonstrations(&ctx, request, &page); !s.ok()) return s;
    for (const auto& d : page.demonstrations()) {
      ++out->listed;
      ++out->by_name[d.name()];
      if (!d.client_request_id().empty()) ++out->by_request_id[d.client_request_id()];
    }
    token = page.next_page_token();
  } while (!token.empty());
  return grpc::Status::OK;
}

}  // namespace robotteam::testing
