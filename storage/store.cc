#include "storage/store.h"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <iterator>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <variant>

#include "core/replay.h"
#include "core/sha256.h"
#include "storage/sqlite.h"

namespace robotteam::storage {

using internal::Connection;
using internal::Statement;
using internal::Transaction;

namespace {

constexpr int kBusyTimeoutMs = 5000;
constexpr size_t kMaxClientRequestIdChars = 128;
constexpr size_t kMaxFilterValues = 10000;
constexpr int kDefaultPageSize = 50;
constexpr int kMaxPageSize = 1000;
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

const std::string& OrDefault(const std::string& workspace_id) {
  static const std::string kDefault = "default";
  return workspace_id.empty() ? kDefault : workspace_id;
}

std::string Quoted(std::string_view s) {
  std::string out = "\"";
  out += s;
  out += '"';
  return out;
}

Status WorkspaceNotFound(const std::string& id) {
  return Status::NotFound("workspace " + Quoted(id) + " not found");
}

int ClampPageSize(int page_size) {
  if (page_size <= 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// ---- Encodings ----

std::string EncodeBlockTypes(const std::vector<BlockType>& types) {
  std::string out;
  for (size_t i = 0; i < types.size(); ++i) {
    if (i > 0) out += ',';
    out += types[i].name;
    out += ':';
    out += types[i].symbol;
  }
  return out;
}

// Names never contain ':' or ','; a symbol is exactly one character (which may be ',' or ':').
StatusOr<std::vector<BlockType>> DecodeBlockTypes(std::string_view text) {
  std::vector<BlockType> types;
  size_t i = 0;
  while (i < text.size()) {
    const size_t colon = text.find(':', i);
    if (colon == std::string_view::npos || colon + 1 >= text.size()) {
      return Status::DataLoss("block types \"" + std::string(text) + "\": expected NAME:symbol");
    }
    types.push_back(BlockType{std::string(text.substr(i, colon - i)), text[colon + 1]});
    i = colon + 2;
    if (i < text.size()) {
      if (text[i] != ',') {
        return Status::DataLoss("block types \"" + std::string(text) + "\": expected ','");
      }
      ++i;
    }
  }
  return types;
}

std::string EncodeActions(const WorkspaceSpec& spec, const std::vector<Action>& actions) {
  std::string out(actions.size() * 2, '\0');
  for (size_t i = 0; i < actions.size(); ++i) {
    const auto id = static_cast<unsigned>(spec.ActionId(actions[i]));
    out[2 * i] = static_cast<char>(id & 0xFF);
    out[2 * i + 1] = static_cast<char>((id >> 8) & 0xFF);
  }
  return out;
}

// The action ids of an actions blob, each checked against the spec.
Status DecodeActionIds(std::string_view blob, int action_count, std::vector<int>* ids) {
  ids->clear();
  if (blob.size() % 2 != 0) return Status::DataLoss("actions: odd blob length");
  ids->reserve(blob.size() / 2);
  for (size_t i = 0; i < blob.size(); i += 2) {
    const int id =
        static_cast<unsigned char>(blob[i]) | (static_cast<unsigned char>(blob[i + 1]) << 8);
    if (id >= action_count) {
      return Status::DataLoss("actions: step " + std::to_string(i / 2 + 1) + ": action id " +
                              std::to_string(id) + " outside 0.." +
                              std::to_string(action_count - 1));
    }
    ids->push_back(id);
  }
  return Status::Ok();
}

// ---- Building SQL from constant fragments and bound values ----

// SQL text made only of constant fragments and '?' placeholders, with the values to bind to the
// placeholders in order. No value ever becomes SQL text.
class Sql {
 public:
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
  Sql& Value(int64_t v) {
    text_ += '?';
    values_.emplace_back(v);
    return *this;
  }
  Sql& Value(const std::string& v) {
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
        Value(vs[i]);
      } else {
        Value(static_cast<int64_t>(vs[i]));
      }
    }
    text_ += ')';
    return *this;
  }

  const std::string& text() const { return text_; }
  void BindTo(Statement& stmt) const {
    for (size_t i = 0; i < values_.size(); ++i) {
      const int index = static_cast<int>(i) + 1;
      if (const auto* n = std::get_if<int64_t>(&values_[i])) {
        stmt.Bind(index, *n);
      } else {
        stmt.Bind(index, std::get<std::string>(values_[i]));
      }
    }
  }

 private:
  std::string text_;
  std::vector<std::variant<int64_t, std::string>> values_;
};

StatusOr<Statement> PrepareSql(Connection& conn, const Sql& sql, std::string_view op) {
  StatusOr<Statement> stmt = conn.Prepare(sql.text(), op);
  if (!stmt.ok()) return stmt.status();
  sql.BindTo(*stmt);
  return stmt;
}

StatusOr<int64_t> CountOf(Connection& conn, const Sql& sql, std::string_view op) {
  StatusOr<Statement> stmt = PrepareSql(conn, sql, op);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  return *row ? stmt->Int(0) : 0;
}

// " WHERE d.workspace_id = ? AND ..." for a demonstration filter on table alias d.
StatusOr<Sql> DemoWhere(const DemoFilter& f) {
  const size_t values = f.structure_ids.size() + f.exclude_structure_ids.size() +
                        f.demonstrators.size() + f.sources.size();
  if (values > kMaxFilterValues) {
    return Status::InvalidArgument("filter: " + std::to_string(values) + " values, at most " +
                                   std::to_string(kMaxFilterValues));
  }
  Sql where(" WHERE d.workspace_id = ");
  where.Value(OrDefault(f.workspace_id));
  if (!f.structure_ids.empty()) (where += " AND d.structure_id IN ").List(f.structure_ids);
  if (!f.exclude_structure_ids.empty()) {
    (where += " AND d.structure_id NOT IN ").List(f.exclude_structure_ids);
  }
  if (!f.demonstrators.empty()) (where += " AND d.demonstrator IN ").List(f.demonstrators);
  if (!f.sources.empty()) {
    std::vector<int64_t> sources;
    for (DemoSource s : f.sources) sources.push_back(static_cast<int64_t>(s));
    (where += " AND d.source IN ").List(sources);
  }
  if (f.start_ms) (where += " AND d.create_time_ms >= ").Value(*f.start_ms);
  if (f.end_ms) (where += " AND d.create_time_ms < ").Value(*f.end_ms);
  return where;
}

Sql StructureWhere(const StructureFilter& f) {
  Sql where(" WHERE s.workspace_id = ");
  where.Value(OrDefault(f.workspace_id));
  switch (f.presence) {
    case StructureFilter::Presence::kAll:
      break;
    case StructureFilter::Presence::kWith:
      where += " AND EXISTS (SELECT 1 FROM demonstrations d WHERE d.structure_id = s.id)";
      break;
    case StructureFilter::Presence::kWithout:
      where += " AND NOT EXISTS (SELECT 1 FROM demonstrations d WHERE d.structure_id = s.id)";
      break;
  }
  if (f.min_blocks > 0) (where += " AND s.block_count >= ").Value(int64_t{f.min_blocks});
  if (f.max_blocks > 0) (where += " AND s.block_count <= ").Value(int64_t{f.max_blocks});
  return where;
}

// ---- Row decoding ----

constexpr std::string_view kWorkspaceColumns =
    "SELECT id, levels, rows, cols, block_types, display_name FROM workspaces";

StatusOr<WorkspaceRecord> DecodeWorkspace(const Statement& row) {
  const std::string id(row.Text(0));
  StatusOr<std::vector<BlockType>> types = DecodeBlockTypes(row.Text(4));
  if (!types.ok()) return types.status().WithContext("workspace " + Quoted(id));
  StatusOr<WorkspaceSpec> spec =
      WorkspaceSpec::Create(static_cast<int>(row.Int(1)), static_cast<int>(row.Int(2)),
                            static_cast<int>(row.Int(3)), std::move(*types));
  if (!spec.ok()) {
    return Status::DataLoss("workspace " + Quoted(id) +
                            ": stored spec is invalid: " + spec.status().message());
  }
  return WorkspaceRecord{id, std::move(*spec), std::string(row.Text(5))};
}

// Columns 0..6 of a structure row on alias s.
constexpr std::string_view kStructureColumns =
    "SELECT s.id, s.workspace_id, s.grid, s.label, s.block_count, s.create_time_ms, "
    "(SELECT COUNT(*) FROM demonstrations d WHERE d.structure_id = s.id) FROM structures s";

StatusOr<StructureRecord> DecodeStructure(const Statement& row, const WorkspaceSpec& spec) {
  StructureRecord r;
  r.id = row.Int(0);
  r.workspace_id = std::string(row.Text(1));
  StatusOr<Structure> structure = Structure::Parse(spec, row.Text(2));
  if (!structure.ok()) {
    return Status::DataLoss("structure " + std::to_string(r.id) +
                            ": stored grid is invalid: " + structure.status().message());
  }
  r.structure = std::move(*structure);
  r.label = std::string(row.Text(3));
  r.block_count = static_cast<int>(row.Int(4));
  r.create_time_ms = row.Int(5);
  r.demonstration_count = row.Int(6);
  return r;
}

// Columns 0..9 of a demonstration row on alias d joined with its structure s.
constexpr std::string_view kDemoColumns =
    "SELECT d.id, d.workspace_id, d.structure_id, d.structure_label, d.demonstrator, d.source, "
    "d.actions, d.create_time_ms, d.client_request_id, s.grid "
    "FROM demonstrations d JOIN structures s ON s.id = d.structure_id";

// Parsed structures by id, for the length of one call that decodes many rows.
using StructureCache = std::unordered_map<int64_t, Structure>;

StatusOr<DemonstrationRecord> DecodeDemo(const Statement& row, const WorkspaceSpec& spec,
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
    StatusOr<Structure> structure = Structure::Parse(spec, row.Text(9));
    if (!structure.ok()) {
      return Status::DataLoss(where + ": stored grid is invalid: " + structure.status().message());
    }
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

constexpr std::string_view kModelColumns =
    "SELECT version, workspace_id, create_time_ms, training_job, metrics, architecture, "
    "artifact_size, artifact_sha256, production, promote_time_ms FROM models";

ModelRecord DecodeModel(const Statement& row) {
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

StatusOr<ModelRecord> LoadModel(Connection& conn, int64_t version) {
  Sql sql(kModelColumns);
  (sql += " WHERE version = ").Value(version);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read model");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("model version " + std::to_string(version) + " not found");
  return DecodeModel(*stmt);
}

// ---- Validation ----

Status CheckSpec(const WorkspaceRecord& workspace, const WorkspaceSpec& spec) {
  if (spec == workspace.spec) return Status::Ok();
  return Status::InvalidArgument("wrong workspace: the structure is in a " + spec.ToString() +
                                 " workspace, " + Quoted(workspace.id) + " is " +
                                 workspace.spec.ToString());
}

Status CheckSubmission(const WorkspaceRecord& workspace, const Demonstration& demo,
                       const std::string& client_request_id) {
  if (client_request_id.size() > kMaxClientRequestIdChars) {
    return Status::InvalidArgument(
        "client_request_id: " + std::to_string(client_request_id.size()) + " characters, at most " +
        std::to_string(kMaxClientRequestIdChars));
  }
  RT_RETURN_IF_ERROR(CheckSpec(workspace, demo.structure.spec()));
  if (demo.demonstrator.empty()) {
    return Status::InvalidArgument("demonstrator: must not be empty");
  }
  switch (demo.source) {
    case DemoSource::kArTablet:
    case DemoSource::kSimulator:
    case DemoSource::kSynthetic:
      break;
    default:
      return Status::InvalidArgument("source: must be AR_TABLET, SIMULATOR or SYNTHETIC, got " +
                                     std::string(DemoSourceName(demo.source)));
  }
  return ValidateDemonstration(demo);
}

}  // namespace

// ---- The workspace cache ----

namespace internal {

// Workspaces never change once created, so a record read once stays right.
class WorkspaceCache {
 public:
  std::optional<WorkspaceRecord> Find(const std::string& id) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = map_.find(id);
    if (it == map_.end()) return std::nullopt;
    return it->second;
  }
  void Put(const WorkspaceRecord& r) {
    std::lock_guard<std::mutex> lock(mu_);
    map_.insert_or_assign(r.id, r);
  }
  // From the cache, else read on `conn` (any connection) and remembered.
  StatusOr<WorkspaceRecord> Get(Connection& conn, const std::string& id) {
    if (std::optional<WorkspaceRecord> r = Find(id)) return *std::move(r);
    Sql sql(kWorkspaceColumns);
    (sql += " WHERE id = ").Value(id);
    StatusOr<Statement> stmt = PrepareSql(conn, sql, "read workspace");
    if (!stmt.ok()) return stmt.status();
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) return WorkspaceNotFound(id);
    StatusOr<WorkspaceRecord> r = DecodeWorkspace(*stmt);
    if (r.ok()) Put(*r);
    return r;
  }

 private:
  std::mutex mu_;
  std::map<std::string, WorkspaceRecord> map_;
};

}  // namespace internal

namespace {

using internal::WorkspaceCache;

StatusOr<StructureRecord> LoadStructure(Connection& conn, WorkspaceCache& workspaces, int64_t id) {
  Sql sql(kStructureColumns);
  (sql += " WHERE s.id = ").Value(id);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read structure");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("structure " + std::to_string(id) + " not found");
  StatusOr<WorkspaceRecord> ws = workspaces.Get(conn, std::string(stmt->Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeStructure(*stmt, ws->spec);
}

// The id of the structure with this grid in the workspace, inserting it if new; inside the
// caller's write transaction. `structure` is valid and in the workspace's spec.
StatusOr<int64_t> FindOrInsertStructure(Connection& w, const std::string& workspace_id,
                                        const Structure& structure, const std::string& label,
                                        int64_t now_ms) {
  const std::string grid = structure.ToText();
  {
    StatusOr<Connection::StatementLease> find =
        w.Cached("SELECT id FROM structures WHERE workspace_id = ? AND grid = ?", "find structure");
    if (!find.ok()) return find.status();
    (*find)->Bind(1, workspace_id).Bind(2, grid);
    StatusOr<bool> row = (*find)->Step();
    if (!row.ok()) return row.status();
    if (*row) return (*find)->Int(0);
  }
  StatusOr<Connection::StatementLease> insert = w.Cached(
      "INSERT INTO structures (workspace_id, grid, label, block_count, create_time_ms) "
      "VALUES (?, ?, ?, ?, ?)",
      "insert structure");
  if (!insert.ok()) return insert.status();
  (*insert)
      ->Bind(1, workspace_id)
      .Bind(2, grid)
      .Bind(3, label)
      .Bind(4, structure.block_count())
      .Bind(5, now_ms);
  RT_RETURN_IF_ERROR((*insert)->Run());
  return w.LastInsertRowid();
}

// Stores one checked demonstration (or finds the earlier one with its client_request_id) inside
// the caller's write transaction.
StatusOr<SubmitResult> InsertDemo(Connection& w, WorkspaceCache& workspaces,
                                  const WorkspaceRecord& workspace, const Demonstration& demo,
                                  const std::string& client_request_id, int64_t now_ms) {
  if (!client_request_id.empty()) {
    StatusOr<Connection::StatementLease> find = w.Cached(
        std::string(kDemoColumns) + " WHERE d.client_request_id = ?", "find client_request_id");
    if (!find.ok()) return find.status();
    (*find)->Bind(1, client_request_id);
    StatusOr<bool> row = (*find)->Step();
    if (!row.ok()) return row.status();
    if (*row) {
      StatusOr<WorkspaceRecord> ws = workspaces.Get(w, std::string((*find)->Text(1)));
      if (!ws.ok()) return ws.status();
      StatusOr<DemonstrationRecord> earlier = DecodeDemo(**find, ws->spec, nullptr);
      if (!earlier.ok()) return earlier.status();
      return SubmitResult{std::move(*earlier), true};
    }
  }

  StatusOr<int64_t> structure_id =
      FindOrInsertStructure(w, workspace.id, demo.structure, demo.structure_id, now_ms);
  if (!structure_id.ok()) return structure_id.status();

  StatusOr<Connection::StatementLease> insert = w.Cached(
      "INSERT INTO demonstrations (workspace_id, structure_id, structure_label, demonstrator, "
      "source, actions, action_count, create_time_ms, client_request_id) "
      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
      "insert demonstration");
  if (!insert.ok()) return insert.status();
  (*insert)
      ->Bind(1, workspace.id)
      .Bind(2, *structure_id)
      .Bind(3, demo.structure_id)
      .Bind(4, demo.demonstrator)
      .Bind(5, static_cast<int64_t>(demo.source))
      .BindBlob(6, EncodeActions(workspace.spec, demo.actions))
      .Bind(7, static_cast<int64_t>(demo.actions.size()))
      .Bind(8, now_ms);
  if (client_request_id.empty()) {
    (*insert)->BindNull(9);
  } else {
    (*insert)->Bind(9, client_request_id);
  }
  RT_RETURN_IF_ERROR((*insert)->Run());

  SubmitResult result;
  result.record.id = w.LastInsertRowid();
  result.record.workspace_id = workspace.id;
  result.record.structure_id = *structure_id;
  result.record.demo = demo;
  result.record.create_time_ms = now_ms;
  result.record.client_request_id = client_request_id;
  return result;
}

}  // namespace

// ---- Store: connections ----

class Store::ReadLease {
 public:
  ReadLease(Store* store, std::unique_ptr<Connection> conn)
      : store_(store), conn_(std::move(conn)) {}
  ~ReadLease() {
    if (conn_ != nullptr) store_->ReleaseReader(std::move(conn_));
  }
  ReadLease(ReadLease&& other) noexcept : store_(other.store_), conn_(std::move(other.conn_)) {}
  ReadLease& operator=(ReadLease&&) = delete;
  ReadLease(const ReadLease&) = delete;
  ReadLease& operator=(const ReadLease&) = delete;

  Connection& conn() const { return *conn_; }

 private:
  Store* store_;
  std::unique_ptr<Connection> conn_;
};

Store::Store(std::string path, StoreOptions options, std::unique_ptr<Connection> writer)
    : path_(std::move(path)),
      options_(std::move(options)),
      workspaces_(std::make_unique<WorkspaceCache>()),
      writer_(std::move(writer)) {}

// Readers close before the writer (members are destroyed in reverse order), so the writer is
// the last connection and checkpoints the WAL into the database as it closes.
Store::~Store() = default;

int64_t Store::NowMs() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

StatusOr<Store::ReadLease> Store::AcquireReader() {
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

void Store::ReleaseReader(std::unique_ptr<Connection> conn) {
  if (sqlite3_get_autocommit(conn->db()) == 0) (void)conn->Exec("ROLLBACK", "rollback");
  std::lock_guard<std::mutex> lock(read_mu_);
  if (static_cast<int>(idle_readers_.size()) < std::max(0, options_.max_idle_readers)) {
    idle_readers_.push_back(std::move(conn));
  }
}

StatusOr<WorkspaceRecord> Store::Workspace(const std::string& id) {
  const std::string& key = OrDefault(id);
  if (std::optional<WorkspaceRecord> r = workspaces_->Find(key)) return *std::move(r);
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return workspaces_->Get(reader->conn(), key);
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

StatusOr<std::unique_ptr<Store>> Store::Open(const std::string& path, StoreOptions options) {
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
    RT_RETURN_IF_ERROR(w.QueryInt(limit.c_str(), "set max_page_count").status().WithContext(
        "database " + path));
  }
  return std::unique_ptr<Store>(new Store(path, std::move(options), std::move(*writer)));
}

// ---- Workspaces ----

StatusOr<WorkspaceRecord> Store::GetWorkspace(const std::string& id) { return Workspace(id); }

StatusOr<std::vector<WorkspaceRecord>> Store::ListWorkspaces() {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<Statement> stmt =
      reader->conn().Prepare(std::string(kWorkspaceColumns) + " ORDER BY id", "list workspaces");
  if (!stmt.ok()) return stmt.status();
  std::vector<WorkspaceRecord> out;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<WorkspaceRecord> r = DecodeWorkspace(*stmt);
    if (!r.ok()) return r.status();
    workspaces_->Put(*r);
    out.push_back(std::move(*r));
  }
  return out;
}

StatusOr<WorkspaceRecord> Store::CreateWorkspace(const WorkspaceRecord& workspace) {
  const std::string& id = workspace.id;
  const bool id_ok =
      !id.empty() && id.size() <= 40 && std::all_of(id.begin(), id.end(), [](char c) {
        return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-';
      });
  if (!id_ok) {
    return Status::InvalidArgument("workspace id " + Quoted(id) + ": must match [a-z0-9-]{1,40}");
  }
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<WorkspaceRecord> existing = workspaces_->Get(*writer_, id);
  if (existing.ok()) {
    if (existing->spec == workspace.spec) return existing;
    return Status::AlreadyExists(
        "workspace " + Quoted(id) +
        " already exists with a different spec: " + existing->spec.ToString());
  }
  if (existing.status().code() != StatusCode::kNotFound) return existing.status();

  const WorkspaceSpec& spec = workspace.spec;
  StatusOr<Connection::StatementLease> insert = writer_->Cached(
      "INSERT INTO workspaces (id, levels, rows, cols, block_types, display_name) "
      "VALUES (?, ?, ?, ?, ?, ?)",
      "insert workspace");
  if (!insert.ok()) return insert.status();
  (*insert)
      ->Bind(1, id)
      .Bind(2, spec.levels())
      .Bind(3, spec.rows())
      .Bind(4, spec.cols())
      .Bind(5, EncodeBlockTypes(spec.block_types()))
      .Bind(6, workspace.display_name);
  RT_RETURN_IF_ERROR((*insert)->Run());
  RT_RETURN_IF_ERROR(txn->Commit());
  workspaces_->Put(workspace);
  return workspace;
}

// ---- Structures ----

StatusOr<StructureRecord> Store::CreateStructure(const std::string& workspace_id,
                                                 const Structure& structure,
                                                 const std::string& label) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSpec(*ws, structure.spec()));
  if (Status valid = structure.Validate(); !valid.ok()) return valid.WithContext("structure");

  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<int64_t> id = FindOrInsertStructure(*writer_, ws->id, structure, label, NowMs());
  if (!id.ok()) return id.status();
  StatusOr<StructureRecord> record = LoadStructure(*writer_, *workspaces_, *id);
  if (!record.ok()) return record.status();
  RT_RETURN_IF_ERROR(txn->Commit());
  return record;
}

StatusOr<StructureRecord> Store::GetStructure(int64_t id) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return LoadStructure(reader->conn(), *workspaces_, id);
}

