// trainer: the Trainer service. Trains on the store's replay stream and publishes each model to
// the store's registry; job records and state live in --data-dir.
//
//   trainer --store 127.0.0.1:50051 --data-dir /var/lib/robotteam/trainer --listen 127.0.0.1:50052
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <map>

#include "core/nn/kernels.h"
#include "services/common/server.h"
#include "services/common/store_client.h"
#include "services/trainer/job_manager.h"
#include "services/trainer/trainer_service.h"

int main(int argc, char** argv) {
  using namespace robotteam;
  server::BlockTerminationSignals();
  server::LimitMallocArenas();

  CLI::App app{"trainer: training jobs (Algorithm 2) on the demonstration store's data"};
  server::ServerOptions options;
  options.listen = "127.0.0.1:50052";
  server::AddServerFlags(app, "TRAINER", &options);
  server::ChannelOptions store_options{.address = "127.0.0.1:50051", .max_message_bytes = 64 << 20};
  trainer::JobManagerOptions job_options{.data_dir = "trainer-data"};
  server::AddPeerFlags(app, "TRAINER", "store", "Demonstration store", &store_options);
  app.add_option("--store-tls-ca", store_options.tls_ca_file, "CA bundle to verify the store (TLS)")
      ->envname(server::EnvName("TRAINER", "store_tls_ca"));
  app.add_option("--data-dir", job_options.data_dir, "Job records (created if missing)")
      ->envname(server::EnvName("TRAINER", "data_dir"))
      ->capture_default_str();
  app.add_option("--max-queued-jobs", job_options.max_queued_jobs, "Queued jobs at most")
      ->envname(server::EnvName("TRAINER", "max_queued_jobs"))
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  app.add_option("--max-ended-jobs", job_options.max_ended_jobs,
                 "Ended jobs kept; the oldest beyond it are removed")
      ->envname(server::EnvName("TRAINER", "max_ended_jobs"))
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  app.add_option("--store-retry", job_options.store_retry_seconds,
                 "Seconds a job retries an unreachable store before it fails")
      ->envname(server::EnvName("TRAINER", "store_retry"))
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  if (Status s = server::InitLogging("trainer", options.log_format, options.log_level); !s.ok()) {
    fprintf(stderr, "trainer: %s\n", s.ToString().c_str());
    return 2;
  }
  // A forced kernel path this CPU lacks fails here, not in the middle of a job.
  if (Status s = nn::ConfigureKernels(); !s.ok()) {
    spdlog::error("{}", s.ToString());
    return 2;
  }
  spdlog::info("network kernels: {}", nn::KernelPathName(nn::ActiveKernelPath()));
  server::StoreClient store(store_options);
  trainer::JobManager jobs(job_options, store);
  if (Status s = jobs.Start(); !s.ok()) {
    spdlog::error("cannot start the job manager: {}", s.ToString());
    return 1;
  }
  server::ServiceHost host("trainer", options);
  trainer::TrainerService service(jobs, store, host.authorizer());
  host.AddService(&service, v1::Trainer::service_full_name());
  // Progress streams end when the manager shuts down; the running job goes back to the queue.
  host.metrics().AddGauges("robotteam_trainer_jobs", "Training jobs kept, by state", "state",
                           [&jobs] {
                             std::map<std::string, double> by_state;
                             int64_t after = 0, next = 0;
                             do {
                               for (const v1::TrainingJob& j : jobs.List(after, 1000, &next)) {
                                 ++by_state[v1::TrainingJob::State_Name(j.state())];
                               }
                               after = next;
                             } while (next != 0);
                             return by_state;
                           });
  host.OnShutdown([&jobs] { jobs.Shutdown(); });
  if (Status s = host.Start(); !s.ok()) {
    spdlog::error("cannot start: {}", s.ToString());
    return 1;
  }
  spdlog::info("store {}, data dir {}", store_options.address, job_options.data_dir);
  server::WaitForTerminationSignal(host);
  return 0;
}
