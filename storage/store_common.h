// Internal to storage/: what both backends (SQLite, PostgreSQL) share. The checks a write makes
// before it touches the database, the encodings of block types and actions, the SQL of filters
// (constant fragments and bound values only), the row decoders (over any row with Int, Text and
// Blob), the workspace cache, the statistics' accumulation, and the group commit of single
// submits. Not for use outside storage/.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <variant>
#include <vector>

#include "core/demonstration.h"
#include "core/order_agreement.h"
#include "core/status.h"
#include "storage/store.h"

namespace robotteam::storage::internal {

constexpr size_t kMaxClientRequestIdChars = 128;
constexpr size_t kMaxFilterValues = 10000;

const std::string& OrDefault(const std::string& workspace_id);
std::string Quoted(std::string_view s);
Status WorkspaceNotFound(const std::string& id);
Status StructureNotFound(int64_t id);
Status DemonstrationNotFound(int64_t id);
Status ModelNotFound(int64_t version);
// <= 0 means 50; above 1000 means 1000.
int ClampPageSize(int page_size);

// "NAME:symbol,NAME:symbol" in block index order, and back (DATA_LOSS for a damaged text).
std::string EncodeBlockTypes(const std::vector<BlockType>& types);
StatusOr<std::vector<BlockType>> DecodeBlockTypes(std::string_view text);
// 2 bytes per action: the action id little-endian (ids < 32768).
std::string EncodeActions(const WorkspaceSpec& spec, const std::vector<Action>& actions);
// The ids of an actions blob, each checked against the spec (DATA_LOSS otherwise).
Status DecodeActionIds(std::string_view blob, int action_count, std::vector<int>* ids);

// ---- Checks before a write (the errors Store's contract lists).
Status CheckWorkspaceId(const std::string& id);
Status CheckSpec(const WorkspaceRecord& workspace, const WorkspaceSpec& spec);
Status CheckSubmission(const WorkspaceRecord& workspace, const Demonstration& demo,
                       const std::string& client_request_id);
// The artifact's SHA-256 (lower-case hex) when meta's checksum and size agree with it.
StatusOr<std::string> CheckArtifact(const ModelRecord& meta, const std::string& artifact);

// ---- SQL from constant fragments and bound values.

// SQL text made only of constant fragments and '?' placeholders, with the values to bind to the
// placeholders in order. No value ever becomes SQL text. The constant fragments never contain
// '?' themselves, so a backend with numbered placeholders ($1, $2, ...) may renumber them.
class Sql {
 public:
  using Value = std::variant<int64_t, std::string>;
  Sql() = default;
  explicit Sql(std::string_view fragment) : text_(fragment) {}

  Sql& operator+=(std::string_view fragment) {
    text_ += fragment;
    return *this;
  }
  Sql& operator+=(const Sql& other) {
    text_ += other.text_;
    values_.insert(values_.end(), other.values_.begin(), other.values_.end());
    return *this;
  }
  Sql& Bind(int64_t v) {
    text_ += '?';
    values_.emplace_back(v);
    return *this;
  }
  Sql& Bind(const std::string& v) {
    text_ += '?';
    values_.emplace_back(v);
    return *this;
  }
  // "(?, ?, ?)" with the values.
  template <typename T>
  Sql& List(const std::vector<T>& vs) {
    text_ += '(';
    for (size_t i = 0; i < vs.size(); ++i) {
      if (i > 0) text_ += ", ";
      if constexpr (std::is_same_v<T, std::string>) {
        Bind(vs[i]);
      } else {
        Bind(static_cast<int64_t>(vs[i]));
      }
    }
    text_ += ')';
    return *this;
  }

  const std::string& text() const { return text_; }
  const std::vector<Value>& values() const { return values_; }

