// The PostgreSQL store's demonstrations (submits, reads, the replay scan) and their statistics.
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

using WorkspaceOf = std::function<StatusOr<WorkspaceRecord>(PgConnection&, const std::string&)>;

// The demonstration stored under client_request_id, if any.
StatusOr<std::optional<DemonstrationRecord>> FindRequest(PgConnection& conn,
                                                         const WorkspaceOf& workspace_of,
                                                         const std::string& client_request_id) {
  StatusOr<PgResult> r = conn.Query(std::string(kDemoColumns) + " WHERE d.client_request_id = $1",
                                    {PgParam::Text(client_request_id)}, "find client_request_id");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return std::optional<DemonstrationRecord>();
  StatusOr<WorkspaceRecord> ws = workspace_of(conn, std::string(r->row(0).Text(1)));
  if (!ws.ok()) return ws.status();
  StatusOr<DemonstrationRecord> earlier = DecodeDemo(r->row(0), ws->spec, nullptr);
  if (!earlier.ok()) return earlier.status();
  return std::optional<DemonstrationRecord>(std::move(*earlier));
}

// Stores one checked demonstration (or finds the earlier one with its client_request_id) inside
// the caller's write transaction. A duplicate found only at the insert (another store committed
// the same request meanwhile) sets *raced: the caller should not keep a structure it inserted.
StatusOr<SubmitResult> InsertDemo(PgConnection& conn, const WorkspaceOf& workspace_of,
                                  const WorkspaceRecord& workspace, const Demonstration& demo,
                                  const std::string& client_request_id, int64_t now_ms,
                                  bool* raced) {
  *raced = false;
  if (!client_request_id.empty()) {
    StatusOr<std::optional<DemonstrationRecord>> earlier =
        FindRequest(conn, workspace_of, client_request_id);
    if (!earlier.ok()) return earlier.status();
    if (earlier->has_value()) return SubmitResult{std::move(**earlier), true};
  }
  bool inserted = false;
  StatusOr<int64_t> structure_id = PgFindOrInsertStructure(conn, workspace.id, demo.structure,
                                                           demo.structure_id, now_ms, &inserted);
  if (!structure_id.ok()) return structure_id.status();

  const std::string actions = EncodeActions(workspace.spec, demo.actions);
  // ON CONFLICT: another transaction storing the same client_request_id is waited for; if it
  // committed, this one stores nothing and returns that one.
  StatusOr<PgResult> insert = conn.Query(
      "INSERT INTO demonstrations (workspace_id, structure_id, structure_label, demonstrator, "
      "source, actions, action_count, create_time_ms, client_request_id) "
      "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) "
      "ON CONFLICT (client_request_id) DO NOTHING RETURNING id",
      {PgParam::Text(workspace.id), PgParam::Int(*structure_id), PgParam::Text(demo.structure_id),
       PgParam::Text(demo.demonstrator), PgParam::Int(static_cast<int64_t>(demo.source)),
       PgParam::Bytes(actions), PgParam::Int(static_cast<int64_t>(demo.actions.size())),
       PgParam::Int(now_ms),
       client_request_id.empty() ? PgParam::Null() : PgParam::Text(client_request_id)},
      "insert demonstration");
  if (!insert.ok()) return insert.status();
  if (insert->rows() == 0) {
    StatusOr<std::optional<DemonstrationRecord>> earlier =
        FindRequest(conn, workspace_of, client_request_id);
    if (!earlier.ok()) return earlier.status();
    if (!earlier->has_value()) {
      return Status::Unavailable("insert demonstration: lost a race; try again");
    }
    *raced = inserted;
    return SubmitResult{std::move(**earlier), true};
  }
  SubmitResult result;
  result.record.id = insert->row(0).Int(0);
  result.record.workspace_id = workspace.id;
  result.record.structure_id = *structure_id;
  result.record.demo = demo;
  result.record.create_time_ms = now_ms;
  result.record.client_request_id = client_request_id;
  return result;
}

