#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <iterator>

#include "storage/sqlite_store_internal.h"

namespace robotteam::storage {

using internal::Connection;
using internal::Quoted;
using internal::Sql;
using internal::Statement;
using internal::Transaction;
using internal::WorkspaceCache;

namespace {

constexpr int kBusyTimeoutMs = 5000;
constexpr size_t kMaxIntegrityProblems = 10;

// ---- Schema ----

struct Migration {
  int version;
  const char* sql;
};

// Applied in order at Open, each in its own transaction with PRAGMA user_version set to its
// version. Never change a migration once it has shipped: add the next one.
//
// Notes. STRICT tables reject values of the wrong type. AUTOINCREMENT keeps ids from being reused
// after a delete (a client may still hold the old id). Opaque bytes are BLOBs; in `models` the
// artifact is the last column so that reading a record's other columns never walks the
// artifact's overflow pages. The partial unique index allows one production model per workspace.
// Actions are stored as 2 bytes per action, the action id little-endian (ids < 32768).
constexpr Migration kMigrations[] = {
    {1, R"sql(
CREATE TABLE workspaces (
  id TEXT PRIMARY KEY NOT NULL,
  levels INTEGER NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  block_types TEXT NOT NULL,  -- "NAME:symbol,NAME:symbol", in block index order
  display_name TEXT NOT NULL DEFAULT ''
) STRICT;

CREATE TABLE structures (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  grid TEXT NOT NULL,  -- canonical text form (Structure::ToText)
  label TEXT NOT NULL DEFAULT '',
  block_count INTEGER NOT NULL,
  create_time_ms INTEGER NOT NULL,
  UNIQUE (workspace_id, grid)
) STRICT;

CREATE TABLE demonstrations (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  structure_id INTEGER NOT NULL REFERENCES structures(id),
  structure_label TEXT NOT NULL DEFAULT '',
  demonstrator TEXT NOT NULL,
  source INTEGER NOT NULL,  -- DemoSource
  actions BLOB NOT NULL,    -- uint16 little-endian action ids, in placement order
  action_count INTEGER NOT NULL,
  create_time_ms INTEGER NOT NULL,
  client_request_id TEXT UNIQUE  -- NULL when none was given
) STRICT;
CREATE INDEX demonstrations_by_structure ON demonstrations(structure_id);
CREATE INDEX demonstrations_by_demonstrator ON demonstrations(demonstrator);
CREATE INDEX demonstrations_by_time ON demonstrations(create_time_ms);

CREATE TABLE models (
  version INTEGER PRIMARY KEY AUTOINCREMENT,
  workspace_id TEXT NOT NULL REFERENCES workspaces(id),
  create_time_ms INTEGER NOT NULL,
  training_job TEXT NOT NULL DEFAULT '',
  metrics BLOB NOT NULL,
  architecture BLOB NOT NULL,
  artifact_size INTEGER NOT NULL,
  artifact_sha256 TEXT NOT NULL,
  production INTEGER NOT NULL DEFAULT 0,
  promote_time_ms INTEGER NOT NULL DEFAULT 0,
  artifact BLOB NOT NULL
) STRICT;
CREATE INDEX models_by_workspace ON models(workspace_id, version);
CREATE UNIQUE INDEX models_one_production ON models(workspace_id) WHERE production = 1;

-- The built-in workspaces: WorkspaceSpec::Default() and WorkspaceSpec::PaperThreeTypes().
INSERT INTO workspaces (id, levels, rows, cols, block_types, display_name) VALUES
  ('default', 3, 3, 5, 'CUBE:x,CYLINDER:o', 'Default: 3 levels of 3 x 5, cubes and cylinders'),
  ('paper3', 3, 3, 5, 'CUBE:x,CYLINDER:o,PRISM:v', 'The paper''s layout: cubes, cylinders, prisms');
)sql"},
};
static_assert(kMigrations[std::size(kMigrations) - 1].version == Store::kSchemaVersion,
              "kSchemaVersion must be the last migration's version");

}  // namespace

namespace internal {

StatusOr<Statement> PrepareSql(Connection& conn, const Sql& sql, std::string_view op) {
  StatusOr<Statement> stmt = conn.Prepare(sql.text(), op);
  if (!stmt.ok()) return stmt.status();
  for (size_t i = 0; i < sql.values().size(); ++i) {
    const int index = static_cast<int>(i) + 1;
    if (const auto* n = std::get_if<int64_t>(&sql.values()[i])) {
      stmt->Bind(index, *n);
    } else {
      stmt->Bind(index, std::get<std::string>(sql.values()[i]));
    }
  }
  return stmt;
}

StatusOr<int64_t> CountOf(Connection& conn, const Sql& sql, std::string_view op) {
  StatusOr<Statement> stmt = PrepareSql(conn, sql, op);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  return *row ? stmt->Int(0) : 0;
}

StatusOr<ModelRecord> LoadModel(Connection& conn, int64_t version) {
  Sql sql(kModelColumns);
  (sql += " WHERE version = ").Bind(version);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read model");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return ModelNotFound(version);
  return DecodeModel(*stmt);
}

}  // namespace internal

// ---- Connections ----

SqliteStore::SqliteStore(std::string path, StoreOptions options, std::unique_ptr<Connection> writer)
    : path_(std::move(path)),
      options_(std::move(options)),
      workspaces_(std::make_unique<WorkspaceCache>()),
      writer_(std::move(writer)),
      submits_(std::make_unique<internal::GroupCommitQueue<PendingSubmit>>(1, 0)) {}

// Readers close before the writer (members are destroyed in reverse order), so the writer is
// the last connection and checkpoints the WAL into the database as it closes.
SqliteStore::~SqliteStore() = default;

int64_t SqliteStore::NowMs() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

StatusOr<SqliteStore::ReadLease> SqliteStore::AcquireReader() {
  {
    std::lock_guard<std::mutex> lock(read_mu_);
    if (!idle_readers_.empty()) {
      std::unique_ptr<Connection> conn = std::move(idle_readers_.back());
      idle_readers_.pop_back();
      return ReadLease(this, std::move(conn));
    }
  }
  StatusOr<std::unique_ptr<Connection>> conn = Connection::Open(path_, SQLITE_OPEN_READONLY);
  if (!conn.ok()) return conn.status();
  sqlite3_busy_timeout((*conn)->db(), kBusyTimeoutMs);
  return ReadLease(this, std::move(*conn));
}

void SqliteStore::ReleaseReader(std::unique_ptr<Connection> conn) {
  if (sqlite3_get_autocommit(conn->db()) == 0) (void)conn->Exec("ROLLBACK", "rollback");
  std::lock_guard<std::mutex> lock(read_mu_);
  if (static_cast<int>(idle_readers_.size()) < std::max(0, options_.max_idle_readers)) {
    idle_readers_.push_back(std::move(conn));
  }
}

StatusOr<WorkspaceRecord> SqliteStore::Workspace(const std::string& id) {
  const std::string& key = internal::OrDefault(id);
  if (std::optional<WorkspaceRecord> r = workspaces_->Find(key)) return *std::move(r);
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return WorkspaceOn(reader->conn(), key);
}

StatusOr<WorkspaceRecord> SqliteStore::WorkspaceOn(Connection& conn, const std::string& id) {
  if (std::optional<WorkspaceRecord> r = workspaces_->Find(id)) return *std::move(r);
  Sql sql(internal::kWorkspaceColumns);
  (sql += " WHERE id = ").Bind(id);
  StatusOr<Statement> stmt = internal::PrepareSql(conn, sql, "read workspace");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return internal::WorkspaceNotFound(id);
  StatusOr<WorkspaceRecord> r = internal::DecodeWorkspace(*stmt);
  if (r.ok()) workspaces_->Put(*r);
  return r;
}

// ---- Open and migrations ----

namespace {

Status Migrate(Connection& w, const std::string& path) {
  for (const Migration& m : kMigrations) {
    StatusOr<Transaction> txn = Transaction::Begin(w, Transaction::kImmediate);
    if (!txn.ok()) return txn.status();
    // Read again under the write lock: another process may have migrated meanwhile.
    StatusOr<int64_t> version = w.QueryInt("PRAGMA user_version", "read schema version");
    if (!version.ok()) return version.status();
    if (*version >= m.version) continue;
    if (*version != m.version - 1) {
      return Status::FailedPrecondition("database " + path + " has schema version " +
                                        std::to_string(*version) + ", expected " +
                                        std::to_string(m.version - 1));
    }
    const std::string op = "migration " + std::to_string(m.version);
    RT_RETURN_IF_ERROR(w.Exec(m.sql, op));
    // PRAGMA takes no bound parameters; the version is a constant of this build, not input.
    const std::string set_version = "PRAGMA user_version = " + std::to_string(m.version);
    RT_RETURN_IF_ERROR(w.Exec(set_version.c_str(), op));
    RT_RETURN_IF_ERROR(txn->Commit());
  }
  return Status::Ok();
}

}  // namespace

StatusOr<std::unique_ptr<SqliteStore>> SqliteStore::Open(const std::string& path,
                                                         StoreOptions options) {
  if (path.empty() || path == ":memory:") {
    return Status::InvalidArgument("database path: must name a file, got " + Quoted(path));
  }
  StatusOr<std::unique_ptr<Connection>> writer =
      Connection::Open(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  if (!writer.ok()) return writer.status();
  Connection& w = **writer;
  sqlite3_busy_timeout(w.db(), kBusyTimeoutMs);

  // The first read of the file: a file that is not SQLite fails here, before anything is written.
  StatusOr<int64_t> version = w.QueryInt("PRAGMA user_version", "read schema version");
  if (!version.ok()) {
    if ((sqlite3_extended_errcode(w.db()) & 0xFF) == SQLITE_NOTADB) {
      return Status::DataLoss("database " + path + " is not a SQLite database (" +
                              sqlite3_errmsg(w.db()) + ")");
    }
    return version.status().WithContext("database " + path);
  }
  if (*version > kSchemaVersion) {
    return Status::FailedPrecondition("database " + path + " has schema version " +
                                      std::to_string(*version) + "; this build knows up to " +
                                      std::to_string(kSchemaVersion) + "; upgrade robotteam");
  }
  if (*version == 0) {
    // Version 0 is a new, empty file; one with tables belongs to something else.
    StatusOr<int64_t> tables = w.QueryInt("SELECT COUNT(*) FROM sqlite_schema", "read schema");
    if (!tables.ok()) return tables.status().WithContext("database " + path);
    if (*tables > 0) {
      return Status::FailedPrecondition("database " + path +
                                        " has tables but no robotteam schema version; it belongs "
                                        "to something else");
    }
  }

  StatusOr<std::string> mode = w.QueryText("PRAGMA journal_mode = WAL", "set journal mode");
  if (!mode.ok()) return mode.status().WithContext("database " + path);
  if (*mode != "wal") {
    return Status::FailedPrecondition("database " + path +
                                      ": cannot use WAL mode (journal mode "
                                      "is " +
                                      *mode + ")");
  }
  RT_RETURN_IF_ERROR(w.Exec("PRAGMA foreign_keys = ON; PRAGMA synchronous = FULL;",
                            "database " + path + ": set pragmas"));
  RT_RETURN_IF_ERROR(Migrate(w, path));
  if (options.max_db_bytes < 0) {
    return Status::InvalidArgument("max_db_bytes: " + std::to_string(options.max_db_bytes) +
                                   " must not be negative");
  }
  if (options.max_db_bytes > 0) {
    // Only the writer connection writes, so its limit is the file's. SQLite keeps a limit below
    // the current size at the current size: an existing file is never refused at Open.
    StatusOr<int64_t> page_size = w.QueryInt("PRAGMA page_size", "read page size");
    if (!page_size.ok()) return page_size.status().WithContext("database " + path);
    const int64_t pages = std::max<int64_t>(1, options.max_db_bytes / *page_size);
    // PRAGMA takes no bound parameters; the number is an integer computed here.
    const std::string limit = "PRAGMA max_page_count = " + std::to_string(pages);
    RT_RETURN_IF_ERROR(
        w.QueryInt(limit.c_str(), "set max_page_count").status().WithContext("database " + path));
  }
  return std::unique_ptr<SqliteStore>(
      new SqliteStore(path, std::move(options), std::move(*writer)));
}

// ---- Maintenance ----

StatusOr<int64_t> SqliteStore::DatabaseBytes() {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<int64_t> pages = reader->conn().QueryInt("PRAGMA page_count", "read page count");
  if (!pages.ok()) return pages.status();
  StatusOr<int64_t> page_size = reader->conn().QueryInt("PRAGMA page_size", "read page size");
  if (!page_size.ok()) return page_size.status();
  return *pages * *page_size;
}

Status SqliteStore::IntegrityCheck() {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<Statement> stmt = reader->conn().Prepare("PRAGMA integrity_check", "integrity check");
  if (!stmt.ok()) return stmt.status();
  std::vector<std::string> problems;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    problems.emplace_back(stmt->Text(0));
  }
  if (problems.size() == 1 && problems[0] == "ok") return Status::Ok();
  std::string message = "integrity check:";
  for (size_t i = 0; i < problems.size() && i < kMaxIntegrityProblems; ++i) {
    message += (i == 0 ? " " : "; ") + problems[i];
  }
  if (problems.size() > kMaxIntegrityProblems) message += "; ...";
  return Status::DataLoss(message);
}

StatusOr<SqliteStore::Settings> SqliteStore::ReadSettings() {
  std::lock_guard<std::mutex> lock(write_mu_);
  Settings s;
  StatusOr<std::string> mode = writer_->QueryText("PRAGMA journal_mode", "read journal mode");
  if (!mode.ok()) return mode.status();
  s.journal_mode = *mode;
  StatusOr<int64_t> fk = writer_->QueryInt("PRAGMA foreign_keys", "read foreign_keys");
  if (!fk.ok()) return fk.status();
  s.foreign_keys = *fk != 0;
  StatusOr<int64_t> sync = writer_->QueryInt("PRAGMA synchronous", "read synchronous");
  if (!sync.ok()) return sync.status();
  s.synchronous = static_cast<int>(*sync);
  StatusOr<int64_t> busy = writer_->QueryInt("PRAGMA busy_timeout", "read busy_timeout");
  if (!busy.ok()) return busy.status();
  s.busy_timeout_ms = *busy;
  StatusOr<int64_t> version = writer_->QueryInt("PRAGMA user_version", "read schema version");
  if (!version.ok()) return version.status();
  s.schema_version = static_cast<int>(*version);
  return s;
}

}  // namespace robotteam::storage