StatusOr<PageResult<StructureRecord>> Store::ListStructures(const StructureFilter& filter,
                                                            const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  const int size = ClampPageSize(page.page_size);
  const Sql where = StructureWhere(filter);

  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();

  PageResult<StructureRecord> result;
  Sql count("SELECT COUNT(*) FROM structures s");
  count += where;
  StatusOr<int64_t> total = CountOf(conn, count, "count structures");
  if (!total.ok()) return total.status();
  result.total = *total;

  Sql sql(kStructureColumns);
  sql += where;
  (sql += " AND s.id > ").Value(std::max<int64_t>(page.after_id, 0));
  (sql += " ORDER BY s.id LIMIT ").Value(int64_t{size} + 1);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "list structures");
  if (!stmt.ok()) return stmt.status();
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (static_cast<int>(result.items.size()) == size) {
      result.next_after_id = result.items.back().id;
      break;
    }
    StatusOr<StructureRecord> r = DecodeStructure(*stmt, ws->spec);
    if (!r.ok()) return r.status();
    result.items.push_back(std::move(*r));
  }
  return result;
}

Status Store::DeleteStructure(int64_t id, bool force) {
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  int64_t demos = 0;
  {
    StatusOr<Connection::StatementLease> count = writer_->Cached(
        "SELECT (SELECT COUNT(*) FROM demonstrations WHERE structure_id = ?1) "
        "FROM structures WHERE id = ?1",
        "count demonstrations of structure");
    if (!count.ok()) return count.status();
    (*count)->Bind(1, id);
    StatusOr<bool> row = (*count)->Step();
    if (!row.ok()) return row.status();
    if (!*row) return Status::NotFound("structure " + std::to_string(id) + " not found");
    demos = (*count)->Int(0);
  }
  if (demos > 0 && !force) {
    return Status::FailedPrecondition(
        "structure " + std::to_string(id) + " has " + std::to_string(demos) +
        (demos == 1 ? " demonstration" : " demonstrations") + "; delete them first or force");
  }
  for (const char* sql : {"DELETE FROM demonstrations WHERE structure_id = ?",
                          "DELETE FROM structures WHERE id = ?"}) {
    StatusOr<Connection::StatementLease> del = writer_->Cached(sql, "delete structure");
    if (!del.ok()) return del.status();
    (*del)->Bind(1, id);
    RT_RETURN_IF_ERROR((*del)->Run());
  }
  return txn->Commit();
}

