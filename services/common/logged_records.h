// Named records that survive a restart, each with an append-only log that readers can follow:
// the trainer's jobs and their progress, the gateway's jobs and their events, its manual
// sessions (records without a log).
//
//   LoggedRecords<v1::TrainingJob, v1::TrainingProgress> jobs(
//       {.dir = data_dir / "jobs", .collection = "trainingJobs", .log_extension = ".progress"});
//   RT_RETURN_IF_ERROR(jobs.Open());                    // loads dir/{id}.binpb
//   RT_RETURN_IF_ERROR(jobs.Insert(job));               // job.name() == "trainingJobs/{id}"
//   jobs.Update(job.name(), [](v1::TrainingJob& j) { j.set_state(v1::TrainingJob::RUNNING); });
//   jobs.Append(job.name(), progress);                  // wakes every Wait on the job
//   jobs.Archive(job.name());                           // ended: the log moves to {id}.progress
//   StatusOr<bool> more = jobs.Wait(job.name(), seen, &entries, deadline);  // a reader
//
// Records are protobuf messages named "{collection}/{id}" (id > 0); a record's file is
// dir/{id}.binpb, rewritten whole (write, fsync, rename) by every Insert and Update when
// `persist_records` is set, so a restart's Open finds each record as its last change left it.
// A log lives in memory while its record is in use; Archive closes it and moves it to
// dir/{id}{log_extension} (one file of length-delimited messages, services/common/files.h), so an
// ended record costs memory for itself alone and its log survives a restart. Without
// `persist_records` nothing but archived logs is written, and Open removes what an earlier run
// left in dir (its ids are about to be reused).
//
// Success and failure: Open is all or nothing: a file that cannot be read or parsed (or that
// holds another record than its name says) fails it with DATA_LOSS naming the file, and nothing
// is loaded or changed on disk but the removal of interrupted writes (*.tmp, whose previous file
// is intact). A record or log that cannot be written is logged and stays in memory (its file
// behind); the owner goes on. Wait reads an archived log back and fails with DATA_LOSS naming
// the file and the record when it is damaged, returning nothing of it. A name that is not
// "{collection}/{id}" is INVALID_ARGUMENT where an answer is asked for (Get: "name: ...",
// Insert), and is simply not found elsewhere.
//
// Threads: every method may be called from any thread; one mutex guards the records and a
// condition variable wakes the waiters. Callbacks (Update's change, Select's and DropOldest's
// tests, List's trim) run under that mutex and must not call back into this object. A caller
// that holds a lock of its own while calling in always takes it first.
#pragma once

#include <spdlog/spdlog.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <iterator>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "services/common/files.h"

namespace robotteam::server {

struct LoggedRecordsOptions {
  std::filesystem::path dir;
  // Records are named "{collection}/{id}".
  std::string collection;
  // The archived log's file: dir/{id}{log_extension}.
  std::string log_extension = ".log";
  // Whether records are written to dir (false: they live as long as the process).
  bool persist_records = true;
};

// The layout of the folder and its file operations; what LoggedRecords does not need to know
// the message types for.
class RecordFiles {
 public:
  explicit RecordFiles(LoggedRecordsOptions options);

  struct Stored {
    int64_t id = 0;
    std::filesystem::path path;
    std::string bytes;
    bool has_log = false;  // dir/{id}{log_extension} exists
  };
  // Creates dir (emptied first without persist_records) and removes interrupted writes; every
  // record file, by id. DATA_LOSS naming a file that cannot be read or whose name is no id.
  [[nodiscard]] StatusOr<std::vector<Stored>> Load() const;

  std::string Name(int64_t id) const;
  // INVALID_ARGUMENT 'name "x": expected {collection}/{id}'.
  [[nodiscard]] StatusOr<int64_t> Id(std::string_view name) const;
  std::filesystem::path RecordPath(int64_t id) const;
  std::filesystem::path LogPath(int64_t id) const;
  // Writes a record's bytes when records persist; logs a failure.
  void WriteRecord(int64_t id, const std::string& bytes) const;
  // Removes a record's file and its log's; a file already gone is no error.
  void Remove(int64_t id) const;
  const LoggedRecordsOptions& options() const { return options_; }

 private:
  const LoggedRecordsOptions options_;
};

// For records without a log (LoggedRecords<v1::ManualSession>).
struct NoLog {};

template <typename Record, typename Entry = NoLog>
class LoggedRecords {
 public:
  explicit LoggedRecords(LoggedRecordsOptions options) : files_(std::move(options)) {}

