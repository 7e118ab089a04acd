// Internal to storage/: thin RAII wrappers over libpq. Not for use outside storage/.
//
//   StatusOr<std::unique_ptr<PgConnection>> db = PgConnection::Connect(uri);
//   StatusOr<PgTransaction> txn = PgTransaction::Begin(**db, PgTransaction::kWrite);
//   StatusOr<PgResult> r = (*db)->Query("INSERT INTO t (a, b) VALUES ($1, $2) RETURNING id",
//                                       {PgParam::Int(7), PgParam::Text("x")}, "insert t");
//   int64_t id = r->row(0).Int(0);
//   RT_RETURN_IF_ERROR(txn->Commit());
//
// Values only ever reach SQL as parameters, sent in binary with their types (BIGINT, TEXT,
// BYTEA); results come back in binary too, so bytes are never escaped. Statements are constant
// text (or Sql built from constant fragments, its '?' renumbered $1, $2, ...). Errors become
// Status with the operation named (CodeForSqlState has the codes).
//
// A PgConnection belongs to one thread at a time; the PostgresStore's pool sees to that.
#pragma once

#include <libpq-fe.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "storage/store_common.h"

namespace robotteam::storage::internal {

// Class 08 (connection), 57P01..57P03 (the server shutting down or starting) -> UNAVAILABLE, as
// are 40001 and 40P01 (a serialization failure or deadlock: try again); 53xxx (disk full, out of
// memory, too many connections) -> RESOURCE_EXHAUSTED; XX001/XX002 (corrupt data) -> DATA_LOSS;
// 42501 (privileges) -> FAILED_PRECONDITION; everything else INTERNAL.
StatusCode CodeForSqlState(std::string_view sqlstate);

// The URI with any password replaced by "***", for messages and logs.
std::string RedactUri(std::string_view uri);

struct PgParam {
  enum Kind { kInt, kText, kBytes, kNull };
  Kind kind = kNull;
  int64_t number = 0;
  std::string_view bytes;  // must outlive the query

  static PgParam Int(int64_t n) { return {kInt, n, {}}; }
  static PgParam Text(std::string_view s) { return {kText, 0, s}; }
  static PgParam Bytes(std::string_view s) { return {kBytes, 0, s}; }
  static PgParam Null() { return {kNull, 0, {}}; }
};

// One row of a binary result. Views are valid while the PgResult lives.
class PgRow {
 public:
  PgRow(const PGresult* res, int row) : res_(res), row_(row) {}
  // BIGINT, INTEGER, SMALLINT or BOOLEAN; 0 for NULL.
  int64_t Int(int col) const;
  std::string_view Text(int col) const;  // "" for NULL
  std::string_view Blob(int col) const { return Text(col); }
  bool IsNull(int col) const { return PQgetisnull(res_, row_, col) != 0; }

 private:
  const PGresult* res_;
  int row_;
};

class PgResult {
 public:
  explicit PgResult(PGresult* res) : res_(res) {}
  ~PgResult() { PQclear(res_); }
  PgResult(PgResult&& o) noexcept : res_(o.res_) { o.res_ = nullptr; }
  PgResult& operator=(PgResult&& o) noexcept {
    if (this != &o) {
      PQclear(res_);
      res_ = o.res_;
      o.res_ = nullptr;
    }
    return *this;
  }
  PgResult(const PgResult&) = delete;
  PgResult& operator=(const PgResult&) = delete;

  int rows() const { return PQntuples(res_); }
  PgRow row(int i) const { return PgRow(res_, i); }

 private:
  PGresult* res_;
};

class PgConnection {
 public:
  // Connects (5 s connect_timeout unless the URI sets one). UNAVAILABLE "connect to
  // postgresql://u@h:5432/db: connection to server at "h" (10.0.0.5), port 5432 failed:
  // Connection refused" with libpq's reason.
  static StatusOr<std::unique_ptr<PgConnection>> Connect(const std::string& uri);
  ~PgConnection() { PQfinish(conn_); }
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  // Constant SQL without values (schema, BEGIN/COMMIT); several statements allowed.
  Status Exec(std::string_view sql, std::string_view op);
  // A statement with $n parameters; rows in binary.
  StatusOr<PgResult> Query(std::string_view sql, const std::vector<PgParam>& params,
                           std::string_view op);
  // Sql's '?' placeholders as $1, $2, ... with its values.
  StatusOr<PgResult> Query(const Sql& sql, std::string_view op);

  // The connection is usable (not lost) and outside any transaction.
  bool Reusable() const;
  // The SQLSTATE of the last statement that failed ("" when it had none).
  const std::string& last_sqlstate() const { return last_sqlstate_; }

  // The connection was lost (the server went away or closed it).
  bool Lost() const { return PQstatus(conn_) != CONNECTION_OK; }

 private:
  explicit PgConnection(PGconn* conn) : conn_(conn) {}
  Status Error(const PGresult* res, std::string_view op);

  PGconn* conn_;
  std::string last_sqlstate_;
};

// BEGIN ... COMMIT, rolled back on destruction unless committed.
class PgTransaction {
 public:
  // kWrite: READ COMMITTED, each statement sees what committed before it (the writes' ON
  // CONFLICT rules rely on it). kSnapshot: REPEATABLE READ READ ONLY, one snapshot for every
  // statement of a read call.
  enum Kind { kWrite, kSnapshot };
  static StatusOr<PgTransaction> Begin(PgConnection& conn, Kind kind);
  ~PgTransaction();
  PgTransaction(PgTransaction&& o) noexcept : conn_(o.conn_) { o.conn_ = nullptr; }
  PgTransaction& operator=(PgTransaction&&) = delete;
  PgTransaction(const PgTransaction&) = delete;
  PgTransaction& operator=(const PgTransaction&) = delete;

  Status Commit();

 private:
  explicit PgTransaction(PgConnection* conn) : conn_(conn) {}
  PgConnection* conn_;  // null once committed or rolled back
};

}  // namespace robotteam::storage::internal
