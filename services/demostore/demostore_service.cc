#include "services/demostore/demostore_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <set>

#include "core/replay.h"
#include "core/sha256.h"
#include "core/state.h"
#include "services/common/convert.h"

namespace robotteam::demostore {
namespace {

using server::ToGrpc;

constexpr int kDefaultChunkPairs = 1024;
constexpr int kMaxChunkPairs = 8192;
// Well under any sensible --max-message-bytes.
constexpr size_t kDownloadChunkBytes = 256 << 10;

grpc::Status Invalid(const std::string& message) {
  return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, message);
}

StatusOr<storage::Page> PageFrom(int32_t page_size, const std::string& token) {
  RT_RETURN_IF_ERROR(server::ValidatePageSize("page_size", page_size));
  StatusOr<int64_t> after = convert::ParsePageToken(token);
  if (!after.ok()) return after.status();
  return storage::Page{.page_size = server::EffectivePageSize(page_size), .after_id = *after};
}

void WorkspaceToProto(const storage::WorkspaceRecord& w, v1::Workspace* out) {
  out->set_name("workspaces/" + w.id);
  convert::SpecToProto(w.spec, out->mutable_spec());
  out->set_display_name(w.display_name);
}

void StructureToProto(const storage::StructureRecord& s, v1::Structure* out) {
  out->set_name(convert::MakeName("structures", s.id));
  out->set_workspace("workspaces/" + s.workspace_id);
  out->set_grid(s.structure.ToText());
  out->set_label(s.label);
  out->set_block_count(s.block_count);
  out->set_demonstration_count(s.demonstration_count);
  convert::MillisToTimestamp(s.create_time_ms, out->mutable_create_time());
}

void DemonstrationToProto(const storage::DemonstrationRecord& d, v1::Demonstration* out) {
  convert::DemonstrationToProto(d.demo, out);
  out->set_name(convert::MakeName("demonstrations", d.id));
  out->set_workspace("workspaces/" + d.workspace_id);
  out->set_structure(convert::MakeName("structures", d.structure_id));
  out->set_client_request_id(d.client_request_id);
  convert::MillisToTimestamp(d.create_time_ms, out->mutable_create_time());
}

void ModelToProto(const storage::ModelRecord& m, v1::Model* out) {
  out->set_name(convert::MakeName("models", m.version));
  out->set_version(m.version);
  out->set_workspace("workspaces/" + m.workspace_id);
  convert::MillisToTimestamp(m.create_time_ms, out->mutable_create_time());
  out->set_training_job(m.training_job);
  out->mutable_metrics()->ParseFromString(m.metrics);
  out->mutable_architecture()->ParseFromString(m.architecture);
  out->set_artifact_size_bytes(m.artifact_size);
  out->set_artifact_sha256(m.artifact_sha256);
  out->set_production(m.production);
  if (m.promote_time_ms != 0) {
    convert::MillisToTimestamp(m.promote_time_ms, out->mutable_promote_time());
  }
}

}  // namespace

DemostoreService::DemostoreService(storage::Store& store, const server::Authorizer& auth,
                                   Limits limits)
    : store_(store), auth_(auth), limits_(limits) {}

void DemostoreService::Shutdown() {
  std::lock_guard lock(watch_mu_);
  shutting_down_ = true;
  watch_cv_.notify_all();
}

void DemostoreService::NotifyProductionChanged() {
  std::lock_guard lock(watch_mu_);
  ++production_changes_;
  watch_cv_.notify_all();
}

StatusOr<WorkspaceSpec> DemostoreService::SpecOf(const std::string& workspace_id) {
  {
    std::lock_guard lock(specs_mu_);
    auto it = specs_.find(workspace_id);
    if (it != specs_.end()) return it->second;
  }
  StatusOr<storage::WorkspaceRecord> w = store_.GetWorkspace(workspace_id);
  if (!w.ok()) return w.status();
  std::lock_guard lock(specs_mu_);
  specs_.emplace(workspace_id, w->spec);
  return w->spec;
}

