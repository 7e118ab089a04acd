// The PostgreSQL store: schema and migrations, Open, the connection pool, workspaces and
// structures.
#include <algorithm>
#include <chrono>
#include <iterator>

#include "storage/postgres_store_internal.h"

namespace robotteam::storage {

using internal::PgConnection;
using internal::PgParam;
using internal::PgResult;
using internal::PgRow;
using internal::PgTransaction;
using internal::Sql;
using namespace internal;  // the shared checks, encodings and decoders

namespace {

struct Migration {
  int version;
  const char* sql;
};

// Applied in order at Open, each in its own transaction under the migration lock, with
// robotteam_schema set to its version. Never change a migration once it has shipped: add the
// next one. The same numbers as the SQLite migrations, for the same schema.
//
// Notes. Identity columns never reuse an id after a delete (a client may still hold the old
// id). Opaque bytes are BYTEA; PostgreSQL keeps a large artifact out of line (TOAST), so reading
// a record's other columns does not read it. The partial unique index allows one production
// model per workspace. Actions are 2 bytes per action, the action id little-endian (ids < 32768),
// as in SQLite, so both backends share the encoding. `production` is an integer 0/1, as in
// SQLite, so both backends share their SQL.
constexpr Migration kMigrations[] = {
    {1, R"sql(
CREATE TABLE robotteam_schema (version INTEGER NOT NULL);
INSERT INTO robotteam_schema (version) VALUES (0);

CREATE TABLE workspaces (
  id TEXT PRIMARY KEY,
  levels INTEGER NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  block_types TEXT NOT NULL,
  display_name TEXT NOT NULL DEFAULT ''
);

CREATE TABLE structures (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  grid TEXT NOT NULL,
  label TEXT NOT NULL DEFAULT '',
  block_count INTEGER NOT NULL,
  create_time_ms BIGINT NOT NULL,
  UNIQUE (workspace_id, grid)
);

CREATE TABLE demonstrations (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  structure_id BIGINT NOT NULL REFERENCES structures(id),
  structure_label TEXT NOT NULL DEFAULT '',
  demonstrator TEXT NOT NULL,
  source INTEGER NOT NULL,
  actions BYTEA NOT NULL,
  action_count INTEGER NOT NULL,
  create_time_ms BIGINT NOT NULL,
  client_request_id TEXT UNIQUE
);
CREATE INDEX demonstrations_by_structure ON demonstrations(structure_id);
CREATE INDEX demonstrations_by_demonstrator ON demonstrations(demonstrator);
CREATE INDEX demonstrations_by_time ON demonstrations(create_time_ms);

CREATE TABLE models (
  version BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  create_time_ms BIGINT NOT NULL,
  training_job TEXT NOT NULL DEFAULT '',
  metrics BYTEA NOT NULL,
  architecture BYTEA NOT NULL,
  artifact_size BIGINT NOT NULL,
  artifact_sha256 TEXT NOT NULL,
  production INTEGER NOT NULL DEFAULT 0,
  promote_time_ms BIGINT NOT NULL DEFAULT 0,
  artifact BYTEA NOT NULL
);
CREATE INDEX models_by_workspace ON models(workspace_id, version);
CREATE INDEX models_by_training_job ON models(training_job);
CREATE UNIQUE INDEX models_one_production ON models(workspace_id) WHERE production = 1;

INSERT INTO workspaces (id, levels, rows, cols, block_types, display_name) VALUES
  ('default', 3, 3, 5, 'CUBE:x,CYLINDER:o', 'Default: 3 levels of 3 x 5, cubes and cylinders'),
  ('paper3', 3, 3, 5, 'CUBE:x,CYLINDER:o,PRISM:v', 'The paper''s layout: cubes, cylinders, prisms');
)sql"},
};
static_assert(kMigrations[std::size(kMigrations) - 1].version == Store::kSchemaVersion,
              "kSchemaVersion must be the last migration's version");

// The schema version, 0 for a database without robotteam_schema; FAILED_PRECONDITION for one
// with other tables and no version.
StatusOr<int64_t> SchemaVersion(PgConnection& conn, const std::string& description) {
  StatusOr<PgResult> has = conn.Query(
      "SELECT to_regclass('robotteam_schema') IS NOT NULL, "
      "(SELECT COUNT(*) FROM pg_tables WHERE schemaname = current_schema())",
      {}, "read schema");
  if (!has.ok()) return has.status().WithContext("database " + description);
  if (has->row(0).Int(0) == 0) {
    if (has->row(0).Int(1) > 0) {
      return Status::FailedPrecondition("database " + description +
                                        " has tables but no robotteam schema version; it belongs "
                                        "to something else");
    }
    return 0;
  }
  StatusOr<PgResult> version =
      conn.Query("SELECT version FROM robotteam_schema", {}, "read schema version");
  if (!version.ok()) return version.status().WithContext("database " + description);
  return version->rows() > 0 ? version->row(0).Int(0) : 0;
}

Status Migrate(PgConnection& conn, const std::string& description) {
  for (const Migration& m : kMigrations) {
    StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
    if (!txn.ok()) return txn.status();
    RT_RETURN_IF_ERROR(conn.Query("SELECT pg_advisory_xact_lock($1)",
                                  {PgParam::Int(kMigrationLock)}, "take the migration lock")
                           .status());
    // Read under the lock: another store may have migrated meanwhile.
    StatusOr<int64_t> version = SchemaVersion(conn, description);
    if (!version.ok()) return version.status();
    if (*version > Store::kSchemaVersion) {
      return Status::FailedPrecondition("database " + description + " has schema version " +
                                        std::to_string(*version) + "; this build knows up to " +
                                        std::to_string(Store::kSchemaVersion) +
                                        "; upgrade robotteam");
    }
    if (*version >= m.version) continue;
    if (*version != m.version - 1) {
      return Status::FailedPrecondition("database " + description + " has schema version " +
                                        std::to_string(*version) + ", expected " +
                                        std::to_string(m.version - 1));
    }
    const std::string op = "migration " + std::to_string(m.version);
    RT_RETURN_IF_ERROR(conn.Exec(m.sql, op));
    RT_RETURN_IF_ERROR(
        conn.Query("UPDATE robotteam_schema SET version = $1", {PgParam::Int(m.version)}, op)
            .status());
    RT_RETURN_IF_ERROR(txn->Commit());
  }
  return Status::Ok();
}

}  // namespace

namespace internal {

StatusOr<int64_t> PgCountOf(PgConnection& conn, const Sql& sql, std::string_view op) {
  StatusOr<PgResult> r = conn.Query(sql, op);
  if (!r.ok()) return r.status();
  return r->rows() > 0 ? r->row(0).Int(0) : 0;
}

StatusOr<ModelRecord> PgLoadModel(PgConnection& conn, int64_t version) {
  Sql sql(kModelColumns);
  (sql += " WHERE version = ").Bind(version);
  StatusOr<PgResult> r = conn.Query(sql, "read model");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return ModelNotFound(version);
  return DecodeModel(r->row(0));
}

StatusOr<int64_t> PgFindOrInsertStructure(PgConnection& conn, const std::string& workspace_id,
                                          const Structure& structure, const std::string& label,
                                          int64_t now_ms, bool* inserted) {
  *inserted = false;
  const std::string grid = structure.ToText();
  const std::vector<PgParam> key = {PgParam::Text(workspace_id), PgParam::Text(grid)};
  constexpr const char* kFind = "SELECT id FROM structures WHERE workspace_id = $1 AND grid = $2";
  StatusOr<PgResult> found = conn.Query(kFind, key, "find structure");
  if (!found.ok()) return found.status();
  if (found->rows() > 0) return found->row(0).Int(0);
  // ON CONFLICT waits for another transaction inserting the same grid and then does nothing;
  // its row is then committed, so the second find sees it.
  StatusOr<PgResult> insert = conn.Query(
      "INSERT INTO structures (workspace_id, grid, label, block_count, create_time_ms) "
      "VALUES ($1, $2, $3, $4, $5) ON CONFLICT (workspace_id, grid) DO NOTHING RETURNING id",
      {PgParam::Text(workspace_id), PgParam::Text(grid), PgParam::Text(label),
       PgParam::Int(structure.block_count()), PgParam::Int(now_ms)},
      "insert structure");
  if (!insert.ok()) return insert.status();
  if (insert->rows() > 0) {
    *inserted = true;
    return insert->row(0).Int(0);
  }
  found = conn.Query(kFind, key, "find structure");
  if (!found.ok()) return found.status();
  if (found->rows() == 0) return Status::Unavailable("insert structure: lost a race; try again");
  return found->row(0).Int(0);
}

}  // namespace internal

// ---- Pool ----

PostgresStore::PostgresStore(std::string uri, StoreOptions options)
    : uri_(std::move(uri)),
      description_(RedactUri(uri_)),
      options_(std::move(options)),
      workspaces_(std::make_unique<WorkspaceCache>()),
      submits_(std::make_unique<GroupCommitQueue<PendingSubmit>>(kSubmitLeaders, kMaxSubmitGroup)) {
}

PostgresStore::~PostgresStore() = default;

int64_t PostgresStore::NowMs() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

StatusOr<PostgresStore::Lease> PostgresStore::Acquire() {
  {
    std::lock_guard<std::mutex> lock(pool_mu_);
    if (!idle_.empty()) {
      std::unique_ptr<PgConnection> conn = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(conn));
    }
  }
  StatusOr<std::unique_ptr<PgConnection>> conn = PgConnection::Connect(uri_);
  if (!conn.ok()) return conn.status();
  return Lease(this, std::move(*conn));
}