// One statement, one round trip: the structure found or inserted and the demonstration inserted
// together (a submit that runs alone commits with it). nullopt when the statement cannot decide
// (another transaction inserted the same new grid after this statement's snapshot, so it sees
// neither its own insert nor that row: NOT NULL fails on structure_id), and nothing was stored:
// the caller then takes InsertDemo's path. A duplicate client_request_id stores nothing and
// returns the earlier demonstration.
StatusOr<std::optional<SubmitResult>> InsertDemoAtOnce(PgConnection& conn,
                                                       const WorkspaceOf& workspace_of,
                                                       const WorkspaceRecord& workspace,
                                                       const Demonstration& demo,
                                                       const std::string& client_request_id,
                                                       int64_t now_ms) {
  const std::string grid = demo.structure.ToText();
  const std::string actions = EncodeActions(workspace.spec, demo.actions);
  StatusOr<PgResult> r = conn.Query(
      "WITH new_structure AS ("
      "  INSERT INTO structures (workspace_id, grid, label, block_count, create_time_ms) "
      "  VALUES ($1, $2, $3, $4, $8) ON CONFLICT (workspace_id, grid) DO NOTHING RETURNING id), "
      "structure AS ("
      "  SELECT id FROM new_structure UNION ALL "
      "  SELECT id FROM structures WHERE workspace_id = $1 AND grid = $2) "
      "INSERT INTO demonstrations (workspace_id, structure_id, structure_label, demonstrator, "
      "source, actions, action_count, create_time_ms, client_request_id) "
      "SELECT $1, (SELECT id FROM structure LIMIT 1), $3, $5, $6, $7, $9, $8, $10 "
      "ON CONFLICT (client_request_id) DO NOTHING RETURNING id, structure_id",
      {PgParam::Text(workspace.id), PgParam::Text(grid), PgParam::Text(demo.structure_id),
       PgParam::Int(demo.structure.block_count()), PgParam::Text(demo.demonstrator),
       PgParam::Int(static_cast<int64_t>(demo.source)), PgParam::Bytes(actions),
       PgParam::Int(now_ms), PgParam::Int(static_cast<int64_t>(demo.actions.size())),
       client_request_id.empty() ? PgParam::Null() : PgParam::Text(client_request_id)},
      "insert demonstration");
  if (!r.ok()) {
    if (conn.last_sqlstate() == "23502") return std::optional<SubmitResult>();  // not_null
    return r.status();
  }
  if (r->rows() == 0) {
    StatusOr<std::optional<DemonstrationRecord>> earlier =
        FindRequest(conn, workspace_of, client_request_id);
    if (!earlier.ok()) return earlier.status();
    if (!earlier->has_value()) {
      return Status::Unavailable("insert demonstration: lost a race; try again");
    }
    return std::optional<SubmitResult>(SubmitResult{std::move(**earlier), true});
  }
  SubmitResult result;
  result.record.id = r->row(0).Int(0);
  result.record.workspace_id = workspace.id;
  result.record.structure_id = r->row(0).Int(1);
  result.record.demo = demo;
  result.record.create_time_ms = now_ms;
  result.record.client_request_id = client_request_id;
  return std::optional<SubmitResult>(std::move(result));
}

}  // namespace

StatusOr<SubmitResult> PostgresStore::SubmitDemonstration(const std::string& workspace_id,
                                                          const Demonstration& demo,
                                                          const std::string& client_request_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSubmission(*ws, demo, client_request_id));
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  const WorkspaceOf workspace_of = [this](PgConnection& c, const std::string& w) {
    return WorkspaceOn(c, w);
  };
  const int64_t now = NowMs();
  StatusOr<std::optional<SubmitResult>> at_once =
      InsertDemoAtOnce(conn, workspace_of, *ws, demo, client_request_id, now);
  if (!at_once.ok()) return at_once.status();
  if (at_once->has_value()) return std::move(**at_once);
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  bool raced = false;
  StatusOr<SubmitResult> r =
      InsertDemo(conn, workspace_of, *ws, demo, client_request_id, now, &raced);
  if (!r.ok() || r->duplicate) return r;  // the transaction rolls back: nothing of it stays
  RT_RETURN_IF_ERROR(txn->Commit());
  return r;
}

StatusOr<Store::BatchOutcome> PostgresStore::SubmitBatch(const std::string& workspace_id,
                                                         const std::vector<BatchItem>& items,
                                                         bool all_or_nothing) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  auto line_of = [](const BatchItem& item) { return "line " + std::to_string(item.line); };
  std::vector<Status> checks;
  checks.reserve(items.size());
  for (const BatchItem& item : items) {
    checks.push_back(CheckSubmission(*ws, item.demo, item.client_request_id));
    if (all_or_nothing && !checks.back().ok()) return checks.back().WithContext(line_of(item));
  }

  BatchOutcome outcome;
  outcome.ids.assign(items.size(), 0);
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  const int64_t now = NowMs();
  const WorkspaceOf workspace_of = [this](PgConnection& c, const std::string& w) {
    return WorkspaceOn(c, w);
  };
  for (size_t i = 0; i < items.size(); ++i) {
    if (!checks[i].ok()) {
      outcome.errors.emplace_back(items[i].line, checks[i]);
      continue;
    }
    // Inside the batch's transaction a failed statement cannot be taken back, so the rare race
    // InsertDemoAtOnce cannot decide fails the batch, which stores nothing, as UNAVAILABLE.
    StatusOr<std::optional<SubmitResult>> r = InsertDemoAtOnce(
        conn, workspace_of, *ws, items[i].demo, items[i].client_request_id, now);
    if (!r.ok()) return r.status().WithContext(line_of(items[i]));
    if (!r->has_value()) {
      return Status::Unavailable(line_of(items[i]) +
                                 ": insert demonstration: another store inserted its structure "
                                 "at the same time; try again");
    }
    outcome.ids[i] = (**r).record.id;
    ++((**r).duplicate ? outcome.duplicates : outcome.stored);
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return outcome;
}

