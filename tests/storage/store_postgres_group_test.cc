// The PostgreSQL store's group commit of single submits: submits that queue while a leader is
// busy are stored in one transaction, a savepoint each, sent in one pipeline. A slow trigger
// holds the leaders so that the group forms for certain; another trigger records each insert's
// top-level transaction, so the tests see that the group really was one transaction.
#include <libpq-fe.h>
#include <signal.h>

#include <chrono>
#include <set>
#include <thread>

#include "storage/postgres_store.h"
#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;

// The first column of the first row of `sql` on `uri` as an integer; -1 when it fails.
int64_t QueryInt(const std::string& uri, const std::string& sql) {
  PGconn* conn = PQconnectdb(uri.c_str());
  int64_t out = -1;
  if (PQstatus(conn) == CONNECTION_OK) {
    PGresult* res = PQexec(conn, sql.c_str());
    if (PQresultStatus(res) == PGRES_TUPLES_OK && PQntuples(res) > 0 && !PQgetisnull(res, 0, 0)) {
      out = std::stoll(PQgetvalue(res, 0, 0));
    }
    PQclear(res);
  }
  PQfinish(conn);
  return out;
}

// Demonstrators named slow* sleep a second in their insert; bad* fail it ("injected for NAME");
// every insert that stays records its demonstrator and its top-level transaction in `seen`
// (txid_current() inside a savepoint is still the top-level transaction's).
constexpr const char* kTriggers =
    "CREATE TABLE seen (demonstrator TEXT NOT NULL, txid BIGINT NOT NULL);"
    "CREATE FUNCTION inject() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
    "IF NEW.demonstrator LIKE 'slow%' THEN PERFORM pg_sleep(1); END IF; "
    "IF NEW.demonstrator LIKE 'bad%' THEN RAISE EXCEPTION 'injected for %', NEW.demonstrator; "
    "END IF; "
    "INSERT INTO seen VALUES (NEW.demonstrator, txid_current()); RETURN NEW; END $$;"
    "CREATE TRIGGER inject BEFORE INSERT ON demonstrations FOR EACH ROW "
    "EXECUTE FUNCTION inject()";

constexpr const char* kSleeping =
    "SELECT COUNT(*) FROM pg_stat_activity WHERE wait_event = 'PgSleep' AND datname = "
    "current_database()";

struct Submission {
  Demonstration demo;
  std::string client_request_id;
};

