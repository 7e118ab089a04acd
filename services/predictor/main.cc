// predictor: the Predictor service. Serves the store's production model (reloaded when a new
// one is promoted) or a pinned version; health is NOT_SERVING until a model has loaded.
//
//   predictor --store 127.0.0.1:50051 --listen 127.0.0.1:50053 [--model models/7]
#include <CLI/CLI.hpp>

#include "services/common/service_main.h"
#include "services/common/store_client.h"
#include "services/predictor/model_source.h"
#include "services/predictor/predictor_service.h"

namespace robotteam {
namespace {

class Predictor : public server::Service {
 public:
  void AddFlags(server::ServiceFlags& flags) override {
    flags.AddPeer("store", "Demonstration store", &store_options_);
    flags.Add("store-tls-ca", store_options_.tls_ca_file, "CA bundle to verify the store (TLS)");
    flags.Add("model", model_options_.pinned,
              "Pin this version (models/7 or 7); default: follow the production model");
    flags.Add("workspace", model_options_.workspace, "Workspace whose models to serve")
        ->capture_default_str();
  }

  server::StartResult Setup(server::ServiceHost& host) override {
    store_ = std::make_unique<server::StoreClient>(store_options_);
    models_ = std::make_unique<predictor::ModelSource>(*store_, model_options_);
    service_ = std::make_unique<predictor::PredictorService>(*models_, host.authorizer());
    host.AddService(service_.get(), v1::Predictor::service_full_name());
    // Not ready until a model has loaded (the overall status too: probes ask for "").
    host.SetServing(v1::Predictor::service_full_name(), false);
    host.SetServing("", false);
    models_->OnServingChanged([&host](const predictor::ServedModel&) {
      host.SetServing(v1::Predictor::service_full_name(), true);
      host.SetServing("", true);
    });
    host.metrics().AddGauge("robotteam_predictor_model_version",
                            "Version of the model served (models/N), 0 before one has loaded",
                            [models = models_.get()] {
                              std::shared_ptr<const predictor::ServedModel> m = models->Serving();
                              if (m == nullptr) return 0.0;
                              return std::stod(m->name.substr(m->name.rfind('/') + 1));
                            });
    host.OnShutdown([models = models_.get()] { models->Shutdown(); });
    return std::nullopt;
  }

  // Loads in the background once the server is up (health says when it is ready).
  void Serving(server::ServiceHost&) override { models_->Start(); }

 private:
  server::ChannelOptions store_options_{.address = "127.0.0.1:50051",
                                        .max_message_bytes = 64 << 20};
  predictor::ModelSourceOptions model_options_;
  std::unique_ptr<server::StoreClient> store_;
  std::unique_ptr<predictor::ModelSource> models_;
  std::unique_ptr<predictor::PredictorService> service_;
};

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) {
  robotteam::Predictor service;
  return robotteam::server::RunService(
      argc, argv,
      {.name = "predictor",
       .env_prefix = "PREDICTOR",
       .description = "predictor: next actions and whole human-like plans from the trained model",
       .default_listen = "127.0.0.1:50053",
       .runs_network = true},
      service);
}
