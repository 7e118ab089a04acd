// Demonstrations: round trip, validation, idempotency, batches, filters, streaming, concurrency.
#include <set>
#include <thread>

#include "tests/storage/store_fixture.h"

namespace robotteam::storage::testing {
namespace {

using ::testing::HasSubstr;

constexpr int kCube = 0;
constexpr int kCylinder = 1;
const char* const kGrid = "xx.../...../.....|o..../...../.....";  // a cylinder on the first cube

Action At(int level, int row, int col, int block) { return Action{Cell{level, row, col}, block}; }

TEST_P(StoreTest, SubmitThenGetRoundTripsExactly) {
  Demonstration demo = MakeDemo(kGrid, "p07", DemoSource::kArTablet);
  demo.structure_id = "s017";
  demo.actions = {At(0, 0, 1, kCube), At(0, 0, 0, kCube), At(1, 0, 0, kCylinder)};
  StatusOr<SubmitResult> r = store_->SubmitDemonstration("default", demo, "req-7");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_FALSE(r->duplicate);
  EXPECT_GT(r->record.id, 0);
  EXPECT_EQ(r->record.demo, demo);

  StatusOr<DemonstrationRecord> got = store_->GetDemonstration(r->record.id);
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->demo, demo);
  EXPECT_EQ(got->workspace_id, "default");
  EXPECT_EQ(got->structure_id, r->record.structure_id);
  EXPECT_EQ(got->create_time_ms, clock_ms_.load());
  EXPECT_EQ(got->client_request_id, "req-7");

