// The Trainer gRPC service: the edge between robotteam.v1.Trainer and the JobManager (jobs) and
// core/training (EvaluateModel).
//
//   JobManager jobs(options, store);
//   TrainerService service(jobs, store, host.authorizer());
//   host.AddService(&service, v1::Trainer::service_full_name());
//
// Thread safety: gRPC calls the handlers from many threads at once; the JobManager and the
// StoreClient are thread-safe and the service holds nothing else.
#pragma once

#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/trainer/job_manager.h"

namespace robotteam::trainer {

class TrainerService final : public v1::Trainer::Service {
 public:
  TrainerService(JobManager& jobs, const server::StoreClient& store,
                 const server::Authorizer& auth);

  grpc::Status CreateTrainingJob(grpc::ServerContext*, const v1::CreateTrainingJobRequest*,
                                 v1::TrainingJob*) override;
  grpc::Status GetTrainingJob(grpc::ServerContext*, const v1::GetTrainingJobRequest*,
                              v1::TrainingJob*) override;
  grpc::Status ListTrainingJobs(grpc::ServerContext*, const v1::ListTrainingJobsRequest*,
                                v1::ListTrainingJobsResponse*) override;
  grpc::Status StreamTrainingProgress(grpc::ServerContext*,
                                      const v1::StreamTrainingProgressRequest*,
                                      grpc::ServerWriter<v1::TrainingProgress>*) override;
  grpc::Status CancelTrainingJob(grpc::ServerContext*, const v1::CancelTrainingJobRequest*,
                                 v1::TrainingJob*) override;
  grpc::Status EvaluateModel(grpc::ServerContext*, const v1::EvaluateModelRequest*,
                             v1::EvaluateModelResponse*) override;

 private:
  JobManager& jobs_;
  const server::StoreClient& store_;
  const server::Authorizer& auth_;
};

}  // namespace robotteam::trainer
