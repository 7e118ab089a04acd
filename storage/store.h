// The demonstration store: workspaces, structures, demonstrations and the model registry. Two
// backends implement the one interface below, chosen by what Open is given: a file path is a
// SQLite file (storage/sqlite_store.h: one machine, one writer process), a postgresql:// URI a
// PostgreSQL database (storage/postgres_store.h: several store processes on one database).
//
//   StatusOr<std::unique_ptr<Store>> store = Store::Open("/var/lib/robotteam/demostore.db");
//   // or Store::Open("postgresql://robotteam@/robotteam?host=/run/postgresql")
//   if (!store.ok()) return store.status();   // e.g. "database ... has schema version 7; ..."
//
//   StatusOr<SubmitResult> r = (*store)->SubmitDemonstration("default", demo, "req-42");
//   if (!r.ok()) return r.status();           // INVALID_ARGUMENT "step 3: CUBE at ...: ..."
//   int64_t id = r->record.id;                // r->duplicate: "req-42" was seen before
//
//   DemoFilter filter;                        // workspace "default", everything in it
//   filter.demonstrators = {"p07"};
//   RT_RETURN_IF_ERROR((*store)->ForEachDemonstration(filter, [&](const DemonstrationRecord& d) {
//     Train(d.demo);
//     return true;                            // false stops early
//   }));
//
// Durability: a write that returned OK is durable (SQLite: WAL with synchronous=FULL;
// PostgreSQL: a committed transaction, durable as the server is configured). Every write is one
// transaction; on any error it has changed nothing. Each read call sees one consistent snapshot.
//
// Thread safety: a Store may be used from any number of threads at once; every method is
// thread-safe. The Store must outlive the calls in progress (including ForEachDemonstration).
//
// Errors. Besides the ones each method lists, a database failure is returned with the operation
// named: "insert demonstration: database or disk is full" as RESOURCE_EXHAUSTED, UNAVAILABLE when
// the database cannot be reached or is busy (SQLite's write lock held past 5 s by another
// process; a PostgreSQL server gone away, which a later call reconnects to), DATA_LOSS for a
// corrupt database, INTERNAL otherwise.
//
// A workspace id "" means "default" in every call.
//
// Schema. Numbered migrations (one list per backend, the same version numbers) run at Open inside
// a transaction each. Action ids are stored relative to their workspace's spec, so a workspace's
// spec never changes once created.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/demonstration.h"
#include "core/order_agreement.h"
#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::storage {

struct WorkspaceRecord {
  std::string id;  // [a-z0-9-]{1,40}, e.g. "default", "paper3"
  WorkspaceSpec spec;
  std::string display_name;
};

struct StructureRecord {
  int64_t id = 0;
  std::string workspace_id;
  Structure structure;
  std::string label;  // the label it was first created with (e.g. "s017"); may be empty
  int block_count = 0;
  int64_t demonstration_count = 0;  // demonstrations referencing it now
  int64_t create_time_ms = 0;       // Unix ms
};

struct DemonstrationRecord {
  int64_t id = 0;
  std::string workspace_id;
  int64_t structure_id = 0;  // the row in structures
  Demonstration demo;        // demo.structure_id holds the label this demonstration came with
  int64_t create_time_ms = 0;
  std::string client_request_id;  // empty if none was given
};

// Which demonstrations: all conditions hold at once; an empty list or an unset bound means no
// condition. At most 10,000 values in the lists together.
struct DemoFilter {
  std::string workspace_id = "default";  // empty means "default"
  std::vector<int64_t> structure_ids;
  std::vector<int64_t> exclude_structure_ids;
  std::vector<std::string> demonstrators;
  std::vector<DemoSource> sources;
  std::optional<int64_t> start_ms, end_ms;  // create_time_ms in [start_ms, end_ms)
};

struct StructureFilter {
  std::string workspace_id = "default";                                     // empty means "default"
  enum class Presence { kAll, kWith, kWithout } presence = Presence::kAll;  // demonstrations
  int min_blocks = 0, max_blocks = 0;  // block_count bounds, inclusive; 0 = no bound
};

// Keyset pagination in ascending id order: a page holds the items with id > after_id.
struct Page {
  int page_size = 50;    // <= 0 means 50; above 1000 means 1000
  int64_t after_id = 0;  // the previous page's next_after_id (0: from the start)
};