// ---- Demonstrations ----

struct Store::PendingSubmit {
  const WorkspaceRecord* workspace;
  const Demonstration* demo;
  const std::string* client_request_id;
  StatusOr<SubmitResult> result = Status::Internal("submit: not run");
  bool done = false;  // guarded by queue_mu_
};

StatusOr<SubmitResult> Store::SubmitDemonstration(const std::string& workspace_id,
                                                  const Demonstration& demo,
                                                  const std::string& client_request_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSubmission(*ws, demo, client_request_id));

  PendingSubmit mine{&*ws, &demo, &client_request_id};
  std::unique_lock<std::mutex> lock(queue_mu_);
  queue_.push_back(&mine);
  while (!mine.done) {
    if (committing_) {
      queue_cv_.wait(lock);
      continue;
    }
    // Lead: take everything queued (at least this one) and store it in one transaction.
    committing_ = true;
    std::vector<PendingSubmit*> group;
    group.swap(queue_);
    lock.unlock();
    CommitGroup(group);
    lock.lock();
    for (PendingSubmit* p : group) p->done = true;
    committing_ = false;
    queue_cv_.notify_all();
  }
  return std::move(mine.result);
}

void Store::CommitGroup(const std::vector<PendingSubmit*>& group) {
  auto fail_all = [&](const Status& s) {
    for (PendingSubmit* p : group) p->result = s;
  };
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return fail_all(txn.status());
  const int64_t now = NowMs();
  // A savepoint per item when there are several, so that one item's failure undoes only it.
  const bool savepoints = group.size() > 1;
  for (PendingSubmit* p : group) {
    if (savepoints) {
      if (Status s = writer_->Exec("SAVEPOINT submit", "submit: savepoint"); !s.ok()) {
        return fail_all(s);
      }
    }
    p->result =
        InsertDemo(*writer_, *workspaces_, *p->workspace, *p->demo, *p->client_request_id, now);
    if (!savepoints) {
      if (!p->result.ok()) return;  // the transaction rolls back: nothing of it stays
      break;
    }
    if (p->result.ok()) {
      if (Status s = writer_->Exec("RELEASE submit", "submit: release"); !s.ok()) {
        return fail_all(s);
      }
    } else if (sqlite3_get_autocommit(writer_->db()) != 0) {
      // SQLite rolled the whole transaction back (e.g. disk full): nothing of the group stays.
      return fail_all(p->result.status());
    } else if (Status s = writer_->Exec("ROLLBACK TO submit; RELEASE submit", "submit: rollback");
               !s.ok()) {
      return fail_all(s);
    }
  }
  if (Status s = txn->Commit(); !s.ok()) {
    for (PendingSubmit* p : group) {
      if (p->result.ok()) p->result = s;
    }
  }
}