  // Loads every record of dir (see above); their logs are those archived, or empty and open.
  [[nodiscard]] Status Open();
  // Wakes every waiter; from now on a Wait returns what the log holds and then false. Records
  // can still be changed (a job put back in its queue is written).
  void Shutdown();

  // One past the highest id held since Open (never lower after a Remove).
  int64_t NextId() const;
  size_t size() const;
  // Adds a record named "{collection}/{id}" for an id not held (INVALID_ARGUMENT,
  // ALREADY_EXISTS otherwise), and writes it.
  [[nodiscard]] Status Insert(Record record);
  // INVALID_ARGUMENT "name: ..." or NOT_FOUND "{name} does not exist".
  [[nodiscard]] StatusOr<Record> Get(const std::string& name) const;
  // The record whose client_request_id is `key` (for records that have one), if any.
  std::optional<Record> FindByRequestId(const std::string& key) const;
  // Runs `change` on the record and writes it; false when there is no such record.
  bool Update(const std::string& name, const std::function<void(Record&)>& change);
  // Names of the records `test` accepts, oldest (lowest id) first.
  std::vector<std::string> Select(const std::function<bool(const Record&)>& test) const;
  // Newest first, `limit` at most, the ids below `after` (0: from the newest); `*next` is the
  // id to pass as `after` for the next page, 0 after the last. `trim` (may be empty) edits each
  // copy (a listing leaves out what Get gives).
  std::vector<Record> List(int64_t after, int limit, int64_t* next,
                           const std::function<void(Record&)>& trim = {}) const;

  // Removes a record, its file and its log's file (waiters see it gone: false).
  void Remove(const std::string& name);
  // Among the records `droppable` accepts, removes all but the newest `keep`; returns them.
  std::vector<Record> DropOldest(size_t keep, const std::function<bool(const Record&)>& droppable);

  // Adds an entry to the record's log and wakes its waiters. NOT_FOUND, or FAILED_PRECONDITION
  // when the log is closed.
  Status Append(const std::string& name, Entry entry);
  // Entries appended to the record's log since Open (archived ones included); 0 for no record.
  size_t LogSize(const std::string& name) const;
  // No entry is added from now on: a waiter that has them all is answered false.
  void Close(const std::string& name);
  // Closes the log and moves it to its file (it stays in memory, logged, if that fails).
  void Archive(const std::string& name);
  // The entries of the log from index `from` on, waiting until there is one, the log is
  // closed, `deadline` passes or Shutdown. Returns false when nothing more will come (closed,
  // or shut down, with everything returned; no such record), true otherwise (at the deadline
  // with no entry). DATA_LOSS naming the file and record when an archived log cannot be read.
  [[nodiscard]] StatusOr<bool> Wait(const std::string& name, size_t from,
                                    std::vector<Entry>* entries,
                                    std::chrono::steady_clock::time_point deadline) const;

 private:
  struct Item {
    Record record;
    std::vector<Entry> log;  // emptied when archived
    size_t archived = 0;     // entries in the log's file
    bool closed = false;
    bool in_file = false;
  };
  static constexpr bool kHasRequestId =
      requires(const Record& r) { r.client_request_id(); };

  Item* Find(const std::string& name);  // under mu_
  const Item* Find(const std::string& name) const;
  void Write(int64_t id, const Item& item) const {  // under mu_
    if (files_.options().persist_records) files_.WriteRecord(id, item.record.SerializeAsString());
  }
  void Index(int64_t id, const Record& record) {
    if constexpr (kHasRequestId) {
      if (!record.client_request_id().empty()) by_request_id_[record.client_request_id()] = id;
    }
  }
  void Unindex(const Record& record) {
    if constexpr (kHasRequestId) by_request_id_.erase(record.client_request_id());
  }

