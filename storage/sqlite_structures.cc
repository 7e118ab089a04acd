// The SQLite store's workspaces and structures.
#include <sqlite3.h>

#include "storage/sqlite_store_internal.h"

namespace robotteam::storage {

using internal::Connection;
using internal::DemoWhere;
using internal::PrepareSql;
using internal::Quoted;
using internal::Sql;
using internal::Statement;
using internal::StructureWhere;
using internal::Transaction;
using namespace internal;  // the shared checks, encodings and decoders

namespace {

template <typename WorkspaceOf>
StatusOr<StructureRecord> LoadStructure(Connection& conn, WorkspaceOf workspace_of, int64_t id) {
  Sql sql(kStructureColumns);
  (sql += " WHERE s.id = ").Bind(id);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read structure");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return internal::StructureNotFound(id);
  StatusOr<WorkspaceRecord> ws = workspace_of(conn, std::string(stmt->Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeStructure(*stmt, ws->spec);
}

}  // namespace

namespace internal {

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

}  // namespace internal

// ---- Workspaces ----

StatusOr<WorkspaceRecord> SqliteStore::GetWorkspace(const std::string& id) { return Workspace(id); }

StatusOr<std::vector<WorkspaceRecord>> SqliteStore::ListWorkspaces() {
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

StatusOr<WorkspaceRecord> SqliteStore::CreateWorkspace(const WorkspaceRecord& workspace) {
  const std::string& id = workspace.id;
  RT_RETURN_IF_ERROR(CheckWorkspaceId(id));
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<WorkspaceRecord> existing = WorkspaceOn(*writer_, id);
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

StatusOr<StructureRecord> SqliteStore::CreateStructure(const std::string& workspace_id,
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
  StatusOr<StructureRecord> record = LoadStructure(*writer_, WorkspaceResolver(), *id);
  if (!record.ok()) return record.status();
  RT_RETURN_IF_ERROR(txn->Commit());
  return record;
}

StatusOr<StructureRecord> SqliteStore::GetStructure(int64_t id) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return LoadStructure(reader->conn(), WorkspaceResolver(), id);
}

StatusOr<PageResult<StructureRecord>> SqliteStore::ListStructures(const StructureFilter& filter,
                                                                  const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  const Sql where = StructureWhere(filter);
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql count("SELECT COUNT(*) FROM structures s");
  count += where;
  Sql select(kStructureColumns);
  select += where;
  return internal::ReadPage<StructureRecord>(
      reader->conn(), count, "count structures", std::move(select), "s.id", page, "list structures",
      [&](const Statement& row) { return DecodeStructure(row, ws->spec); },
      [](const StructureRecord& r) { return r.id; });
}

Status SqliteStore::DeleteStructure(int64_t id, bool force) {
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
    if (!*row) return StructureNotFound(id);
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

}  // namespace robotteam::storage
