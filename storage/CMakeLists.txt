# The SQLite store: schema, migrations, queries. sqlite.h is internal to this folder.
add_library(rt_storage STATIC
  sqlite.cc
  store.cc
)
target_link_libraries(rt_storage PUBLIC rt_core SQLite::SQLite3)
robotteam_warnings(rt_storage)
