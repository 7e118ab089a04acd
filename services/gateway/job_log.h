// The gateway's jobs and their event logs, on services/common/logged_records.h: a job's record
// and its events in memory while it runs; when it ends its log moves to data_dir/jobs/{id}.events,
// so an ended job costs memory for its record alone (a build's log is mostly robot poses: some
// 0.4 MB). Records are not persisted: job ids start again at 1 with each run of the gateway, so
// Open clears the logs an earlier run left.
//
//   JobLog log(data_dir, /*max_kept=*/200);
//   RT_RETURN_IF_ERROR(log.Open());
//   v1::Job job;  job.set_name(log.NextName());  ...
//   RT_RETURN_IF_ERROR(log.Add(job));             // then start it; log.Discard(name) if it cannot
//   log.Append(job.name(), event, construction);  // sequence 1, 2, ...; wakes the streams
//   log.End(job.name());                          // the log moves to its file
//   log.WaitForEvents(name, /*after=*/0, &events, deadline);
//
// Errors: Get names a bad name (INVALID_ARGUMENT "name: ...") or an unknown job (NOT_FOUND);
// WaitForEvents is DATA_LOSS naming the file when an ended job's log cannot be read back.
// Threads: every method may be called from any thread (the records have their own lock, taken
// after any lock of the caller's).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "robotteam/v1/gateway.pb.h"
#include "services/common/logged_records.h"

namespace robotteam::gateway {

class JobLog {
 public:
  JobLog(const std::string& data_dir, int max_kept);

  [[nodiscard]] Status Open();
  // Ends every wait (answered false once it has what the log holds).
  void Shutdown();

  // The name of the next job: jobs/{id}, one past the last one added and not discarded.
  std::string NextName() const;
  // Adds a job named NextName(), before it starts (its first events come as it starts).
  [[nodiscard]] Status Add(v1::Job job);
  // Removes a job that could not start; its id is given again.
  void Discard(const std::string& name);
  // Drops the oldest jobs beyond max_kept, never `active`.
  void DropOldest(const std::string& active);

  [[nodiscard]] StatusOr<v1::Job> Get(const std::string& name) const;
  std::optional<v1::Job> FindByRequestId(const std::string& key) const;
  bool Update(const std::string& name, const std::function<void(v1::Job&)>& change);
  // Newest first, without their tasks (GetJob has them); `after` is a job id (0: the newest).
  std::vector<v1::Job> List(int64_t after, int limit, int64_t* next) const;

  // Stamps the event (its job, the next sequence number, the time, the construction after it)
  // and appends it. One writer at a time per job (the sequence is the log's length).
  void Append(const std::string& name, v1::JobEvent event, const std::string& construction_grid);
  // The job has ended: its log is closed and moves to its file.
  void End(const std::string& name);
  // Events with sequence > after, waiting until there is one, the job has ended, `deadline`
  // passes or Shutdown; false when nothing more will come.
  [[nodiscard]] StatusOr<bool> WaitForEvents(const std::string& name, int64_t after,
                                             std::vector<v1::JobEvent>* events,
                                             std::chrono::steady_clock::time_point deadline) const;

 private:
  server::LoggedRecords<v1::Job, v1::JobEvent> jobs_;
  const int max_kept_;
  std::atomic<int64_t> next_{1};
};

}  // namespace robotteam::gateway
