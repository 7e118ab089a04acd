// The internal SQLite wrappers: error translation, transactions, bind errors.
#include "storage/sqlite.h"
#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using internal::CodeForSqlite;
using internal::Connection;
using internal::SqliteError;
using internal::Statement;
using internal::Transaction;

TEST(SqliteErrorTest, CodesMapToStatusCodesWithTheOperationNamed) {
  EXPECT_EQ(SqliteError(nullptr, SQLITE_FULL, "insert demonstration"),
            Status::ResourceExhausted("insert demonstration: database or disk is full"));
  EXPECT_EQ(CodeForSqlite(SQLITE_BUSY), StatusCode::kUnavailable);
  EXPECT_EQ(CodeForSqlite(SQLITE_BUSY_SNAPSHOT), StatusCode::kUnavailable);  // extended codes too
  EXPECT_EQ(CodeForSqlite(SQLITE_LOCKED), StatusCode::kUnavailable);
  EXPECT_EQ(CodeForSqlite(SQLITE_CORRUPT), StatusCode::kDataLoss);
  EXPECT_EQ(CodeForSqlite(SQLITE_NOTADB), StatusCode::kDataLoss);
  EXPECT_EQ(CodeForSqlite(SQLITE_CANTOPEN), StatusCode::kFailedPrecondition);
  EXPECT_EQ(CodeForSqlite(SQLITE_CONSTRAINT_UNIQUE), StatusCode::kInternal);
  EXPECT_EQ(CodeForSqlite(SQLITE_IOERR_FSYNC), StatusCode::kInternal);
}

class SqliteWrapperTest : public ::testing::Test {
 protected:
  void SetUp() override {
    StatusOr<std::unique_ptr<Connection>> c =
        Connection::Open(dir_.path() + "/raw.db", SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    conn_ = std::move(*c);
    ASSERT_TRUE(conn_->Exec("CREATE TABLE t (x INTEGER UNIQUE)", "create").ok());
  }
  int64_t Rows() { return *conn_->QueryInt("SELECT COUNT(*) FROM t", "count"); }

  TempDir dir_;
  std::unique_ptr<Connection> conn_;
};

TEST_F(SqliteWrapperTest, TransactionRollsBackUnlessCommitted) {
  {
    StatusOr<Transaction> txn = Transaction::Begin(*conn_, Transaction::kImmediate);
    ASSERT_TRUE(txn.ok());
    ASSERT_TRUE(conn_->Exec("INSERT INTO t VALUES (1)", "insert").ok());
  }
  EXPECT_EQ(Rows(), 0);
  {
    StatusOr<Transaction> txn = Transaction::Begin(*conn_, Transaction::kImmediate);
    ASSERT_TRUE(txn.ok());
    ASSERT_TRUE(conn_->Exec("INSERT INTO t VALUES (1)", "insert").ok());
    ASSERT_TRUE(txn->Commit().ok());
  }
  EXPECT_EQ(Rows(), 1);
}

TEST_F(SqliteWrapperTest, StatementErrorsNameTheOperation) {
  StatusOr<Connection::StatementLease> insert =
      conn_->Cached("INSERT INTO t VALUES (?)", "insert row");
  ASSERT_TRUE(insert.ok());
  (*insert)->Bind(1, int64_t{5});
  ASSERT_TRUE((*insert)->Run().ok());
  (*insert)->Reset();
  (*insert)->Bind(1, int64_t{5});
  EXPECT_EQ((*insert)->Run(), Status::Internal("insert row: UNIQUE constraint failed: t.x"));
  (*insert)->Reset();
  (*insert)->Bind(2, int64_t{6});  // no such parameter: reported by the next step
  EXPECT_EQ((*insert)->Run(),
            Status::Internal("insert row (binding a value): column index out of range"));
  EXPECT_EQ(conn_->Prepare("SELEKT 1", "typo").status().code(), StatusCode::kInternal);
  EXPECT_THAT(conn_->Prepare("SELEKT 1", "typo").status().message(),
              ::testing::StartsWith("typo (prepare): near \"SELEKT\": syntax error"));
}

TEST_P(StoreTest, ConcurrentRetriesOfOneRequestStoreItOnce) {
  constexpr int kThreads = 4;
  constexpr int kRequests = 100;
  std::vector<std::vector<SubmitResult>> results(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kRequests; ++i) {
        StatusOr<SubmitResult> r = store_->SubmitDemonstration("default", MakeDemo(NthGrid(i)),
                                                               "retry-" + std::to_string(i));
        EXPECT_TRUE(r.ok()) << r.status().ToString();
        if (r.ok()) results[static_cast<size_t>(t)].push_back(*r);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(CountAll(), kRequests);
  for (int i = 0; i < kRequests; ++i) {
    int fresh = 0;
    for (int t = 0; t < kThreads; ++t) {
      const SubmitResult& r = results[static_cast<size_t>(t)].at(static_cast<size_t>(i));
      EXPECT_EQ(r.record.id, results[0][static_cast<size_t>(i)].record.id);
      EXPECT_EQ(r.record.client_request_id, "retry-" + std::to_string(i));
      if (!r.duplicate) ++fresh;
    }
    EXPECT_EQ(fresh, 1) << "request " << i;
  }
}

// A trigger makes inserting a demonstration fail after its structure was inserted: every path
// must then leave nothing behind, and in a group commit only the failing submit fails.
TEST_P(StoreTest, AFailedInsertLeavesNothingBehind) {
  FailInsertsOfDemonstrator("bad");
  const Demonstration bad = MakeDemo(NthGrid(1000), "bad");
  EXPECT_EQ(store_->SubmitDemonstration("default", bad, "").status(),
            Status::Internal("insert demonstration: injected"));
  StatusOr<Store::BatchOutcome> batch =
      store_->SubmitBatch("default", {{MakeDemo(NthGrid(1)), "", 1}, {bad, "", 2}}, false);
  EXPECT_EQ(batch.status(), Status::Internal("line 2: insert demonstration: injected"));
  EXPECT_EQ(CountAll(), 0);
  EXPECT_EQ(CountStructures(), 0);

  constexpr int kThreads = 4;
  constexpr int kEach = 50;
  std::atomic<int> good_ok{0}, bad_failed{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kEach; ++i) {
        const bool is_bad = i % 5 == 0;
        const int n = t * kEach + i;
        const Demonstration d =
            is_bad ? MakeDemo(NthGrid(2000 + n), "bad") : MakeDemo(NthGrid(n % 10), "good");
        StatusOr<SubmitResult> r = store_->SubmitDemonstration("default", d, "");
        if (is_bad) {
          EXPECT_EQ(r.status(), Status::Internal("insert demonstration: injected"));
          bad_failed += !r.ok();
        } else {
          EXPECT_TRUE(r.ok()) << r.status().ToString();
          good_ok += r.ok();
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(good_ok.load(), kThreads * kEach * 4 / 5);
  EXPECT_EQ(bad_failed.load(), kThreads * kEach / 5);
  EXPECT_EQ(CountAll(), good_ok.load());
  // The good ones use NthGrid(n % 10) with n % 5 != 0: 8 grids; none of the bad ones stayed.
  EXPECT_EQ(CountStructures(), 8);
  ExpectIntact();
}

}  // namespace
}  // namespace robotteam::storage::testing
