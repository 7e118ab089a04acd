// demostore: the DemonstrationStore service on a SQLite file or a PostgreSQL database.
//
//   demostore --db /var/lib/robotteam/demostore.db --listen 127.0.0.1:50051
//   demostore --db 'postgresql://robotteam@/robotteam?host=/run/postgresql' --listen ...
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "services/common/service_main.h"
#include "services/demostore/demostore_service.h"
#include "storage/store.h"

namespace robotteam {
namespace {

class Demostore : public server::Service {
 public:
  void AddFlags(server::ServiceFlags& flags) override {
    flags.Add("db", db_,
              "SQLite database file (created if missing), or a postgresql:// URI (libpq's form)")
        ->capture_default_str();
    flags.Add("max-db-bytes", store_options_.max_db_bytes,
              "SQLite only: largest size of the database file in bytes (0: as large as the volume "
              "allows); writes beyond it fail as on a full disk")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
  }

  server::StartResult Setup(server::ServiceHost& host) override {
    StatusOr<std::unique_ptr<storage::Store>> store = storage::Store::Open(db_, store_options_);
    if (!store.ok()) return server::StartError{"cannot open the database", store.status()};
    store_ = std::move(*store);
    spdlog::info("database {} (schema version {}{})", store_->Describe(),
                 storage::Store::kSchemaVersion,
                 store_options_.max_db_bytes > 0
                     ? ", at most " + std::to_string(store_options_.max_db_bytes) + " bytes"
                     : "");
    service_ = std::make_unique<demostore::DemostoreService>(*store_, host.authorizer());
    host.AddService(service_.get(), v1::DemonstrationStore::service_full_name());
    host.metrics().AddGauge("robotteam_store_database_bytes", "Size of the database in bytes",
                            [store = store_.get()] {
                              StatusOr<int64_t> bytes = store->DatabaseBytes();
                              return bytes.ok() ? static_cast<double>(*bytes) : -1.0;
                            });
    host.OnShutdown([service = service_.get()] { service->Shutdown(); });
    return std::nullopt;
  }

 private:
  std::string db_ = "demostore.db";
  storage::StoreOptions store_options_;
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<demostore::DemostoreService> service_;
};

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) {
  robotteam::Demostore service;
  return robotteam::server::RunService(
      argc, argv,
      {.name = "demostore",
       .env_prefix = "DEMOSTORE",
       .description =
           "demostore: demonstrations, structures and the model registry, on SQLite or PostgreSQL",
       .default_listen = "127.0.0.1:50051"},
      service);
}