  StatusOr<StructureRecord> structure = store_->GetStructure(got->structure_id);
  ASSERT_TRUE(structure.ok());
  EXPECT_EQ(structure->label, "s017");  // created from the demonstration
  EXPECT_EQ(structure->demonstration_count, 1);
  EXPECT_EQ(store_->GetDemonstration(12345).status(),
            Status::NotFound("demonstration 12345 not found"));
}

TEST_P(StoreTest, EachKindOfInvalidDemonstrationIsRefusedAndNothingStored) {
  struct Case {
    const char* name;
    Demonstration demo;
    std::string workspace;
    std::string expected;  // the whole message, or a prefix ending in "..."
  };
  const Demonstration good = MakeDemo(kGrid);
  std::vector<Case> cases;
  auto with_actions = [&](std::vector<Action> actions) {
    Demonstration d = good;
    d.actions = std::move(actions);
    return d;
  };
  cases.push_back({"skip", with_actions({At(0, 0, 0, kCube), At(0, 0, 1, kCube)}), "default",
                   "after step 2 the structure is incomplete: 1 block missing, first CYLINDER at "
                   "(level 1, row 0, col 0)"});
  cases.push_back({"repeat", with_actions({At(0, 0, 0, kCube), At(0, 0, 0, kCube)}), "default",
                   "step 2: CUBE at (level 0, row 0, col 0): the cell is already filled"});
  cases.push_back({"misorder", with_actions({At(1, 0, 0, kCylinder), At(0, 0, 0, kCube)}),
                   "default",
                   "step 1: CYLINDER at (level 1, row 0, col 0): nothing beneath it yet"});
  cases.push_back(
      {"wrong type", with_actions({At(0, 0, 0, kCylinder)}), "default",
       "step 1: CYLINDER at (level 0, row 0, col 0): the structure needs a CUBE there"});
  cases.push_back({"out of range", with_actions({At(3, 0, 0, kCube)}), "default",
                   "step 1: CUBE at (level 3, row 0, col 0): outside the 3x3x5 workspace"});
  cases.push_back({"unknown block", with_actions({At(0, 0, 0, 7)}), "default",
                   "step 1: block type 7 unknown at (level 0, row 0, col 0)"});
  cases.push_back({"empty", with_actions({}), "default", "the demonstration has no actions"});
  Demonstration floating = good;
  floating.structure = MustParse(WorkspaceSpec::Default(), ".x.../...../.....|o..../...../.....");
  cases.push_back({"floating structure", floating, "default",
                   "structure: CYLINDER at (level 1, row 0, col 0) has nothing beneath it"});
  Demonstration nobody = good;
  nobody.demonstrator = "";
  cases.push_back({"no demonstrator", nobody, "default", "demonstrator: must not be empty"});
  Demonstration unspecified = good;
  unspecified.source = DemoSource::kUnspecified;
  cases.push_back({"unspecified source", unspecified, "default",
                   "source: must be AR_TABLET, SIMULATOR or SYNTHETIC, got UNSPECIFIED"});
  const Demonstration paper = MakeDemo("xv.../...../.....", "p01", DemoSource::kSimulator,
                                       WorkspaceSpec::PaperThreeTypes());
  cases.push_back({"wrong workspace", paper, "default",
                   "wrong workspace: the structure is in a 3x3x5 [CUBE x, CYLINDER o, PRISM v] "
                   "workspace, \"default\" is 3x3x5 [CUBE x, CYLINDER o]"});

  for (const Case& c : cases) {
    StatusOr<SubmitResult> r = store_->SubmitDemonstration(c.workspace, c.demo, "");
    EXPECT_EQ(r.status(), Status::InvalidArgument(c.expected)) << c.name;
    // A batch refuses it the same way, naming the line.
    StatusOr<Store::BatchOutcome> batch =
        store_->SubmitBatch(c.workspace, {{good, "", 1}, {c.demo, "", 2}}, true);
    EXPECT_EQ(batch.status(), Status::InvalidArgument("line 2: " + c.expected)) << c.name;
  }
  EXPECT_EQ(CountAll(), 0);
  EXPECT_EQ(CountStructures(), 0);  // not even the structure was created

  EXPECT_EQ(store_->SubmitDemonstration("default", good, std::string(129, 'r')).status(),
            Status::InvalidArgument("client_request_id: 129 characters, at most 128"));
  EXPECT_TRUE(store_->SubmitDemonstration("default", good, std::string(128, 'r')).ok());
  EXPECT_EQ(store_->SubmitDemonstration("nope", good, "").status(),
            Status::NotFound("workspace \"nope\" not found"));
  EXPECT_TRUE(store_->SubmitDemonstration("paper3", paper, "").ok());
  EXPECT_EQ(CountAll("default"), 1);
  EXPECT_EQ(CountAll("paper3"), 1);
}

TEST_P(StoreTest, ClientRequestIdMakesARetryIdempotent) {
  const Demonstration demo = MakeDemo(kGrid);
  StatusOr<SubmitResult> first = store_->SubmitDemonstration("default", demo, "req-1");
  ASSERT_TRUE(first.ok());
  clock_ms_ += 1000;
  StatusOr<SubmitResult> retry = store_->SubmitDemonstration("default", demo, "req-1");
  ASSERT_TRUE(retry.ok()) << retry.status().ToString();
  EXPECT_TRUE(retry->duplicate);
  EXPECT_EQ(retry->record.id, first->record.id);
  EXPECT_EQ(retry->record.create_time_ms, first->record.create_time_ms);
  EXPECT_EQ(retry->record.demo, demo);
  EXPECT_EQ(CountAll(), 1);

  StatusOr<SubmitResult> other = store_->SubmitDemonstration("default", demo, "req-2");
  ASSERT_TRUE(other.ok());
  EXPECT_FALSE(other->duplicate);
  EXPECT_NE(other->record.id, first->record.id);
  // Without an id every submit is new.
  ASSERT_TRUE(store_->SubmitDemonstration("default", demo, "").ok());
  ASSERT_TRUE(store_->SubmitDemonstration("default", demo, "").ok());
  EXPECT_EQ(CountAll(), 4);
}

TEST_P(StoreTest, BatchAllOrNothingStoresNothingWhenOneItemIsBad) {
  std::vector<Store::BatchItem> items;
  for (int i = 0; i < 5; ++i) items.push_back({MakeDemo(NthGrid(10 + i)), "", 10 + i});
  items[3].demo.actions.pop_back();
  StatusOr<Store::BatchOutcome> r = store_->SubmitBatch("default", items, true);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("line 13: after step "));
  EXPECT_EQ(CountAll(), 0);
  EXPECT_EQ(CountStructures(), 0);
}

TEST_P(StoreTest, BatchEachItemStoresTheGoodOnesAndReportsTheBad) {
  std::vector<Store::BatchItem> items;
  for (int i = 0; i < 5; ++i)
    items.push_back({MakeDemo(NthGrid(i)), "b-" + std::to_string(i), i + 1});
  items[2].demo.actions.clear();
  items.push_back({MakeDemo(NthGrid(9)), "b-0", 6});  // repeats line 1's request id
  StatusOr<Store::BatchOutcome> r = store_->SubmitBatch("default", items, false);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->stored, 4);
  EXPECT_EQ(r->duplicates, 1);
  ASSERT_EQ(r->errors.size(), 1u);
  EXPECT_EQ(r->errors[0].first, 3);
  EXPECT_EQ(r->errors[0].second, Status::InvalidArgument("the demonstration has no actions"));
  ASSERT_EQ(r->ids.size(), 6u);
  EXPECT_EQ(r->ids[2], 0);
  EXPECT_EQ(r->ids[5], r->ids[0]);
  EXPECT_EQ(CountAll(), 4);
  for (int i : {0, 1, 3, 4}) {
    StatusOr<DemonstrationRecord> d = store_->GetDemonstration(r->ids[static_cast<size_t>(i)]);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->demo, items[static_cast<size_t>(i)].demo);
  }
  // The same batch again: all duplicates.
  StatusOr<Store::BatchOutcome> again = store_->SubmitBatch("default", items, false);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->stored, 0);
  EXPECT_EQ(again->duplicates, 5);
  EXPECT_EQ(CountAll(), 4);
}

