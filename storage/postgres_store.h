// The PostgreSQL backend of storage::Store (Debian's libpq): several store processes may share
// one database.
//
//   StatusOr<std::unique_ptr<PostgresStore>> store =
//       PostgresStore::Open("postgresql://robotteam@/robotteam?host=/run/postgresql&port=5432");
//
// Durability and concurrency. Every write is one transaction that returns only once committed, so
// it is as durable as the server makes commits (synchronous_commit, the default, waits for the WAL
// flush). Single submits that arrive while kSubmitLeaders groups of them are being stored are
// stored together in the next transaction (group commit, as on SQLite: a savepoint each, so that
// one failing submit fails alone; each acknowledged only after that commit), its statements sent in
// one round trip (libpq's pipeline mode); a batch's inserts are pipelined the same way. Two groups
// (or batches) in different processes that insert the same new structures or client_request_ids in
// opposite orders can deadlock; the server breaks that after its deadlock_timeout (1 s by default),
// and the submit (or batch) it chose fails with UNAVAILABLE, for the client to retry. Other writers
// in one process or several do not queue on each other: idempotent submits rely on the unique
// client_request_id and structure (workspace, grid) keys, with INSERT ... ON CONFLICT, so two
// stores racing on one request store it once; the model registry's writes (upload, promote) take
// one transaction-scoped advisory lock, so versions and the one production model per workspace stay
// consistent across processes. Reads use REPEATABLE READ READ ONLY transactions: each read call
// sees one snapshot. ForEachDemonstration and ComputeStatistics read in pages of 500 rows within
// that snapshot, so memory stays flat.
//
// Connections come from a pool (StoreOptions::max_idle_readers idle ones kept; more opened on
// demand). Each prepares the constant statements it runs (once per connection), so a pooler in
// front of the server must keep a client on one server connection or support prepared statements
// (PgBouncer 1.21 and later do). A server that goes away makes the calls that need it fail with
// UNAVAILABLE naming the operation; the lost connections are dropped (and the idle ones with them),
// and the next call connects again, so the store recovers on its own when the server is back. A
// transaction that was in progress is rolled back by the server: nothing is half-written.
//
// Not supported: StoreOptions::max_db_bytes (INVALID_ARGUMENT at Open; the server's disk and
// quotas limit the database).
//
// Schema. The table robotteam_schema holds the last migration applied (postgres_store.cc);
// migrations run under an advisory lock, so stores starting at once migrate once.
#pragma once

#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "storage/store.h"

namespace robotteam::storage {

namespace internal {
class PgConnection;
class WorkspaceCache;
template <typename T>
class GroupCommitQueue;
}  // namespace internal

class PostgresStore final : public Store {
 public:
  // Connects to `uri` (libpq's URI form: postgresql://[user[:password]@][host][:port][/db]
  // [?host=SOCKET_DIR&port=N&...]) and applies the migrations it lacks. Errors:
  //   UNAVAILABLE "connect to postgresql://u@db.example:5432/robotteam: connection to server at
  //     "db.example" (10.0.0.5), port 5432 failed: Connection refused; Is the server running ..."
  //     (libpq's reason; a password in the URI is shown as ***)
  //   FAILED_PRECONDITION "database postgresql://... has schema version 7; this build knows up
  //     to 1; upgrade robotteam"
  //   FAILED_PRECONDITION "database postgresql://... has tables but no robotteam schema version;
  //     it belongs to something else"
  //   INVALID_ARGUMENT "max_db_bytes: SQLite only; ..."
  static StatusOr<std::unique_ptr<PostgresStore>> Open(const std::string& uri,
                                                       StoreOptions options = {});
  ~PostgresStore() override;

  std::string Describe() const override { return description_; }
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

  // A pooled connection for the caller's exclusive use until the lease goes away.
  class Lease;

  // Groups of single submits stored at once, each on its own connection (while that many are
  // under way, submits queue for the next group); and the most submits one group holds, which
  // keeps a group's savepoints within the server's cache of a transaction's subtransactions (64).
  static constexpr int kSubmitLeaders = 4;
  static constexpr size_t kMaxSubmitGroup = 64;

 private:
  PostgresStore(std::string uri, StoreOptions options);

  int64_t NowMs() const;
  StatusOr<Lease> Acquire();
  void Release(std::unique_ptr<internal::PgConnection> conn);
  // The workspace `id` ("" = "default"): from the cache, else read on a pooled connection.
  StatusOr<WorkspaceRecord> Workspace(const std::string& id);
  StatusOr<WorkspaceRecord> WorkspaceOn(internal::PgConnection& conn, const std::string& id);
  // The group commit of single submits: one transaction, a savepoint each, pipelined.
  struct PendingSubmit;
  void CommitGroup(const std::vector<PendingSubmit*>& group);

  const std::string uri_;
  const std::string description_;  // the URI without its password
  const StoreOptions options_;
  const std::unique_ptr<internal::WorkspaceCache> workspaces_;  // thread-safe itself

  std::mutex pool_mu_;  // guards idle_
  std::vector<std::unique_ptr<internal::PgConnection>> idle_;

  const std::unique_ptr<internal::GroupCommitQueue<PendingSubmit>> submits_;
};

}  // namespace robotteam::storage
