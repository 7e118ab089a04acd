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

// The earlier submit of a client_request_id whose insert stored nothing.
StatusOr<SubmitResult> EarlierSubmit(PgConnection& conn, const WorkspaceOf& workspace_of,
                                     const std::string& client_request_id) {
  StatusOr<std::optional<DemonstrationRecord>> earlier =
      FindRequest(conn, workspace_of, client_request_id);
  if (!earlier.ok()) return earlier.status();
  if (!earlier->has_value()) {
    return Status::Unavailable("insert demonstration: lost a race; try again");
  }
  return SubmitResult{std::move(**earlier), true};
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
    StatusOr<SubmitResult> earlier = EarlierSubmit(conn, workspace_of, client_request_id);
    if (earlier.ok()) *raced = inserted;
    return earlier;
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
// together (a submit that runs alone commits with it). It cannot decide when another transaction
// inserted the same new grid after this statement's snapshot (it then sees neither its own
// insert nor that row: NOT NULL fails on structure_id, SQLSTATE 23502), and then stores nothing:
// the caller takes InsertDemo's path instead. A duplicate client_request_id stores nothing and
// returns no row.
constexpr std::string_view kInsertAtOnce =
    "WITH new_structure AS ("
    "  INSERT INTO structures (workspace_id, grid, label, block_count, create_time_ms) "
    "  VALUES ($1, $2, $3, $4, $8) ON CONFLICT (workspace_id, grid) DO NOTHING RETURNING id), "
    "structure AS ("
    "  SELECT id FROM new_structure UNION ALL "
    "  SELECT id FROM structures WHERE workspace_id = $1 AND grid = $2) "
    "INSERT INTO demonstrations (workspace_id, structure_id, structure_label, demonstrator, "
    "source, actions, action_count, create_time_ms, client_request_id) "
    "SELECT $1, (SELECT id FROM structure LIMIT 1), $3, $5, $6, $7, $9, $8, $10 "
    "ON CONFLICT (client_request_id) DO NOTHING RETURNING id, structure_id";
constexpr std::string_view kUndecided = "23502";  // not_null_violation: see kInsertAtOnce

// One submit for kInsertAtOnce: the values it encodes, which its statement points into.
struct AtOnce {
  AtOnce(const WorkspaceRecord& workspace, const Demonstration& demo,
         const std::string& client_request_id, int64_t now_ms)
      : workspace(workspace),
        demo(demo),
        client_request_id(client_request_id),
        now_ms(now_ms),
        grid(demo.structure.ToText()),
        actions(EncodeActions(workspace.spec, demo.actions)) {}
  AtOnce(const AtOnce&) = delete;
  AtOnce& operator=(const AtOnce&) = delete;

  PgStatement Statement() const {
    return {kInsertAtOnce,
            {PgParam::Text(workspace.id), PgParam::Text(grid), PgParam::Text(demo.structure_id),
             PgParam::Int(demo.structure.block_count()), PgParam::Text(demo.demonstrator),
             PgParam::Int(static_cast<int64_t>(demo.source)), PgParam::Bytes(actions),
             PgParam::Int(now_ms), PgParam::Int(static_cast<int64_t>(demo.actions.size())),
             client_request_id.empty() ? PgParam::Null() : PgParam::Text(client_request_id)},
            "insert demonstration"};
  }
  // What the statement stored, from its result; nullopt when it stored nothing (a duplicate).
  std::optional<SubmitResult> Stored(const PgResult& r) const {
    if (r.rows() == 0) return std::nullopt;
    SubmitResult result;
    result.record.id = r.row(0).Int(0);
    result.record.workspace_id = workspace.id;
    result.record.structure_id = r.row(0).Int(1);
    result.record.demo = demo;
    result.record.create_time_ms = now_ms;
    result.record.client_request_id = client_request_id;
    return result;
  }

  const WorkspaceRecord& workspace;
  const Demonstration& demo;
  const std::string& client_request_id;
  const int64_t now_ms;
  const std::string grid;
  const std::string actions;
};

// A submit alone: kInsertAtOnce in autocommit (one round trip, one commit), or, when it cannot
// decide, InsertDemo in a transaction of its own.
StatusOr<SubmitResult> SubmitAlone(PgConnection& conn, const WorkspaceOf& workspace_of,
                                   const WorkspaceRecord& workspace, const Demonstration& demo,
                                   const std::string& client_request_id, int64_t now_ms) {
  const AtOnce at_once(workspace, demo, client_request_id, now_ms);
  const PgStatement statement = at_once.Statement();
  StatusOr<PgResult> r = conn.Query(statement.sql, statement.params, statement.op);
  if (r.ok()) {
    if (std::optional<SubmitResult> stored = at_once.Stored(*r)) return std::move(*stored);
    return EarlierSubmit(conn, workspace_of, client_request_id);
  }
  if (conn.last_sqlstate() != kUndecided) return r.status();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  bool raced = false;
  StatusOr<SubmitResult> result =
      InsertDemo(conn, workspace_of, workspace, demo, client_request_id, now_ms, &raced);
  if (!result.ok() || result->duplicate) return result;  // rolled back: nothing of it stays
  RT_RETURN_IF_ERROR(txn->Commit());
  return result;
}

}  // namespace

