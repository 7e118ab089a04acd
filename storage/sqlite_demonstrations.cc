// The SQLite store's demonstrations (submits with group commit, reads, the replay scan) and
// their statistics.
#include <sqlite3.h>

#include "storage/sqlite_store_internal.h"

namespace robotteam::storage {

using internal::Connection;
using internal::DemoWhere;
using internal::PrepareSql;
using internal::Quoted;
using internal::Sql;
using internal::Statement;
using internal::StructureCache;
using internal::Transaction;
using namespace internal;  // the shared checks, encodings and decoders

namespace {

// Stores one checked demonstration (or finds the earlier one with its client_request_id) inside
// the caller's write transaction.
template <typename WorkspaceOf>
StatusOr<SubmitResult> InsertDemo(Connection& w, WorkspaceOf workspace_of,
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
      StatusOr<WorkspaceRecord> ws = workspace_of(w, std::string((*find)->Text(1)));
      if (!ws.ok()) return ws.status();
      StatusOr<DemonstrationRecord> earlier = DecodeDemo(**find, ws->spec, nullptr);
      if (!earlier.ok()) return earlier.status();
      return SubmitResult{std::move(*earlier), true};
    }
  }

  StatusOr<int64_t> structure_id =
      internal::FindOrInsertStructure(w, workspace.id, demo.structure, demo.structure_id, now_ms);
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

struct SqliteStore::PendingSubmit {
  const WorkspaceRecord* workspace;
  const Demonstration* demo;
  const std::string* client_request_id;
  StatusOr<SubmitResult> result = Status::Internal("submit: not run");
};

StatusOr<SubmitResult> SqliteStore::SubmitDemonstration(const std::string& workspace_id,
                                                        const Demonstration& demo,
                                                        const std::string& client_request_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSubmission(*ws, demo, client_request_id));

  PendingSubmit mine{&*ws, &demo, &client_request_id};
  submits_->Join(&mine, [this](const std::vector<PendingSubmit*>& group) { CommitGroup(group); });
  return std::move(mine.result);
}

void SqliteStore::CommitGroup(const std::vector<PendingSubmit*>& group) {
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
    p->result = InsertDemo(*writer_, WorkspaceResolver(), *p->workspace, *p->demo,
                           *p->client_request_id, now);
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

StatusOr<SqliteStore::BatchOutcome> SqliteStore::SubmitBatch(const std::string& workspace_id,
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
    StatusOr<SubmitResult> r = InsertDemo(*writer_, WorkspaceResolver(), *ws, items[i].demo,
                                          items[i].client_request_id, now);
    if (!r.ok()) return r.status().WithContext(line_of(items[i]));
    outcome.ids[i] = r->record.id;
    ++(r->duplicate ? outcome.duplicates : outcome.stored);
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return outcome;
}

StatusOr<DemonstrationRecord> SqliteStore::GetDemonstration(int64_t id) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Connection& conn = reader->conn();
  Sql sql(kDemoColumns);
  (sql += " WHERE d.id = ").Bind(id);
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read demonstration");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return DemonstrationNotFound(id);
  StatusOr<WorkspaceRecord> ws = WorkspaceOn(conn, std::string(stmt->Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeDemo(*stmt, ws->spec, nullptr);
}

StatusOr<PageResult<DemonstrationRecord>> SqliteStore::ListDemonstrations(const DemoFilter& filter,
                                                                          const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql count("SELECT COUNT(*) FROM demonstrations d");
  count += *where;
  Sql select(kDemoColumns);
  select += *where;
  StructureCache cache;
  return internal::ReadPage<DemonstrationRecord>(
      reader->conn(), count, "count demonstrations", std::move(select), "d.id", page,
      "list demonstrations",
      [&](const Statement& row) { return DecodeDemo(row, ws->spec, &cache); },
      [](const DemonstrationRecord& d) { return d.id; });
}

Status SqliteStore::DeleteDemonstration(int64_t id) {
  std::lock_guard<std::mutex> lock(write_mu_);
  StatusOr<Transaction> txn = Transaction::Begin(*writer_, Transaction::kImmediate);
  if (!txn.ok()) return txn.status();
  StatusOr<Connection::StatementLease> del =
      writer_->Cached("DELETE FROM demonstrations WHERE id = ?", "delete demonstration");
  if (!del.ok()) return del.status();
  (*del)->Bind(1, id);
  RT_RETURN_IF_ERROR((*del)->Run());
  if (writer_->Changes() == 0) {
    return DemonstrationNotFound(id);
  }
  return txn->Commit();
}

Status SqliteStore::ForEachDemonstration(
    const DemoFilter& filter, const std::function<bool(const DemonstrationRecord&)>& visit) {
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

StatusOr<int64_t> SqliteStore::CountDemonstrations(const DemoFilter& filter) {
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

// ---- Statistics ----

StatusOr<SqliteStore::Statistics> SqliteStore::ComputeStatistics(const DemoFilter& filter) {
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
  Sql sql(kStatisticsColumns);
  sql += *where;
  sql += " ORDER BY d.structure_id, d.id";
  StatusOr<Statement> stmt = PrepareSql(conn, sql, "read demonstrations for statistics");
  if (!stmt.ok()) return stmt.status();

  StatisticsBuilder stats(ws->spec);
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    RT_RETURN_IF_ERROR(stats.Add(*stmt));
  }
  return stats.Finish();
}

}  // namespace robotteam::storage