void PostgresStore::Release(std::unique_ptr<PgConnection> conn) {
  if (conn->Lost()) {
    // The server went away or restarted: the idle connections are as dead as this one, and
    // each would fail its next call. Drop them all, so the next calls connect afresh.
    std::lock_guard<std::mutex> lock(pool_mu_);
    idle_.clear();
    return;
  }
  if (!conn->Reusable()) return;  // left inside a transaction: close rather than guess
  std::lock_guard<std::mutex> lock(pool_mu_);
  if (static_cast<int>(idle_.size()) < std::max(0, options_.max_idle_readers)) {
    idle_.push_back(std::move(conn));
  }
}

StatusOr<WorkspaceRecord> PostgresStore::Workspace(const std::string& id) {
  const std::string& key = OrDefault(id);
  if (std::optional<WorkspaceRecord> r = workspaces_->Find(key)) return *std::move(r);
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  return WorkspaceOn(lease->conn(), key);
}

StatusOr<WorkspaceRecord> PostgresStore::WorkspaceOn(PgConnection& conn, const std::string& id) {
  if (std::optional<WorkspaceRecord> r = workspaces_->Find(id)) return *std::move(r);
  Sql sql(kWorkspaceColumns);
  (sql += " WHERE id = ").Bind(id);
  StatusOr<PgResult> r = conn.Query(sql, "read workspace");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return WorkspaceNotFound(id);
  StatusOr<WorkspaceRecord> record = DecodeWorkspace(r->row(0));
  if (record.ok()) workspaces_->Put(*record);
  return record;
}

