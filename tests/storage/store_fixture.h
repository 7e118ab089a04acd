// Shared by the storage tests: a fresh temporary folder and Store per test, a settable clock,
// and builders of valid demonstrations.
#pragma once

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "core/demonstration.h"
#include "core/structure.h"
#include "core/workspace.h"
#include "storage/store.h"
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

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.path() + "/store.db";
    store_ = MustOpen();
  }

  std::unique_ptr<Store> MustOpen() {
    StoreOptions options;
    options.clock = [this] { return clock_ms_.load(); };
    StatusOr<std::unique_ptr<Store>> store = Store::Open(path_, std::move(options));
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

  // Runs SQL on the file through a separate raw connection (to tamper with it).
  void RawExec(const std::string& sql) {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
    char* error = nullptr;
    EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
        << (error ? error : "");
    sqlite3_free(error);
    sqlite3_close(db);
  }

  TempDir dir_;
  std::string path_;
  std::atomic<int64_t> clock_ms_{1'700'000'000'000};
  std::unique_ptr<Store> store_;
};

}  // namespace robotteam::storage::testing