StatusOr<Store::BatchOutcome> Store::SubmitBatch(const std::string& workspace_id,
                                                 const std::vector<BatchItem>& items,
                                                 bool all_or_nothing) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  auto line_of = [](const BatchItem& item) { return "line " + std::to_string(item.line); };

  // Validation is CPU work: done before taking the write lock.
  std::vector<Status> checks;
  checks.reserve(items.size());
  for (const BatchItem& item : items) {
    checks.push_back(CheckSubmission(*ws, item.demo, item.client_request_id));
    if (all_or_nothing && !checks.back().ok()) return checks.back().WithContext(line_of(item));
  }

  BatchOutcome outcome;
  outcome.ids.assign(items.size(), 0);
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  const int64_t now = NowMs();
  for (size_t i = 0; i < items.size(); ++i) {
    if (!checks[i].ok()) {
      outcome.errors.emplace_back(items[i].line, checks[i]);
      continue;
    }
    StatusOr<SubmitResult> r =
        InsertDemo(*writer_, *workspaces_, *ws, items[i].demo, items[i].client_request_id, now);
    if (!r.ok()) return r.status().WithContext(line_of(items[i]));
    outcome.ids[i] = r->record.id;
    ++(r->duplicate ? outcome.duplicates : outcome.stored);
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return outcome;
}

