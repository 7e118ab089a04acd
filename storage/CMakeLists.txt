# The store: one interface (store.h), a SQLite backend (sqlite_*.cc) and a PostgreSQL backend
# (postgres_*.cc, Debian's libpq), with what both share in store_common.{h,cc}. sqlite.h,
# postgres.h and the *_internal.h headers are internal to this folder.
find_package(PostgreSQL REQUIRED)
add_library(rt_storage STATIC
  postgres.cc
  postgres_store.cc
  postgres_demonstrations.cc
  postgres_models.cc
  sqlite.cc
  sqlite_store.cc
  sqlite_structures.cc
  sqlite_demonstrations.cc
  sqlite_models.cc
  store.cc
  store_common.cc
)
target_link_libraries(rt_storage PUBLIC rt_core SQLite::SQLite3 PRIVATE PostgreSQL::PostgreSQL)
robotteam_warnings(rt_storage)