// Batches longer than one pipeline chunk (PostgreSQL sends a batch's inserts 256 statements a
// round trip): a line that fails in the database (a trigger) fails the batch naming the line,
// in either mode, and nothing of it stays.
TEST_P(StoreTest, ALongBatchWithALineFailingInTheDatabaseStoresNothing) {
  FailInsertsOfDemonstrator("bad");
  std::vector<Store::BatchItem> items;
  for (int i = 0; i < 600; ++i) {
    items.push_back({MakeDemo(NthGrid(i)), "r-" + std::to_string(i), i + 1});
  }
  items[400].demo.demonstrator = "bad";
  for (bool all_or_nothing : {true, false}) {
    EXPECT_EQ(store_->SubmitBatch("default", items, all_or_nothing).status(),
              Status::Internal("line 401: insert demonstration: injected"))
        << "all_or_nothing " << all_or_nothing;
    EXPECT_EQ(CountAll(), 0);
    EXPECT_EQ(CountStructures(), 0);
  }
  // The last line failing, and the first.
  items[400].demo.demonstrator = "p01";
  items[599].demo.demonstrator = "bad";
  EXPECT_EQ(store_->SubmitBatch("default", items, false).status(),
            Status::Internal("line 600: insert demonstration: injected"));
  items[599].demo.demonstrator = "p01";
  items[0].demo.demonstrator = "bad";
  EXPECT_EQ(store_->SubmitBatch("default", items, true).status(),
            Status::Internal("line 1: insert demonstration: injected"));
  EXPECT_EQ(CountAll(), 0);
  items[0].demo.demonstrator = "p01";
  StatusOr<Store::BatchOutcome> fixed = store_->SubmitBatch("default", items, true);
  ASSERT_TRUE(fixed.ok()) << fixed.status().ToString();
  EXPECT_EQ(fixed->stored, 600);
  EXPECT_EQ(CountAll(), 600);
}

// A long batch with duplicates of its own lines and of an earlier submit stores each request
// once and gives every line the id its request is stored under.
TEST_P(StoreTest, ALongBatchStoresEachRequestOnce) {
  StatusOr<SubmitResult> earlier =
      store_->SubmitDemonstration("default", MakeDemo(NthGrid(5)), "r-5");
  ASSERT_TRUE(earlier.ok()) << earlier.status().ToString();
  std::vector<Store::BatchItem> items;
  for (int i = 0; i < 600; ++i) {
    const int request = i < 500 ? i : i - 500;  // the last 100 lines repeat the first 100
    items.push_back({MakeDemo(NthGrid(request)), "r-" + std::to_string(request), i + 1});
  }
  items.push_back({MakeDemo(NthGrid(700)), "", 601});  // no request id: always new
  StatusOr<Store::BatchOutcome> r = store_->SubmitBatch("default", items, false);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->stored, 500);  // r-0 .. r-499 but r-5, and line 601
  EXPECT_EQ(r->duplicates, 101);
  EXPECT_TRUE(r->errors.empty());
  ASSERT_EQ(r->ids.size(), 601u);
  EXPECT_EQ(r->ids[5], earlier->record.id);
  for (size_t j = 0; j < 100; ++j) EXPECT_EQ(r->ids[500 + j], r->ids[j]) << j;
  std::set<int64_t> distinct(r->ids.begin(), r->ids.end());
  EXPECT_EQ(distinct.size(), 501u);
  for (size_t i : {0u, 255u, 256u, 499u, 600u}) {
    StatusOr<DemonstrationRecord> d = store_->GetDemonstration(r->ids[i]);
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    EXPECT_EQ(d->demo, items[i].demo);
    EXPECT_EQ(d->client_request_id, items[i].client_request_id);
  }
  EXPECT_EQ(CountAll(), 501);

  items.pop_back();
  StatusOr<Store::BatchOutcome> again = store_->SubmitBatch("default", items, true);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->stored, 0);
  EXPECT_EQ(again->duplicates, 600);
  EXPECT_EQ(again->ids, std::vector<int64_t>(r->ids.begin(), r->ids.end() - 1));
  EXPECT_EQ(CountAll(), 501);
}

