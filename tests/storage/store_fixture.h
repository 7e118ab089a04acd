// Shared by the storage tests: a fresh Store per test on either backend (a SQLite file in a
// temporary folder, or a new database in the PostgreSQL test cluster), a settable clock, and
// builders of valid demonstrations.
//
// StoreTest is parameterised by the backend (INSTANTIATE_ROBOTTEAM_STORE_TEST(StoreTest) runs
// its TEST_Ps on both); on PostgreSQL it skips, with the reason, when no server is installed.
// SqliteStoreTest is the same fixture on SQLite alone, for what only SQLite has (files, PRAGMAs).
#pragma once

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <atomic>
#include <filesystem>
#include <memory>
#include <ostream>
#include <string>
#include <thread>
#include <vector>

#include "core/demonstration.h"
#include "core/structure.h"
#include "core/workspace.h"
#include "storage/sqlite_store.h"
#include "storage/store.h"
#include "tests/util/postgres_cluster.h"
#include "tests/util/temp_dir.h"

namespace robotteam::storage::testing {

using robotteam::testing::TempDir;

inline Structure MustParse(const WorkspaceSpec& spec, const std::string& grid) {
  StatusOr<Structure> s = Structure::Parse(spec, grid);
  EXPECT_TRUE(s.ok()) << grid << ": " << s.status().ToString();
  return s.ok() ? *s : Structure(spec);
}

// Every block in cell order: level by level, so always a valid order.
inline std::vector<Action> BottomUp(const Structure& s) {
  std::vector<Action> actions;
  for (int i = 0; i < s.spec().cell_count(); ++i) {
    if (std::optional<int> b = s.BlockAtIndex(i)) actions.push_back({s.spec().CellAt(i), *b});
  }
  return actions;
}

inline Demonstration MakeDemo(const std::string& grid, const std::string& demonstrator = "p01",
                              DemoSource source = DemoSource::kSimulator,
                              const WorkspaceSpec& spec = WorkspaceSpec::Default()) {
  Demonstration d;
  d.structure = MustParse(spec, grid);
  d.structure_id = "label-" + grid.substr(0, 5);
  d.demonstrator = demonstrator;
  d.source = source;
  d.actions = BottomUp(d.structure);
  return d;
}

// The i-th of 32767 distinct one-level structures of cubes (i in 0..32766): the bits of i + 1
// choose the level-0 cells.
inline std::string NthGrid(int i) {
  std::string grid;
  const int mask = i + 1;
  for (int cell = 0; cell < 15; ++cell) {
    if (cell > 0 && cell % 5 == 0) grid += '/';
    grid += (mask >> cell) & 1 ? 'x' : '.';
  }
  return grid;
}

enum class Backend { kSqlite, kPostgres };

inline void PrintTo(Backend b, std::ostream* os) {
  *os << (b == Backend::kSqlite ? "SQLite" : "PostgreSQL");
}

inline std::string BackendName(const ::testing::TestParamInfo<Backend>& info) {
  return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
}

class StoreFixture : public ::testing::Test {
 protected:
  virtual Backend backend() const = 0;

  void SetUp() override {
    if (backend() == Backend::kPostgres) {
      std::string skip;
      cluster_ = robotteam::testing::PostgresCluster::Shared(&skip);
      if (cluster_ == nullptr) GTEST_SKIP() << "PostgreSQL: " << skip;
      location_ = cluster_->CreateDatabase();
    } else {
      location_ = dir_.path() + "/store.db";
    }
    store_ = MustOpen();
  }
  void TearDown() override {
    store_.reset();
    if (cluster_ != nullptr) cluster_->DropDatabase(location_);
  }

  std::unique_ptr<Store> MustOpen() {
    StoreOptions options;
    options.clock = [this] { return clock_ms_.load(); };
    StatusOr<std::unique_ptr<Store>> store = Store::Open(location_, std::move(options));
    EXPECT_TRUE(store.ok()) << store.status().ToString();
    return store.ok() ? std::move(*store) : nullptr;
  }

  int64_t CountAll(const std::string& workspace = "default") {
    DemoFilter f;
    f.workspace_id = workspace;
    StatusOr<int64_t> n = store_->CountDemonstrations(f);
    EXPECT_TRUE(n.ok()) << n.status().ToString();
    return n.ok() ? *n : -1;
  }
  int64_t CountStructures(const std::string& workspace = "default") {
    StructureFilter f;
    f.workspace_id = workspace;
    StatusOr<PageResult<StructureRecord>> page = store_->ListStructures(f, Page{});
    EXPECT_TRUE(page.ok()) << page.status().ToString();
    return page.ok() ? page->total : -1;
  }

  // Runs SQL on the database through a separate raw connection (to tamper with it).
  void RawExec(const std::string& sql) {
    if (backend() == Backend::kPostgres) {
      EXPECT_EQ(robotteam::testing::PostgresCluster::Exec(location_, sql), "") << sql;
      return;
    }
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(location_.c_str(), &db), SQLITE_OK);
    char* error = nullptr;
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << (error ? error : "");
    sqlite3_free(error);
    sqlite3_close(db);
  }

  // A trigger that makes inserting a demonstration by `demonstrator` fail in the database
  // ("injected"), after anything else the same statement or transaction inserted.
  void FailInsertsOfDemonstrator(const std::string& demonstrator) {
    if (backend() == Backend::kPostgres) {
      RawExec("CREATE FUNCTION inject() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
              "IF NEW.demonstrator = '" + demonstrator +
              "' THEN RAISE EXCEPTION 'injected'; END IF; RETURN NEW; END $$;"
              "CREATE TRIGGER inject BEFORE INSERT ON demonstrations FOR EACH ROW "
              "EXECUTE FUNCTION inject()");
    } else {
      RawExec("CREATE TRIGGER inject BEFORE INSERT ON demonstrations WHEN NEW.demonstrator = '" +
              demonstrator + "' BEGIN SELECT RAISE(ABORT, 'injected'); END");
    }
  }

  // SQLite's integrity check on a SQLite store (PostgreSQL has no cheap equivalent).
  void ExpectIntact() {
    if (auto* sqlite = dynamic_cast<SqliteStore*>(store_.get())) {
      EXPECT_TRUE(sqlite->IntegrityCheck().ok());
    }
  }

  TempDir dir_;
  robotteam::testing::PostgresCluster* cluster_ = nullptr;
  std::string location_;  // the SQLite file or the PostgreSQL URI
  std::atomic<int64_t> clock_ms_{1'700'000'000'000};
  std::unique_ptr<Store> store_;
};

// On both backends.
class StoreTest : public StoreFixture, public ::testing::WithParamInterface<Backend> {
 protected:
  Backend backend() const override { return GetParam(); }
};

#define INSTANTIATE_ROBOTTEAM_STORE_TEST(fixture)                                                \
  INSTANTIATE_TEST_SUITE_P(Backends, fixture,                                                    \
                           ::testing::Values(::robotteam::storage::testing::Backend::kSqlite,    \
                                             ::robotteam::storage::testing::Backend::kPostgres), \
                           ::robotteam::storage::testing::BackendName)

// On SQLite alone.
class SqliteStoreTest : public StoreFixture {
 protected:
  Backend backend() const override { return Backend::kSqlite; }
  SqliteStore& sqlite() { return dynamic_cast<SqliteStore&>(*store_); }
};

}  // namespace robotteam::storage::testing