StatusOr<DemonstrationRecord> Store::GetDemonstration(int64_t id) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  Sql sql(kDemoColumns);
  (sql += " WHERE d.id = ").Value(id);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read demonstration");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("demonstration " + std::to_string(id) + " not found");
  StatusOr<WorkspaceRecord> ws = workspaces_->Get(conn, std::string(stmt->Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeDemo(*stmt, ws->spec, nullptr);
}

StatusOr<PageResult<DemonstrationRecord>> Store::ListDemonstrations(const DemoFilter& filter,
                                                                    const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  const int size = ClampPageSize(page.page_size);

  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();

  PageResult<DemonstrationRecord> result;
  Sql count("SELECT COUNT(*) FROM demonstrations d");
  count += *where;
  StatusOr<int64_t> total = CountOf(conn, count, "count demonstrations");
  if (!total.ok()) return total.status();
  result.total = *total;

  Sql sql(kDemoColumns);
  sql += *where;
  (sql += " AND d.id > ").Value(std::max<int64_t>(page.after_id, 0));
  (sql += " ORDER BY d.id LIMIT ").Value(int64_t{size} + 1);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "list demonstrations");
  if (!stmt.ok()) return stmt.status();
  StructureCache cache;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (static_cast<int>(result.items.size()) == size) {
      result.next_after_id = result.items.back().id;
      break;
    }
    StatusOr<DemonstrationRecord> r = DecodeDemo(*stmt, ws->spec, &cache);
    if (!r.ok()) return r.status();
    result.items.push_back(std::move(*r));
  }
  return result;
}