StatusOr<storage::DemoFilter> DemostoreService::FilterFromProto(
    const v1::DemonstrationFilter& proto) {
  storage::DemoFilter filter;
  StatusOr<std::string> workspace = convert::ParseWorkspaceName(proto.workspace());
  if (!workspace.ok()) return workspace.status().WithContext("filter");
  filter.workspace_id = *workspace;
  for (const auto& name : proto.structures()) {
    StatusOr<int64_t> id = convert::ParseName(name, "structures");
    if (!id.ok()) return id.status().WithContext("filter.structures");
    filter.structure_ids.push_back(*id);
  }
  for (const auto& name : proto.exclude_structures()) {
    StatusOr<int64_t> id = convert::ParseName(name, "structures");
    if (!id.ok()) return id.status().WithContext("filter.exclude_structures");
    filter.exclude_structure_ids.push_back(*id);
  }
  filter.demonstrators.assign(proto.demonstrators().begin(), proto.demonstrators().end());
  for (int source : proto.sources()) {
    DemoSource s = convert::SourceFromProto(static_cast<v1::DemoSource>(source));
    if (s == DemoSource::kUnspecified) {
      return Status::InvalidArgument("filter.sources: " + std::to_string(source) +
                                     " is not a source");
    }
    filter.sources.push_back(s);
  }
  if (proto.has_start_time()) filter.start_ms = convert::TimestampToMillis(proto.start_time());
  if (proto.has_end_time()) filter.end_ms = convert::TimestampToMillis(proto.end_time());
  return filter;
}

// ---- Workspaces.

grpc::Status DemostoreService::GetWorkspace(grpc::ServerContext* ctx,
                                            const v1::GetWorkspaceRequest* request,
                                            v1::Workspace* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "GetWorkspace");
  RT_ASSIGN_OR_RETURN_GRPC(id, convert::ParseWorkspaceName(request->name()));
  RT_ASSIGN_OR_RETURN_GRPC(workspace, store_.GetWorkspace(id));
  WorkspaceToProto(workspace, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::ListWorkspaces(grpc::ServerContext* ctx,
                                              const v1::ListWorkspacesRequest*,
                                              v1::ListWorkspacesResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "ListWorkspaces");
  RT_ASSIGN_OR_RETURN_GRPC(workspaces, store_.ListWorkspaces());
  for (const auto& w : workspaces) WorkspaceToProto(w, out->add_workspaces());
  return grpc::Status::OK;
}

grpc::Status DemostoreService::CreateWorkspace(grpc::ServerContext* ctx,
                                               const v1::CreateWorkspaceRequest* request,
                                               v1::Workspace* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "CreateWorkspace");
  StatusOr<WorkspaceSpec> spec = convert::SpecFromProto(request->spec());
  if (!spec.ok()) return ToGrpc(spec.status().WithContext("spec"));
  RT_ASSIGN_OR_RETURN_GRPC(
      created, store_.CreateWorkspace({request->workspace_id(), *spec, request->display_name()}));
  WorkspaceToProto(created, out);
  return grpc::Status::OK;
}

// ---- Structures.

