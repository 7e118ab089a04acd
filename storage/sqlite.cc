#include "storage/sqlite.h"

#include <utility>

namespace robotteam::storage::internal {

StatusCode CodeForSqlite(int rc) {
  switch (rc & 0xFF) {
    case SQLITE_OK:
    case SQLITE_ROW:
    case SQLITE_DONE:
      return StatusCode::kOk;
    case SQLITE_FULL:
    case SQLITE_NOMEM:
      return StatusCode::kResourceExhausted;
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return StatusCode::kUnavailable;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return StatusCode::kDataLoss;
    case SQLITE_CANTOPEN:
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return StatusCode::kFailedPrecondition;
    default:
      return StatusCode::kInternal;
  }
}

// A full database says which file: the operator must know which volume (or --max-db-bytes)
// to grow.
void NameFileIfFull(sqlite3* db, int rc, std::string* message) {
  if ((rc & 0xFF) != SQLITE_FULL || db == nullptr) return;
  const char* file = sqlite3_db_filename(db, "main");
  if (file == nullptr || *file == '\0') return;
  *message += " (database ";
  *message += file;
  *message += ")";
}

Status SqliteError(sqlite3* db, int rc, std::string_view op) {
  StatusCode code = CodeForSqlite(rc);
  if (code == StatusCode::kOk) code = StatusCode::kInternal;  // an unexpected ROW/DONE
  // sqlite3_errmsg describes the connection's most recent error, which is this one when rc came
  // from the call just made; fall back to the generic text for the code otherwise.
  const char* text = nullptr;
  if (db != nullptr && sqlite3_extended_errcode(db) == rc) text = sqlite3_errmsg(db);
  if (text == nullptr) text = sqlite3_errstr(rc);
  std::string message(op);
  message += ": ";
  message += text;
  NameFileIfFull(db, rc, &message);
  return Status(code, std::move(message));
}

// ---- Statement ----

Statement::~Statement() {
  if (stmt_ != nullptr && !borrowed_) sqlite3_finalize(stmt_);
}

Statement::Statement(Statement&& other) noexcept
    : stmt_(std::exchange(other.stmt_, nullptr)),
      op_(std::move(other.op_)),
      bind_error_(other.bind_error_),
      borrowed_(other.borrowed_) {}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    if (stmt_ != nullptr && !borrowed_) sqlite3_finalize(stmt_);
    stmt_ = std::exchange(other.stmt_, nullptr);
    op_ = std::move(other.op_);
    bind_error_ = other.bind_error_;
    borrowed_ = other.borrowed_;
  }
  return *this;
}

void Statement::Note(int rc) {
  if (rc != SQLITE_OK && bind_error_ == SQLITE_OK) bind_error_ = rc;
}

Statement& Statement::Bind(int index, int64_t value) {
  Note(sqlite3_bind_int64(stmt_, index, value));
  return *this;
}

Statement& Statement::Bind(int index, std::string_view text) {
  Note(sqlite3_bind_text64(stmt_, index, text.data(), text.size(), SQLITE_TRANSIENT, SQLITE_UTF8));
  return *this;
}

Statement& Statement::BindBlob(int index, std::string_view bytes) {
  if (bytes.empty()) {
    Note(sqlite3_bind_zeroblob(stmt_, index, 0));
  } else {
    Note(sqlite3_bind_blob64(stmt_, index, bytes.data(), bytes.size(), SQLITE_TRANSIENT));
  }
  return *this;
}

Statement& Statement::BindNull(int index) {
  Note(sqlite3_bind_null(stmt_, index));
  return *this;
}

StatusOr<bool> Statement::Step() {
  if (bind_error_ != SQLITE_OK) {
    return SqliteError(sqlite3_db_handle(stmt_), bind_error_, op_ + " (binding a value)");
  }
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return SqliteError(sqlite3_db_handle(stmt_), rc, op_);
}

Status Statement::Run() {
  for (;;) {
    StatusOr<bool> row = Step();
    if (!row.ok()) return row.status();
    if (!*row) return Status::Ok();
  }
}

void Statement::Reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
  bind_error_ = SQLITE_OK;
}

