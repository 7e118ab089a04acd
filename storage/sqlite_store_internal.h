// Internal to storage/sqlite_*.cc: what the SQLite store's files share (statements from Sql, the
// read lease, the one page reader of the List calls, the model and structure loaders).
#pragma once

#include <algorithm>
#include <memory>
#include <optional>
#include <string_view>
#include <utility>

#include "storage/sqlite.h"
#include "storage/sqlite_store.h"
#include "storage/store_common.h"

namespace robotteam::storage {

class SqliteStore::ReadLease {
 public:
  ReadLease(SqliteStore* store, std::unique_ptr<internal::Connection> conn)
      : store_(store), conn_(std::move(conn)) {}
  ~ReadLease() {
    if (conn_ != nullptr) store_->ReleaseReader(std::move(conn_));
  }
  ReadLease(ReadLease&& other) noexcept : store_(other.store_), conn_(std::move(other.conn_)) {}
  ReadLease& operator=(ReadLease&&) = delete;
  ReadLease(const ReadLease&) = delete;
  ReadLease& operator=(const ReadLease&) = delete;

  internal::Connection& conn() const { return *conn_; }

 private:
  SqliteStore* store_;
  std::unique_ptr<internal::Connection> conn_;
};

namespace internal {

// A one-off statement of `sql` with its values bound.
StatusOr<Statement> PrepareSql(Connection& conn, const Sql& sql, std::string_view op);
// The first column of the first row of a COUNT query (0 without rows).
StatusOr<int64_t> CountOf(Connection& conn, const Sql& sql, std::string_view op);
// The model record (no artifact) of `version`; NOT_FOUND "model version 7 not found".
StatusOr<ModelRecord> LoadModel(Connection& conn, int64_t version);

// The id of the structure with this grid in the workspace, inserting it if new; inside the
// caller's write transaction. `structure` is valid and in the workspace's spec.
StatusOr<int64_t> FindOrInsertStructure(Connection& w, const std::string& workspace_id,
                                        const Structure& structure, const std::string& label,
                                        int64_t now_ms);

// The List calls' page: in one read transaction on `conn`, the total of `count` and the rows of
// `select` (its WHERE already written) with `id_column` > page.after_id, ascending, each turned
// into an item by decode(const Statement&) -> StatusOr<T>; id_of(const T&) gives the key of the
// next page.
template <typename T, typename Decode, typename IdOf>
StatusOr<PageResult<T>> ReadPage(Connection& conn, const Sql& count, std::string_view count_op,
                                 Sql select, std::string_view id_column, const Page& page,
                                 std::string_view op, Decode decode, IdOf id_of) {
  StatusOr<Transaction> txn = Transaction::Begin(conn, Transaction::kDeferred);
  if (!txn.ok()) return txn.status();
  StatusOr<int64_t> total = CountOf(conn, count, count_op);
  if (!total.ok()) return total.status();
  PageBuilder<T> builder(page);
  ((select += " AND ") += id_column) += " > ";
  select.Bind(std::max<int64_t>(page.after_id, 0));
  ((select += " ORDER BY ") += id_column) += " LIMIT ";
  select.Bind(builder.limit());
  StatusOr<Statement> stmt = PrepareSql(conn, select, op);
  if (!stmt.ok()) return stmt.status();
  std::optional<int64_t> last_id;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (!builder.WantsMore()) {
      builder.MarkMore(*last_id);
      break;
    }
    StatusOr<T> item = decode(*stmt);
    if (!item.ok()) return item.status();
    last_id = id_of(*item);
    builder.Add(std::move(*item));
  }
  return builder.Finish(*total);
}

}  // namespace internal
}  // namespace robotteam::storage