class ListTest : public StoreTest {
 protected:
  void SetUp() override {
    StoreTest::SetUp();
    // time  demonstrator source     structure
    // 1000  p1           SIMULATOR  A
    // 2000  p2           AR_TABLET  A
    // 3000  p1           SYNTHETIC  B
    // 4000  p3           SIMULATOR  B
    const struct {
      int64_t time;
      const char* who;
      DemoSource source;
      const char* grid;
    } rows[] = {{1000, "p1", DemoSource::kSimulator, "xx.../...../....."},
                {2000, "p2", DemoSource::kArTablet, "xx.../...../....."},
                {3000, "p1", DemoSource::kSynthetic, "xxx../...../....."},
                {4000, "p3", DemoSource::kSimulator, "xxx../...../....."}};
    for (const auto& row : rows) {
      clock_ms_ = row.time;
      StatusOr<SubmitResult> r =
          store_->SubmitDemonstration("default", MakeDemo(row.grid, row.who, row.source), "");
      ASSERT_TRUE(r.ok());
      ids_.push_back(r->record.id);
      structures_.push_back(r->record.structure_id);
    }
  }
  std::vector<int64_t> Ids(const DemoFilter& f) {
    std::vector<int64_t> out;
    StatusOr<PageResult<DemonstrationRecord>> page = store_->ListDemonstrations(f, Page{});
    EXPECT_TRUE(page.ok()) << page.status().ToString();
    if (!page.ok()) return out;
    for (const DemonstrationRecord& d : page->items) out.push_back(d.id);
    EXPECT_EQ(page->total, static_cast<int64_t>(out.size()));
    StatusOr<int64_t> count = store_->CountDemonstrations(f);
    EXPECT_TRUE(count.ok());
    if (count.ok()) {
      EXPECT_EQ(*count, page->total);
    }
    return out;
  }
  std::vector<int64_t> Pick(std::initializer_list<size_t> which) {
    std::vector<int64_t> out;
    for (size_t i : which) out.push_back(ids_[i]);
    return out;
  }
  std::vector<int64_t> ids_, structures_;
};

TEST_P(ListTest, FiltersByDemonstratorSourceStructureAndTime) {
  DemoFilter all;
  EXPECT_EQ(Ids(all), Pick({0, 1, 2, 3}));
  DemoFilter f;
  f.demonstrators = {"p1", "p3"};
  EXPECT_EQ(Ids(f), Pick({0, 2, 3}));
  f = {};
  f.sources = {DemoSource::kSimulator};
  EXPECT_EQ(Ids(f), Pick({0, 3}));
  f = {};
  f.structure_ids = {structures_[2]};
  EXPECT_EQ(Ids(f), Pick({2, 3}));
  f = {};
  f.exclude_structure_ids = {structures_[2]};
  EXPECT_EQ(Ids(f), Pick({0, 1}));
  f = {};
  f.start_ms = 2000;
  f.end_ms = 4000;  // [2000, 4000)
  EXPECT_EQ(Ids(f), Pick({1, 2}));
  f.demonstrators = {"p1"};
  EXPECT_EQ(Ids(f), Pick({2}));
  f = {};
  f.workspace_id = "paper3";
  EXPECT_EQ(Ids(f), Pick({}));
  f.workspace_id = "nope";
  EXPECT_EQ(store_->CountDemonstrations(f).status(),
            Status::NotFound("workspace \"nope\" not found"));
  f = {};
  f.structure_ids.assign(10001, 1);
  EXPECT_EQ(store_->CountDemonstrations(f).status(),
            Status::InvalidArgument("filter: 10001 values, at most 10000"));
}

TEST_P(ListTest, PagesAndDeletes) {
  StatusOr<PageResult<DemonstrationRecord>> first = store_->ListDemonstrations({}, Page{3, 0});
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->items.size(), 3u);
  EXPECT_EQ(first->total, 4);
  EXPECT_EQ(first->next_after_id, ids_[2]);
  StatusOr<PageResult<DemonstrationRecord>> second =
      store_->ListDemonstrations({}, Page{3, first->next_after_id});
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->items.size(), 1u);
  EXPECT_EQ(second->items[0].id, ids_[3]);
  EXPECT_EQ(second->next_after_id, 0);

  EXPECT_TRUE(store_->DeleteDemonstration(ids_[1]).ok());
  EXPECT_EQ(store_->DeleteDemonstration(ids_[1]),
            Status::NotFound("demonstration " + std::to_string(ids_[1]) + " not found"));
  EXPECT_EQ(Ids({}), Pick({0, 2, 3}));
  // Ids are never reused after a delete.
  EXPECT_TRUE(store_->DeleteDemonstration(ids_[3]).ok());
  StatusOr<SubmitResult> next =
      store_->SubmitDemonstration("default", MakeDemo("x..../...../....."), "");
  ASSERT_TRUE(next.ok());
  EXPECT_GT(next->record.id, ids_[3]);
}