Status Store::DeleteDemonstration(int64_t id) {
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<Connection::StatementLease> del =
      writer_->Cached("DELETE FROM demonstrations WHERE id = ?", "delete demonstration");
  if (!del.ok()) return del.status();
  (*del)->Bind(1, id);
  RT_RETURN_IF_ERROR((*del)->Run());
  if (writer_->Changes() == 0) {
    return Status::NotFound("demonstration " + std::to_string(id) + " not found");
  }
  return txn->Commit();
}

Status Store::ForEachDemonstration(const DemoFilter& filter,
                                   const std::function<bool(const DemonstrationRecord&)>& visit) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();

  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();
  Sql sql(kDemoColumns);
  sql += *where;
  sql += " ORDER BY d.id";
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read demonstrations");
  if (!stmt.ok()) return stmt.status();
  StructureCache cache;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<DemonstrationRecord> r = DecodeDemo(*stmt, ws->spec, &cache);
    if (!r.ok()) return r.status();
    if (!visit(*r)) break;
  }
  return Status::Ok();
}

StatusOr<int64_t> Store::CountDemonstrations(const DemoFilter& filter) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql count("SELECT COUNT(*) FROM demonstrations d");
  count += *where;
  return CountOf(reader->conn(), count, "count demonstrations");
}