grpc::Status DemostoreService::CreateStructure(grpc::ServerContext* ctx,
                                               const v1::CreateStructureRequest* request,
                                               v1::Structure* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "CreateStructure");
  const v1::Structure& in = request->structure();
  RT_ASSIGN_OR_RETURN_GRPC(workspace, convert::ParseWorkspaceName(in.workspace()));
  RT_ASSIGN_OR_RETURN_GRPC(spec, SpecOf(workspace));
  StatusOr<Structure> structure = Structure::Parse(spec, in.grid());
  if (!structure.ok()) return ToGrpc(structure.status().WithContext("grid"));
  RT_ASSIGN_OR_RETURN_GRPC(record, store_.CreateStructure(workspace, *structure, in.label()));
  StructureToProto(record, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::GetStructure(grpc::ServerContext* ctx,
                                            const v1::GetStructureRequest* request,
                                            v1::Structure* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "GetStructure");
  RT_ASSIGN_OR_RETURN_GRPC(id, convert::ParseName(request->name(), "structures"));
  RT_ASSIGN_OR_RETURN_GRPC(record, store_.GetStructure(id));
  StructureToProto(record, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::ListStructures(grpc::ServerContext* ctx,
                                              const v1::ListStructuresRequest* request,
                                              v1::ListStructuresResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "ListStructures");
  RT_ASSIGN_OR_RETURN_GRPC(page, PageFrom(request->page_size(), request->page_token()));
  storage::StructureFilter filter;
  RT_ASSIGN_OR_RETURN_GRPC(workspace, convert::ParseWorkspaceName(request->workspace()));
  filter.workspace_id = workspace;
  switch (request->demonstrations()) {
    case v1::ListStructuresRequest::WITH_DEMONSTRATIONS:
      filter.presence = storage::StructureFilter::Presence::kWith;
      break;
    case v1::ListStructuresRequest::WITHOUT_DEMONSTRATIONS:
      filter.presence = storage::StructureFilter::Presence::kWithout;
      break;
    default: break;
  }
  if (request->min_blocks() < 0 || request->max_blocks() < 0) {
    return Invalid("min_blocks, max_blocks: must not be negative");
  }
  filter.min_blocks = request->min_blocks();
  filter.max_blocks = request->max_blocks();
  RT_ASSIGN_OR_RETURN_GRPC(result, store_.ListStructures(filter, page));
  for (const auto& s : result.items) StructureToProto(s, out->add_structures());
  out->set_next_page_token(convert::MakePageToken(result.next_after_id));
  out->set_total_size(result.total);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::DeleteStructure(grpc::ServerContext* ctx,
                                               const v1::DeleteStructureRequest* request,
                                               google::protobuf::Empty*) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "DeleteStructure");
  RT_ASSIGN_OR_RETURN_GRPC(id, convert::ParseName(request->name(), "structures"));
  return ToGrpc(store_.DeleteStructure(id, request->force()));
}

// ---- Demonstrations.

