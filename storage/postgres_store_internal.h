// Internal to storage/postgres_*.cc: what the PostgreSQL store's files share (the pooled
// connection lease, the one page reader of the List calls, the loaders).
#pragma once

#include <algorithm>
#include <memory>
#include <optional>
#include <string_view>
#include <utility>

#include "storage/postgres.h"
#include "storage/postgres_store.h"
#include "storage/store_common.h"

namespace robotteam::storage {

class PostgresStore::Lease {
 public:
  Lease(PostgresStore* store, std::unique_ptr<internal::PgConnection> conn)
      : store_(store), conn_(std::move(conn)) {}
  ~Lease() {
    if (conn_ != nullptr) store_->Release(std::move(conn_));
  }
  Lease(Lease&& other) noexcept : store_(other.store_), conn_(std::move(other.conn_)) {}
  Lease& operator=(Lease&&) = delete;
  Lease(const Lease&) = delete;
  Lease& operator=(const Lease&) = delete;

  internal::PgConnection& conn() const { return *conn_; }

 private:
  PostgresStore* store_;
  std::unique_ptr<internal::PgConnection> conn_;
};

namespace internal {

// Rows read at a time by the scans (ForEachDemonstration, ComputeStatistics).
constexpr int64_t kScanPageRows = 500;

// The advisory lock (pg_advisory_xact_lock) of the model registry's writes, and of migrations.
constexpr int64_t kModelsLock = 0x726f626f74'01;  // "robot" 1
constexpr int64_t kMigrationLock = 0x726f626f74'02;

// The first column of the first row of a COUNT query (0 without rows).
StatusOr<int64_t> PgCountOf(PgConnection& conn, const Sql& sql, std::string_view op);
// The model record (no artifact) of `version`; NOT_FOUND "model version 7 not found".
StatusOr<ModelRecord> PgLoadModel(PgConnection& conn, int64_t version);
// The id of the structure with this grid in the workspace, inserting it if new (first label
// wins, also against another store inserting it at once); inside the caller's write transaction.
// `inserted` says whether this call created it.
StatusOr<int64_t> PgFindOrInsertStructure(PgConnection& conn, const std::string& workspace_id,
                                          const Structure& structure, const std::string& label,
                                          int64_t now_ms, bool* inserted);

// The List calls' page: in one snapshot on `conn`, the total of `count` and the rows of `select`
// (its WHERE already written) with `id_column` > page.after_id, ascending, each turned into an
// item by decode(const PgRow&) -> StatusOr<T>; id_of(const T&) gives the key of the next page.
template <typename T, typename Decode, typename IdOf>
StatusOr<PageResult<T>> PgReadPage(PgConnection& conn, const Sql& count, std::string_view count_op,
                                   Sql select, std::string_view id_column, const Page& page,
                                   std::string_view op, Decode decode, IdOf id_of) {
  StatusOr<PgTransaction> txn = PgTransaction::Begin(conn, PgTransaction::kSnapshot);
  if (!txn.ok()) return txn.status();
  StatusOr<int64_t> total = PgCountOf(conn, count, count_op);
  if (!total.ok()) return total.status();
  PageBuilder<T> builder(page);
  ((select += " AND ") += id_column) += " > ";
  select.Bind(std::max<int64_t>(page.after_id, 0));
  ((select += " ORDER BY ") += id_column) += " LIMIT ";
  select.Bind(builder.limit());
  StatusOr<PgResult> rows = conn.Query(select, op);
  if (!rows.ok()) return rows.status();
  std::optional<int64_t> last_id;
  for (int i = 0; i < rows->rows(); ++i) {
    if (!builder.WantsMore()) {
      builder.MarkMore(*last_id);
      break;
    }
    StatusOr<T> item = decode(rows->row(i));
    if (!item.ok()) return item.status();
    last_id = id_of(*item);
    builder.Add(std::move(*item));
  }
  RT_RETURN_IF_ERROR(txn->Commit());
  return builder.Finish(*total);
}

}  // namespace internal
}  // namespace robotteam::storage
