// What only the PostgreSQL backend has: connection errors, its schema checks, several stores on
// one database, and the server going away and coming back. The tests every backend passes are
// the StoreTest ones.
#include <gmock/gmock.h>

#include <thread>

#include "core/sha256.h"
#include "storage/postgres.h"
#include "storage/postgres_store.h"
#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class PostgresStoreTest : public StoreFixture {
 protected:
  Backend backend() const override { return Backend::kPostgres; }
};

TEST(PostgresConnectTest, AnUnreachableServerFailsAtOpenNamingTheHostAndTheReason) {
  // Nothing listens on port 1.
  StatusOr<std::unique_ptr<Store>> tcp =
      Store::Open("postgresql://robotteam@127.0.0.1:1/robotteam");
  EXPECT_EQ(tcp.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(tcp.status().message(),
              HasSubstr("connect to postgresql://robotteam@127.0.0.1:1/robotteam: connection to "
                        "server at \"127.0.0.1\", port 1 failed: Connection refused"));

  StatusOr<std::unique_ptr<Store>> socket =
      Store::Open("postgresql://robotteam@/robotteam?host=/nonexistent-robotteam-dir&port=5432");
  EXPECT_EQ(socket.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(socket.status().message(),
              HasSubstr("connection to server on socket "
                        "\"/nonexistent-robotteam-dir/.s.PGSQL.5432\" failed: No such file or "
                        "directory"));
}

TEST(PostgresConnectTest, APasswordNeverAppearsInAnError) {
  StatusOr<std::unique_ptr<Store>> s =
      Store::Open("postgresql://robotteam:hunter2@127.0.0.1:1/robotteam?password=hunter3");
  EXPECT_EQ(s.status().code(), StatusCode::kUnavailable);
  EXPECT_THAT(s.status().message(), Not(HasSubstr("hunter")));
  EXPECT_THAT(s.status().message(), HasSubstr("postgresql://robotteam:***@127.0.0.1:1/robotteam"));
  EXPECT_EQ(internal::RedactUri("postgres://u@h/db?sslmode=require&password=x&port=5"),
            "postgres://u@h/db?sslmode=require&password=***&port=5");
  EXPECT_EQ(internal::RedactUri("postgresql://u@h:5432/db"), "postgresql://u@h:5432/db");
}

TEST(PostgresConnectTest, SqlStatesMapToStatusCodes) {
  EXPECT_EQ(internal::CodeForSqlState("08006"), StatusCode::kUnavailable);
  EXPECT_EQ(internal::CodeForSqlState("57P01"), StatusCode::kUnavailable);
  EXPECT_EQ(internal::CodeForSqlState("40001"), StatusCode::kUnavailable);
  EXPECT_EQ(internal::CodeForSqlState("53100"), StatusCode::kResourceExhausted);
  EXPECT_EQ(internal::CodeForSqlState("XX001"), StatusCode::kDataLoss);
  EXPECT_EQ(internal::CodeForSqlState("42501"), StatusCode::kFailedPrecondition);
  EXPECT_EQ(internal::CodeForSqlState("23505"), StatusCode::kInternal);
  EXPECT_EQ(internal::CodeForSqlState(""), StatusCode::kUnavailable);
}

TEST_F(PostgresStoreTest, NewerSchemaVersionIsRefused) {
  store_.reset();
  RawExec("UPDATE robotteam_schema SET version = 99");
  EXPECT_EQ(Store::Open(location_).status(),
            Status::FailedPrecondition("database " + location_ +
                                       " has schema version 99; this build knows up to 1; upgrade "
                                       "robotteam"));
}

TEST_F(PostgresStoreTest, ADatabaseOfAnotherProgramIsRefusedAndLeftUntouched) {
  const std::string other = cluster_->CreateDatabase();
  ASSERT_EQ(robotteam::testing::PostgresCluster::Exec(other, "CREATE TABLE t (x INTEGER)"), "");
  EXPECT_EQ(Store::Open(other).status(),
            Status::FailedPrecondition("database " + other +
                                       " has tables but no robotteam schema version; it belongs "
                                       "to something else"));
  EXPECT_EQ(robotteam::testing::PostgresCluster::Exec(other, "SELECT * FROM robotteam_schema"),
            "ERROR:  relation \"robotteam_schema\" does not exist\nLINE 1: SELECT * FROM "
            "robotteam_schema\n                      ^\n");
  cluster_->DropDatabase(other);
}

TEST_F(PostgresStoreTest, MaxDbBytesIsRefused) {
  EXPECT_EQ(Store::Open(location_, {.max_db_bytes = 1 << 20}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(PostgresStoreTest, DatabaseBytesIsTheDatabasesSize) {
  StatusOr<int64_t> bytes = store_->DatabaseBytes();
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  EXPECT_GT(*bytes, 1 << 20);  // an empty PostgreSQL database is about 7 MB
}

// Two stores (as two demostore replicas) on one database: they migrate once between them, a
// request raced through both is stored once, and a model promoted through one is the other's
// production model.
TEST_F(PostgresStoreTest, TwoStoresOnOneDatabaseActAsOne) {
  store_.reset();
  const std::string fresh = cluster_->CreateDatabase();
  std::unique_ptr<Store> a, b;
  {
    StatusOr<std::unique_ptr<Store>> ra = Status::Internal("not run"), rb = ra.status();
    std::thread ta([&] { ra = Store::Open(fresh); });
    std::thread tb([&] { rb = Store::Open(fresh); });
    ta.join();
    tb.join();
    ASSERT_TRUE(ra.ok()) << ra.status().ToString();
    ASSERT_TRUE(rb.ok()) << rb.status().ToString();
    a = std::move(*ra);
    b = std::move(*rb);
  }

  constexpr int kRequests = 40;
  std::vector<int64_t> ids_a(kRequests), ids_b(kRequests);
  std::atomic<int> fresh_count{0};
  auto submit_all = [&](Store* store, std::vector<int64_t>* ids) {
    for (int i = 0; i < kRequests; ++i) {
      StatusOr<SubmitResult> r = store->SubmitDemonstration("default", MakeDemo(NthGrid(i % 7)),
                                                            "race-" + std::to_string(i));
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      (*ids)[i] = r->record.id;
      fresh_count += !r->duplicate;
    }
  };
  std::thread ta(submit_all, a.get(), &ids_a);
  std::thread tb(submit_all, b.get(), &ids_b);
  ta.join();
  tb.join();
  EXPECT_EQ(ids_a, ids_b);
  EXPECT_EQ(fresh_count.load(), kRequests);
  DemoFilter all;
  EXPECT_EQ(*b->CountDemonstrations(all), kRequests);
  StatusOr<PageResult<StructureRecord>> structures = a->ListStructures({}, Page{});
  ASSERT_TRUE(structures.ok());
  EXPECT_EQ(structures->total, 7);

  const std::string artifact = "weights";
  ModelRecord meta;
  meta.artifact_sha256 = Sha256Hex(artifact);
  StatusOr<ModelRecord> first = a->PutModel(meta, artifact, /*promote=*/true);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  StatusOr<ModelRecord> second = b->PutModel(meta, artifact, /*promote=*/false);
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->version, first->version + 1);
  EXPECT_EQ(b->GetProductionModel("default")->version, first->version);
  ASSERT_TRUE(b->PromoteModel(second->version).ok());
  EXPECT_EQ(a->GetProductionModel("default")->version, second->version);
  EXPECT_FALSE(a->GetModel(first->version)->production);
  a.reset();
  b.reset();
  cluster_->DropDatabase(fresh);
}

// The server stops mid-run: calls that need it are UNAVAILABLE naming what failed, nothing is
// half-written, and once it is back the same Store works again without a restart.
TEST(PostgresOutageTest, AServerGoneAwayIsUnavailableAndTheStoreRecoversWhenItReturns) {
  std::string error;
  std::unique_ptr<robotteam::testing::PostgresCluster> cluster =
      robotteam::testing::PostgresCluster::Start(&error);
  if (cluster == nullptr) GTEST_SKIP() << "PostgreSQL: " << error;
  const std::string uri = cluster->CreateDatabase();
  StatusOr<std::unique_ptr<Store>> store = Store::Open(uri);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  StatusOr<SubmitResult> before =
      (*store)->SubmitDemonstration("default", MakeDemo(NthGrid(1)), "before");
  ASSERT_TRUE(before.ok()) << before.status().ToString();

  ASSERT_TRUE(cluster->Halt());
  StatusOr<SubmitResult> during =
      (*store)->SubmitDemonstration("default", MakeDemo(NthGrid(2)), "during");
  EXPECT_EQ(during.status().code(), StatusCode::kUnavailable) << during.status().ToString();
  StatusOr<DemonstrationRecord> read = (*store)->GetDemonstration(before->record.id);
  EXPECT_EQ(read.status().code(), StatusCode::kUnavailable) << read.status().ToString();
  EXPECT_THAT(read.status().message(), HasSubstr("connect to " + uri));

  ASSERT_TRUE(cluster->Resume());
  StatusOr<SubmitResult> after =
      (*store)->SubmitDemonstration("default", MakeDemo(NthGrid(2)), "during");
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_FALSE(after->duplicate);  // the failed attempt left nothing behind
  DemoFilter all;
  EXPECT_EQ(*(*store)->CountDemonstrations(all), 2);
  EXPECT_EQ((*store)->GetDemonstration(before->record.id)->client_request_id, "before");
}

}  // namespace
}  // namespace robotteam::storage::testing