// Waits (up to 20 s) until `n` inserts of this database sleep in the trigger.
bool WaitForSleepers(const std::string& uri, int64_t n) {
  for (int i = 0; i < 400; ++i) {
    if (QueryInt(uri, kSleeping) == n) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// Occupies every leader with a slow submit of its own, then submits `group` from one thread
// each: they queue, and the first leader free stores them as one group. The group's results,
// in order; the slow submits are checked here.
std::vector<StatusOr<SubmitResult>> SubmitAsOneGroup(
    Store& store, const std::string& uri, const std::vector<Submission>& group,
    const std::function<void()>& while_stored = nullptr) {
  std::vector<std::thread> slow;
  for (int i = 0; i < PostgresStore::kSubmitLeaders; ++i) {
    slow.emplace_back([&store, i] {
      StatusOr<SubmitResult> r = store.SubmitDemonstration(
          "default", MakeDemo(NthGrid(30000 + i), "slow-leader-" + std::to_string(i)), "");
      EXPECT_TRUE(r.ok()) << r.status().ToString();
    });
  }
  EXPECT_TRUE(WaitForSleepers(uri, PostgresStore::kSubmitLeaders));
  std::vector<StatusOr<SubmitResult>> results(group.size(), Status::Internal("not run"));
  std::vector<std::thread> threads;
  for (size_t i = 0; i < group.size(); ++i) {
    threads.emplace_back([&, i] {
      results[i] = store.SubmitDemonstration("default", group[i].demo, group[i].client_request_id);
    });
  }
  for (std::thread& t : slow) t.join();
  if (while_stored) while_stored();
  for (std::thread& t : threads) t.join();
  return results;
}

class PostgresGroupCommitTest : public StoreFixture {
 protected:
  Backend backend() const override { return Backend::kPostgres; }
  void SetUp() override {
    StoreFixture::SetUp();
    if (IsSkipped()) return;
    RawExec(kTriggers);
  }
  // How many top-level transactions stored the demonstrators matching `like`.
  int64_t TransactionsOf(const std::string& like) {
    return QueryInt(location_,
                    "SELECT COUNT(DISTINCT txid) FROM seen WHERE demonstrator LIKE '" + like + "'");
  }
};

TEST_F(PostgresGroupCommitTest, OneBadSubmitInAGroupFailsAloneWithItsMessage) {
  const std::vector<Submission> group = {{MakeDemo(NthGrid(1), "good-1"), "g-1"},
                                         {MakeDemo(NthGrid(2), "bad-2"), "g-2"},
                                         {MakeDemo(NthGrid(3), "good-3"), "g-3"},
                                         {MakeDemo(NthGrid(4), "good-4"), ""},
                                         {MakeDemo(NthGrid(5), "bad-5"), ""}};
  std::vector<StatusOr<SubmitResult>> r = SubmitAsOneGroup(*store_, location_, group);
  std::set<int64_t> ids;
  for (size_t i : {0u, 2u, 3u}) {
    ASSERT_TRUE(r[i].ok()) << i << ": " << r[i].status().ToString();
    EXPECT_FALSE(r[i]->duplicate);
    EXPECT_EQ(r[i]->record.demo, group[i].demo);
    EXPECT_EQ(r[i]->record.client_request_id, group[i].client_request_id);
    ids.insert(r[i]->record.id);
    StatusOr<DemonstrationRecord> stored = store_->GetDemonstration(r[i]->record.id);
    ASSERT_TRUE(stored.ok()) << stored.status().ToString();
    EXPECT_EQ(stored->demo, group[i].demo);
  }
  EXPECT_EQ(ids.size(), 3u);
  EXPECT_EQ(r[1].status(), Status::Internal("insert demonstration: injected for bad-2"));
  EXPECT_EQ(r[4].status(), Status::Internal("insert demonstration: injected for bad-5"));
  EXPECT_EQ(TransactionsOf("good-%"), 1) << "the group was not stored as one transaction";
  constexpr int64_t kLeaders = PostgresStore::kSubmitLeaders;  // the slow submits
  EXPECT_EQ(CountAll(), kLeaders + 3);
  EXPECT_EQ(CountStructures(), kLeaders + 3);  // the bad ones' structures were undone with them
  // The failed requests left nothing behind: sent again without the fault, they are new.
  StatusOr<SubmitResult> again =
      store_->SubmitDemonstration("default", MakeDemo(NthGrid(2), "fixed-2"), "g-2");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_FALSE(again->duplicate);
}

TEST_F(PostgresGroupCommitTest, DuplicatesInsideOneGroupAreStoredOnce) {
  const Demonstration old_demo = MakeDemo(NthGrid(7), "earlier");
  StatusOr<SubmitResult> old = store_->SubmitDemonstration("default", old_demo, "old");
  ASSERT_TRUE(old.ok()) << old.status().ToString();
  clock_ms_ += 1000;
  const std::vector<Submission> group = {{MakeDemo(NthGrid(1), "g-a"), "twice"},
                                         {MakeDemo(NthGrid(1), "g-b"), "twice"},
                                         {MakeDemo(NthGrid(8), "g-c"), "old"},
                                         {MakeDemo(NthGrid(9), "g-d"), ""},
                                         {MakeDemo(NthGrid(1), "g-e"), "twice"}};
  std::vector<StatusOr<SubmitResult>> r = SubmitAsOneGroup(*store_, location_, group);
  for (size_t i = 0; i < r.size(); ++i)
    ASSERT_TRUE(r[i].ok()) << i << ": " << r[i].status().ToString();
  // "twice" (three times): one stored, the others its duplicates, all with its id and demo.
  int fresh = 0;
  for (size_t i : {0u, 1u, 4u}) {
    EXPECT_EQ(r[i]->record.id, r[0]->record.id);
    EXPECT_EQ(r[i]->record.client_request_id, "twice");
    fresh += !r[i]->duplicate;
  }
  EXPECT_EQ(fresh, 1);
  StatusOr<DemonstrationRecord> twice = store_->GetDemonstration(r[0]->record.id);
  ASSERT_TRUE(twice.ok());
  for (size_t i : {0u, 1u, 4u}) EXPECT_EQ(r[i]->record.demo, twice->demo);
  // "old" was stored before the group: the earlier one comes back, as it was.
  EXPECT_TRUE(r[2]->duplicate);
  EXPECT_EQ(r[2]->record.id, old->record.id);
  EXPECT_EQ(r[2]->record.demo, old_demo);
  EXPECT_EQ(r[2]->record.create_time_ms, old->record.create_time_ms);
  EXPECT_FALSE(r[3]->duplicate);
  EXPECT_EQ(TransactionsOf("g-%"), 1) << "the group was not stored as one transaction";
  // The slow leaders' submits, "old", "twice" and g-d.
  EXPECT_EQ(CountAll(), PostgresStore::kSubmitLeaders + 1 + 2);
}

// The backend's server process is killed while a group's transaction is under way (some of its
// inserts done, one sleeping): every submit of the group is UNAVAILABLE, none of them was
// stored, and once the server has recovered the same store stores them.
TEST(PostgresGroupCommitOutageTest, AServerKilledMidGroupFailsTheGroupAndStoresNothing) {
  std::string error;
  std::unique_ptr<robotteam::testing::PostgresCluster> cluster =
      robotteam::testing::PostgresCluster::Start(&error);
  if (cluster == nullptr) GTEST_SKIP() << "PostgreSQL: " << error;
  const std::string uri = cluster->CreateDatabase();
  // The test clusters run with synchronous_commit off (cheap databases); this test kills a
  // server process, after which only what was flushed survives, so it needs commits flushed as
  // in production.
  const std::string name = uri.substr(uri.find("@/") + 2, uri.find('?') - uri.find("@/") - 2);
  ASSERT_EQ(robotteam::testing::PostgresCluster::Exec(
                uri, "ALTER DATABASE " + name + " SET synchronous_commit = on"),
            "");
  StatusOr<std::unique_ptr<Store>> store = Store::Open(uri);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_EQ(robotteam::testing::PostgresCluster::Exec(uri, kTriggers), "");

  const std::vector<Submission> group = {{MakeDemo(NthGrid(1), "g-1"), "k-1"},
                                         {MakeDemo(NthGrid(2), "g-2"), "k-2"},
                                         {MakeDemo(NthGrid(3), "slow-g-3"), "k-3"},
                                         {MakeDemo(NthGrid(4), "g-4"), "k-4"}};
  int64_t killed = 0;
  std::vector<StatusOr<SubmitResult>> r = SubmitAsOneGroup(**store, uri, group, [&] {
    // The leaders' slow submits are done; now the group's own slow insert sleeps, after the
    // inserts before it. Kill its server process (the postmaster then restarts the server).
    ASSERT_TRUE(WaitForSleepers(uri, 1));
    killed = QueryInt(uri,
                      "SELECT pid FROM pg_stat_activity WHERE wait_event = 'PgSleep' AND "
                      "datname = current_database()");
    ASSERT_GT(killed, 0);
    ASSERT_EQ(kill(static_cast<pid_t>(killed), SIGKILL), 0);
  });
  for (size_t i = 0; i < r.size(); ++i) {
    EXPECT_EQ(r[i].status().code(), StatusCode::kUnavailable)
        << i << ": " << r[i].status().ToString();
  }

  // The server recovers on its own; the store reconnects.
  StatusOr<int64_t> count = Status::Internal("not read");
  for (int i = 0; i < 300 && !count.ok(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    count = (*store)->CountDemonstrations({});
  }
  ASSERT_TRUE(count.ok()) << count.status().ToString();
  EXPECT_EQ(*count, PostgresStore::kSubmitLeaders);  // the slow leaders' submits only
  EXPECT_EQ(QueryInt(uri, "SELECT COUNT(*) FROM seen WHERE demonstrator LIKE '%g-%'"), 0);
  for (const Submission& s : group) {
    if (s.demo.demonstrator.starts_with("slow")) continue;
    StatusOr<SubmitResult> again =
        (*store)->SubmitDemonstration("default", s.demo, s.client_request_id);
    ASSERT_TRUE(again.ok()) << again.status().ToString();
    EXPECT_FALSE(again->duplicate) << s.client_request_id << " had been stored";
  }
}

}  // namespace
}  // namespace robotteam::storage::testing
