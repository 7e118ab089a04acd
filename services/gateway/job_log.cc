#include "services/gateway/job_log.h"

#include <algorithm>
#include <filesystem>

#include "services/common/convert.h"
#include "services/gateway/event_mapping.h"

namespace robotteam::gateway {
namespace {
constexpr std::string_view kJobs = "jobs";
}  // namespace

JobLog::JobLog(const std::string& data_dir, int max_kept)
    : jobs_({.dir = std::filesystem::path(data_dir) / "jobs",
             .collection = std::string(kJobs),
             .log_extension = ".events",
             .persist_records = false}),
      max_kept_(max_kept) {}

Status JobLog::Open() { return jobs_.Open(); }

void JobLog::Shutdown() { jobs_.Shutdown(); }

std::string JobLog::NextName() const { return convert::MakeName(kJobs, next_); }

Status JobLog::Add(v1::Job job) {
  RT_RETURN_IF_ERROR(jobs_.Insert(std::move(job)));
  ++next_;
  return Status::Ok();
}

void JobLog::Discard(const std::string& name) {
  jobs_.Remove(name);
  if (name == convert::MakeName(kJobs, next_ - 1)) --next_;
}

void JobLog::DropOldest(const std::string& active) {
  const size_t keep = static_cast<size_t>(std::max(max_kept_ - 1, 0));
  (void)jobs_.DropOldest(keep, [&](const v1::Job& job) { return job.name() != active; });
}

StatusOr<v1::Job> JobLog::Get(const std::string& name) const { return jobs_.Get(name); }

std::optional<v1::Job> JobLog::FindByRequestId(const std::string& key) const {
  return jobs_.FindByRequestId(key);
}

bool JobLog::Update(const std::string& name, const std::function<void(v1::Job&)>& change) {
  return jobs_.Update(name, change);
}

std::vector<v1::Job> JobLog::List(int64_t after, int limit, int64_t* next) const {
  return jobs_.List(after, limit, next, [](v1::Job& job) { job.clear_tasks(); });
}

void JobLog::Append(const std::string& name, v1::JobEvent event,
                    const std::string& construction_grid) {
  event.set_job(name);
  event.set_sequence(static_cast<int64_t>(jobs_.LogSize(name)) + 1);
  Stamp(event.mutable_time());
  event.set_construction_grid(construction_grid);
  (void)jobs_.Append(name, std::move(event));  // an ended job's log takes no more
}

void JobLog::End(const std::string& name) { jobs_.Archive(name); }

StatusOr<bool> JobLog::WaitForEvents(const std::string& name, int64_t after,
                                     std::vector<v1::JobEvent>* events,
                                     std::chrono::steady_clock::time_point deadline) const {
  // Sequence numbers are consecutive from 1: the events after `after` start at index `after`.
  return jobs_.Wait(name, static_cast<size_t>(std::max<int64_t>(after, 0)), events, deadline);
}

}  // namespace robotteam::gateway