 private:
  std::string text_;
  std::vector<Value> values_;
};

// " WHERE d.workspace_id = ? AND ..." for a demonstration filter on table alias d;
// INVALID_ARGUMENT "filter: 10001 values, at most 10000".
StatusOr<Sql> DemoWhere(const DemoFilter& f);
// " WHERE s.workspace_id = ? AND ..." for a structure filter on table alias s.
Sql StructureWhere(const StructureFilter& f);

// ---- Row decoding. The SELECTs give the columns the decoders read, in order.

extern const std::string_view kWorkspaceColumns;   // FROM workspaces
extern const std::string_view kStructureColumns;   // FROM structures s, with its demo count
extern const std::string_view kDemoColumns;        // FROM demonstrations d JOIN structures s
extern const std::string_view kModelColumns;       // FROM models (no artifact)
extern const std::string_view kStatisticsColumns;  // FROM demonstrations d JOIN structures s

// Parsed structures by id, for the length of one call that decodes many rows.
using StructureCache = std::unordered_map<int64_t, Structure>;

StatusOr<WorkspaceRecord> MakeWorkspace(std::string id, int64_t levels, int64_t rows, int64_t cols,
                                        std::string_view block_types, std::string display_name);
StatusOr<Structure> ParseStoredGrid(const WorkspaceSpec& spec, std::string_view grid,
                                    const std::string& where);

template <typename Row>
StatusOr<WorkspaceRecord> DecodeWorkspace(const Row& row) {
  return MakeWorkspace(std::string(row.Text(0)), row.Int(1), row.Int(2), row.Int(3), row.Text(4),
                       std::string(row.Text(5)));
}

template <typename Row>
StatusOr<StructureRecord> DecodeStructure(const Row& row, const WorkspaceSpec& spec) {
  StructureRecord r;
  r.id = row.Int(0);
  r.workspace_id = std::string(row.Text(1));
  StatusOr<Structure> structure =
      ParseStoredGrid(spec, row.Text(2), "structure " + std::to_string(r.id));
  if (!structure.ok()) return structure.status();
  r.structure = std::move(*structure);
  r.label = std::string(row.Text(3));
  r.block_count = static_cast<int>(row.Int(4));
  r.create_time_ms = row.Int(5);
  r.demonstration_count = row.Int(6);
  return r;
}

template <typename Row>
StatusOr<DemonstrationRecord> DecodeDemo(const Row& row, const WorkspaceSpec& spec,
                                         StructureCache* cache) {
  DemonstrationRecord r;
  r.id = row.Int(0);
  const std::string where = "demonstration " + std::to_string(r.id);
  r.workspace_id = std::string(row.Text(1));
  r.structure_id = row.Int(2);
  r.demo.structure_id = std::string(row.Text(3));
  r.demo.demonstrator = std::string(row.Text(4));
  r.demo.source = static_cast<DemoSource>(row.Int(5));
  r.create_time_ms = row.Int(7);
  r.client_request_id = std::string(row.Text(8));

  auto it = cache != nullptr ? cache->find(r.structure_id) : StructureCache::iterator{};
  if (cache != nullptr && it != cache->end()) {
    r.demo.structure = it->second;
  } else {
    StatusOr<Structure> structure = ParseStoredGrid(spec, row.Text(9), where);
    if (!structure.ok()) return structure.status();
    r.demo.structure = std::move(*structure);
    if (cache != nullptr) cache->emplace(r.structure_id, r.demo.structure);
  }

  std::vector<int> ids;
  Status s = DecodeActionIds(row.Blob(6), spec.action_count(), &ids);
  if (!s.ok()) return s.WithContext(where);
  r.demo.actions.reserve(ids.size());
  for (int id : ids) r.demo.actions.push_back(spec.ActionAt(id));
  return r;
}

template <typename Row>
ModelRecord DecodeModel(const Row& row) {
  ModelRecord m;
  m.version = row.Int(0);
  m.workspace_id = std::string(row.Text(1));
  m.create_time_ms = row.Int(2);
  m.training_job = std::string(row.Text(3));
  m.metrics = std::string(row.Blob(4));
  m.architecture = std::string(row.Blob(5));
  m.artifact_size = row.Int(6);
  m.artifact_sha256 = std::string(row.Text(7));
  m.production = row.Int(8) != 0;
  m.promote_time_ms = row.Int(9);
  return m;
}

// Keyset pages: rows arrive in ascending id order, at most page size + 1 of them; the extra row
// only says that there is a next page.
template <typename T>
class PageBuilder {
 public:
  explicit PageBuilder(const Page& page) : size_(ClampPageSize(page.page_size)) {}
  // The LIMIT to ask for.
  int64_t limit() const { return int64_t{size_} + 1; }
  // false once the page is full (the row given was the extra one: stop reading).
  bool WantsMore() const { return static_cast<int>(result_.items.size()) < size_; }
  void Add(T item) { result_.items.push_back(std::move(item)); }
  void MarkMore(int64_t last_id) { result_.next_after_id = last_id; }
  PageResult<T> Finish(int64_t total) {
    result_.total = total;
    return std::move(result_);
  }