template <typename T>
struct PageResult {
  std::vector<T> items;
  int64_t next_after_id = 0;  // pass as Page::after_id for the next page; 0 = this is the last
  int64_t total = 0;          // items matching the filter on all pages
};

struct ModelRecord {
  int64_t version = 0;  // assigned by PutModel: 1, 2, 3, ... across all workspaces
  std::string workspace_id = "default";
  int64_t create_time_ms = 0;  // 0 in PutModel: the store's clock
  std::string training_job;
  std::string metrics, architecture;  // opaque serialized bytes, stored as given
  int64_t artifact_size = 0;          // bytes; 0 in PutModel: taken from the artifact
  std::string artifact_sha256;        // lower-case hex of the artifact's SHA-256
  bool production = false;
  int64_t promote_time_ms = 0;  // the last time it was promoted; 0 = never
};

struct SubmitResult {
  DemonstrationRecord record;
  bool duplicate = false;  // an earlier submit had the same client_request_id: record is that one
};

struct StoreOptions {
  // Idle connections kept open for reuse (SQLite: read-only ones; PostgreSQL: all). More are opened
  // on demand when all are busy (reads never wait for each other); the surplus is closed when
  // returned.
  int max_idle_readers = 4;
  // Unix ms for create and promote times; the system clock when empty. For tests.
  std::function<int64_t()> clock;
  // SQLite only: the database file may grow to about this many bytes (SQLite's
  // max_page_count); 0 means no limit but the volume's. A write beyond it fails as on a full disk:
  // RESOURCE_EXHAUSTED
  // "...: database or disk is full (database /p)", and reads go on.
  int64_t max_db_bytes = 0;
};

class Store {
 public:
  // The schema version this build writes and reads.
  static constexpr int kSchemaVersion = 1;

  // Opens the store `db` names and applies the migrations it lacks: a postgresql:// or
  // postgres:// URI (libpq's form; PostgresStore::Open has its errors), anything else the path
  // of a SQLite file, created (and nothing else: the folder must exist) if missing. SQLite's
  // errors:
  //   INVALID_ARGUMENT "database path: ..."  for "" or ":memory:" (the pool needs a real file)
  //   FAILED_PRECONDITION "database /p has schema version 7; this build knows up to 1; upgrade
  //     robotteam"  (the file is not touched)
  //   DATA_LOSS "database /p is not a SQLite database (file is not a database)"
  //   FAILED_PRECONDITION "database /p has tables but no robotteam schema version; it belongs to
  //     something else"  (a SQLite file of another program)
  //   FAILED_PRECONDITION "open /p: unable to open database file" (missing folder, permissions)
  static StatusOr<std::unique_ptr<Store>> Open(const std::string& db, StoreOptions options = {});
  // True when `db` is a PostgreSQL URI (postgresql:// or postgres://).
  static bool IsPostgresUri(const std::string& db);

  Store() = default;
  virtual ~Store() = default;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // Where the data is, for logs: the file's path, or the URI without its password.
  virtual std::string Describe() const = 0;
  // The database's size in bytes (SQLite: the file's pages; PostgreSQL: pg_database_size).
  virtual StatusOr<int64_t> DatabaseBytes() = 0;

  // ---- Workspaces. "default" (WorkspaceSpec::Default()) and "paper3"
  // (WorkspaceSpec::PaperThreeTypes()) always exist. Workspaces are never changed or deleted.

  // NOT_FOUND "workspace \"x\" not found".
  virtual StatusOr<WorkspaceRecord> GetWorkspace(const std::string& id) = 0;
  // All workspaces, ascending id.
  virtual StatusOr<std::vector<WorkspaceRecord>> ListWorkspaces() = 0;
  // Creates a workspace. Idempotent: an existing one with an equal spec is returned as stored
  // (its display name kept). INVALID_ARGUMENT "workspace id \"X\": must match [a-z0-9-]{1,40}";
  // ALREADY_EXISTS "workspace \"x\" already exists with a different spec: 3x3x5 [...]".
  virtual StatusOr<WorkspaceRecord> CreateWorkspace(const WorkspaceRecord& workspace) = 0;

  // ---- Structures, unique per workspace by canonical grid.