struct PostgresStore::PendingSubmit {
  const WorkspaceRecord* workspace;
  const Demonstration* demo;
  const std::string* client_request_id;
  StatusOr<SubmitResult> result = Status::Internal("submit: not run");
};

StatusOr<SubmitResult> PostgresStore::SubmitDemonstration(const std::string& workspace_id,
                                                          const Demonstration& demo,
                                                          const std::string& client_request_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  RT_RETURN_IF_ERROR(CheckSubmission(*ws, demo, client_request_id));
  PendingSubmit mine{&*ws, &demo, &client_request_id};
  submits_->Join(&mine, [this](const std::vector<PendingSubmit*>& group) { CommitGroup(group); });
  return std::move(mine.result);
}

void PostgresStore::CommitGroup(const std::vector<PendingSubmit*>& group) {
  auto fail_all = [&](const Status& s) {
    for (PendingSubmit* p : group) p->result = s;
  };
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return fail_all(lease.status());
  PgConnection& conn = lease->conn();
  const WorkspaceOf workspace_of = [this](PgConnection& c, const std::string& w) {
    return WorkspaceOn(c, w);
  };
  const int64_t now = NowMs();
  if (group.size() == 1) {
    PendingSubmit& p = *group[0];
    p.result = SubmitAlone(conn, workspace_of, *p.workspace, *p.demo, *p.client_request_id, now);
    return;
  }

  std::vector<std::unique_ptr<AtOnce>> inserts;
  inserts.reserve(group.size());
  for (PendingSubmit* p : group) {
    inserts.push_back(
        std::make_unique<AtOnce>(*p->workspace, *p->demo, *p->client_request_id, now));
  }
  // Duplicates store nothing; their earlier submits are read once the group has committed.
  std::vector<bool> duplicate(group.size(), false);
  std::optional<PgTransaction> txn;
  size_t next = 0;  // the first submit not yet run
  for (;;) {
    // BEGIN (the first time), then SAVEPOINT, the insert and RELEASE for each submit from
    // `next` on, then COMMIT: one round trip when nothing fails.
    std::vector<PgStatement> statements;
    if (!txn.has_value()) statements.push_back({"BEGIN", {}, "submit: begin transaction"});
    const size_t first = statements.size();
    for (size_t i = next; i < group.size(); ++i) {
      statements.push_back({"SAVEPOINT submit", {}, "submit: savepoint"});
      statements.push_back(inserts[i]->Statement());
      statements.push_back({"RELEASE submit", {}, "submit: release savepoint"});
    }
    statements.push_back({"COMMIT", {}, "submit: commit"});
    PgConnection::PipelineResult run = conn.Pipeline(statements);
    if (!txn.has_value()) {
      txn.emplace(PgTransaction::Begun(conn));
      if (!run.results[0].ok()) return fail_all(run.results[0].status());
    }

    bool stopped = false;
    for (size_t i = next, at = first; i < group.size(); ++i, at += 3) {
      const StatusOr<PgResult>& insert = run.results[at + 1];
      if (!run.results[at].ok()) return fail_all(run.results[at].status());
      if (insert.ok()) {
        if (!run.results[at + 2].ok()) return fail_all(run.results[at + 2].status());
        if (std::optional<SubmitResult> stored = inserts[i]->Stored(*insert)) {
          group[i]->result = std::move(*stored);
        } else {
          duplicate[i] = true;
        }
        continue;
      }
      // This submit failed and the rest were not run: undo it alone, then go on from the next.
      const bool undecided = conn.last_sqlstate() == kUndecided;
      if (Status s = conn.Exec("ROLLBACK TO SAVEPOINT submit", "submit: rollback to savepoint");
          !s.ok()) {
        return fail_all(s);
      }
      if (undecided) {
        bool raced = false;
        group[i]->result = InsertDemo(conn, workspace_of, *group[i]->workspace, *group[i]->demo,
                                      *group[i]->client_request_id, now, &raced);
        if (!group[i]->result.ok() || group[i]->result->duplicate) {
          // Nothing of it stays (not even a structure it inserted).
          if (Status s = conn.Exec("ROLLBACK TO SAVEPOINT submit", "submit: rollback to savepoint");
              !s.ok()) {
            return fail_all(s);
          }
        }
      } else {
        group[i]->result = insert.status();
      }
      if (Status s = conn.Exec("RELEASE submit", "submit: release savepoint"); !s.ok()) {
        return fail_all(s);
      }
      next = i + 1;
      stopped = true;
      break;
    }
    if (stopped) continue;
    // Every submit ran: the COMMIT decides (a failed COMMIT has rolled back, or the connection
    // is gone; either way nothing is left to roll back).
    txn->Ended();
    if (const StatusOr<PgResult>& commit = run.results.back(); !commit.ok()) {
      for (size_t i = 0; i < group.size(); ++i) {
        if (group[i]->result.ok() || duplicate[i]) group[i]->result = commit.status();
      }
      return;
    }
    break;
  }
  for (size_t i = 0; i < group.size(); ++i) {
    if (duplicate[i]) {
      group[i]->result = EarlierSubmit(conn, workspace_of, *group[i]->client_request_id);
    }
  }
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
  const int64_t now = NowMs();
  std::vector<std::unique_ptr<AtOnce>> inserts;
  std::vector<size_t> item_of;  // the item of each insert
  // BEGIN and every insert in one pipeline: a round trip per kPipelineChunk statements rather
  // than one per demonstration.
  std::vector<PgStatement> statements = {{"BEGIN", {}, "begin transaction"}};
  for (size_t i = 0; i < items.size(); ++i) {
    if (!checks[i].ok()) {
      outcome.errors.emplace_back(items[i].line, checks[i]);
      continue;
    }
    inserts.push_back(
        std::make_unique<AtOnce>(*ws, items[i].demo, items[i].client_request_id, now));
    item_of.push_back(i);
    statements.push_back(inserts.back()->Statement());
  }
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  PgConnection::PipelineResult run = conn.Pipeline(statements);
  PgTransaction txn = PgTransaction::Begun(conn);
  if (run.failed == 0) return run.results[0].status();
  if (run.failed > 0) {
    // Inside the batch's transaction a failed statement cannot be taken back, so the rare race
    // kInsertAtOnce cannot decide fails the batch, which stores nothing, as UNAVAILABLE.
    const BatchItem& item = items[item_of[static_cast<size_t>(run.failed) - 1]];
    if (conn.last_sqlstate() == kUndecided) {
      return Status::Unavailable(line_of(item) +
                                 ": insert demonstration: another store inserted its structure "
                                 "at the same time; try again");
    }
    return run.results[static_cast<size_t>(run.failed)].status().WithContext(line_of(item));
  }
  // Duplicates stored nothing: their earlier ids, read in one more pipeline.
  std::vector<PgStatement> lookups;
  std::vector<size_t> looked_up;  // the item of each lookup
  for (size_t k = 0; k < inserts.size(); ++k) {
    const size_t i = item_of[k];
    if (std::optional<SubmitResult> stored = inserts[k]->Stored(*run.results[k + 1])) {
      outcome.ids[i] = stored->record.id;
      ++outcome.stored;
    } else {
      lookups.push_back({"SELECT id FROM demonstrations WHERE client_request_id = $1",
                         {PgParam::Text(items[i].client_request_id)},
                         "find client_request_id"});
      looked_up.push_back(i);
    }
  }
  if (!lookups.empty()) {
    PgConnection::PipelineResult found = conn.Pipeline(lookups);
    for (size_t j = 0; j < lookups.size(); ++j) {
      const BatchItem& item = items[looked_up[j]];
      if (!found.results[j].ok()) return found.results[j].status().WithContext(line_of(item));
      if (found.results[j]->rows() == 0) {
        return Status::Unavailable(line_of(item) +
                                   ": insert demonstration: lost a race; try again");
      }
      outcome.ids[looked_up[j]] = found.results[j]->row(0).Int(0);
      ++outcome.duplicates;
    }
  }
  RT_RETURN_IF_ERROR(txn.Commit());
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
