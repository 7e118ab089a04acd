// Opening, migrating and refusing databases; the connection settings.
#include <fstream>
#include <sstream>

#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_F(SqliteStoreTest, MaxDbBytesFailsWritesAsAFullDiskNamingTheFileAndReadsGoOn) {
  store_.reset();
  StatusOr<std::unique_ptr<SqliteStore>> small =
      SqliteStore::Open(location_, {.max_db_bytes = 128 << 10});
  ASSERT_TRUE(small.ok()) << small.status().ToString();
  Status full;
  int stored = 0;
  for (int i = 0; i < 5000 && full.ok(); ++i) {
    StatusOr<SubmitResult> r = (*small)->SubmitDemonstration("default", MakeDemo(NthGrid(i)), "");
    if (r.ok()) ++stored;
    full = r.status();
  }
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted) << full.ToString();
  EXPECT_THAT(full.message(), HasSubstr("database or disk is full (database " + location_ + ")"));
  EXPECT_GT(stored, 0);
  DemoFilter all;
  StatusOr<int64_t> n = (*small)->CountDemonstrations(all);
  ASSERT_TRUE(n.ok()) << n.status().ToString();
  EXPECT_EQ(*n, stored);
  EXPECT_TRUE((*small)->IntegrityCheck().ok());
  EXPECT_EQ(Store::Open(location_, {.max_db_bytes = -1}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_P(StoreTest, NewDatabaseHasTheBuiltInWorkspaces) {
  StatusOr<std::vector<WorkspaceRecord>> all = store_->ListWorkspaces();
  ASSERT_TRUE(all.ok()) << all.status().ToString();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, "default");
  EXPECT_EQ((*all)[0].spec, WorkspaceSpec::Default());
  EXPECT_EQ((*all)[1].id, "paper3");
  EXPECT_EQ((*all)[1].spec, WorkspaceSpec::PaperThreeTypes());
}

TEST_P(StoreTest, ReopenKeepsDataAndDoesNotMigrateAgain) {
  const Demonstration demo = MakeDemo("xxx../...../.....|o..../...../.....");
  StatusOr<SubmitResult> r = store_->SubmitDemonstration("default", demo, "req-1");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  store_.reset();

  store_ = MustOpen();
  ASSERT_NE(store_, nullptr);
  StatusOr<DemonstrationRecord> back = store_->GetDemonstration(r->record.id);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->demo, demo);
  EXPECT_EQ(CountAll(), 1);
  StatusOr<std::vector<WorkspaceRecord>> all = store_->ListWorkspaces();
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 2u);  // the built-ins were not inserted twice
  if (backend() == Backend::kSqlite) {
    StatusOr<SqliteStore::Settings> settings = dynamic_cast<SqliteStore&>(*store_).ReadSettings();
    ASSERT_TRUE(settings.ok());
    EXPECT_EQ(settings->schema_version, Store::kSchemaVersion);
  }
}

TEST_F(SqliteStoreTest, NewerSchemaVersionIsRefused) {
  store_.reset();
  RawExec("PRAGMA user_version = 99");
  StatusOr<std::unique_ptr<Store>> store = Store::Open(location_);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status(),
            Status::FailedPrecondition("database " + location_ +
                                       " has schema version 99; this build knows up to 1; "
                                       "upgrade robotteam"));
}

TEST_F(SqliteStoreTest, GarbageFileIsRefusedAndLeftUntouched) {
  const std::string garbage_path = dir_.path() + "/garbage.db";
  const std::string garbage(4096, 'g');
  std::ofstream(garbage_path, std::ios::binary) << garbage;
  StatusOr<std::unique_ptr<Store>> store = Store::Open(garbage_path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status(), Status::DataLoss("database " + garbage_path +
                                             " is not a SQLite database (file is not a database)"));
  EXPECT_EQ(ReadFile(garbage_path), garbage);
}

TEST_F(SqliteStoreTest, SqliteFileOfAnotherProgramIsRefused) {
  const std::string other = dir_.path() + "/other.db";
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(other.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t (x)", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  StatusOr<std::unique_ptr<Store>> store = Store::Open(other);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message(), HasSubstr("has tables but no robotteam schema version"));
}

TEST_F(SqliteStoreTest, PathsThatAreNotFilesAreRefused) {
  EXPECT_EQ(Store::Open("").status(),
            Status::InvalidArgument("database path: must name a file, got \"\""));
  EXPECT_EQ(Store::Open(":memory:").status().code(), StatusCode::kInvalidArgument);
  const std::string missing = dir_.path() + "/no/such/folder/x.db";
  EXPECT_EQ(Store::Open(missing).status(),
            Status::FailedPrecondition("open " + missing + ": unable to open database file"));
}

TEST_F(SqliteStoreTest, WalFullSyncForeignKeysAndBusyTimeoutAreOn) {
  StatusOr<SqliteStore::Settings> s = sqlite().ReadSettings();
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->journal_mode, "wal");
  EXPECT_TRUE(s->foreign_keys);
  EXPECT_EQ(s->synchronous, 2);  // FULL
  EXPECT_EQ(s->busy_timeout_ms, 5000);
  EXPECT_EQ(s->schema_version, Store::kSchemaVersion);

  // WAL is a property of the file: another connection sees it too.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(location_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &stmt, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0)), "wal");
  sqlite3_finalize(stmt);
  sqlite3_close(db);
}

TEST_F(SqliteStoreTest, IntegrityCheckIsOkOnAFreshAndAUsedDatabase) {
  EXPECT_TRUE(sqlite().IntegrityCheck().ok());
  ASSERT_TRUE(store_->SubmitDemonstration("default", MakeDemo("xx.../...../....."), "").ok());
  EXPECT_TRUE(sqlite().IntegrityCheck().ok());
}

TEST_P(StoreTest, WorkspaceCreateIsIdempotentAndRefusesADifferentSpec) {
  StatusOr<WorkspaceSpec> spec = WorkspaceSpec::Create(2, 2, 2, {{"CUBE", 'x'}, {"COMMA", ','}});
  ASSERT_TRUE(spec.ok());
  StatusOr<WorkspaceRecord> created = store_->CreateWorkspace({"small-2", *spec, "Small"});
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  StatusOr<WorkspaceRecord> again = store_->CreateWorkspace({"small-2", *spec, "Other name"});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->display_name, "Small");

  StatusOr<WorkspaceRecord> different =
      store_->CreateWorkspace({"small-2", WorkspaceSpec::Default(), ""});
  EXPECT_EQ(different.status(),
            Status::AlreadyExists("workspace \"small-2\" already exists with a different spec: " +
                                  spec->ToString()));
  EXPECT_EQ(store_->CreateWorkspace({"Bad_Id", *spec, ""}).status(),
            Status::InvalidArgument("workspace id \"Bad_Id\": must match [a-z0-9-]{1,40}"));
  EXPECT_EQ(store_->GetWorkspace("nope").status(),
            Status::NotFound("workspace \"nope\" not found"));

  // Read back from the file (not the cache): the ',' symbol survives the encoding.
  store_.reset();
  store_ = MustOpen();
  StatusOr<WorkspaceRecord> back = store_->GetWorkspace("small-2");
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->spec, *spec);
  EXPECT_EQ(back->display_name, "Small");
}

INSTANTIATE_ROBOTTEAM_STORE_TEST(StoreTest);

}  // namespace
}  // namespace robotteam::storage::testing