grpc::Status DemostoreService::SubmitDemonstration(grpc::ServerContext* ctx,
                                                   const v1::SubmitDemonstrationRequest* request,
                                                   v1::Demonstration* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "SubmitDemonstration");
  RT_ASSIGN_OR_RETURN_GRPC(workspace,
                           convert::ParseWorkspaceName(request->demonstration().workspace()));
  RT_ASSIGN_OR_RETURN_GRPC(spec, SpecOf(workspace));
  RT_ASSIGN_OR_RETURN_GRPC(demo, convert::DemonstrationFromProto(spec, request->demonstration()));
  RT_ASSIGN_OR_RETURN_GRPC(result,
                           store_.SubmitDemonstration(workspace, demo, request->client_request_id()));
  DemonstrationToProto(result.record, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::BatchSubmitDemonstrations(
    grpc::ServerContext* ctx, grpc::ServerReader<v1::BatchSubmitDemonstrationsRequest>* reader,
    v1::BatchSubmitDemonstrationsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "BatchSubmitDemonstrations");
  RT_ADMIT_STREAM(auth_, ctx, "BatchSubmitDemonstrations");
  v1::BatchSubmitDemonstrationsRequest request;
  bool first = true;
  bool all_or_nothing = true;
  std::string workspace;
  std::optional<WorkspaceSpec> spec;
  std::vector<storage::Store::BatchItem> items;
  std::vector<std::pair<int64_t, Status>> conversion_errors;
  int64_t received = 0;
  while (reader->Read(&request)) {
    ++received;
    if (received > limits_.max_batch_items) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "batch: more than " + std::to_string(limits_.max_batch_items) +
                              " items (max_batch_items); split the batch");
    }
    const int64_t line = request.line() != 0 ? request.line() : received;
    const std::string where = "line " + std::to_string(line);
    StatusOr<std::string> ws =
        convert::ParseWorkspaceName(request.item().demonstration().workspace());
    if (first) {
      // The first item fixes the batch's mode and workspace.
      if (!ws.ok()) return ToGrpc(ws.status().WithContext(where));
      all_or_nothing = request.mode() != v1::EACH_ITEM;
      workspace = *ws;
      StatusOr<WorkspaceSpec> s = SpecOf(workspace);
      if (!s.ok()) return ToGrpc(s.status().WithContext(where));
      spec = *s;
      first = false;
    }
    Status item_status;
    if (!ws.ok()) {
      item_status = ws.status();
    } else if (*ws != workspace) {
      item_status = Status::InvalidArgument("workspace: a batch holds one workspace (\"" +
                                            workspace + "\"), this item is in \"" + *ws + "\"");
    }
    StatusOr<Demonstration> demo =
        item_status.ok() ? convert::DemonstrationFromProto(*spec, request.item().demonstration())
                         : StatusOr<Demonstration>(item_status);
    if (!demo.ok()) {
      if (all_or_nothing) return ToGrpc(demo.status().WithContext(where));
      conversion_errors.emplace_back(line, demo.status());
      continue;
    }
    items.push_back({std::move(*demo), request.item().client_request_id(), line});
  }
  // Read() also ends when the client cancels: a half-sent batch is never stored.
  if (ctx->IsCancelled()) {
    return grpc::Status(grpc::StatusCode::CANCELLED, "batch cancelled by the client; nothing stored");
  }
  out->set_received(received);
  if (received == 0) return grpc::Status::OK;
  StatusOr<storage::Store::BatchOutcome> outcome = store_.SubmitBatch(workspace, items, all_or_nothing);
  if (!outcome.ok()) return ToGrpc(outcome.status());
  out->set_stored(outcome->stored);
  out->set_duplicates(outcome->duplicates);
  auto all_errors = conversion_errors;
  all_errors.insert(all_errors.end(), outcome->errors.begin(), outcome->errors.end());
  std::sort(all_errors.begin(), all_errors.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (const auto& [line, status] : all_errors) {
    auto* e = out->add_errors();
    e->set_line(line);
    e->set_code(static_cast<int32_t>(status.code()));
    e->set_message("line " + std::to_string(line) + ": " + status.message());
  }
  return grpc::Status::OK;
}

grpc::Status DemostoreService::GetDemonstration(grpc::ServerContext* ctx,
                                                const v1::GetDemonstrationRequest* request,
                                                v1::Demonstration* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "GetDemonstration");
  RT_ASSIGN_OR_RETURN_GRPC(id, convert::ParseName(request->name(), "demonstrations"));
  RT_ASSIGN_OR_RETURN_GRPC(record, store_.GetDemonstration(id));
  DemonstrationToProto(record, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::ListDemonstrations(grpc::ServerContext* ctx,
                                                  const v1::ListDemonstrationsRequest* request,
                                                  v1::ListDemonstrationsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "ListDemonstrations");
  RT_ASSIGN_OR_RETURN_GRPC(page, PageFrom(request->page_size(), request->page_token()));
  RT_ASSIGN_OR_RETURN_GRPC(filter, FilterFromProto(request->filter()));
  RT_ASSIGN_OR_RETURN_GRPC(result, store_.ListDemonstrations(filter, page));
  for (const auto& d : result.items) DemonstrationToProto(d, out->add_demonstrations());
  out->set_next_page_token(convert::MakePageToken(result.next_after_id));
  out->set_total_size(result.total);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::DeleteDemonstration(grpc::ServerContext* ctx,
                                                   const v1::DeleteDemonstrationRequest* request,
                                                   google::protobuf::Empty*) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "DeleteDemonstration");
  RT_ASSIGN_OR_RETURN_GRPC(id, convert::ParseName(request->name(), "demonstrations"));
  return ToGrpc(store_.DeleteDemonstration(id));
}

