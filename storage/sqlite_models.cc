// The SQLite store's model registry.
#include <sqlite3.h>

#include "core/sha256.h"
#include "storage/sqlite_store_internal.h"

namespace robotteam::storage {

using internal::Connection;
using internal::DemoWhere;
using internal::LoadModel;
using internal::PrepareSql;
using internal::Quoted;
using internal::Sql;
using internal::Statement;
using internal::Transaction;
using namespace internal;  // the shared checks, encodings and decoders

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

StatusOr<ModelRecord> SqliteStore::PutModel(const ModelRecord& meta, const std::string& artifact,
                                            bool promote) {
  StatusOr<WorkspaceRecord> ws = Workspace(meta.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<std::string> checked = CheckArtifact(meta, artifact);
  if (!checked.ok()) return checked.status();
  const std::string& sha = *checked;
  const auto size = static_cast<int64_t>(artifact.size());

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

StatusOr<ModelRecord> SqliteStore::GetModel(int64_t version) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return LoadModel(reader->conn(), version);
}

StatusOr<ModelRecord> SqliteStore::GetProductionModel(const std::string& workspace_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql sql(kModelColumns);
  (sql += " WHERE workspace_id = ").Bind(ws->id);
  sql += " AND production = 1";
  StatusOr<Statement> stmt = PrepareSql(reader->conn(), sql, "read production model");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no production model for workspace " + Quoted(ws->id));
  return DecodeModel(*stmt);
}

StatusOr<std::string> SqliteStore::ReadArtifact(int64_t version) {
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql sql("SELECT artifact, artifact_sha256 FROM models WHERE version = ");
  sql.Bind(version);
  StatusOr<Statement> stmt = PrepareSql(reader->conn(), sql, "read model artifact");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return ModelNotFound(version);
  std::string artifact(stmt->Blob(0));
  if (Sha256Hex(artifact) != stmt->Text(1)) {
    return Status::DataLoss("model version " + std::to_string(version) +
                            ": artifact checksum mismatch");
  }
  return artifact;
}

StatusOr<PageResult<ModelRecord>> SqliteStore::ListModels(const std::string& workspace_id,
                                                          const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<ReadLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  Sql count("SELECT COUNT(*) FROM models WHERE workspace_id = ");
  count.Bind(ws->id);
  Sql select(kModelColumns);
  (select += " WHERE workspace_id = ").Bind(ws->id);
  return internal::ReadPage<ModelRecord>(
      reader->conn(), count, "count models", std::move(select), "version", page, "list models",
      [](const Statement& row) { return StatusOr<ModelRecord>(DecodeModel(row)); },
      [](const ModelRecord& m) { return m.version; });
}

StatusOr<ModelRecord> SqliteStore::PromoteModel(int64_t version) {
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

}  // namespace robotteam::storage