  // Creates a structure, or returns the existing one with the same grid in that workspace (with
  // its first label). Errors: NOT_FOUND for the workspace; INVALID_ARGUMENT "wrong workspace: ..."
  // when structure.spec() is not the workspace's spec; INVALID_ARGUMENT "structure: <reason>"
  // from Structure::Validate ("structure: the structure has no blocks").
  virtual StatusOr<StructureRecord> CreateStructure(const std::string& workspace_id,
                                                    const Structure& structure,
                                                    const std::string& label) = 0;
  // NOT_FOUND "structure 4 not found".
  virtual StatusOr<StructureRecord> GetStructure(int64_t id) = 0;
  // Matching structures, ascending id, a page at a time. NOT_FOUND for the workspace.
  virtual StatusOr<PageResult<StructureRecord>> ListStructures(const StructureFilter& filter,
                                                               const Page& page) = 0;
  // Deletes a structure. With demonstrations referencing it: FAILED_PRECONDITION "structure 4 has
  // 12 demonstrations; delete them first or force", unless `force`, which deletes them too (in
  // the same transaction). NOT_FOUND "structure 4 not found".
  virtual Status DeleteStructure(int64_t id, bool force) = 0;

  // ---- Demonstrations.

  // Validates and stores one demonstration, creating its structure if the workspace does not
  // have it yet (labelled demo.structure_id). Checks, each INVALID_ARGUMENT, nothing stored:
  //   "client_request_id: 130 characters, at most 128"
  //   "wrong workspace: the structure is in a 3x3x5 [CUBE x, CYLINDER o, PRISM v] workspace,
  //    \"default\" is 3x3x5 [CUBE x, CYLINDER o]"
  //   "demonstrator: must not be empty"
  //   "source: must be AR_TABLET, SIMULATOR or SYNTHETIC, got UNSPECIFIED"
  //   and ValidateDemonstration's ("structure: ...", "the demonstration has no actions",
  //   "step 3: CUBE at (level 0, row 1, col 2): the cell is already filled", "after step 12 ...").
  // NOT_FOUND for the workspace. A non-empty client_request_id makes the call idempotent: if a
  // demonstration was stored with it before, nothing is stored and that one is returned with
  // duplicate = true (the new content is not compared; ids are global, across workspaces).
  // Concurrent calls may share one transaction (group commit); each returns only after its
  // demonstration is durable, and a failure of one never stores or fails another, except a
  // failed commit, which all in the group report.
  virtual StatusOr<SubmitResult> SubmitDemonstration(const std::string& workspace_id,
                                                     const Demonstration& demo,
                                                     const std::string& client_request_id) = 0;

  struct BatchItem {
    Demonstration demo;
    std::string client_request_id;  // may be empty
    int64_t line = 0;               // how errors name the item: "line 12: ..."
  };
  struct BatchOutcome {
    int64_t stored = 0;      // newly stored
    int64_t duplicates = 0;  // already stored under their client_request_id
    // Items refused, with the item's line and the error without a "line N: " prefix (each-item
    // mode only; all-or-nothing returns the first error instead).
    std::vector<std::pair<int64_t, Status>> errors;
    // One per item, in item order: the stored (or earlier duplicate) id; 0 for a refused item.
    std::vector<int64_t> ids;
  };
  // Several demonstrations in ONE transaction, validated as SubmitDemonstration does; items
  // repeating a client_request_id (also within the batch) are duplicates. all_or_nothing: the
  // first invalid item (in order) fails the call with its error prefixed by its line
  // ("line 12: step 3: ...") and nothing is stored. Otherwise invalid items are listed in
  // `errors` and the valid ones stored. Either way a SQLite failure fails the whole batch and
  // stores nothing. NOT_FOUND for the workspace.
  virtual StatusOr<BatchOutcome> SubmitBatch(const std::string& workspace_id,
                                             const std::vector<BatchItem>& items,
                                             bool all_or_nothing) = 0;
  // NOT_FOUND "demonstration 5 not found".
  virtual StatusOr<DemonstrationRecord> GetDemonstration(int64_t id) = 0;
  // Matching demonstrations, ascending id, a page at a time. INVALID_ARGUMENT for a filter with
  // too many values; NOT_FOUND for the workspace.
  virtual StatusOr<PageResult<DemonstrationRecord>> ListDemonstrations(const DemoFilter& filter,
                                                                       const Page& page) = 0;
  // NOT_FOUND "demonstration 5 not found". Its structure stays.
  virtual Status DeleteDemonstration(int64_t id) = 0;
  // Calls visit for every matching demonstration in ascending id order, stepping one statement
  // (memory stays flat however many match), all from one snapshot: writes that commit meanwhile
  // are not seen. visit returning false stops early (OK). visit may call this Store (it runs on
  // its own read connection), but a long visit keeps the snapshot open, which holds back WAL
  // checkpoints. Errors as ListDemonstrations, or DATA_LOSS for an undecodable row.
  virtual Status ForEachDemonstration(
      const DemoFilter& filter, const std::function<bool(const DemonstrationRecord&)>& visit) = 0;
  // How many demonstrations match. Errors as ListDemonstrations.
  virtual StatusOr<int64_t> CountDemonstrations(const DemoFilter& filter) = 0;

