// The SQLite backend of storage::Store: one file, one writer process.
//
//   StatusOr<std::unique_ptr<SqliteStore>> store =
//   SqliteStore::Open("/var/lib/robotteam/demostore.db");
//
// Durability and concurrency. The file is in WAL mode with synchronous=FULL: every commit waits
// for the WAL to reach the disk, so a write that returned OK survives a process crash and also a
// power loss (with synchronous=NORMAL, the WAL default, the last commits can be lost on power
// loss, which would break "every acknowledged demonstration is there"). Foreign keys are
// enforced. Every write is one transaction (BEGIN IMMEDIATE) on the single writer connection,
// which a mutex guards, so the store's own writers queue on the mutex and never see SQLITE_BUSY;
// another process holding the write lock is waited for up to 5 s (busy_timeout), after which the
// call fails with UNAVAILABLE. Single submits that arrive while another commit is in progress
// are stored together in the next transaction (group commit: one disk flush for all of them, each
// acknowledged only after that flush), so concurrent submitters do not wait for one flush each.
// Reads run on a small pool of read-only connections, concurrently with each other and with the
// writer; each read call sees one consistent snapshot.
//
// SQLite's codes: SQLITE_FULL as RESOURCE_EXHAUSTED (naming the file), BUSY after the timeout as
// UNAVAILABLE, a corrupt file as DATA_LOSS, INTERNAL otherwise (storage/sqlite.h).
//
// Schema. PRAGMA user_version records the last migration applied (sqlite_store.cc).
#pragma once

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "storage/store.h"

namespace robotteam::storage {

namespace internal {
class Connection;
class WorkspaceCache;
template <typename T>
class GroupCommitQueue;
}  // namespace internal

class SqliteStore final : public Store {
 public:
  // Store::Open's SQLite errors.
  static StatusOr<std::unique_ptr<SqliteStore>> Open(const std::string& path,
                                                     StoreOptions options = {});
  ~SqliteStore() override;

  const std::string& path() const { return path_; }
  std::string Describe() const override { return path_; }
  StatusOr<int64_t> DatabaseBytes() override;

  StatusOr<WorkspaceRecord> GetWorkspace(const std::string& id) override;
  StatusOr<std::vector<WorkspaceRecord>> ListWorkspaces() override;
  StatusOr<WorkspaceRecord> CreateWorkspace(const WorkspaceRecord& workspace) override;
  StatusOr<StructureRecord> CreateStructure(const std::string& workspace_id,
                                            const Structure& structure,
                                            const std::string& label) override;
  StatusOr<StructureRecord> GetStructure(int64_t id) override;
  StatusOr<PageResult<StructureRecord>> ListStructures(const StructureFilter& filter,
                                                       const Page& page) override;
  Status DeleteStructure(int64_t id, bool force) override;
  StatusOr<SubmitResult> SubmitDemonstration(const std::string& workspace_id,
                                             const Demonstration& demo,
                                             const std::string& client_request_id) override;
  StatusOr<BatchOutcome> SubmitBatch(const std::string& workspace_id,
                                     const std::vector<BatchItem>& items,
                                     bool all_or_nothing) override;
  StatusOr<DemonstrationRecord> GetDemonstration(int64_t id) override;
  StatusOr<PageResult<DemonstrationRecord>> ListDemonstrations(const DemoFilter& filter,
                                                               const Page& page) override;
  Status DeleteDemonstration(int64_t id) override;
  Status ForEachDemonstration(
      const DemoFilter& filter,
      const std::function<bool(const DemonstrationRecord&)>& visit) override;
  StatusOr<int64_t> CountDemonstrations(const DemoFilter& filter) override;
  StatusOr<ModelRecord> PutModel(const ModelRecord& meta, const std::string& artifact,
                                 bool promote) override;
  StatusOr<ModelRecord> GetModel(int64_t version) override;
  StatusOr<ModelRecord> GetProductionModel(const std::string& workspace_id) override;
  StatusOr<std::string> ReadArtifact(int64_t version) override;
  StatusOr<PageResult<ModelRecord>> ListModels(const std::string& workspace_id,
                                               const Page& page) override;
  StatusOr<ModelRecord> PromoteModel(int64_t version) override;
  StatusOr<Statistics> ComputeStatistics(const DemoFilter& filter) override;

  // OK when PRAGMA integrity_check says "ok"; otherwise DATA_LOSS "integrity check: <the first
  // problems>". Reads the whole file: slow on a large database.
  Status IntegrityCheck();

  // The writer connection's settings, for diagnostics and tests.
  struct Settings {
    std::string journal_mode;  // "wal"
    bool foreign_keys = false;
    int synchronous = 0;  // 2 = FULL
    int64_t busy_timeout_ms = 0;
    int schema_version = 0;
  };
  StatusOr<Settings> ReadSettings();

  // A read-only connection for the caller's exclusive use until the lease goes away.
  class ReadLease;

 private:
  SqliteStore(std::string path, StoreOptions options, std::unique_ptr<internal::Connection> writer);

  int64_t NowMs() const;
  StatusOr<ReadLease> AcquireReader();
  void ReleaseReader(std::unique_ptr<internal::Connection> conn);
  // The workspace `id` ("" = "default"): from the cache, else read on a reader connection.
  StatusOr<WorkspaceRecord> Workspace(const std::string& id);
  // The workspace `id` from the cache, else read on `conn` (any connection) and remembered.
  StatusOr<WorkspaceRecord> WorkspaceOn(internal::Connection& conn, const std::string& id);
  // WorkspaceOn as a callable, for the helpers that resolve a row's workspace.
  auto WorkspaceResolver() {
    return
        [this](internal::Connection& conn, const std::string& id) { return WorkspaceOn(conn, id); };
  }
  // Group commit of single submits (internal::GroupCommitQueue): one submitter at a time (the
  // leader) takes every queued submit and stores them in one transaction, a savepoint each,
  // while the others wait.
  struct PendingSubmit;
  void CommitGroup(const std::vector<PendingSubmit*>& group);

  const std::string path_;
  const StoreOptions options_;
  const std::unique_ptr<internal::WorkspaceCache> workspaces_;  // thread-safe itself

  std::mutex write_mu_;  // guards writer_ and so every write transaction
  std::unique_ptr<internal::Connection> writer_;

  std::mutex read_mu_;  // guards idle_readers_
  std::vector<std::unique_ptr<internal::Connection>> idle_readers_;

  const std::unique_ptr<internal::GroupCommitQueue<PendingSubmit>> submits_;  // one leader
};

}  // namespace robotteam::storage