// ---- Replay (Algorithm 1).

grpc::Status DemostoreService::StreamReplay(grpc::ServerContext* ctx,
                                            const v1::StreamReplayRequest* request,
                                            grpc::ServerWriter<v1::StreamReplayResponse>* writer) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "StreamReplay");
  RT_ADMIT_STREAM(auth_, ctx, "StreamReplay");
  if (request->chunk_size() < 0 || request->chunk_size() > kMaxChunkPairs) {
    return Invalid("chunk_size: " + std::to_string(request->chunk_size()) + " is outside 0.." +
                   std::to_string(kMaxChunkPairs));
  }
  const int chunk_pairs = request->chunk_size() == 0 ? kDefaultChunkPairs : request->chunk_size();
  RT_ASSIGN_OR_RETURN_GRPC(filter, FilterFromProto(request->filter()));
  RT_ASSIGN_OR_RETURN_GRPC(spec, SpecOf(filter.workspace_id));

  // One snapshot: the header's totals and the pairs describe the same set.
  std::vector<storage::DemonstrationRecord> records;
  int64_t pairs = 0;
  std::set<int64_t> structures;
  Status read = store_.ForEachDemonstration(filter, [&](const storage::DemonstrationRecord& d) {
    pairs += static_cast<int64_t>(d.demo.actions.size());
    structures.insert(d.structure_id);
    records.push_back(d);
    return !ctx->IsCancelled();
  });
  if (!read.ok()) return ToGrpc(read);
  if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");

  v1::StreamReplayResponse message;
  auto* header = message.mutable_header();
  convert::SpecToProto(spec, header->mutable_workspace());
  header->set_demonstrations(static_cast<int64_t>(records.size()));
  header->set_pairs(pairs);
  header->set_structures(static_cast<int64_t>(structures.size()));
  if (!writer->Write(message)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");

  message.Clear();
  auto* chunk = message.mutable_chunk();
  int pairs_in_chunk = 0;
  std::vector<int8_t> encoding(spec.action_count());
  for (const auto& record : records) {
    auto* group = chunk->add_demonstrations();
    group->set_demonstration(convert::MakeName("demonstrations", record.id));
    group->set_structure(convert::MakeName("structures", record.structure_id));
    group->set_demonstrator(record.demo.demonstrator);
    Status replayed = ReplayDemonstration(
        record.demo, [&](const State& state, int action_id, int step) {
          auto* pair = group->add_pairs();
          state.Encode(encoding.data());
          pair->set_state(reinterpret_cast<const char*>(encoding.data()), encoding.size());
          pair->set_action(action_id);
          pair->set_step(step);
        });
    if (!replayed.ok()) {
      // Stored demonstrations were validated on the way in; this is damage, not bad input.
      return ToGrpc(Status::DataLoss(group->demonstration() + ": " + replayed.message()));
    }
    pairs_in_chunk += group->pairs_size();
    if (pairs_in_chunk >= chunk_pairs) {
      if (!writer->Write(message)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
      chunk->clear_demonstrations();
      pairs_in_chunk = 0;
    }
  }
  if (chunk->demonstrations_size() > 0 && !writer->Write(message)) {
    return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
  }
  return grpc::Status::OK;
}

// ---- Model registry.

StatusOr<storage::ModelRecord> DemostoreService::ResolveModel(const std::string& name) {
  constexpr std::string_view kProduction = "models/production";
  if (name == kProduction) return store_.GetProductionModel("default");
  StatusOr<int64_t> version = convert::ParseName(name, "models");
  if (!version.ok()) {
    return Status::InvalidArgument("name \"" + name +
                                   "\": expected models/{version} or models/production");
  }
  return store_.GetModel(*version);
}

grpc::Status DemostoreService::UploadModel(grpc::ServerContext* ctx,
                                           grpc::ServerReader<v1::UploadModelRequest>* reader,
                                           v1::Model* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "UploadModel");
  RT_ADMIT_STREAM(auth_, ctx, "UploadModel");
  v1::UploadModelRequest request;
  if (!reader->Read(&request) || !request.has_model()) {
    return Invalid("the first message must carry the model's metadata (field \"model\")");
  }
  const v1::Model meta = request.model();
  const bool promote = request.promote();
  if (meta.artifact_sha256().empty()) return Invalid("model.artifact_sha256: required");
  RT_ASSIGN_OR_RETURN_GRPC(workspace, convert::ParseWorkspaceName(meta.workspace()));
  std::string artifact;
  while (reader->Read(&request)) {
    if (request.has_model()) return Invalid("model metadata may only come in the first message");
    if (static_cast<int64_t>(artifact.size() + request.chunk().size()) >
        limits_.max_artifact_bytes) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "artifact: over " + std::to_string(limits_.max_artifact_bytes) +
                              " bytes (max_artifact_bytes)");
    }
    artifact += request.chunk();
  }
  if (artifact.empty()) return Invalid("artifact: no bytes received");
  storage::ModelRecord record;
  record.workspace_id = workspace;
  record.training_job = meta.training_job();
  record.metrics = meta.metrics().SerializeAsString();
  record.architecture = meta.architecture().SerializeAsString();
  record.artifact_sha256 = meta.artifact_sha256();
  record.artifact_size = meta.artifact_size_bytes();
  RT_ASSIGN_OR_RETURN_GRPC(stored, store_.PutModel(record, artifact, promote));
  ModelToProto(stored, out);
  spdlog::info("stored model version {} ({} bytes){}", stored.version, stored.artifact_size,
               promote ? ", promoted to production" : "");
  if (promote) NotifyProductionChanged();
  return grpc::Status::OK;
}

