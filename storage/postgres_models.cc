// The PostgreSQL store's model registry. Its writes take one advisory lock (kModelsLock) for the
// length of their transaction, so uploads and promotions from several stores are serialised:
// the repeated-upload check and the one production model per workspace hold across them.
#include "core/sha256.h"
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

Status LockModels(PgConnection& conn) {
  return conn
      .Query("SELECT pg_advisory_xact_lock($1)", {PgParam::Int(kModelsLock)},
             "take the model registry lock")
      .status();
}

// Demotes the workspace's production model, if any, and promotes `version`; inside the caller's
// write transaction.
Status SetProduction(PgConnection& conn, const std::string& workspace_id, int64_t version,
                     int64_t now_ms) {
  RT_RETURN_IF_ERROR(
      conn.Query("UPDATE models SET production = 0 WHERE workspace_id = $1 AND production = 1",
                 {PgParam::Text(workspace_id)}, "demote model")
          .status());
  return conn
      .Query("UPDATE models SET production = 1, promote_time_ms = $1 WHERE version = $2",
             {PgParam::Int(now_ms), PgParam::Int(version)}, "promote model")
      .status();
}

}  // namespace

StatusOr<ModelRecord> PostgresStore::PutModel(const ModelRecord& meta, const std::string& artifact,
                                              bool promote) {
  StatusOr<WorkspaceRecord> ws = Workspace(meta.workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<std::string> checked = CheckArtifact(meta, artifact);
  if (!checked.ok()) return checked.status();
  const std::string& sha = *checked;
  const auto size = static_cast<int64_t>(artifact.size());

  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  RT_RETURN_IF_ERROR(LockModels(conn));
  const int64_t now = NowMs();
  if (!meta.training_job.empty()) {
    StatusOr<PgResult> earlier = conn.Query(
        "SELECT version FROM models WHERE training_job = $1 AND artifact_sha256 = $2 "
        "ORDER BY version LIMIT 1",
        {PgParam::Text(meta.training_job), PgParam::Text(sha)}, "find repeated model upload");
    if (!earlier.ok()) return earlier.status();
    if (earlier->rows() > 0) {
      const int64_t version = earlier->row(0).Int(0);
      StatusOr<ModelRecord> model = PgLoadModel(conn, version);
      if (!model.ok()) return model.status();
      if (promote && !model->production) {
        RT_RETURN_IF_ERROR(SetProduction(conn, model->workspace_id, version, now));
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
  StatusOr<PgResult> insert = conn.Query(
      "INSERT INTO models (workspace_id, create_time_ms, training_job, metrics, architecture, "
      "artifact_size, artifact_sha256, production, promote_time_ms, artifact) "
      "VALUES ($1, $2, $3, $4, $5, $6, $7, 0, 0, $8) RETURNING version",
      {PgParam::Text(record.workspace_id), PgParam::Int(record.create_time_ms),
       PgParam::Text(record.training_job), PgParam::Bytes(record.metrics),
       PgParam::Bytes(record.architecture), PgParam::Int(record.artifact_size),
       PgParam::Text(record.artifact_sha256), PgParam::Bytes(artifact)},
      "insert model");
  if (!insert.ok()) return insert.status();
  record.version = insert->row(0).Int(0);
  if (promote) {
    RT_RETURN_IF_ERROR(SetProduction(conn, record.workspace_id, record.version, now));
    record.production = true;
    record.promote_time_ms = now;
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return record;
}

StatusOr<ModelRecord> PostgresStore::GetModel(int64_t version) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  return PgLoadModel(lease->conn(), version);
}

StatusOr<ModelRecord> PostgresStore::GetProductionModel(const std::string& workspace_id) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  Sql sql(kModelColumns);
  (sql += " WHERE workspace_id = ").Bind(ws->id);
  sql += " AND production = 1";
  StatusOr<PgResult> r = lease->conn().Query(sql, "read production model");
  if (!r.ok()) return r.status();
  if (r->rows() == 0)
    return Status::NotFound("no production model for workspace " + Quoted(ws->id));
  return DecodeModel(r->row(0));
}

StatusOr<std::string> PostgresStore::ReadArtifact(int64_t version) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  StatusOr<PgResult> r =
      lease->conn().Query("SELECT artifact, artifact_sha256 FROM models WHERE version = $1",
                          {PgParam::Int(version)}, "read model artifact");
  if (!r.ok()) return r.status();
  if (r->rows() == 0) return ModelNotFound(version);
  std::string artifact(r->row(0).Blob(0));
  if (Sha256Hex(artifact) != r->row(0).Text(1)) {
    return Status::DataLoss("model version " + std::to_string(version) +
                            ": artifact checksum mismatch");
  }
  return artifact;
}

StatusOr<PageResult<ModelRecord>> PostgresStore::ListModels(const std::string& workspace_id,
                                                            const Page& page) {
  StatusOr<WorkspaceRecord> ws = Workspace(workspace_id);
  if (!ws.ok()) return ws.status();
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  Sql count("SELECT COUNT(*) FROM models WHERE workspace_id = ");
  count.Bind(ws->id);
  Sql select(kModelColumns);
  (select += " WHERE workspace_id = ").Bind(ws->id);
  return PgReadPage<ModelRecord>(
      lease->conn(), count, "count models", std::move(select), "version", page, "list models",
      [](const PgRow& row) { return StatusOr<ModelRecord>(DecodeModel(row)); },
      [](const ModelRecord& m) { return m.version; });
}

StatusOr<ModelRecord> PostgresStore::PromoteModel(int64_t version) {
  StatusOr<Lease> lease = Acquire();
  if (!lease.ok()) return lease.status();
  PgConnection& conn = lease->conn();
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kWrite);
  if (!txn.ok()) return txn.status();
  RT_RETURN_IF_ERROR(LockModels(conn));
  StatusOr<ModelRecord> model = PgLoadModel(conn, version);
  if (!model.ok()) return model.status();
  if (model->production) return model;  // already: nothing to change
  const int64_t now = NowMs();
  RT_RETURN_IF_ERROR(SetProduction(conn, model->workspace_id, version, now));
  RT_RETURN_IF_ERROR(txn->Commit());
  model->production = true;
  model->promote_time_ms = now;
  return model;
}

}  // namespace robotteam::storage