std::string_view Statement::Text(int col) const {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, col));
  const int n = sqlite3_column_bytes(stmt_, col);
  if (p == nullptr) return {};
  return {p, static_cast<size_t>(n)};
}

std::string_view Statement::Blob(int col) const {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, col));
  const int n = sqlite3_column_bytes(stmt_, col);
  if (p == nullptr) return {};
  return {p, static_cast<size_t>(n)};
}

// ---- Connection ----

StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& path, int flags) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    Status s = SqliteError(db, rc, "open " + path);
    sqlite3_close_v2(db);  // a handle is returned even on most failures
    return s;
  }
  sqlite3_extended_result_codes(db, 1);
  return std::unique_ptr<Connection>(new Connection(db));
}

Connection::~Connection() {
  // Finalize every cached statement before closing.
  for (auto& entry : cache_) {
    sqlite3_finalize(entry.second->stmt_);
    entry.second->stmt_ = nullptr;
  }
  cache_.clear();
  if (db_ != nullptr) sqlite3_close_v2(db_);
}

Status Connection::Exec(const char* sql, std::string_view op) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
  if (rc == SQLITE_OK) return Status::Ok();
  std::string message(op);
  message += ": ";
  message += error != nullptr ? error : sqlite3_errstr(rc);
  sqlite3_free(error);
  NameFileIfFull(db_, rc, &message);
  StatusCode code = CodeForSqlite(rc);
  if (code == StatusCode::kOk) code = StatusCode::kInternal;
  return Status(code, std::move(message));
}

StatusOr<Statement> Connection::Prepare(std::string_view sql, std::string_view op) {
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v2(db_, sql.data(), static_cast<int>(sql.size()), &stmt, nullptr);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    return SqliteError(db_, rc, std::string(op) + " (prepare)");
  }
  return Statement(stmt, std::string(op));
}

StatusOr<Connection::StatementLease> Connection::Cached(std::string_view sql, std::string_view op) {
  auto it = cache_.find(std::string(sql));
  if (it == cache_.end()) {
    sqlite3_stmt* stmt = nullptr;
    const int rc = sqlite3_prepare_v3(db_, sql.data(), static_cast<int>(sql.size()),
                                      SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
    if (rc != SQLITE_OK) {
      sqlite3_finalize(stmt);
      return SqliteError(db_, rc, std::string(op) + " (prepare)");
    }
    auto owned = std::make_unique<Statement>(stmt, std::string(op));
    owned->borrowed_ = true;  // finalized below, by the cache, not by the handle
    it = cache_.emplace(std::string(sql), std::move(owned)).first;
  }
  it->second->op_ = std::string(op);
  return StatementLease(it->second.get());
}

StatusOr<int64_t> Connection::QueryInt(const char* sql, std::string_view op) {
  StatusOr<Statement> stmt = Prepare(sql, op);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::Internal(std::string(op) + ": no row");
  return stmt->Int(0);
}

StatusOr<std::string> Connection::QueryText(const char* sql, std::string_view op) {
  StatusOr<Statement> stmt = Prepare(sql, op);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::Internal(std::string(op) + ": no row");
  return std::string(stmt->Text(0));
}

// ---- Transaction ----

StatusOr<Transaction> Transaction::Begin(Connection& conn, Kind kind) {
  RT_RETURN_IF_ERROR(
      conn.Exec(kind == kImmediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED",
                kind == kImmediate ? "begin write transaction" : "begin read transaction"));
  return Transaction(&conn);
}

Transaction::~Transaction() {
  // A failed COMMIT may leave the transaction open (BUSY) or roll it back itself (FULL, IOERR);
  // roll back only what is still open.
  if (conn_ != nullptr && sqlite3_get_autocommit(conn_->db()) == 0) {
    (void)conn_->Exec("ROLLBACK", "rollback");
  }
}

Status Transaction::Commit() {
  if (conn_ == nullptr) return Status::Internal("commit: no transaction");
  Status s = conn_->Exec("COMMIT", "commit");
  if (s.ok()) conn_ = nullptr;
  return s;
}

}  // namespace robotteam::storage::internal
