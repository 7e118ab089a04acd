#include "storage/store.h"

#include "storage/postgres_store.h"
#include "storage/sqlite_store.h"

namespace robotteam::storage {

bool Store::IsPostgresUri(const std::string& db) {
  return db.starts_with("postgresql://") || db.starts_with("postgres://");
}

StatusOr<std::unique_ptr<Store>> Store::Open(const std::string& db, StoreOptions options) {
  if (IsPostgresUri(db)) {
    StatusOr<std::unique_ptr<PostgresStore>> store = PostgresStore::Open(db, std::move(options));
    if (!store.ok()) return store.status();
    return std::unique_ptr<Store>(std::move(*store));
  }
  StatusOr<std::unique_ptr<SqliteStore>> store = SqliteStore::Open(db, std::move(options));
  if (!store.ok()) return store.status();
  return std::unique_ptr<Store>(std::move(*store));
}

}  // namespace robotteam::storage
