#include "services/common/store_client.h"

#include "core/sha256.h"
#include "services/common/convert.h"
#include "services/common/server.h"

namespace robotteam::server {
namespace {

constexpr size_t kUploadChunkBytes = 1 << 20;
// Whole-set reads and artifact moves may take far longer than one request.
constexpr std::chrono::minutes kBulkTimeout{10};

}  // namespace

bool IsTransient(const Status& status) {
  return status.code() == StatusCode::kUnavailable ||
         status.code() == StatusCode::kDeadlineExceeded;
}

Status StoreClient::Named(const grpc::Status& s, std::string_view call) const {
  Status status = FromGrpc(s).WithContext(std::string(call));
  // When the store itself cannot be reached, say which store: the caller's logs and job errors
  // then point at the address to check.
  if (IsTransient(status)) status = status.WithContext("demonstration store " + options_.address);
  return status;
}

StoreClient::StoreClient(ChannelOptions options, std::chrono::milliseconds timeout)
    : options_(std::move(options)),
      timeout_(timeout),
      channel_(MakeChannel(options_)),
      stub_(v1::DemonstrationStore::NewStub(channel_)) {}

void StoreClient::Prepare(grpc::ClientContext* context, std::chrono::milliseconds timeout) const {
  PrepareContext(context, options_, timeout);
}

StatusOr<ReplaySet> StoreClient::ReadReplay(const v1::DemonstrationFilter& filter,
                                            const std::function<bool()>& cancelled) const {
  grpc::ClientContext ctx;
  Prepare(&ctx, kBulkTimeout);
  v1::StreamReplayRequest request;
  *request.mutable_filter() = filter;
  auto reader = stub_->StreamReplay(&ctx, request);
  v1::StreamReplayResponse message;
  if (!reader->Read(&message) || !message.has_header()) {
    grpc::Status s = reader->Finish();
    if (!s.ok()) return Named(s, "StreamReplay");
    return Status::DataLoss("StreamReplay: the stream did not start with a header");
  }
  StatusOr<WorkspaceSpec> spec = convert::SpecFromProto(message.header().workspace());
  if (!spec.ok()) return spec.status().WithContext("StreamReplay: header");
  ReplaySet set{.spec = *spec};
  const int actions = spec->action_count();
  while (reader->Read(&message)) {
    if (cancelled && cancelled()) {
      ctx.TryCancel();
      reader->Finish();
      return Status::Cancelled("StreamReplay: cancelled");
    }
    for (const v1::ReplayDemonstration& d : message.chunk().demonstrations()) {
      ReplayedDemonstration out{.name = d.demonstration(), .structure = d.structure()};
      out.demonstration.structure = Structure(*spec);
      out.demonstration.demonstrator = d.demonstrator();
      for (const v1::StateActionPair& pair : d.pairs()) {
        if (static_cast<int>(pair.state().size()) != actions || pair.action() < 0 ||
            pair.action() >= actions) {
          return Status::DataLoss("StreamReplay: " + d.demonstration() + " step " +
                                  std::to_string(pair.step()) +
                                  ": the pair does not fit the workspace");
        }
        out.states.emplace_back(pair.state().begin(), pair.state().end());
        out.actions.push_back(pair.action());
        const Action action = spec->ActionAt(pair.action());
        out.demonstration.actions.push_back(action);
        out.demonstration.structure.Set(action.cell, action.block);
      }
      set.pairs += static_cast<int64_t>(out.actions.size());
      set.demonstrations.push_back(std::move(out));
    }
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Named(s, "StreamReplay");
  return set;
}

StatusOr<StoreClient::DownloadedModel> StoreClient::DownloadModel(const std::string& name) const {
  grpc::ClientContext ctx;
  Prepare(&ctx, kBulkTimeout);
  v1::DownloadModelRequest request;
  request.set_name(name);
  auto reader = stub_->DownloadModel(&ctx, request);
  v1::DownloadModelResponse message;
  DownloadedModel out;
  while (reader->Read(&message)) {
    if (message.has_model()) {
      out.model = message.model();
    } else {
      out.artifact += message.chunk();
    }
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Named(s, "DownloadModel " + name);
  return out;
}

StatusOr<v1::Model> StoreClient::UploadModel(const std::string& artifact, v1::Model metadata,
                                             bool promote) const {
  grpc::ClientContext ctx;
  Prepare(&ctx, kBulkTimeout);
  v1::Model stored;
  auto writer = stub_->UploadModel(&ctx, &stored);
  metadata.set_artifact_sha256(Sha256Hex(artifact));
  metadata.set_artifact_size_bytes(static_cast<int64_t>(artifact.size()));
  v1::UploadModelRequest message;
  *message.mutable_model() = std::move(metadata);
  message.set_promote(promote);
  bool open = writer->Write(message);
  for (size_t offset = 0; open && offset < artifact.size(); offset += kUploadChunkBytes) {
    message.Clear();
    message.set_chunk(artifact.substr(offset, kUploadChunkBytes));
    open = writer->Write(message);
  }
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  if (!s.ok()) return Named(s, "UploadModel");
  return stored;
}

StatusOr<v1::Demonstration> StoreClient::SubmitDemonstration(
    const v1::SubmitDemonstrationRequest& request) const {
  grpc::ClientContext ctx;
  Prepare(&ctx, timeout_);
  v1::Demonstration out;
  grpc::Status s = stub_->SubmitDemonstration(&ctx, request, &out);
  if (!s.ok()) return Named(s, "SubmitDemonstration");
  return out;
}

StatusOr<WorkspaceSpec> StoreClient::GetWorkspaceSpec(const std::string& name) const {
  grpc::ClientContext ctx;
  Prepare(&ctx, timeout_);
  v1::GetWorkspaceRequest request;
  request.set_name(name);
  v1::Workspace workspace;
  grpc::Status s = stub_->GetWorkspace(&ctx, request, &workspace);
  if (!s.ok()) return Named(s, "GetWorkspace " + name);
  return convert::SpecFromProto(workspace.spec());
}

}  // namespace robotteam::server
