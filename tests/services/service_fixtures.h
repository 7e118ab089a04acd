// In-process services on loopback for tests that need a real peer: a demonstration store on a
// fresh SQLite file, filled with synthetic demonstrations on request.
//
//   StoreServer store;                                 // listening on an ephemeral port
//   store.SubmitSynthetic({.structures = 20, .test_structures = 0, .demonstrators = 5});
//   server::StoreClient client({.address = store.address()});
//   std::string model = TrainAndUpload(client, data.train, SmallNetwork(), /*promote=*/true);
//   PredictorServer predictor(store.address());        // serves it once loaded
//   predictor.WaitForModel(model);
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <string>

#include <thread>

#include "core/replay.h"
#include "core/synth/dataset.h"
#include "core/training/training.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "services/common/convert.h"
#include "services/common/model_artifact.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/demostore/demostore_service.h"
#include "services/predictor/model_source.h"
#include "services/predictor/predictor_service.h"
#include "storage/store.h"
#include "tests/util/temp_dir.h"

namespace robotteam::testing {

class StoreServer {
 public:
  explicit StoreServer(server::ServerOptions options = {},
                       storage::StoreOptions store_options = {}) {
    auto store = storage::Store::Open(dir_.File("store.db"), std::move(store_options));
    if (!store.ok()) throw std::runtime_error(store.status().ToString());
    store_ = std::move(*store);
    host_ = std::make_unique<server::ServiceHost>("demostore", std::move(options));
    service_ = std::make_unique<demostore::DemostoreService>(*store_, host_->authorizer());
    host_->AddService(service_.get(), v1::DemonstrationStore::service_full_name());
    host_->OnShutdown([this] { service_->Shutdown(); });
    if (Status s = host_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
  }
  ~StoreServer() { host_->Shutdown(); }

  std::string address() const { return host_->address(); }
  storage::Store& store() { return *store_; }
  server::ServiceHost& host() { return *host_; }

  // Submits the training part of a synthetic data set; returns the data set.
  synth::SynthDataset SubmitSynthetic(const synth::SynthConfig& config) {
    synth::SynthDataset data = synth::GenerateDataset(WorkspaceSpec::Default(), config);
    auto stub = v1::DemonstrationStore::NewStub(
        grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
    for (const Demonstration& d : data.train) {
      grpc::ClientContext ctx;
      v1::SubmitDemonstrationRequest request;
      convert::DemonstrationToProto(d, request.mutable_demonstration());
      v1::Demonstration out;
      grpc::Status s = stub->SubmitDemonstration(&ctx, request, &out);
      EXPECT_TRUE(s.ok()) << s.error_message();
    }
    return data;
  }

 private:
  TempDir dir_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<demostore::DemostoreService> service_;
};

// An in-process predictor following (or pinned to) a store's models.
class PredictorServer {
 public:
  explicit PredictorServer(const std::string& store_address, std::string pinned = "")
      : store_({.address = store_address, .max_message_bytes = 64 << 20}),
        models_(store_, {.pinned = std::move(pinned),
                         .retry_min = std::chrono::milliseconds(20),
                         .retry_max = std::chrono::milliseconds(100)}) {
    host_ = std::make_unique<server::ServiceHost>("predictor", server::ServerOptions{});
    service_ = std::make_unique<predictor::PredictorService>(models_, host_->authorizer());
    host_->AddService(service_.get(), v1::Predictor::service_full_name());
    host_->SetServing(v1::Predictor::service_full_name(), false);
    models_.OnServingChanged([this](const predictor::ServedModel&) {
      host_->SetServing(v1::Predictor::service_full_name(), true);
    });
    host_->OnShutdown([this] { models_.Shutdown(); });
    if (Status s = host_->Start(); !s.ok()) throw std::runtime_error(s.ToString());
    models_.Start();
    channel_ = grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials());
    stub_ = v1::Predictor::NewStub(channel_);
  }
  ~PredictorServer() { host_->Shutdown(); }

  v1::Predictor::Stub& stub() { return *stub_; }
  predictor::ModelSource& models() { return models_; }
  std::string address() const { return host_->address(); }

  std::string ServingModel() {
    grpc::ClientContext ctx;
    v1::ServingModel out;
    EXPECT_TRUE(stub_->GetServingModel(&ctx, {}, &out).ok());
    return out.model();
  }
  // Waits (up to 10 s) until `name` serves.
  bool WaitForModel(const std::string& name) {
    for (int i = 0; i < 1000; ++i) {
      if (ServingModel() == name) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  grpc::health::v1::HealthCheckResponse::ServingStatus Health() {
    auto health = grpc::health::v1::Health::NewStub(channel_);
    grpc::ClientContext ctx;
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(v1::Predictor::service_full_name());
    grpc::health::v1::HealthCheckResponse response;
    EXPECT_TRUE(health->Check(&ctx, request, &response).ok());
    return response.status();
  }

 private:
  server::StoreClient store_;
  predictor::ModelSource models_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<predictor::PredictorService> service_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Predictor::Stub> stub_;
};

// A small network for tests: trains in well under a second.
inline training::TrainingOptions SmallNetwork(int epochs = 3, uint64_t seed = 7) {
  training::TrainingOptions o;
  o.conv_channels = {4};
  o.dense_units = {16};
  o.epochs = epochs;
  o.batch_size = 32;
  o.seed = seed;
  return o;
}

// Trains a model on `demos` here (not through the trainer) and stores it; returns its name
// ("models/N"). Fails the test on any error.
inline std::string TrainAndUpload(const server::StoreClient& store,
                                  const std::vector<Demonstration>& demos,
                                  const training::TrainingOptions& options, bool promote) {
  std::vector<training::TrainingExample> examples;
  for (size_t i = 0; i < demos.size(); ++i) {
    auto pairs = Replay(demos[i]);
    EXPECT_TRUE(pairs.ok()) << pairs.status().ToString();
    if (!pairs.ok()) return "";
    for (auto& p : *pairs) examples.push_back({std::move(p.state), p.action, static_cast<int64_t>(i)});
  }
  auto outcome = training::Train(WorkspaceSpec::Default(), examples, {}, options, {});
  EXPECT_TRUE(outcome.ok()) << outcome.status().ToString();
  if (!outcome.ok()) return "";
  auto bytes = artifact::SerializeModelArtifact(outcome->model, WorkspaceSpec::Default(), {});
  EXPECT_TRUE(bytes.ok());
  auto stored = store.UploadModel(*bytes, {}, promote);
  EXPECT_TRUE(stored.ok()) << stored.status().ToString();
  return stored.ok() ? stored->name() : "";
}

}  // namespace robotteam::testing
