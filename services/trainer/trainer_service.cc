#include "services/trainer/trainer_service.h"

#include <limits>

#include "core/replay.h"
#include "core/training/evaluation.h"
#include "services/common/convert.h"
#include "services/common/metrics.h"
#include "services/common/model_artifact.h"

namespace robotteam::trainer {
namespace {

using server::ToGrpc;
constexpr int kMaxInlineDemonstrations = 100'000;

}  // namespace

TrainerService::TrainerService(JobManager& jobs, const server::StoreClient& store,
                               const server::Authorizer& auth)
    : jobs_(jobs), store_(store), auth_(auth) {}

grpc::Status TrainerService::CreateTrainingJob(grpc::ServerContext* ctx,
                                               const v1::CreateTrainingJobRequest* request,
                                               v1::TrainingJob* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "CreateTrainingJob");
  RT_ASSIGN_OR_RETURN_GRPC(job, jobs_.Create(request->job()));
  *out = job;
  return grpc::Status::OK;
}

grpc::Status TrainerService::GetTrainingJob(grpc::ServerContext* ctx,
                                            const v1::GetTrainingJobRequest* request,
                                            v1::TrainingJob* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "GetTrainingJob");
  RT_ASSIGN_OR_RETURN_GRPC(job, jobs_.Get(request->name()));
  *out = job;
  return grpc::Status::OK;
}

grpc::Status TrainerService::ListTrainingJobs(grpc::ServerContext* ctx,
                                              const v1::ListTrainingJobsRequest* request,
                                              v1::ListTrainingJobsResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "ListTrainingJobs");
  if (Status s = server::ValidatePageSize("page_size", request->page_size()); !s.ok()) {
    return ToGrpc(s);
  }
  RT_ASSIGN_OR_RETURN_GRPC(after, convert::ParsePageToken(request->page_token()));
  int64_t next = 0;
  for (auto& job : jobs_.List(after, server::EffectivePageSize(request->page_size()), &next)) {
    *out->add_jobs() = std::move(job);
  }
  out->set_next_page_token(convert::MakePageToken(next));
  return grpc::Status::OK;
}

grpc::Status TrainerService::StreamTrainingProgress(
    grpc::ServerContext* ctx, const v1::StreamTrainingProgressRequest* request,
    grpc::ServerWriter<v1::TrainingProgress>* writer) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "StreamTrainingProgress");
  RT_ADMIT_STREAM(auth_, ctx, "StreamTrainingProgress");
  if (StatusOr<v1::TrainingJob> job = jobs_.Get(request->name()); !job.ok()) {
    return ToGrpc(job.status());
  }
  // Every record so far at once (so that a client that comes late still draws the whole
  // curve), then every later one.
  std::vector<v1::TrainingProgress> records;
  const StatusOr<bool> any =
      jobs_.WaitForProgress(request->name(), 0, &records, std::chrono::steady_clock::now());
  if (!any.ok()) return ToGrpc(any.status());
  for (const auto& r : records) {
    if (!writer->Write(r)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
  }
  size_t next = records.size();
  if (!*any) return grpc::Status::OK;  // an ended job: that was all of it
  while (true) {
    // Wake at least every 200 ms to notice a client that went away.
    StatusOr<bool> more = jobs_.WaitForProgress(
        request->name(), next, &records,
        std::chrono::steady_clock::now() + std::chrono::milliseconds(200));
    if (!more.ok()) return ToGrpc(more.status());
    for (const auto& r : records) {
      if (!writer->Write(r)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    }
    next += records.size();
    if (!*more) break;
    if (ctx->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "client cancelled");
  }
  return grpc::Status::OK;
}

grpc::Status TrainerService::CancelTrainingJob(grpc::ServerContext* ctx,
                                               const v1::CancelTrainingJobRequest* request,
                                               v1::TrainingJob* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "CancelTrainingJob");
  RT_ASSIGN_OR_RETURN_GRPC(job, jobs_.Cancel(request->name()));
  *out = job;
  return grpc::Status::OK;
}

grpc::Status TrainerService::EvaluateModel(grpc::ServerContext* ctx,
                                           const v1::EvaluateModelRequest* request,
                                           v1::EvaluateModelResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Trainer, "EvaluateModel");
  if (request->model().empty()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "model: required (\"models/{version}\" or \"models/production\")");
  }
  if (request->demonstrations_size() > kMaxInlineDemonstrations) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "demonstrations: over " + std::to_string(kMaxInlineDemonstrations) +
                            " (max_inline_demonstrations)");
  }
  RT_ASSIGN_OR_RETURN_GRPC(downloaded, store_.DownloadModel(request->model()));
  RT_ASSIGN_OR_RETURN_GRPC(loaded, artifact::ParseModelArtifact(downloaded.artifact));
  std::vector<Demonstration> demos;
  if (request->demonstrations_size() > 0) {
    for (int i = 0; i < request->demonstrations_size(); ++i) {
      const v1::EvaluationDemonstration& in = request->demonstrations(i);
      v1::Demonstration proto;
      proto.set_grid(in.grid());
      proto.set_demonstrator(in.demonstrator());
      *proto.mutable_actions() = in.actions();
      const std::string where = "demonstrations[" + std::to_string(i) + "]";
      StatusOr<Demonstration> demo = convert::DemonstrationFromProto(loaded.spec, proto);
      if (!demo.ok()) return ToGrpc(demo.status().WithContext(where));
      if (Status s = ValidateDemonstration(*demo); !s.ok()) return ToGrpc(s.WithContext(where));
      demos.push_back(std::move(*demo));
    }
  } else {
    RT_ASSIGN_OR_RETURN_GRPC(replay, store_.ReadReplay(request->filter(),
                                                       [ctx] { return ctx->IsCancelled(); }));
    for (auto& d : replay.demonstrations) demos.push_back(std::move(d.demonstration));
  }
  const training::ModelPolicy policy = loaded.Policy();
  if (request->include_reference()) {
    RT_ASSIGN_OR_RETURN_GRPC(rule, artifact::FittedRuleOf(loaded.metadata));
    RT_ASSIGN_OR_RETURN_GRPC(result, training::EvaluateWithBaselines(policy, demos, rule));
    artifact::EvaluationToProto(result, out->mutable_metrics());
  } else {
    RT_ASSIGN_OR_RETURN_GRPC(result, training::Evaluate(policy, demos));
    artifact::MetricsToProto(result, out->mutable_metrics());
  }
  out->set_model(downloaded.model.name());
  return grpc::Status::OK;
}

}  // namespace robotteam::trainer