// ---- Open ----

StatusOr<std::unique_ptr<PostgresStore>> PostgresStore::Open(const std::string& uri,
                                                             StoreOptions options) {
  if (options.max_db_bytes != 0) {
    return Status::InvalidArgument(
        "max_db_bytes: SQLite only; on PostgreSQL the server's disk and quotas limit the "
        "database");
  }
  auto store = std::unique_ptr<PostgresStore>(new PostgresStore(uri, std::move(options)));
  StatusOr<std::unique_ptr<PgConnection>> conn = PgConnection::Connect(uri);
  if (!conn.ok()) return conn.status();
  RT_RETURN_IF_ERROR(Migrate(**conn, store->description_));
  store->Release(std::move(*conn));
  return store;
}

StatusOr<int64_t> PostgresStore::DatabaseBytes() {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  StatusOr<PgResult> r =
      lease->conn().Query("SELECT pg_database_size(current_database())", {}, "read database size");
  if (!r.ok()) return r.status();
  return r->row(0).Int(0);
}

// ---- Workspaces ----

StatusOr<WorkspaceRecord> PostgresStore::GetWorkspace(const std::string& id) {
  return Workspace(id);
}

StatusOr<std::vector<WorkspaceRecord>> PostgresStore::ListWorkspaces() {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  StatusOr<PgResult> r =
      lease->conn().Query(std::string(kWorkspaceColumns) + " ORDER BY id", {}, "list workspaces");
  if (!r.ok()) return r.status();
  std::vector<WorkspaceRecord> out;
  for (int i = 0; i < r->rows(); ++i) {
    StatusOr<WorkspaceRecord> w = DecodeWorkspace(r->row(i));
    if (!w.ok()) return w.status();
    workspaces_->Put(*w);
    out.push_back(std::move(*w));
  }
  return out;
}

