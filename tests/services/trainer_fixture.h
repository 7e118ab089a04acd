// An in-process trainer on loopback (JobManager + TrainerService on a ServiceHost), against a
// store at `store_address`, for tests over real channels.
//
//   testing::TrainerServer trainer(store.address(), dir.path());
//   v1::TrainingJob job, created;
//   *job.mutable_config() = testing::TinyConfig();
//   ASSERT_TRUE(trainer.Create(job, &created).ok());
//   trainer.Follow(created.name());                  // the progress stream to its end
#pragma once

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/trainer/job_manager.h"
#include "services/trainer/trainer_service.h"

namespace robotteam::testing {

// A network small enough to train in a second.
inline v1::TrainingConfig TinyConfig(int epochs = 3) {
  v1::TrainingConfig c;
  c.mutable_architecture()->add_conv_channels(4);
  c.mutable_architecture()->add_dense_units(16);
  c.set_epochs(epochs);
  c.set_batch_size(32);
  c.set_seed(7);
  c.set_threads(1);
  return c;
}

class TrainerServer {
 public:
  TrainerServer(const std::string& store_address, const std::string& data_dir,
                int max_queued = 16, server::ServerOptions options = {},
                double store_retry_seconds = 60)
      : store_({.address = store_address, .max_message_bytes = 64 << 20}),
        jobs_({.data_dir = data_dir,
               .max_queued_jobs = max_queued,
               .store_retry_seconds = store_retry_seconds},
              store_) {
    if (Status s = jobs_.Start(); !s.ok()) throw std::runtime_error(s.ToString());
    host_ = std::make_unique<server::ServiceHost>("trainer", std::move(options));
    service_ = std::make_unique<trainer::TrainerService>(jobs_, store_, host_->authorizer());
    host_->AddService(service_.get(), v1::Trainer::service_full_name());
    host_->OnShutdown([this] { jobs_.Shutdown(); });
    if (Status s = host_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
    stub_ = v1::Trainer::NewStub(grpc::CreateChannel(host_->address(),
                                                     grpc::InsecureChannelCredentials()));
  }
  ~TrainerServer() { host_->Shutdown(); }

  v1::Trainer::Stub& stub() { return *stub_; }
  trainer::JobManager& jobs() { return jobs_; }
  server::ServiceHost& host() { return *host_; }
  std::string address() const { return host_->address(); }

  grpc::Status Create(const v1::TrainingJob& job, v1::TrainingJob* out) {
    grpc::ClientContext ctx;
    v1::CreateTrainingJobRequest request;
    *request.mutable_job() = job;
    return stub_->CreateTrainingJob(&ctx, request, out);
  }
  // Follows the progress stream to its end.
  std::vector<v1::TrainingProgress> Follow(const std::string& name) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::StreamTrainingProgressRequest request;
    request.set_name(name);
    auto reader = stub_->StreamTrainingProgress(&ctx, request);
    std::vector<v1::TrainingProgress> records;
    v1::TrainingProgress p;
    while (reader->Read(&p)) records.push_back(p);
    grpc::Status s = reader->Finish();
    EXPECT_TRUE(s.ok()) << s.error_message();
    return records;
  }
  v1::TrainingJob Get(const std::string& name) {
    grpc::ClientContext ctx;
    v1::GetTrainingJobRequest request;
    request.set_name(name);
    v1::TrainingJob job;
    EXPECT_TRUE(stub_->GetTrainingJob(&ctx, request, &job).ok());
    return job;
  }

 private:
  server::StoreClient store_;
  trainer::JobManager jobs_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<trainer::TrainerService> service_;
  std::unique_ptr<v1::Trainer::Stub> stub_;
};

}  // namespace robotteam::testing