  // ---- Model registry. Versions are global and ascending; at most one production model per
  // workspace.

  // Stores a new version of a model with its artifact. Checks (INVALID_ARGUMENT):
  //   "artifact checksum mismatch: the record says X, the artifact's SHA-256 is Y"
  //   "artifact size mismatch: the record says 10, the artifact has 12 bytes" (if size given)
  // NOT_FOUND for the workspace. `promote` makes it the workspace's production model in the same
  // transaction. meta.version and meta.production are ignored. Returns the stored record. A
  // repeated upload (the same training_job, not empty, and the same artifact) stores nothing
  // new and returns the earlier version (promoted if asked), so a trainer may retry an upload
  // whose answer it lost.
  virtual StatusOr<ModelRecord> PutModel(const ModelRecord& meta, const std::string& artifact,
                                         bool promote) = 0;
  // NOT_FOUND "model version 7 not found".
  virtual StatusOr<ModelRecord> GetModel(int64_t version) = 0;
  // NOT_FOUND "no production model for workspace \"default\"" (or for the workspace itself).
  virtual StatusOr<ModelRecord> GetProductionModel(const std::string& workspace_id) = 0;
  // The artifact bytes, checked against the stored SHA-256 (DATA_LOSS "model version 7: artifact
  // checksum mismatch" if the file was damaged). NOT_FOUND as GetModel.
  virtual StatusOr<std::string> ReadArtifact(int64_t version) = 0;
  // A workspace's models, ascending version, a page at a time (Page::after_id is a version).
  virtual StatusOr<PageResult<ModelRecord>> ListModels(const std::string& workspace_id,
                                                       const Page& page) = 0;
  // Makes `version` its workspace's only production model (the previous one is demoted) and
  // returns it. Promoting the production model again changes nothing. NOT_FOUND as GetModel.
  virtual StatusOr<ModelRecord> PromoteModel(int64_t version) = 0;

  // ---- Statistics.

  struct StructureStatistics {
    int64_t structure_id = 0;
    std::string label;
    int block_count = 0;
    OrderAgreement agreement;  // over its matching demonstrations; .demonstrations is the count
  };
  struct Statistics {
    int64_t demonstrations = 0;
    int64_t state_action_pairs = 0;            // the sum of the action counts (Algorithm 1's pairs)
    std::map<std::string, int64_t> by_source;  // DemoSourceName -> demonstrations
    std::map<std::string, int64_t> by_demonstrator;  // demonstrator -> demonstrations
    std::map<int, int64_t> by_block_count;  // the structure's block count -> demonstrations
    // Every structure with at least one matching demonstration, ascending id.
    std::vector<StructureStatistics> per_structure;
    // Over the structures with at least 2 matching demonstrations, each counted once (an
    // unweighted mean); both 0 when there are none.
    int64_t structures_compared = 0;
    double mean_pairwise_order_agreement = 0;
    double mean_modal_order_share = 0;
  };
  // Statistics over the matching demonstrations, from one snapshot; the order agreement is
  // core/order_agreement.h's measure. Errors as ListDemonstrations.
  virtual StatusOr<Statistics> ComputeStatistics(const DemoFilter& filter) = 0;
};

}  // namespace robotteam::storage
