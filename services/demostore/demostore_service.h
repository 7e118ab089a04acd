// The DemonstrationStore gRPC service: translates robotteam.v1 requests into storage::Store
// calls and back. The rules (validation, idempotency, transactions) live in core/ and storage/;
// this file is the edge.
//
//   storage::Store& store = ...;
//   DemostoreService service(store, host.authorizer());
//   host.AddService(&service, v1::DemonstrationStore::service_full_name());
//   host.OnShutdown([&] { service.Shutdown(); });   // ends WatchProductionModel streams
//
// Thread safety: gRPC calls the handlers from many threads at once; the service holds only the
// store (thread-safe) and the watch notifier (mutex-guarded).
#pragma once

#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/server.h"
#include "storage/store.h"

namespace robotteam::demostore {

// Limits a request must respect (breaches are RESOURCE_EXHAUSTED naming the limit).
struct Limits {
  int64_t max_batch_items = 100'000;
  int64_t max_artifact_bytes = 256 << 20;
};

class DemostoreService final : public v1::DemonstrationStore::Service {
 public:
  DemostoreService(storage::Store& store, const server::Authorizer& auth, Limits limits = {});

  // Wakes and ends every WatchProductionModel stream; later watches end at once.
  void Shutdown();

  grpc::Status GetWorkspace(grpc::ServerContext*, const v1::GetWorkspaceRequest*,
                            v1::Workspace*) override;
  grpc::Status ListWorkspaces(grpc::ServerContext*, const v1::ListWorkspacesRequest*,
                              v1::ListWorkspacesResponse*) override;
  grpc::Status CreateWorkspace(grpc::ServerContext*, const v1::CreateWorkspaceRequest*,
                               v1::Workspace*) override;
  grpc::Status CreateStructure(grpc::ServerContext*, const v1::CreateStructureRequest*,
                               v1::Structure*) override;
  grpc::Status GetStructure(grpc::ServerContext*, const v1::GetStructureRequest*,
                            v1::Structure*) override;
  grpc::Status ListStructures(grpc::ServerContext*, const v1::ListStructuresRequest*,
                              v1::ListStructuresResponse*) override;
  grpc::Status DeleteStructure(grpc::ServerContext*, const v1::DeleteStructureRequest*,
                               google::protobuf::Empty*) override;
  grpc::Status SubmitDemonstration(grpc::ServerContext*, const v1::SubmitDemonstrationRequest*,
                                   v1::Demonstration*) override;
  grpc::Status BatchSubmitDemonstrations(
      grpc::ServerContext*, grpc::ServerReader<v1::BatchSubmitDemonstrationsRequest>*,
      v1::BatchSubmitDemonstrationsResponse*) override;
  grpc::Status GetDemonstration(grpc::ServerContext*, const v1::GetDemonstrationRequest*,
                                v1::Demonstration*) override;
  grpc::Status ListDemonstrations(grpc::ServerContext*, const v1::ListDemonstrationsRequest*,
                                  v1::ListDemonstrationsResponse*) override;
  grpc::Status DeleteDemonstration(grpc::ServerContext*, const v1::DeleteDemonstrationRequest*,
                                   google::protobuf::Empty*) override;
  grpc::Status StreamReplay(grpc::ServerContext*, const v1::StreamReplayRequest*,
                            grpc::ServerWriter<v1::StreamReplayResponse>*) override;
  grpc::Status UploadModel(grpc::ServerContext*, grpc::ServerReader<v1::UploadModelRequest>*,
                           v1::Model*) override;
  grpc::Status GetModel(grpc::ServerContext*, const v1::GetModelRequest*, v1::Model*) override;
  grpc::Status DownloadModel(grpc::ServerContext*, const v1::DownloadModelRequest*,
                             grpc::ServerWriter<v1::DownloadModelResponse>*) override;
  grpc::Status ListModels(grpc::ServerContext*, const v1::ListModelsRequest*,
                          v1::ListModelsResponse*) override;
  grpc::Status PromoteModel(grpc::ServerContext*, const v1::PromoteModelRequest*,
                            v1::Model*) override;
  grpc::Status WatchProductionModel(grpc::ServerContext*, const v1::WatchProductionModelRequest*,
                                    grpc::ServerWriter<v1::Model>*) override;
  grpc::Status GetStatistics(grpc::ServerContext*, const v1::GetStatisticsRequest*,
                             v1::Statistics*) override;

 private:
  StatusOr<WorkspaceSpec> SpecOf(const std::string& workspace_id);
  StatusOr<storage::DemoFilter> FilterFromProto(const v1::DemonstrationFilter& proto);
  StatusOr<storage::ModelRecord> ResolveModel(const std::string& name);
  void NotifyProductionChanged();

  storage::Store& store_;
  const server::Authorizer& auth_;
  Limits limits_;

  std::mutex specs_mu_;
  std::map<std::string, WorkspaceSpec> specs_;  // workspaces never change once created

  std::mutex watch_mu_;
  std::condition_variable watch_cv_;
  int64_t production_changes_ = 0;
  bool shutting_down_ = false;
};

}  // namespace robotteam::demostore
