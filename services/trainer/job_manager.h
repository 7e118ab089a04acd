// Training jobs: a persisted queue, one worker that runs Algorithm 2 on the store's replay
// stream, and the progress each job reports.
//
//   JobManager jobs({.data_dir = "/var/lib/robotteam/trainer"}, store);
//   if (Status s = jobs.Start(); !s.ok()) ...          // loads the jobs of an earlier run
//   StatusOr<v1::TrainingJob> job = jobs.Create(request_job);
//   jobs.WaitForProgress(job->name(), seen, &records, deadline);   // for progress streams
//   jobs.Shutdown();                                   // the running job goes back to the queue
//
// A job runs: LOADING (StreamReplay of its filter; test structures drawn by the seed), TRAINING
// and SELF_TRAINING (every candidate of the config's search, the best by validation top-1
// kept), EVALUATING (on the test structures, or the training data when none are held out),
// PUBLISHING (UploadModel, promoted if asked). Every state change and every epoch's progress is
// written to data_dir/jobs/{id}.binpb (write, fsync, rename), so a restart finds every job:
// queued ones run; one found RUNNING was interrupted by a crash and is marked FAILED with the
// round and epoch it reached (re-running it could crash again); one running at a graceful
// Shutdown is put back in the queue and starts over (the same seed gives the same model).
// A running job's progress records are in memory; when it ends (a cancelled one: when its
// worker has stopped) they move to data_dir/jobs/{id}.progress
// (services/common/logged_records.h), so an ended job costs memory for its record alone and its
// learning curve survives a restart (a job interrupted by a crash keeps its last record only).
// A cancelled job's stream ends at once; the epoch its worker was in is not recorded.
// A store that cannot be reached while a job loads its data or publishes its model is retried
// for store_retry_seconds, then the job fails naming the store; an upload retried after a lost
// answer is stored once (the store recognises the job's artifact).
//
// Thread-safe: every method may be called from any thread.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/status.h"
#include "robotteam/v1/trainer.pb.h"
#include "services/common/logged_records.h"
#include "services/common/store_client.h"

namespace robotteam::trainer {

struct JobManagerOptions {
  std::string data_dir;
  // Queued (not yet running) jobs at most; Create beyond it is RESOURCE_EXHAUSTED.
  int max_queued_jobs = 16;
  // Ended jobs kept (records and progress files); beyond it the oldest are removed, from
  // memory and from data_dir, as each job ends. Their models stay in the store's registry.
  int max_ended_jobs = 1000;
  // Self-training structures per job at most.
  int max_self_training_grids = 10000;
  // How long a job keeps retrying a store it cannot reach (reading its data, publishing its
  // model) before it fails naming the store; 0 fails at the first such error.
  double store_retry_seconds = 60;
};

class JobManager {
 public:
  JobManager(JobManagerOptions options, const server::StoreClient& store);
  ~JobManager();  // Shutdown()

  // Creates data_dir/jobs if needed, loads every job found there and starts the worker.
  // DATA_LOSS naming the file for one that cannot be read (and nothing is loaded).
  [[nodiscard]] Status Start();
  // Stops the worker: a running job stops at its next epoch and is re-queued.
  void Shutdown();

  // Validates and queues a job (the output-only fields of `job` are ignored). A repeated
  // client_request_id returns the job created first. INVALID_ARGUMENT naming the field
  // ("config.epochs: ...", "self_training_grids[3]: ..."), RESOURCE_EXHAUSTED when the queue is
  // full, UNAVAILABLE when the store cannot say what the workspace is.
  [[nodiscard]] StatusOr<v1::TrainingJob> Create(const v1::TrainingJob& job);
  [[nodiscard]] StatusOr<v1::TrainingJob> Get(const std::string& name) const;
  // Newest first; `after` is the page token (a job id), 0 for the first page.
  std::vector<v1::TrainingJob> List(int64_t after, int limit, int64_t* next) const;
  // A queued job ends at once; a running one is marked CANCELLED at once and its worker stops at
  // the next epoch. An ended job is returned unchanged.
  [[nodiscard]] StatusOr<v1::TrainingJob> Cancel(const std::string& name);

  // Progress records of `name` from index `from` on, waiting until there is one, the job has
  // ended, `deadline` passes or Shutdown. Returns false when nothing more will come (the job
  // has ended and everything was returned, or shutdown); DATA_LOSS naming the file when an
  // ended job's records cannot be read back.
  [[nodiscard]] StatusOr<bool> WaitForProgress(
      const std::string& name, size_t from, std::vector<v1::TrainingProgress>* records,
      std::chrono::steady_clock::time_point deadline) const;

 private:
  void WorkerLoop();
  void RunJob(const std::string& name);
  // The job's body; returns the model name and metrics through `job`.
  Status Execute(const std::string& name, v1::TrainingJob job);
  // Runs `call` (a store call returning StatusOr) again while it fails with a transient error,
  // backing off, for up to options_.store_retry_seconds; stops early when the job is stopped.
  template <typename Call>
  auto RetryStore(const std::string& name, std::string_view what, const Call& call)
      -> decltype(call());
  void AddProgress(const std::string& name, v1::TrainingProgress progress);
  // Removes the oldest ended jobs beyond options_.max_ended_jobs (never one the worker runs).
  void DropOldEndedJobs();  // under mu_
  bool StopRequested() const;

  const JobManagerOptions options_;
  const server::StoreClient& store_;
  // The job records and their progress (data_dir/jobs); its lock is taken after mu_.
  server::LoggedRecords<v1::TrainingJob, v1::TrainingProgress> jobs_;
  mutable std::mutex mu_;
  std::condition_variable changed_;  // wakes the worker
  std::deque<std::string> queue_;
  std::string running_;             // the job the worker runs (a cancelled one too, until it stops)
  bool running_cancelled_ = false;  // Cancel has ended it: the worker stops at the next epoch
  bool shutdown_ = false;
  std::thread worker_;
};

}  // namespace robotteam::trainer