 private:
  int size_;
  PageResult<T> result_;
};

// Workspaces never change once created, so a record read once stays right.
class WorkspaceCache {
 public:
  std::optional<WorkspaceRecord> Find(const std::string& id);
  void Put(const WorkspaceRecord& r);

 private:
  std::mutex mu_;
  std::map<std::string, WorkspaceRecord> map_;
};

// Statistics over rows of kStatisticsColumns ordered by structure then id: one structure's
// orders in memory at a time.
class StatisticsBuilder {
 public:
  explicit StatisticsBuilder(const WorkspaceSpec& spec) : spec_(spec) {}
  template <typename Row>
  Status Add(const Row& row) {
    return Add(row.Int(0), row.Int(1), row.Text(2), row.Int(3), row.Blob(4), row.Int(5),
               row.Text(6));
  }
  Status Add(int64_t demo_id, int64_t structure_id, std::string_view demonstrator, int64_t source,
             std::string_view actions, int64_t block_count, std::string_view label);
  Store::Statistics Finish();

 private:
  void FinishStructure();

  const WorkspaceSpec& spec_;
  Store::Statistics stats_;
  std::vector<std::vector<int>> orders_;  // of the current structure
  double agreement_sum_ = 0;
  double modal_sum_ = 0;
};

// Group commit. Callers that arrive while `max_leaders` groups are being stored queue; the next
// caller to lead takes up to `max_group` of the queued items (0: all of them) and stores them
// together with commit(group), then wakes the others. Each caller returns once the group that
// held its item has been stored, by itself or by another leader, so every item is acknowledged
// only after its group's commit, and concurrent callers share one commit (one disk flush)
// instead of waiting for one each. commit sets each item's outcome itself.
//
//   GroupCommitQueue<PendingSubmit> queue(/*max_leaders=*/1, /*max_group=*/0);
//   PendingSubmit mine{...};
//   queue.Join(&mine, [&](const std::vector<PendingSubmit*>& group) { CommitGroup(group); });
template <typename T>
class GroupCommitQueue {
 public:
  GroupCommitQueue(int max_leaders, size_t max_group)
      : max_leaders_(max_leaders < 1 ? 1 : max_leaders), max_group_(max_group) {}

  template <typename Commit>
  void Join(T* item, const Commit& commit) {
    Waiter mine{item};
    std::unique_lock<std::mutex> lock(mu_);
    queue_.push_back(&mine);
    while (!mine.done) {
      // Nothing left to lead (this item is in a group another leader is storing), or enough
      // groups under way: wait.
      if (queue_.empty() || leaders_ >= max_leaders_) {
        cv_.wait(lock);
        continue;
      }
      // Lead: take the oldest queued items (this one among them unless the group is full; then
      // it waits for a later group, which it may lead itself).
      ++leaders_;
      const size_t n = max_group_ == 0 || queue_.size() < max_group_ ? queue_.size() : max_group_;
      std::vector<Waiter*> taken(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
      queue_.erase(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
      lock.unlock();
      std::vector<T*> group;
      group.reserve(taken.size());
      for (Waiter* w : taken) group.push_back(w->item);
      commit(group);
      lock.lock();
      for (Waiter* w : taken) w->done = true;
      --leaders_;
      cv_.notify_all();
    }
  }

 private:
  struct Waiter {
    T* item;
    bool done = false;  // guarded by mu_
  };

  const int max_leaders_;
  const size_t max_group_;
  std::mutex mu_;  // guards queue_, leaders_ and Waiter::done
  std::condition_variable cv_;
  std::vector<Waiter*> queue_;  // items waiting for a group, oldest first
  int leaders_ = 0;             // groups being stored
};

}  // namespace robotteam::storage::internal
