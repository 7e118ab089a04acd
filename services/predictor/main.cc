// predictor: the Predictor service. Serves the store's production model (reloaded when a new
// one is promoted) or a pinned version; health is NOT_SERVING until a model has loaded.
//
//   predictor --store 127.0.0.1:50051 --listen 127.0.0.1:50053 [--model models/7]
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "core/nn/kernels.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/predictor/model_source.h"
#include "services/predictor/predictor_service.h"

int main(int argc, char** argv) {
  using namespace robotteam;
  server::BlockTerminationSignals();
  server::LimitMallocArenas();

  CLI::App app{"predictor: next actions and whole human-like plans from the trained model"};
  server::ServerOptions options;
  options.listen = "127.0.0.1:50053";
  server::AddServerFlags(app, "PREDICTOR", &options);
  server::ChannelOptions store_options{.address = "127.0.0.1:50051", .max_message_bytes = 64 << 20};
  predictor::ModelSourceOptions model_options;
  server::AddPeerFlags(app, "PREDICTOR", "store", "Demonstration store", &store_options);
  app.add_option("--store-tls-ca", store_options.tls_ca_file, "CA bundle to verify the store (TLS)")
      ->envname(server::EnvName("PREDICTOR", "store_tls_ca"));
  app.add_option("--model", model_options.pinned,
                 "Pin this version (models/7 or 7); default: follow the production model")
      ->envname(server::EnvName("PREDICTOR", "model"));
  app.add_option("--workspace", model_options.workspace, "Workspace whose models to serve")
      ->envname(server::EnvName("PREDICTOR", "workspace"))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  if (Status s = server::InitLogging("predictor", options.log_format, options.log_level); !s.ok()) {
    fprintf(stderr, "predictor: %s\n", s.ToString().c_str());
    return 2;
  }
  // A forced kernel path this CPU lacks fails here, not in the middle of a job.
  if (Status s = nn::ConfigureKernels(); !s.ok()) {
    spdlog::error("{}", s.ToString());
    return 2;
  }
  spdlog::info("network kernels: {}", nn::KernelPathName(nn::ActiveKernelPath()));
  server::StoreClient store(store_options);
  predictor::ModelSource models(store, model_options);
  server::ServiceHost host("predictor", options);
  predictor::PredictorService service(models, host.authorizer());
  host.AddService(&service, v1::Predictor::service_full_name());
  // Not ready until a model has loaded (the overall status too: probes ask for "").
  host.SetServing(v1::Predictor::service_full_name(), false);
  host.SetServing("", false);
  models.OnServingChanged([&host](const predictor::ServedModel&) {
    host.SetServing(v1::Predictor::service_full_name(), true);
    host.SetServing("", true);
  });
  host.metrics().AddGauge("robotteam_predictor_model_version",
                          "Version of the model served (models/N), 0 before one has loaded",
                          [&models] {
                            std::shared_ptr<const predictor::ServedModel> m = models.Serving();
                            if (m == nullptr) return 0.0;
                            return std::stod(m->name.substr(m->name.rfind('/') + 1));
                          });
  host.OnShutdown([&models] { models.Shutdown(); });
  if (Status s = host.Start(); !s.ok()) {
    spdlog::error("cannot start: {}", s.ToString());
    return 1;
  }
  models.Start();
  server::WaitForTerminationSignal(host);
  return 0;
}