TEST_P(ListTest, ForEachVisitsInIdOrderFromOneSnapshotAndStopsEarly) {
  std::vector<int64_t> seen;
  Status s = store_->ForEachDemonstration({}, [&](const DemonstrationRecord& d) {
    if (seen.empty()) {
      // Written while the iteration runs: not in its snapshot. The store may be called here.
      EXPECT_TRUE(store_->SubmitDemonstration("default", MakeDemo("x..../...../....."), "").ok());
      EXPECT_TRUE(store_->GetDemonstration(d.id).ok());
    }
    seen.push_back(d.id);
    return true;
  });
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(seen, Pick({0, 1, 2, 3}));
  EXPECT_EQ(CountAll(), 5);

  seen.clear();
  DemoFilter p1;
  p1.demonstrators = {"p1"};
  ASSERT_TRUE(store_
                  ->ForEachDemonstration(p1,
                                         [&](const DemonstrationRecord& d) {
                                           seen.push_back(d.id);
                                           EXPECT_EQ(d.demo.demonstrator, "p1");
                                           return true;
                                         })
                  .ok());
  EXPECT_EQ(seen, Pick({0, 2}));

  seen.clear();
  ASSERT_TRUE(store_
                  ->ForEachDemonstration({},
                                         [&](const DemonstrationRecord& d) {
                                           seen.push_back(d.id);
                                           return seen.size() < 2;
                                         })
                  .ok());
  EXPECT_EQ(seen, Pick({0, 1}));
}

TEST_P(StoreTest, EightConcurrentWritersAllSucceedWithDistinctIds) {
  constexpr int kThreads = 8;
  constexpr int kPerThread = 500;
  std::vector<Demonstration> demos;
  for (int i = 0; i < 25; ++i) demos.push_back(MakeDemo(NthGrid(i * 37)));
  std::vector<std::vector<int64_t>> ids(kThreads);
  std::vector<std::vector<Status>> failures(kThreads);
  std::atomic<bool> writing{true};
  std::atomic<int64_t> reads{0};

  std::thread reader([&] {
    while (writing.load()) {
      StatusOr<int64_t> n = store_->CountDemonstrations({});
      EXPECT_TRUE(n.ok()) << n.status().ToString();
      StatusOr<PageResult<DemonstrationRecord>> page = store_->ListDemonstrations({}, Page{20, 0});
      EXPECT_TRUE(page.ok()) << page.status().ToString();
      ++reads;
    }
  });
  std::vector<std::thread> writers;
  for (int t = 0; t < kThreads; ++t) {
    writers.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        Demonstration d = demos[static_cast<size_t>((t * kPerThread + i) % 25)];
        d.demonstrator = "t" + std::to_string(t);
        StatusOr<SubmitResult> r = store_->SubmitDemonstration(
            "default", d, "t" + std::to_string(t) + "-" + std::to_string(i));
        if (r.ok()) {
          ids[static_cast<size_t>(t)].push_back(r->record.id);
        } else {
          failures[static_cast<size_t>(t)].push_back(r.status());
        }
      }
    });
  }
  for (std::thread& w : writers) w.join();
  writing = false;
  reader.join();

  std::set<int64_t> distinct;
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_TRUE(failures[static_cast<size_t>(t)].empty())
        << failures[static_cast<size_t>(t)].front().ToString();
    for (int64_t id : ids[static_cast<size_t>(t)]) distinct.insert(id);
  }
  EXPECT_EQ(distinct.size(), static_cast<size_t>(kThreads * kPerThread));
  EXPECT_EQ(CountAll(), kThreads * kPerThread);
  DemoFilter one;
  one.demonstrators = {"t3"};
  StatusOr<int64_t> t3 = store_->CountDemonstrations(one);
  ASSERT_TRUE(t3.ok());
  EXPECT_EQ(*t3, kPerThread);
  EXPECT_EQ(CountStructures(), 25);
  EXPECT_GT(reads.load(), 0);
  ExpectIntact();
}

INSTANTIATE_ROBOTTEAM_STORE_TEST(ListTest);

}  // namespace
}  // namespace robotteam::storage::testing