StatusOr<WorkspaceRecord> PostgresStore::CreateWorkspace(const WorkspaceRecord& workspace) {
  const std::string& id = workspace.id;
  RT_RETURN_IF_ERROR(CheckWorkspaceId(id));
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  const WorkspaceSpec& spec = workspace.spec;
  const std::string types = EncodeBlockTypes(spec.block_types());
  StatusOr<PgResult> insert = conn.Query(
      "INSERT INTO workspaces (id, levels, rows, cols, block_types, display_name) "
      "VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (id) DO NOTHING",
      {PgParam::Text(id), PgParam::Int(spec.levels()), PgParam::Int(spec.rows()),
       PgParam::Int(spec.cols()), PgParam::Text(types), PgParam::Text(workspace.display_name)},
      "insert workspace");
  if (!insert.ok()) return insert.status();
  RT_RETURN_IF_ERROR(txn->Commit());
  // Whoever inserted it, the stored one decides.
  StatusOr<WorkspaceRecord> stored = WorkspaceOn(conn, id);
  if (!stored.ok()) return stored.status();
  if (stored->spec == spec) return stored;
  return Status::AlreadyExists("workspace " + Quoted(id) +
                               " already exists with a different spec: " + stored->spec.ToString());
}

// ---- Structures ----

namespace {

StatusOr<StructureRecord> PgLoadStructure(
    PgConnection& conn, int64_t id,
    const std::function<StatusOr<WorkspaceRecord>(PgConnection&, const std::string&)>&
        workspace_of) {
  Sql sql(kStructureColumns);
  (sql += " WHERE s.id = ").Bind(id);
  StatusOr<PgResult> r = conn.Query(sql, "read structure");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return StructureNotFound(id);
  StatusOr<WorkspaceRecord> ws = workspace_of(conn, std::string(r->row(0).Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeStructure(r->row(0), ws->spec);
}

}  // namespace

StatusOr<StructureRecord> PostgresStore::CreateStructure(const std::string& workspace_id,
                                                         const Structure& structure,
                                                         const std::string& label) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSpec(*ws, structure.spec()));
  if (Status valid = structure.Validate(); !valid.ok()) return valid.WithContext("structure");
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  bool inserted = false;
  StatusOr<int64_t> id =
      PgFindOrInsertStructure(conn, ws->id, structure, label, NowMs(), &inserted);
  if (!id.ok()) return id.status();
  StatusOr<StructureRecord> record = PgLoadStructure(
      conn, *id, [this](PgConnection& c, const std::string& w) { return WorkspaceOn(c, w); });
  if (!record.ok()) return record.status();
  RT_RETURN_IF_ERROR(txn->Commit());
  return record;
}

StatusOr<StructureRecord> PostgresStore::GetStructure(int64_t id) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  return PgLoadStructure(lease->conn(), id, [this](PgConnection& c, const std::string& w) {
    return WorkspaceOn(c, w);
  });
}

StatusOr<PageResult<StructureRecord>> PostgresStore::ListStructures(const StructureFilter& filter,
                                                                    const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  const Sql where = StructureWhere(filter);
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  Sql count("SELECT COUNT(*) FROM structures s");
  count += where;
  Sql select(kStructureColumns);
  select += where;
  return PgReadPage<StructureRecord>(
      lease->conn(), count, "count structures", std::move(select), "s.id", page, "list structures",
      [&](const PgRow& row) { return DecodeStructure(row, ws->spec); },
      [](const StructureRecord& r) { return r.id; });
}

Status PostgresStore::DeleteStructure(int64_t id, bool force) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  // FOR UPDATE: a submit of this structure in another transaction waits for the delete (and then
  // fails on the foreign key, or creates the structure again), never slips a demonstration in.
  StatusOr<PgResult> row = conn.Query("SELECT id FROM structures WHERE id = $1 FOR UPDATE",
                                      {PgParam::Int(id)}, "lock structure");
  if (!row.ok()) return row.status();
  if (row->rows() == 0) return StructureNotFound(id);
  StatusOr<PgResult> count =
      conn.Query("SELECT COUNT(*) FROM demonstrations WHERE structure_id = $1", {PgParam::Int(id)},
                 "count demonstrations of structure");
  if (!count.ok()) return count.status();
  const int64_t demos = count->row(0).Int(0);
  if (demos > 0 && !force) {
    return Status::FailedPrecondition(
        "structure " + std::to_string(id) + " has " + std::to_string(demos) +
        (demos == 1 ? " demonstration" : " demonstrations") + "; delete them first or force");
  }
  for (const char* sql : {"DELETE FROM demonstrations WHERE structure_id = $1",
                          "DELETE FROM structures WHERE id = $1"}) {
    RT_RETURN_IF_ERROR(conn.Query(sql, {PgParam::Int(id)}, "delete structure").status());
  }
  return txn->Commit();
}

}  // namespace robotteam::storage