  const RecordFiles files_;
  mutable std::mutex mu_;
  mutable std::condition_variable changed_;
  std::map<int64_t, Item> items_;
  std::map<std::string, int64_t> by_request_id_;
  int64_t next_id_ = 1;
  bool shutdown_ = false;
};

// ---- Implementation.

template <typename Record, typename Entry>
Status LoggedRecords<Record, Entry>::Open() {
  StatusOr<std::vector<RecordFiles::Stored>> stored = files_.Load();
  if (!stored.ok()) return stored.status();
  std::map<int64_t, Item> loaded;  // installed only when every file is good
  for (const RecordFiles::Stored& s : *stored) {
    Item item;
    if (!item.record.ParseFromString(s.bytes)) {
      return Status::DataLoss(s.path.string() + ": not a " + item.record.GetTypeName() +
                              " record (it cannot be parsed)");
    }
    if (item.record.name() != files_.Name(s.id)) {
      return Status::DataLoss(s.path.string() + ": holds \"" + item.record.name() +
                              "\", not " + files_.Name(s.id));
    }
    item.in_file = item.closed = s.has_log;
    loaded[s.id] = std::move(item);
  }
  std::lock_guard lock(mu_);
  items_ = std::move(loaded);
  for (const auto& [id, item] : items_) Index(id, item.record);
  if (!items_.empty()) next_id_ = items_.rbegin()->first + 1;
  return Status::Ok();
}

template <typename Record, typename Entry>
void LoggedRecords<Record, Entry>::Shutdown() {
  {
    std::lock_guard lock(mu_);
    shutdown_ = true;
  }
  changed_.notify_all();
}

template <typename Record, typename Entry>
auto LoggedRecords<Record, Entry>::Find(const std::string& name) -> Item* {
  StatusOr<int64_t> id = files_.Id(name);
  if (!id.ok()) return nullptr;
  auto it = items_.find(*id);
  return it == items_.end() ? nullptr : &it->second;
}
template <typename Record, typename Entry>
auto LoggedRecords<Record, Entry>::Find(const std::string& name) const -> const Item* {
  return const_cast<LoggedRecords*>(this)->Find(name);
}

template <typename Record, typename Entry>
int64_t LoggedRecords<Record, Entry>::NextId() const {
  std::lock_guard lock(mu_);
  return next_id_;
}

template <typename Record, typename Entry>
size_t LoggedRecords<Record, Entry>::size() const {
  std::lock_guard lock(mu_);
  return items_.size();
}

template <typename Record, typename Entry>
Status LoggedRecords<Record, Entry>::Insert(Record record) {
  StatusOr<int64_t> id = files_.Id(record.name());
  if (!id.ok()) return id.status();
  std::lock_guard lock(mu_);
  if (items_.count(*id)) return Status::AlreadyExists(record.name() + " exists");
  Item& item = items_[*id];
  item.record = std::move(record);
  Index(*id, item.record);
  next_id_ = std::max(next_id_, *id + 1);
  Write(*id, item);
  return Status::Ok();
}

template <typename Record, typename Entry>
StatusOr<Record> LoggedRecords<Record, Entry>::Get(const std::string& name) const {
  RT_RETURN_IF_ERROR(files_.Id(name).status().WithContext("name"));
  std::lock_guard lock(mu_);
  const Item* item = Find(name);
  if (!item) return Status::NotFound(name + " does not exist");
  return item->record;
}

template <typename Record, typename Entry>
std::optional<Record> LoggedRecords<Record, Entry>::FindByRequestId(const std::string& key) const {
  std::lock_guard lock(mu_);
  auto it = by_request_id_.find(key);
  if (key.empty() || it == by_request_id_.end()) return std::nullopt;
  return items_.at(it->second).record;
}

template <typename Record, typename Entry>
bool LoggedRecords<Record, Entry>::Update(const std::string& name,
                                          const std::function<void(Record&)>& change) {
  std::lock_guard lock(mu_);
  Item* item = Find(name);
  if (!item) return false;
  change(item->record);
  Write(files_.Id(name).value(), *item);
  return true;
}

template <typename Record, typename Entry>
std::vector<std::string> LoggedRecords<Record, Entry>::Select(
    const std::function<bool(const Record&)>& test) const {
  std::lock_guard lock(mu_);
  std::vector<std::string> names;
  for (const auto& [id, item] : items_) {
    if (test(item.record)) names.push_back(item.record.name());
  }
  return names;
}

template <typename Record, typename Entry>
std::vector<Record> LoggedRecords<Record, Entry>::List(
    int64_t after, int limit, int64_t* next, const std::function<void(Record&)>& trim) const {
  std::lock_guard lock(mu_);
  std::vector<Record> out;
  *next = 0;
  int64_t last = 0;
  for (auto it = items_.rbegin(); it != items_.rend(); ++it) {
    if (after > 0 && it->first >= after) continue;
    if (static_cast<int>(out.size()) == limit) {
      *next = last;
      break;
    }
    out.push_back(it->second.record);
    if (trim) trim(out.back());
    last = it->first;
  }
  return out;
}

template <typename Record, typename Entry>
void LoggedRecords<Record, Entry>::Remove(const std::string& name) {
  {
    std::lock_guard lock(mu_);
    StatusOr<int64_t> id = files_.Id(name);
    if (!id.ok()) return;
    auto it = items_.find(*id);
    if (it == items_.end()) return;
    Unindex(it->second.record);
    items_.erase(it);
    files_.Remove(*id);
  }
  changed_.notify_all();
}

template <typename Record, typename Entry>
std::vector<Record> LoggedRecords<Record, Entry>::DropOldest(
    size_t keep, const std::function<bool(const Record&)>& droppable) {
  std::vector<Record> dropped;
  {
    std::lock_guard lock(mu_);
    size_t count = 0;
    for (const auto& [id, item] : items_) count += droppable(item.record);
    for (auto it = items_.begin(); count > keep && it != items_.end();) {
      if (!droppable(it->second.record)) {
        ++it;
        continue;
      }
      Unindex(it->second.record);
      files_.Remove(it->first);
      dropped.push_back(std::move(it->second.record));
      it = items_.erase(it);
      --count;
    }
  }
  if (!dropped.empty()) changed_.notify_all();
  return dropped;
}

template <typename Record, typename Entry>
Status LoggedRecords<Record, Entry>::Append(const std::string& name, Entry entry) {
  {
    std::lock_guard lock(mu_);
    Item* item = Find(name);
    if (!item) return Status::NotFound(name + " does not exist");
    if (item->closed) return Status::FailedPrecondition(name + ": its log is closed");
    item->log.push_back(std::move(entry));
  }
  changed_.notify_all();
  return Status::Ok();
}

template <typename Record, typename Entry>
size_t LoggedRecords<Record, Entry>::LogSize(const std::string& name) const {
  std::lock_guard lock(mu_);
  const Item* item = Find(name);
  return item ? item->archived + item->log.size() : 0;
}

template <typename Record, typename Entry>
void LoggedRecords<Record, Entry>::Close(const std::string& name) {
  {
    std::lock_guard lock(mu_);
    if (Item* item = Find(name)) item->closed = true;
  }
  changed_.notify_all();
}

template <typename Record, typename Entry>
void LoggedRecords<Record, Entry>::Archive(const std::string& name) {
  {
    std::lock_guard lock(mu_);
    Item* item = Find(name);
    if (!item) return;
    item->closed = true;
    if (!item->in_file) {
      const int64_t id = files_.Id(name).value();
      if (Status s = WriteRecordsAtomically(files_.LogPath(id), item->log); !s.ok()) {
        spdlog::error("{}: its log stays in memory: {}", name, s.ToString());
      } else {
        item->archived = item->log.size();
        std::vector<Entry>().swap(item->log);
        item->in_file = true;
      }
    }
  }
  changed_.notify_all();
}

template <typename Record, typename Entry>
StatusOr<bool> LoggedRecords<Record, Entry>::Wait(
    const std::string& name, size_t from, std::vector<Entry>* entries,
    std::chrono::steady_clock::time_point deadline) const {
  entries->clear();
  std::unique_lock lock(mu_);
  while (true) {
    const Item* item = Find(name);
    if (!item) return false;
    if (item->in_file) {
      // An archived log no longer changes, so it is read without the lock.
      const std::filesystem::path path = files_.LogPath(files_.Id(name).value());
      lock.unlock();
      StatusOr<std::vector<Entry>> all = ReadRecords<Entry>(path);
      if (all.status().code() == StatusCode::kNotFound) return false;  // removed meanwhile
      if (!all.ok()) return all.status();
      if (all->size() > from) {
        entries->assign(std::make_move_iterator(all->begin() + static_cast<std::ptrdiff_t>(from)),
                        std::make_move_iterator(all->end()));
      }
      return false;
    }
    if (item->log.size() > from) {
      entries->assign(item->log.begin() + static_cast<std::ptrdiff_t>(from), item->log.end());
      return true;
    }
    if (item->closed || shutdown_) return false;
    if (changed_.wait_until(lock, deadline) == std::cv_status::timeout) return true;
  }
}

}  // namespace robotteam::server