grpc::Status DemostoreService::GetModel(grpc::ServerContext* ctx,
                                        const v1::GetModelRequest* request, v1::Model* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "GetModel");
  RT_ASSIGN_OR_RETURN_GRPC(record, ResolveModel(request->name()));
  ModelToProto(record, out);
  return grpc::Status::OK;
}

grpc::Status DemostoreService::DownloadModel(grpc::ServerContext* ctx,
                                             const v1::DownloadModelRequest* request,
                                             grpc::ServerWriter<v1::DownloadModelResponse>* writer) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "DownloadModel");
  RT_ADMIT_STREAM(auth_, ctx, "DownloadModel");
  RT_ASSIGN_OR_RETURN_GRPC(record, ResolveModel(request->name()));
  RT_ASSIGN_OR_RETURN_GRPC(artifact, store_.ReadArtifact(record.version));
  v1::DownloadModelResponse message;
  ModelToProto(record, message.mutable_model());
  if (!writer->Write(message)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
  for (size_t offset = 0; offset < artifact.size(); offset += kDownloadChunkBytes) {
    message.Clear();
    message.set_chunk(artifact.substr(offset, kDownloadChunkBytes));
    if (!writer->Write(message)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
  }
  return grpc::Status::OK;
}

grpc::Status DemostoreService::ListModels(grpc::ServerContext* ctx,
                                          const v1::ListModelsRequest* request,
                                          v1::ListModelsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "ListModels");
  RT_ASSIGN_OR_RETURN_GRPC(page, PageFrom(request->page_size(), request->page_token()));
  RT_ASSIGN_OR_RETURN_GRPC(workspace, convert::ParseWorkspaceName(request->workspace()));
  RT_ASSIGN_OR_RETURN_GRPC(result, store_.ListModels(workspace, page));
  for (const auto& m : result.items) ModelToProto(m, out->add_models());
  out->set_next_page_token(convert::MakePageToken(result.next_after_id));
  return grpc::Status::OK;
}