// ---- Models ----

namespace {

// Demotes the workspace's production model, if any, and promotes `version`; inside the caller's
// write transaction.
Status SetProduction(Connection& w, const std::string& workspace_id, int64_t version,
                     int64_t now_ms) {
  {
    StatusOr<Connection::StatementLease> demote =
        w.Cached("UPDATE models SET production = 0 WHERE workspace_id = ? AND production = 1",
                 "demote model");
    if (!demote.ok()) return demote.status();
    (*demote)->Bind(1, workspace_id);
    RT_RETURN_IF_ERROR((*demote)->Run());
  }
  StatusOr<Connection::StatementLease> promote = w.Cached(
      "UPDATE models SET production = 1, promote_time_ms = ? WHERE version = ?", "promote model");
  if (!promote.ok()) return promote.status();
  (*promote)->Bind(1, now_ms).Bind(2, version);
  return (*promote)->Run();
}

}  // namespace

StatusOr<ModelRecord> Store::PutModel(const ModelRecord& meta, const std::string& artifact,
                                      bool promote) {
  StatusOr<WorkspaceRecord> ws = Workspace(meta.workspace_id);
  if (!ws.ok()) return ws.status();
  const std::string sha = Sha256Hex(artifact);
  if (meta.artifact_sha256 != sha) {
    return Status::InvalidArgument("artifact checksum mismatch: the record says " +
                                   Quoted(meta.artifact_sha256) + ", the artifact's SHA-256 is " +
                                   sha);
  }
  const auto size = static_cast<int64_t>(artifact.size());
  if (meta.artifact_size != 0 && meta.artifact_size != size) {
    return Status::InvalidArgument("artifact size mismatch: the record says " +
                                   std::to_string(meta.artifact_size) + ", the artifact has " +
                                   std::to_string(size) + " bytes");
  }

  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  const int64_t now = NowMs();
  if (!meta.training_job.empty()) {
    StatusOr<Connection::StatementLease> earlier = writer_->Cached(
        "SELECT version FROM models WHERE training_job = ? AND artifact_sha256 = ? "
        "ORDER BY version LIMIT 1",
        "find repeated model upload");
    if (!earlier.ok()) return earlier.status();
    (*earlier)->Bind(1, meta.training_job).Bind(2, sha);
    StatusOr<bool> found = (*earlier)->Step();
    if (!found.ok()) return found.status();
    if (*found) {
      const int64_t version = (*earlier)->Int(0);
      StatusOr<ModelRecord> model = LoadModel(*writer_, version);
      if (!model.ok()) return model.status();
      if (promote && !model->production) {
        RT_RETURN_IF_ERROR(SetProduction(*writer_, model->workspace_id, version, now));
        RT_RETURN_IF_ERROR(txn->Commit());
        model->production = true;
        model->promote_time_ms = now;
      }
      return model;
    }
  }
  ModelRecord record = meta;
  record.workspace_id = ws->id;
  record.create_time_ms = meta.create_time_ms != 0 ? meta.create_time_ms : now;
  record.artifact_size = size;
  record.artifact_sha256 = sha;
  record.production = false;
  record.promote_time_ms = 0;
  {
    StatusOr<Connection::StatementLease> insert = writer_->Cached(
        "INSERT INTO models (workspace_id, create_time_ms, training_job, metrics, architecture, "
        "artifact_size, artifact_sha256, production, promote_time_ms, artifact) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, 0, 0, ?)",
        "insert model");
    if (!insert.ok()) return insert.status();
    (*insert)
        ->Bind(1, record.workspace_id)
        .Bind(2, record.create_time_ms)
        .Bind(3, record.training_job)
        .BindBlob(4, record.metrics)
        .BindBlob(5, record.architecture)
        .Bind(6, record.artifact_size)
        .Bind(7, record.artifact_sha256)
        .BindBlob(8, artifact);
    RT_RETURN_IF_ERROR((*insert)->Run());
  }
  record.version = writer_->LastInsertRowid();
  if (promote) {
    RT_RETURN_IF_ERROR(SetProduction(*writer_, record.workspace_id, record.version, now));
    record.production = true;
    record.promote_time_ms = now;
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return record;
}

StatusOr<ModelRecord> Store::GetModel(int64_t version) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return LoadModel(reader->conn(), version);
}