StatusOr<DemonstrationRecord> PostgresStore::GetDemonstration(int64_t id) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  Sql sql(kDemoColumns);
  (sql += " WHERE d.id = ").Bind(id);
  StatusOr<PgResult> r = conn.Query(sql, "read demonstration");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return DemonstrationNotFound(id);
  StatusOr<WorkspaceRecord> ws = WorkspaceOn(conn, std::string(r->row(0).Text(1)));
  if (!ws.ok()) return ws.status();
  return DecodeDemo(r->row(0), ws->spec, nullptr);
}

StatusOr<PageResult<DemonstrationRecord>> PostgresStore::ListDemonstrations(
    const DemoFilter& filter, const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  Sql count("SELECT COUNT(*) FROM demonstrations d");
  count += *where;
  Sql select(kDemoColumns);
  select += *where;
  StructureCache cache;
  return PgReadPage<DemonstrationRecord>(
      lease->conn(), count, "count demonstrations", std::move(select), "d.id", page,
      "list demonstrations", [&](const PgRow& row) { return DecodeDemo(row, ws->spec, &cache); },
      [](const DemonstrationRecord& d) { return d.id; });
}

Status PostgresStore::DeleteDemonstration(int64_t id) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  StatusOr<PgResult> r =
      lease->conn().Query("DELETE FROM demonstrations WHERE id = $1 RETURNING id",
                          {PgParam::Int(id)}, "delete demonstration");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return DemonstrationNotFound(id);
  return Status::Ok();
}

Status PostgresStore::ForEachDemonstration(
    const DemoFilter& filter, const std::function<bool(const DemonstrationRecord&)>& visit) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kSnapshot);
  if (!txn.ok()) return txn.status();
  StructureCache cache;
  int64_t after = 0;
  for (;;) {
    // Keyset pages inside one REPEATABLE READ snapshot: flat memory, and writes that commit
    // meanwhile are not seen.
    Sql sql(kDemoColumns);
    sql += *where;
    (sql += " AND d.id > ").Bind(after);
    (sql += " ORDER BY d.id LIMIT ").Bind(kScanPageRows);
    StatusOr<PgResult> rows = conn.Query(sql, "read demonstrations");
    if (!rows.ok()) return rows.status();
    for (int i = 0; i < rows->rows(); ++i) {
      StatusOr<DemonstrationRecord> r = DecodeDemo(rows->row(i), ws->spec, &cache);
      if (!r.ok()) return r.status();
      after = r->id;
      if (!visit(*r)) return Status::Ok();
    }
    if (rows->rows() < kScanPageRows) return Status::Ok();
  }
}

StatusOr<int64_t> PostgresStore::CountDemonstrations(const DemoFilter& filter) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  Sql count("SELECT COUNT(*) FROM demonstrations d");
  count += *where;
  return PgCountOf(lease->conn(), count, "count demonstrations");
}

StatusOr<Store::Statistics> PostgresStore::ComputeStatistics(const DemoFilter& filter) {
  StatusOr<WorkspaceRecord> ws = Workspace(filter.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Sql> where = DemoWhere(filter);
  if (!where.ok()) return where.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kSnapshot);
  if (!txn.ok()) return txn.status();
  StatisticsBuilder stats(ws->spec);
  int64_t after_structure = 0, after_id = 0;
  for (;;) {
    // Grouped by structure, so that only one structure's orders are in memory at a time; pages
    // keyed on (structure, id) inside one snapshot.
    Sql sql(kStatisticsColumns);
    sql += *where;
    (sql += " AND (d.structure_id, d.id) > (").Bind(after_structure);
    (sql += ", ").Bind(after_id);
    (sql += ") ORDER BY d.structure_id, d.id LIMIT ").Bind(kScanPageRows);
    StatusOr<PgResult> rows = conn.Query(sql, "read demonstrations for statistics");
    if (!rows.ok()) return rows.status();
    for (int i = 0; i < rows->rows(); ++i) {
      const PgRow row = rows->row(i);
      RT_RETURN_IF_ERROR(stats.Add(row));
      after_id = row.Int(0);
      after_structure = row.Int(1);
    }
    if (rows->rows() < kScanPageRows) break;
  }
  return stats.Finish();
}

}  // namespace robotteam::storage