grpc::Status DemostoreService::PromoteModel(grpc::ServerContext* ctx,
                                            const v1::PromoteModelRequest* request,
                                            v1::Model* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "PromoteModel");
  RT_ASSIGN_OR_RETURN_GRPC(version, convert::ParseName(request->name(), "models"));
  RT_ASSIGN_OR_RETURN_GRPC(record, store_.PromoteModel(version));
  ModelToProto(record, out);
  spdlog::info("model version {} promoted to production", version);
  NotifyProductionChanged();
  return grpc::Status::OK;
}

grpc::Status DemostoreService::WatchProductionModel(grpc::ServerContext* ctx,
                                                    const v1::WatchProductionModelRequest* request,
                                                    grpc::ServerWriter<v1::Model>* writer) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "WatchProductionModel");
  RT_ADMIT_STREAM(auth_, ctx, "WatchProductionModel");
  RT_ASSIGN_OR_RETURN_GRPC(workspace, convert::ParseWorkspaceName(request->workspace()));
  int64_t sent_version = 0;
  int64_t seen_changes = -1;
  while (true) {
    {
      std::unique_lock lock(watch_mu_);
      // Wake on a promotion or shutdown; also every 200 ms to notice a cancelled client.
      watch_cv_.wait_for(lock, std::chrono::milliseconds(200), [&] {
        return shutting_down_ || production_changes_ != seen_changes;
      });
      if (shutting_down_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "store shutting down");
      seen_changes = production_changes_;
    }
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
    StatusOr<storage::ModelRecord> production = store_.GetProductionModel(workspace);
    if (!production.ok()) {
      if (production.status().code() == StatusCode::kNotFound) continue;
      return ToGrpc(production.status());
    }
    if (production->version == sent_version) continue;
    v1::Model model;
    ModelToProto(*production, &model);
    if (!writer->Write(model)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    sent_version = production->version;
  }
}

// ---- Statistics.

grpc::Status DemostoreService::GetStatistics(grpc::ServerContext* ctx,
                                             const v1::GetStatisticsRequest* request,
                                             v1::Statistics* out) {
  RT_AUTHORIZE(auth_, ctx, v1::DemonstrationStore, "GetStatistics");
  RT_ASSIGN_OR_RETURN_GRPC(filter, FilterFromProto(request->filter()));
  RT_ASSIGN_OR_RETURN_GRPC(stats, store_.ComputeStatistics(filter));
  out->set_demonstrations(stats.demonstrations);
  out->set_structures(static_cast<int64_t>(stats.per_structure.size()));
  out->set_demonstrators(static_cast<int64_t>(stats.by_demonstrator.size()));
  out->set_state_action_pairs(stats.state_action_pairs);
  for (const auto& [k, v] : stats.by_source) (*out->mutable_by_source())[k] = v;
  for (const auto& [k, v] : stats.by_demonstrator) (*out->mutable_by_demonstrator())[k] = v;
  for (const auto& [k, v] : stats.by_block_count) {
    (*out->mutable_by_block_count())[std::to_string(k)] = v;
  }
  for (const auto& s : stats.per_structure) {
    auto* p = out->add_per_structure();
    p->set_structure(convert::MakeName("structures", s.structure_id));
    if (StatusOr<storage::StructureRecord> r = store_.GetStructure(s.structure_id); r.ok()) {
      p->set_grid(r->structure.ToText());
    }
    p->set_demonstrations(s.agreement.demonstrations);
    p->set_distinct_orders(s.agreement.distinct_orders);
    p->set_pairwise_order_agreement(s.agreement.pairwise_order_agreement);
    p->set_modal_order_share(s.agreement.modal_order_share);
  }
  out->set_mean_pairwise_order_agreement(stats.mean_pairwise_order_agreement);
  out->set_mean_modal_order_share(stats.mean_modal_order_share);
  return grpc::Status::OK;
}

}  // namespace robotteam::demostore