StatusOr<ModelRecord> Store::GetProductionModel(const std::string& workspace_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql sql(kModelColumns);
  (sql += " WHERE workspace_id = ").Value(ws->id);
  sql += " AND production = 1";
  StatusOr<Statement> stmt = PrepareSql(reader->conn(), sql, "read production model");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no production model for workspace " + Quoted(ws->id));
  return DecodeModel(*stmt);
}

StatusOr<std::string> Store::ReadArtifact(int64_t version) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql sql("SELECT artifact, artifact_sha256 FROM models WHERE version = ");
  sql.Value(version);
  StatusOr<Statement> stmt = PrepareSql(reader->conn(), sql, "read model artifact");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("model version " + std::to_string(version) + " not found");
  std::string artifact(stmt->Blob(0));
  if (Sha256Hex(artifact) != stmt->Text(1)) {
    return Status::DataLoss("model version " + std::to_string(version) +
                            ": artifact checksum mismatch");
  }
  return artifact;
}

StatusOr<PageResult<ModelRecord>> Store::ListModels(const std::string& workspace_id,
                                                    const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  const int size = ClampPageSize(page.page_size);
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();

  PageResult<ModelRecord> result;
  Sql count("SELECT COUNT(*) FROM models WHERE workspace_id = ");
  count.Value(ws->id);
  StatusOr<int64_t> total = CountOf(conn, count, "count models");
  if (!total.ok()) return total.status();
  result.total = *total;

  Sql sql(kModelColumns);
  (sql += " WHERE workspace_id = ").Value(ws->id);
  (sql += " AND version > ").Value(std::max<int64_t>(page.after_id, 0));
  (sql += " ORDER BY version LIMIT ").Value(int64_t{size} + 1);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "list models");
  if (!stmt.ok()) return stmt.status();
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (static_cast<int>(result.items.size()) == size) {
      result.next_after_id = result.items.back().version;
      break;
    }
    result.items.push_back(DecodeModel(*stmt));
  }
  return result;
}

StatusOr<ModelRecord> Store::PromoteModel(int64_t version) {
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<ModelRecord> model = LoadModel(*writer_, version);
  if (!model.ok()) return model.status();
  if (model->production) return model;  // already: nothing to change
  const int64_t now = NowMs();
  RT_RETURN_IF_ERROR(SetProduction(*writer_, model->workspace_id, version, now));
  RT_RETURN_IF_ERROR(txn->Commit());
  model->production = true;
  model->promote_time_ms = now;
  return model;
}

// ---- Statistics ----

StatusOr<Store::Statistics> Store::ComputeStatistics(const DemoFilter& filter) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();

  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();
  // Grouped by structure so that only one structure's orders are in memory at a time.
  Sql sql(
      "SELECT d.id, d.structure_id, d.demonstrator, d.source, d.actions, s.block_count, s.label "
      "FROM demonstrations d JOIN structures s ON s.id = d.structure_id");
  sql += *where;
  sql += " ORDER BY d.structure_id, d.id";
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read demonstrations for statistics");
  if (!stmt.ok()) return stmt.status();

  Statistics stats;
  std::vector<std::vector<int>> orders;  // of the current structure
  double agreement_sum = 0;
  double modal_sum = 0;
  auto finish_structure = [&] {
    if (orders.empty()) return;
    StructureStatistics& s = stats.per_structure.back();
    s.agreement = ComputeOrderAgreement(orders);
    if (s.agreement.demonstrations >= 2) {
      ++stats.structures_compared;
      agreement_sum += s.agreement.pairwise_order_agreement;
      modal_sum += s.agreement.modal_order_share;
    }
    orders.clear();
  };
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    const int64_t structure_id = stmt->Int(1);
    if (stats.per_structure.empty() || stats.per_structure.back().structure_id != structure_id) {
      finish_structure();
      StructureStatistics s;
      s.structure_id = structure_id;
      s.block_count = static_cast<int>(stmt->Int(5));
      s.label = std::string(stmt->Text(6));
      stats.per_structure.push_back(std::move(s));
    }
    std::vector<int> ids;
    Status decoded = DecodeActionIds(stmt->Blob(4), ws->spec.action_count(), &ids);
    if (!decoded.ok()) return decoded.WithContext("demonstration " + std::to_string(stmt->Int(0)));
    ++stats.demonstrations;
    stats.state_action_pairs += static_cast<int64_t>(ids.size());
    ++stats.by_source[std::string(DemoSourceName(static_cast<DemoSource>(stmt->Int(3))))];
    ++stats.by_demonstrator[std::string(stmt->Text(2))];
    ++stats.by_block_count[stats.per_structure.back().block_count];
    orders.push_back(std::move(ids));
  }
  finish_structure();
  if (stats.structures_compared > 0) {
    stats.mean_pairwise_order_agreement =
        agreement_sum / static_cast<double>(stats.structures_compared);
    stats.mean_modal_order_share = modal_sum / static_cast<double>(stats.structures_compared);
  }
  return stats;
}

// ---- Maintenance ----

Status Store::IntegrityCheck() {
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

StatusOr<Store::Settings> Store::ReadSettings() {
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
