// Internal to storage/: thin RAII wrappers over the SQLite C API. Not for use outside storage/.
//
//   StatusOr<std::unique_ptr<Connection>> db = Connection::Open(path, SQLITE_OPEN_READWRITE);
//   StatusOr<Transaction> txn = Transaction::Begin(**db, Transaction::kImmediate);
//   StatusOr<Connection::StatementLease> insert =
//       (*db)->Cached("INSERT INTO t (a, b) VALUES (?, ?)", "insert t");   // prepared once
//   (*insert)->Bind(1, int64_t{7}).Bind(2, "text");
//   RT_RETURN_IF_ERROR((*insert)->Run());                   // reset when the lease goes away
//   RT_RETURN_IF_ERROR(txn->Commit());
//
// Values only ever reach SQL through Bind; statements are constant text (or built from constant
// fragments and '?' placeholders). Errors become Status with the operation named:
// "insert demonstration: database or disk is full" (see CodeForSqlite for the codes).
//
// A Connection, and its statements, belong to one thread at a time; the Store's mutex and
// connection pool see to that.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>

#include "core/status.h"

namespace robotteam::storage::internal {

// SQLITE_FULL and NOMEM -> RESOURCE_EXHAUSTED; BUSY and LOCKED (after the busy timeout) ->
// UNAVAILABLE; CORRUPT and NOTADB -> DATA_LOSS; CANTOPEN, READONLY and PERM -> FAILED_PRECONDITION
// (the file or its folder needs fixing); everything else INTERNAL. Uses the primary code.
StatusCode CodeForSqlite(int rc);

// "op: <sqlite's message>" with the code above. `db` may be null (then sqlite3_errstr(rc)).
Status SqliteError(sqlite3* db, int rc, std::string_view op);

// A prepared statement. Owning (finalized on destruction) or borrowed from a Connection's cache
// (then it is reset and its bindings cleared when the Borrowed handle goes away).
class Statement {
 public:
  Statement() = default;
  Statement(sqlite3_stmt* stmt, std::string op) : stmt_(stmt), op_(std::move(op)) {}
  ~Statement();
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Parameters are 1-based. A failed bind is remembered and returned by the next Step/Run.
  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, int value) { return Bind(index, static_cast<int64_t>(value)); }
  Statement& Bind(int index, std::string_view text);  // TEXT (copied)
  Statement& Bind(int index, const char* text) { return Bind(index, std::string_view(text)); }
  Statement& Bind(int index, const std::string& text) {
    return Bind(index, std::string_view(text));
  }
  Statement& BindBlob(int index, std::string_view bytes);  // BLOB (copied), empty is a 0-byte blob
  Statement& BindNull(int index);

  // Steps once: true when a row is available, false when done; an error otherwise.
  StatusOr<bool> Step();
  // Steps to completion, ignoring rows.
  Status Run();
  // Resets to run again and clears the bindings.
  void Reset();

  // Column accessors for the current row (0-based). Text and Blob views are valid until the next
  // Step, Reset or destruction.
  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Double(int col) const { return sqlite3_column_double(stmt_, col); }
  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  std::string_view Text(int col) const;
  std::string_view Blob(int col) const;

  const std::string& op() const { return op_; }
  sqlite3_stmt* get() const { return stmt_; }

 private:
  friend class Connection;
  void Note(int rc);

  sqlite3_stmt* stmt_ = nullptr;
  std::string op_;
  int bind_error_ = SQLITE_OK;
  bool borrowed_ = false;  // owned by a Connection's cache: reset, never finalize
};

class Connection {
 public:
  // Opens `path` with `flags` (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, or
  // SQLITE_OPEN_READONLY); SQLITE_OPEN_NOMUTEX is added (one thread at a time). Extended result
  // codes on. Errors: "open /path: unable to open database file".
  static StatusOr<std::unique_ptr<Connection>> Open(const std::string& path, int flags);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  sqlite3* db() const { return db_; }

  // Runs constant SQL without values (schema, pragmas, BEGIN/COMMIT). Several statements allowed.
  Status Exec(const char* sql, std::string_view op);
  // Prepares a one-off statement (finalized when the result goes away).
  StatusOr<Statement> Prepare(std::string_view sql, std::string_view op);

  // A statement prepared once per connection and kept (for the hot, constant statements). The
  // pointer stays valid for the connection's life; StatementLease resets it after use.
  class StatementLease {
   public:
    explicit StatementLease(Statement* s) : s_(s) {}
    ~StatementLease() {
      if (s_ != nullptr) s_->Reset();
    }
    StatementLease(StatementLease&& o) noexcept : s_(o.s_) { o.s_ = nullptr; }
    StatementLease& operator=(StatementLease&&) = delete;
    StatementLease(const StatementLease&) = delete;
    StatementLease& operator=(const StatementLease&) = delete;
    Statement* operator->() const { return s_; }
    Statement& operator*() const { return *s_; }

   private:
    Statement* s_;
  };
  StatusOr<StatementLease> Cached(std::string_view sql, std::string_view op);

  // A single-row, single-column query of constant SQL (PRAGMA user_version, COUNT(*)).
  StatusOr<int64_t> QueryInt(const char* sql, std::string_view op);
  StatusOr<std::string> QueryText(const char* sql, std::string_view op);

  // Rows changed by the last INSERT/UPDATE/DELETE, and the last inserted rowid.
  int64_t Changes() const { return sqlite3_changes64(db_); }
  int64_t LastInsertRowid() const { return sqlite3_last_insert_rowid(db_); }

 private:
  explicit Connection(sqlite3* db) : db_(db) {}

  sqlite3* db_;
  std::unordered_map<std::string, std::unique_ptr<Statement>> cache_;  // by SQL text
};

// BEGIN ... COMMIT, rolled back on destruction unless committed.
class Transaction {
 public:
  enum Kind { kDeferred, kImmediate };
  // kImmediate takes the write lock at once (waiting up to the busy timeout): what every write
  // uses, so that a transaction never has to upgrade a read lock (which could fail with BUSY).
  // kDeferred is a read snapshot from the first read on.
  static StatusOr<Transaction> Begin(Connection& conn, Kind kind);
  ~Transaction();
  Transaction(Transaction&& other) noexcept : conn_(other.conn_) { other.conn_ = nullptr; }
  Transaction& operator=(Transaction&&) = delete;
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  Status Commit();

 private:
  explicit Transaction(Connection* conn) : conn_(conn) {}
  Connection* conn_;  // null once committed or rolled back
};

}  // namespace robotteam::storage::internal
