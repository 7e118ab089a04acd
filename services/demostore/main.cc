// demostore: the DemonstrationStore service on a SQLite file or a PostgreSQL database.
//
//   demostore --db /var/lib/robotteam/demostore.db --listen 127.0.0.1:50051
//   demostore --db 'postgresql://robotteam@/robotteam?host=/run/postgresql' --listen ...
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "storage/store.h"

int main(int argc, char** argv) {
  using namespace robotteam;
  server::BlockTerminationSignals();
  server::LimitMallocArenas();

  CLI::App app{
      "demostore: demonstrations, structures and the model registry, on SQLite or PostgreSQL"};
  server::ServerOptions options;
  options.listen = "127.0.0.1:50051";
  server::AddServerFlags(app, "DEMOSTORE", &options);
  std::string db = "demostore.db";
  app.add_option("--db", db,
                 "SQLite database file (created if missing), or a postgresql:// URI (libpq's form)")
      ->envname(server::EnvName("DEMOSTORE", "db"))
      ->capture_default_str();
  storage::StoreOptions store_options;
  app.add_option(
         "--max-db-bytes", store_options.max_db_bytes,
         "SQLite only: largest size of the database file in bytes (0: as large as the volume "
         "allows); writes beyond it fail as on a full disk")
      ->envname(server::EnvName("DEMOSTORE", "max_db_bytes"))
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  if (Status s = server::InitLogging("demostore", options.log_format, options.log_level); !s.ok()) {
    fprintf(stderr, "demostore: %s\n", s.ToString().c_str());
    return 2;
  }
  StatusOr<std::unique_ptr<storage::Store>> store = storage::Store::Open(db, store_options);
  if (!store.ok()) {
    spdlog::error("cannot open the database: {}", store.status().ToString());
    return 1;
  }
  spdlog::info("database {} (schema version {}{})", (*store)->Describe(),
               storage::Store::kSchemaVersion,
               store_options.max_db_bytes > 0
                   ? ", at most " + std::to_string(store_options.max_db_bytes) + " bytes"
                   : "");

  server::ServiceHost host("demostore", options);
  demostore::DemostoreService service(**store, host.authorizer());
  host.AddService(&service, v1::DemonstrationStore::service_full_name());
  storage::Store* store_ptr = store->get();
  host.metrics().AddGauge("robotteam_store_database_bytes", "Size of the database in bytes",
                          [store_ptr] {
                            StatusOr<int64_t> bytes = store_ptr->DatabaseBytes();
                            return bytes.ok() ? static_cast<double>(*bytes) : -1.0;
                          });
  host.OnShutdown([&service] { service.Shutdown(); });
  if (Status s = host.Start(); !s.ok()) {
    spdlog::error("cannot start: {}", s.ToString());
    return 1;
  }
  server::WaitForTerminationSignal(host);
  return 0;
}
