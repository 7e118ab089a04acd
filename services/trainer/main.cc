// trainer: the Trainer service. Trains on the store's replay stream and publishes each model to
// the store's registry; job records and state live in --data-dir.
//
//   trainer --store 127.0.0.1:50051 --data-dir /var/lib/robotteam/trainer --listen 127.0.0.1:50052
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <map>
#include <mutex>
#include <vector>

#include "services/common/service_main.h"
#include "services/common/store_client.h"
#include "services/trainer/job_manager.h"
#include "services/trainer/trainer_service.h"

namespace robotteam {
namespace {

class Trainer : public server::Service {
 public:
  void AddFlags(server::ServiceFlags& flags) override {
    flags.AddPeer("store", "Demonstration store", &store_options_);
    flags.Add("store-tls-ca", store_options_.tls_ca_file, "CA bundle to verify the store (TLS)");
    flags.Add("data-dir", job_options_.data_dir, "Job records (created if missing)")
        ->capture_default_str();
    flags.Add("max-queued-jobs", job_options_.max_queued_jobs, "Queued jobs at most")
        ->check(CLI::Range(1, 10000))
        ->capture_default_str();
    flags.Add("max-ended-jobs", job_options_.max_ended_jobs,
              "Ended jobs kept; the oldest beyond it are removed")
        ->check(CLI::Range(1, 10000000))
        ->capture_default_str();
    flags.Add("store-retry", job_options_.store_retry_seconds,
              "Seconds a job retries an unreachable store before it fails")
        ->check(CLI::Range(0.0, 86400.0))
        ->capture_default_str();
  }

  server::StartResult Setup(server::ServiceHost& host) override {
    store_ = std::make_unique<server::StoreClient>(store_options_);
    jobs_ = std::make_unique<trainer::JobManager>(job_options_, *store_);
    if (Status s = jobs_->Start(); !s.ok()) {
      return server::StartError{"cannot start the job manager", s};
    }
    service_ = std::make_unique<trainer::TrainerService>(*jobs_, *store_, host.authorizer());
    host.AddService(service_.get(), v1::Trainer::service_full_name());
    host.metrics().AddGauges("robotteam_trainer_jobs", "Training jobs kept, by state", "state",
                             [jobs = jobs_.get()] { return JobsByState(*jobs); });
    host.metrics().AddGauge("robotteam_trainer_samples_per_second",
                            "Training samples per second of the latest epoch of the job that "
                            "started last (0 until its first epoch)",
                            [this] { return SamplesPerSecond(); });
    // Progress streams end when the manager shuts down; the running job goes back to the queue.
    host.OnShutdown([jobs = jobs_.get()] { jobs->Shutdown(); });
    return std::nullopt;
  }

  void Serving(server::ServiceHost&) override {
    spdlog::info("store {}, data dir {}", store_options_.address, job_options_.data_dir);
  }

 private:
  // The job manager's listing, for ForEachListed.
  static auto ListJobs(const trainer::JobManager& jobs) {
    return [&jobs](int64_t after, int limit, int64_t* next) {
      return jobs.List(after, limit, next);
    };
  }
  static std::map<std::string, double> JobsByState(const trainer::JobManager& jobs) {
    std::map<std::string, double> by_state;
    server::ForEachListed(ListJobs(jobs), [&](const v1::TrainingJob& j) {
      ++by_state[v1::TrainingJob::State_Name(j.state())];
      return true;
    });
    return by_state;
  }

  // Read from the epochs' progress records at each scrape, so the job manager needs no hook. With
  // one worker and a FIFO queue, the newest job with a start time is the one that started last;
  // an ended job's rate no longer changes and is kept, so its file is read once.
  double SamplesPerSecond() {
    double rate = 0;
    server::ForEachListed(ListJobs(*jobs_), [&](const v1::TrainingJob& j) {
      if (!j.has_start_time()) return true;  // queued, or cancelled before it ran
      rate = RateOf(j);
      return false;
    });
    return rate;
  }
  // The latest training epoch's samples per second of a job that has started.
  double RateOf(const v1::TrainingJob& j) {
    const bool ended = j.state() == v1::TrainingJob::SUCCEEDED ||
                       j.state() == v1::TrainingJob::FAILED ||
                       j.state() == v1::TrainingJob::CANCELLED;
    std::lock_guard lock(rate_mu_);
    if (ended && j.name() == rate_job_) return rate_;
    std::vector<v1::TrainingProgress> records;
    // A deadline already past: returns what there is without waiting.
    if (!jobs_->WaitForProgress(j.name(), 0, &records, std::chrono::steady_clock::now()).ok()) {
      return 0;
    }
    double rate = 0;
    for (const v1::TrainingProgress& p : records) {
      if ((p.phase() == v1::TrainingProgress::TRAINING ||
           p.phase() == v1::TrainingProgress::SELF_TRAINING) &&
          p.samples_per_second() > 0) {
        rate = p.samples_per_second();
      }
    }
    if (ended) rate_job_ = j.name(), rate_ = rate;
    return rate;
  }

  std::mutex rate_mu_;
  std::string rate_job_;  // the ended job whose rate_ is kept
  double rate_ = 0;
  server::ChannelOptions store_options_{.address = "127.0.0.1:50051",
                                        .max_message_bytes = 64 << 20};
  trainer::JobManagerOptions job_options_{.data_dir = "trainer-data"};
  std::unique_ptr<server::StoreClient> store_;
  std::unique_ptr<trainer::JobManager> jobs_;
  std::unique_ptr<trainer::TrainerService> service_;
};

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) {
  robotteam::Trainer service;
  return robotteam::server::RunService(
      argc, argv,
      {.name = "trainer",
       .env_prefix = "TRAINER",
       .description = "trainer: training jobs (Algorithm 2) on the demonstration store's data",
       .default_listen = "127.0.0.1:50052",
       .runs_network = true},
      service);
}
