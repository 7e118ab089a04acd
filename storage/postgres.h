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
// Constant text is prepared on its connection the first time it runs (parsed and planned once
// per connection, then executed by name), which the hot statements (a submit's insert) need:
// planning them was a good part of the server's CPU per submit. Sql built from fragments is
// not: its text varies with the filter, and a connection would collect a prepared statement for
// every variant. Pipeline sends several statements in one round trip.
//
// A PgConnection belongs to one thread at a time; the PostgresStore's pool sees to that.
#pragma once

#include <libpq-fe.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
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

// One statement of a pipeline: constant text with $n parameters (prepared, as Query's), its
// values and the operation its errors name.
struct PgStatement {
  std::string_view sql;
  std::vector<PgParam> params;
  std::string_view op;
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
  // Constant text with $n parameters, prepared on this connection the first time; rows in
  // binary.
  StatusOr<PgResult> Query(std::string_view sql, const std::vector<PgParam>& params,
                           std::string_view op);
  // Sql's '?' placeholders as $1, $2, ... with its values; not prepared.
  StatusOr<PgResult> Query(const Sql& sql, std::string_view op);

  // Sends the statements together (libpq's pipeline mode, a Sync after every kPipelineChunk of
  // them) and reads their results in order: one round trip per chunk instead of one per
  // statement. The server runs them in order; the first that fails stops the rest, which come
  // back as ABORTED "OP: not run: an earlier statement of its pipeline failed". Inside a
  // transaction that failure leaves the transaction aborted: roll it back, or back to a
  // savepoint, before anything else. A lost connection is the failure (UNAVAILABLE) of the
  // first statement not yet answered, and the connection is not reused.
  struct PipelineResult {
    std::vector<StatusOr<PgResult>> results;  // one per statement
    int failed = -1;                          // the statement that failed, or -1
  };
  static constexpr size_t kPipelineChunk = 256;
  PipelineResult Pipeline(const std::vector<PgStatement>& statements);

  // The connection is usable (not lost, not left mid-pipeline) and outside any transaction.
  bool Reusable() const;
  // The SQLSTATE of the last statement that failed ("" when it had none).
  const std::string& last_sqlstate() const { return last_sqlstate_; }

  // The connection was lost (the server went away or closed it).
  bool Lost() const { return PQstatus(conn_) != CONNECTION_OK; }

 private:
  explicit PgConnection(PGconn* conn) : conn_(conn) {}
  Status Error(const PGresult* res, std::string_view op);
  // The name of the statement prepared under `key` (PreparedKey's), null if none yet.
  const std::string* PreparedName(const std::string& key) const;
  // Sends one chunk of Pipeline's statements and reads its results into `out`.
  void PipelineChunk(const std::vector<PgStatement>& statements, size_t begin, size_t end,
                     PipelineResult* out);

  PGconn* conn_;
  std::string last_sqlstate_;
  // Prepared statements by their text and parameter types (a NULL has none, so the same text
  // with a NULL and with a value are two statements).
  std::unordered_map<std::string, std::string> prepared_;
  bool broken_ = false;  // a pipeline's results went out of step: not to be reused
};

// BEGIN ... COMMIT, rolled back on destruction unless committed.
class PgTransaction {
 public:
  // kWrite: READ COMMITTED, each statement sees what committed before it (the writes' ON
  // CONFLICT rules rely on it). kSnapshot: REPEATABLE READ READ ONLY, one snapshot for every
  // statement of a read call.
  enum Kind { kWrite, kSnapshot };
  static StatusOr<PgTransaction> Begin(PgConnection& conn, Kind kind);
  // The transaction a statement the caller sent (a pipeline's BEGIN) has begun on `conn`.
  static PgTransaction Begun(PgConnection& conn) { return PgTransaction(&conn); }
  ~PgTransaction();
  PgTransaction(PgTransaction&& o) noexcept : conn_(o.conn_) { o.conn_ = nullptr; }
  PgTransaction& operator=(PgTransaction&&) = delete;
  PgTransaction(const PgTransaction&) = delete;
  PgTransaction& operator=(const PgTransaction&) = delete;

  Status Commit();
  // The caller's own statement (a pipeline's COMMIT) ended the transaction, committed or not:
  // nothing is left to roll back.
  void Ended() { conn_ = nullptr; }

 private:
  explicit PgTransaction(PgConnection* conn) : conn_(conn) {}
  PgConnection* conn_;  // null once committed or rolled back
};

}  // namespace robotteam::storage::internal
