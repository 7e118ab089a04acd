// What the other services (and rtctl) ask of the demonstration store, over one channel: the
// replay set, model downloads and uploads, demonstration submission.
//
//   StoreClient store({.address = "127.0.0.1:50051", .token = token});
//   StatusOr<ReplaySet> replay = store.ReadReplay(filter, cancelled);
//   if (!replay.ok()) return replay.status();          // UNAVAILABLE, INVALID_ARGUMENT, ...
//   for (const ReplayedDemonstration& d : replay->demonstrations) Use(d.demonstration, d.pairs);
//
//   StatusOr<v1::Model> stored = store.UploadModel(artifact_bytes, metadata, /*promote=*/true);
//
// Every call has a deadline (the constructor's timeout, longer for whole-set reads). Errors are
// the store's status, translated, with the call named ("StreamReplay: ..."), and the store's
// address when it could not be reached. Thread-safe: the
// channel and stub are shared; each call has its own context.
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/workspace.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/client.h"

namespace robotteam::server {

// One demonstration of the replay stream: the demonstration itself (rebuilt from its actions)
// and Algorithm 1's pairs as the store computed them.
struct ReplayedDemonstration {
  std::string name;       // "demonstrations/{id}"
  std::string structure;  // "structures/{id}"
  Demonstration demonstration;
  std::vector<std::vector<int8_t>> states;  // state before each action, [types][L][R][C]
  std::vector<int> actions;                 // action ids, in step order
};

struct ReplaySet {
  WorkspaceSpec spec;
  std::vector<ReplayedDemonstration> demonstrations;
  int64_t pairs = 0;
};

// UNAVAILABLE or DEADLINE_EXCEEDED: the peer could not be reached or did not answer in time,
// so the same call may succeed when tried again.
bool IsTransient(const Status& status);

class StoreClient {
 public:
  explicit StoreClient(ChannelOptions options,
                       std::chrono::milliseconds timeout = std::chrono::seconds(10));

  // The replay set of the demonstrations `filter` selects. A pair whose state or action does
  // not fit the header's workspace is DATA_LOSS naming the demonstration and step. `cancelled`
  // (may be empty) is polled between chunks; when it returns true the read ends with CANCELLED.
  [[nodiscard]] StatusOr<ReplaySet> ReadReplay(const v1::DemonstrationFilter& filter,
                                               const std::function<bool()>& cancelled = {}) const;
  // The model's registry record and its artifact bytes ("models/7" or "models/production").
  struct DownloadedModel {
    v1::Model model;
    std::string artifact;
  };
  [[nodiscard]] StatusOr<DownloadedModel> DownloadModel(const std::string& name) const;
  // Stores an artifact in chunks; artifact_sha256 and size are filled from `artifact`.
  [[nodiscard]] StatusOr<v1::Model> UploadModel(const std::string& artifact, v1::Model metadata,
                                                bool promote) const;
  [[nodiscard]] StatusOr<v1::Demonstration> SubmitDemonstration(
      const v1::SubmitDemonstrationRequest& request) const;
  [[nodiscard]] StatusOr<WorkspaceSpec> GetWorkspaceSpec(const std::string& name) const;

  v1::DemonstrationStore::Stub& stub() const { return *stub_; }
  const ChannelOptions& options() const { return options_; }
  // A context with the token and the given deadline.
  void Prepare(grpc::ClientContext* context, std::chrono::milliseconds timeout) const;

 private:
  // The store's status, translated, with the call named; transient failures also name the
  // store's address ("demonstration store 127.0.0.1:50051: UploadModel: ...").
  Status Named(const grpc::Status& s, std::string_view call) const;

  ChannelOptions options_;
  std::chrono::milliseconds timeout_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::DemonstrationStore::Stub> stub_;
};

}  // namespace robotteam::server
