// The DemonstrationStore service through real gRPC channels on loopback, on real SQLite files.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <random>
#include <thread>

#include "core/generate.h"
#include "core/sha256.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/convert.h"
#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "storage/store.h"
#include "tests/services/grpc_test_util.h"
#include "tests/util/postgres_cluster.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace v1 = robotteam::v1;

v1::Action A(int level, int row, int col, const std::string& block = "CUBE") {
  v1::Action a;
  a.set_level(level);
  a.set_row(row);
  a.set_col(col);
  a.set_block(block);
  return a;
}

// A valid demonstration of a two-block tower at (row 0, col 0): cube, then cylinder on top.
v1::Demonstration Tower(const std::string& person = "p01") {
  v1::Demonstration d;
  d.set_grid("x..../...../.....|o..../...../.....");
  d.set_demonstrator(person);
  d.set_source(v1::SIMULATOR);
  *d.add_actions() = A(0, 0, 0);
  *d.add_actions() = A(1, 0, 0, "CYLINDER");
  return d;
}

v1::Demonstration Random(std::mt19937_64& rng, const std::string& person) {
  Demonstration demo;
  demo.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.4);
  demo.actions = RandomValidOrder(demo.structure, rng);
  demo.demonstrator = person;
  demo.source = DemoSource::kSynthetic;
  v1::Demonstration out;
  convert::DemonstrationToProto(demo, &out);
  return out;
}

// Which database the store under test uses: every DemostoreTest runs on both.
enum class Backend { kSqlite, kPostgres };

void PrintTo(Backend b, std::ostream* os) {
  *os << (b == Backend::kSqlite ? "SQLite" : "PostgreSQL");
}
std::string BackendName(const ::testing::TestParamInfo<Backend>& info) {
  return info.param == Backend::kSqlite ? "Sqlite" : "Postgres";
}

class DemostoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  void SetUp() override {
    if (GetParam() == Backend::kPostgres) {
      std::string skip;
      cluster_ = testing::PostgresCluster::Shared(&skip);
      if (cluster_ == nullptr) GTEST_SKIP() << "PostgreSQL: " << skip;
      db_ = cluster_->CreateDatabase();
    } else {
      db_ = dir_.File("store.db");
    }
    auto store = storage::Store::Open(db_);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    server::ServerOptions options;
    options.max_message_bytes = 1 << 20;
    host_ = std::make_unique<server::ServiceHost>("demostore", options);
    service_ = std::make_unique<demostore::DemostoreService>(*store_, host_->authorizer());
    host_->AddService(service_.get(), v1::DemonstrationStore::service_full_name());
    host_->OnShutdown([this] { service_->Shutdown(); });
    ASSERT_TRUE(host_->Start().ok());
    channel_ = grpc::CreateChannel(host_->address(), grpc::InsecureChannelCredentials());
    stub_ = v1::DemonstrationStore::NewStub(channel_);
  }
  void TearDown() override {
    if (host_ != nullptr) host_->Shutdown();
    host_.reset();
    service_.reset();
    store_.reset();
    if (cluster_ != nullptr) cluster_->DropDatabase(db_);
  }

  grpc::Status Submit(const v1::Demonstration& d, v1::Demonstration* out = nullptr,
                      const std::string& request_id = "") {
    grpc::ClientContext ctx;
    v1::SubmitDemonstrationRequest request;
    *request.mutable_demonstration() = d;
    request.set_client_request_id(request_id);
    v1::Demonstration ignored;
    return stub_->SubmitDemonstration(&ctx, request, out ? out : &ignored);
  }

  int64_t Count() {
    grpc::ClientContext ctx;
    v1::ListDemonstrationsResponse response;
    EXPECT_TRUE(stub_->ListDemonstrations(&ctx, {}, &response).ok());
    return response.total_size();
  }
  int64_t StructureCount() {
    grpc::ClientContext ctx;
    v1::ListStructuresResponse response;
    EXPECT_TRUE(stub_->ListStructures(&ctx, {}, &response).ok());
    return response.total_size();
  }

  // Sends `items` as one batch; returns the call's status.
  grpc::Status Batch(const std::vector<v1::Demonstration>& items, v1::BatchMode mode,
                     v1::BatchSubmitDemonstrationsResponse* response) {
    grpc::ClientContext ctx;
    auto writer = stub_->BatchSubmitDemonstrations(&ctx, response);
    for (size_t i = 0; i < items.size(); ++i) {
      v1::BatchSubmitDemonstrationsRequest r;
      r.set_mode(mode);
      r.set_line(static_cast<int64_t>(i) + 1);
      *r.mutable_item()->mutable_demonstration() = items[i];
      writer->Write(r);
    }
    writer->WritesDone();
    return writer->Finish();
  }

  testing::TempDir dir_;
  testing::PostgresCluster* cluster_ = nullptr;
  std::string db_;  // the SQLite file or the PostgreSQL URI
  std::unique_ptr<storage::Store> store_;
  std::unique_ptr<server::ServiceHost> host_;
  std::unique_ptr<demostore::DemostoreService> service_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::DemonstrationStore::Stub> stub_;
};

TEST_P(DemostoreTest, SubmitThenGetReturnsTheSameDemonstration) {
  v1::Demonstration stored;
  ASSERT_TRUE(Submit(Tower(), &stored).ok());
  EXPECT_THAT(stored.name(), ::testing::StartsWith("demonstrations/"));
  EXPECT_THAT(stored.structure(), ::testing::StartsWith("structures/"));
  grpc::ClientContext ctx;
  v1::GetDemonstrationRequest request;
  request.set_name(stored.name());
  v1::Demonstration got;
  ASSERT_TRUE(stub_->GetDemonstration(&ctx, request, &got).ok());
  EXPECT_EQ(got.grid(), "x..../...../.....|o..../...../.....");
  ASSERT_EQ(got.actions_size(), 2);
  EXPECT_EQ(got.actions(1).block(), "CYLINDER");
  EXPECT_EQ(got.actions(1).level(), 1);
  EXPECT_EQ(got.demonstrator(), "p01");
  EXPECT_EQ(got.source(), v1::SIMULATOR);
}

// Each bad input is INVALID_ARGUMENT saying what and where, and nothing changes.
TEST_P(DemostoreTest, BadInputIsRefusedWithWhatAndWhereAndNothingStored) {
  ASSERT_TRUE(Submit(Tower()).ok());
  struct Case {
    std::string name;
    v1::Demonstration demo;
    std::string message;
  };
  std::vector<Case> cases;
  {
    auto d = Tower();
    d.set_grid("x..../..q../.....");
    cases.push_back({"malformed grid", d, "grid: character 8 (level 0, row 1, col 2): unknown block symbol 'q'"});
  }
  {
    auto d = Tower();
    d.set_grid("x..../.....");
    cases.push_back({"wrong row count", d, "grid: level 0 has 2 rows, the workspace has 3"});
  }
  {
    auto d = Tower();
    *d.mutable_actions(0) = A(0, 7, 0);
    cases.push_back({"out-of-range cell", d, "step 1: CUBE at (level 0, row 7, col 0): outside the 3x3x5 workspace"});
  }
  {
    auto d = Tower();
    d.mutable_actions(1)->set_block("SPHERE");
    cases.push_back({"unknown block", d, "step 2: field \"block\": unknown block \"SPHERE\""});
  }
  {
    auto d = Tower();
    d.set_grid("...../...../.....|o..../...../.....");
    d.mutable_actions()->DeleteSubrange(0, 1);
    cases.push_back({"floating block", d, "nothing beneath it"});
  }
  {
    auto d = Tower();
    d.mutable_actions()->DeleteSubrange(1, 1);
    cases.push_back({"skipped block", d, "after step 1 the structure is incomplete"});
  }
  {
    auto d = Tower();
    *d.add_actions() = A(0, 0, 0);
    cases.push_back({"repeated block", d, "step 3: CUBE at (level 0, row 0, col 0)"});
  }
  {
    auto d = Tower();
    std::swap(*d.mutable_actions(0), *d.mutable_actions(1));
    cases.push_back({"misordered blocks", d, "step 1: CYLINDER at (level 1, row 0, col 0): nothing beneath it yet"});
  }
  {
    auto d = Tower();
    d.mutable_actions(0)->set_block("CYLINDER");
    cases.push_back({"wrong type", d, "step 1: CYLINDER at (level 0, row 0, col 0): the structure needs a CUBE there"});
  }
  {
    auto d = Tower();
    d.clear_actions();
    cases.push_back({"empty sequence", d, "the demonstration has no actions"});
  }
  {
    auto d = Tower();
    d.set_workspace("workspaces/paper3");
    d.set_grid("v..../...../.....");
    d.clear_actions();
    *d.add_actions() = A(0, 0, 0, "PRISM");
    ASSERT_TRUE(Submit(d).ok());  // valid in paper3
    d.set_workspace("workspaces/default");
    cases.push_back({"wrong workspace", d, "grid: character 0 (level 0, row 0, col 0): unknown block symbol 'v'"});
  }
  const int64_t demos = Count(), structures = StructureCount();
  for (const auto& c : cases) {
    grpc::Status s = Submit(c.demo);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name;
    EXPECT_THAT(s.error_message(), HasSubstr(c.message)) << c.name;
  }
  EXPECT_EQ(Count(), demos);
  EXPECT_EQ(StructureCount(), structures);
}

TEST_P(DemostoreTest, OversizeMessageIsRefusedAndNothingStored) {
  auto d = Tower();
  d.set_demonstrator(std::string(2 << 20, 'p'));
  grpc::Status s = Submit(d);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(Count(), 0);
}

TEST_P(DemostoreTest, RetryWithTheSameRequestIdStoresOnce) {
  v1::Demonstration first, second;
  ASSERT_TRUE(Submit(Tower(), &first, "tablet-7-42").ok());
  ASSERT_TRUE(Submit(Tower(), &second, "tablet-7-42").ok());
  EXPECT_EQ(first.name(), second.name());
  EXPECT_EQ(Count(), 1);
}

TEST_P(DemostoreTest, AllOrNothingBatchWithOneBadItemStoresNothingAndNamesItsLine) {
  std::mt19937_64 rng(1);
  std::vector<v1::Demonstration> items;
  for (int i = 0; i < 10; ++i) items.push_back(Random(rng, "p01"));
  items[6].mutable_actions()->SwapElements(0, items[6].actions_size() - 1);
  v1::BatchSubmitDemonstrationsResponse response;
  grpc::Status s = Batch(items, v1::ALL_OR_NOTHING, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("line 7: step"));
  EXPECT_EQ(Count(), 0);
  EXPECT_EQ(StructureCount(), 0);
}

TEST_P(DemostoreTest, EachItemBatchStoresTheGoodItemsAndReportsTheBad) {
  std::mt19937_64 rng(2);
  std::vector<v1::Demonstration> items;
  for (int i = 0; i < 5; ++i) items.push_back(Random(rng, "p02"));
  items[1].mutable_actions(0)->set_block("SPHERE");
  items[3].clear_actions();
  v1::BatchSubmitDemonstrationsResponse response;
  ASSERT_TRUE(Batch(items, v1::EACH_ITEM, &response).ok());
  EXPECT_EQ(response.received(), 5);
  EXPECT_EQ(response.stored(), 3);
  ASSERT_EQ(response.errors_size(), 2);
  EXPECT_THAT(response.errors(0).message(), HasSubstr("line 2: step 1: field \"block\""));
  EXPECT_THAT(response.errors(1).message(), HasSubstr("line 4: the demonstration has no actions"));
  EXPECT_EQ(Count(), 3);
}

TEST_P(DemostoreTest, CancelledBatchStoresNothing) {
  std::mt19937_64 rng(3);
  grpc::ClientContext ctx;
  v1::BatchSubmitDemonstrationsResponse response;
  auto writer = stub_->BatchSubmitDemonstrations(&ctx, &response);
  for (int i = 0; i < 20; ++i) {
    v1::BatchSubmitDemonstrationsRequest r;
    *r.mutable_item()->mutable_demonstration() = Random(rng, "p03");
    writer->Write(r);
  }
  ctx.TryCancel();
  EXPECT_FALSE(writer->Finish().ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(Count(), 0);
}

TEST_P(DemostoreTest, ConcurrentWritersLoseAndDoubleNothing) {
  constexpr int kWriters = 8, kEach = 500;
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  std::vector<std::vector<std::string>> names(kWriters);
  for (int w = 0; w < kWriters; ++w) {
    threads.emplace_back([&, w] {
      std::mt19937_64 rng(100 + w);
      auto stub = v1::DemonstrationStore::NewStub(channel_);
      for (int i = 0; i < kEach; ++i) {
        grpc::ClientContext ctx;
        v1::SubmitDemonstrationRequest request;
        *request.mutable_demonstration() = Random(rng, "w" + std::to_string(w));
        request.set_client_request_id("w" + std::to_string(w) + "-" + std::to_string(i));
        v1::Demonstration out;
        grpc::Status s = stub->SubmitDemonstration(&ctx, request, &out);
        if (!s.ok()) {
          ++failures;
          ADD_FAILURE() << s.error_message();
        } else {
          names[w].push_back(out.name());
        }
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(failures, 0);
  EXPECT_EQ(Count(), kWriters * kEach);
  std::set<std::string> distinct;
  for (const auto& n : names) distinct.insert(n.begin(), n.end());
  EXPECT_EQ(distinct.size(), static_cast<size_t>(kWriters * kEach));
}

TEST_P(DemostoreTest, ListPagesThroughEveryDemonstrationOnce) {
  std::mt19937_64 rng(4);
  std::vector<v1::Demonstration> items;
  for (int i = 0; i < 120; ++i) items.push_back(Random(rng, i % 2 ? "odd" : "even"));
  v1::BatchSubmitDemonstrationsResponse response;
  ASSERT_TRUE(Batch(items, v1::ALL_OR_NOTHING, &response).ok());
  std::set<std::string> seen;
  v1::ListDemonstrationsRequest request;
  request.set_page_size(25);
  request.mutable_filter()->add_demonstrators("odd");
  int pages = 0;
  do {
    grpc::ClientContext ctx;
    v1::ListDemonstrationsResponse page;
    ASSERT_TRUE(stub_->ListDemonstrations(&ctx, request, &page).ok());
    for (const auto& d : page.demonstrations()) {
      EXPECT_EQ(d.demonstrator(), "odd");
      EXPECT_TRUE(seen.insert(d.name()).second);
    }
    request.set_page_token(page.next_page_token());
    ++pages;
  } while (!request.page_token().empty());
  EXPECT_EQ(seen.size(), 60u);
  EXPECT_EQ(pages, 3);
}

TEST_P(DemostoreTest, BadPageTokenAndPageSizeAreInvalid) {
  grpc::ClientContext ctx;
  v1::ListDemonstrationsRequest request;
  request.set_page_token("garbage");
  v1::ListDemonstrationsResponse page;
  grpc::Status s = stub_->ListDemonstrations(&ctx, request, &page);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("page_token \"garbage\""));
  grpc::ClientContext ctx2;
  request.set_page_token("");
  request.set_page_size(5000);
  s = stub_->ListDemonstrations(&ctx2, request, &page);
  EXPECT_THAT(s.error_message(), HasSubstr("page_size: 5000 is over the limit of 1000"));
}

TEST_P(DemostoreTest, CreateStructureIsIdempotentAndDeleteNeedsForce) {
  v1::CreateStructureRequest create;
  create.mutable_structure()->set_grid("xxxxx/x...x/xxxxx");
  v1::Structure a, b;
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(stub_->CreateStructure(&ctx, create, &a).ok());
  }
  {
    grpc::ClientContext ctx;
    ASSERT_TRUE(stub_->CreateStructure(&ctx, create, &b).ok());
  }
  EXPECT_EQ(a.name(), b.name());
  EXPECT_EQ(a.block_count(), 12);

  v1::Structure tower;
  {
    v1::Demonstration stored;
    ASSERT_TRUE(Submit(Tower(), &stored).ok());
    tower.set_name(stored.structure());
  }
  v1::DeleteStructureRequest del;
  del.set_name(tower.name());
  google::protobuf::Empty empty;
  {
    grpc::ClientContext ctx;
    grpc::Status s = stub_->DeleteStructure(&ctx, del, &empty);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_THAT(s.error_message(), HasSubstr("has 1 demonstration"));
  }
  del.set_force(true);
  {
    grpc::ClientContext ctx;
    EXPECT_TRUE(stub_->DeleteStructure(&ctx, del, &empty).ok());
  }
  EXPECT_EQ(Count(), 0);
}

TEST_P(DemostoreTest, InvalidStructureIsRefusedWithTheCell) {
  grpc::ClientContext ctx;
  v1::CreateStructureRequest create;
  create.mutable_structure()->set_grid("...../...../.....|..o../...../.....");
  v1::Structure out;
  grpc::Status s = stub_->CreateStructure(&ctx, create, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("CYLINDER at (level 1, row 0, col 2) has nothing beneath it"));
}

TEST_P(DemostoreTest, ReplayStreamsTheHeaderThenEveryPairInOrder) {
  std::mt19937_64 rng(5);
  std::vector<v1::Demonstration> items;
  int64_t actions = 0;
  for (int i = 0; i < 30; ++i) {
    items.push_back(Random(rng, "p05"));
    actions += items.back().actions_size();
  }
  v1::BatchSubmitDemonstrationsResponse response;
  ASSERT_TRUE(Batch(items, v1::ALL_OR_NOTHING, &response).ok());

  auto replay = [&] {
    grpc::ClientContext ctx;
    v1::StreamReplayRequest request;
    request.set_chunk_size(37);
    auto reader = stub_->StreamReplay(&ctx, request);
    std::vector<v1::StreamReplayResponse> messages;
    v1::StreamReplayResponse m;
    while (reader->Read(&m)) messages.push_back(m);
    EXPECT_TRUE(reader->Finish().ok());
    return messages;
  };
  auto messages = replay();
  ASSERT_FALSE(messages.empty());
  ASSERT_TRUE(messages[0].has_header());
  EXPECT_EQ(messages[0].header().demonstrations(), 30);
  EXPECT_EQ(messages[0].header().pairs(), actions);
  EXPECT_EQ(messages[0].header().workspace().cols(), 5);
  int64_t pairs = 0;
  std::set<std::string> seen;
  for (size_t i = 1; i < messages.size(); ++i) {
    ASSERT_TRUE(messages[i].has_chunk());
    for (const auto& group : messages[i].chunk().demonstrations()) {
      EXPECT_TRUE(seen.insert(group.demonstration()).second) << "split or repeated";
      EXPECT_EQ(group.demonstrator(), "p05");
      EXPECT_THAT(group.structure(), ::testing::StartsWith("structures/"));
      for (int k = 0; k < group.pairs_size(); ++k) {
        const auto& p = group.pairs(k);
        ++pairs;
        EXPECT_EQ(p.step(), k + 1);
        EXPECT_EQ(p.state().size(), 90u);
        // The first state is the target alone: no -1 entries yet.
        if (k == 0) {
          EXPECT_EQ(p.state().find(static_cast<char>(-1)), std::string::npos);
        }
        // The action targets a cell its block type still needs.
        EXPECT_EQ(p.state()[p.action()], 1);
      }
    }
  }
  EXPECT_EQ(seen.size(), 30u);
  EXPECT_EQ(pairs, actions);
  auto again = replay();
  ASSERT_EQ(again.size(), messages.size());
  for (size_t i = 0; i < messages.size(); ++i) {
    EXPECT_EQ(again[i].SerializeAsString(), messages[i].SerializeAsString());
  }
}

class ModelRegistryTest : public DemostoreTest {
 protected:
  grpc::Status Upload(const std::string& artifact, const std::string& sha, bool promote,
                      v1::Model* out) {
    grpc::ClientContext ctx;
    auto writer = stub_->UploadModel(&ctx, out);
    v1::UploadModelRequest first;
    first.mutable_model()->set_artifact_sha256(sha);
    first.mutable_model()->set_training_job("trainingJobs/1");
    first.mutable_model()->mutable_metrics()->add_top_k_accuracy(0.75);
    first.set_promote(promote);
    writer->Write(first);
    for (size_t offset = 0; offset < artifact.size(); offset += 300'000) {
      v1::UploadModelRequest chunk;
      chunk.set_chunk(artifact.substr(offset, 300'000));
      writer->Write(chunk);
    }
    writer->WritesDone();
    return writer->Finish();
  }
};

TEST_P(ModelRegistryTest, UploadInChunksThenDownloadGivesTheSameBytes) {
  std::string artifact(2'500'000, '\0');  // over the 1 MiB message limit of this server
  for (size_t i = 0; i < artifact.size(); ++i) artifact[i] = static_cast<char>(i * 7);
  v1::Model model;
  ASSERT_TRUE(Upload(artifact, Sha256Hex(artifact), false, &model).ok());
  EXPECT_EQ(model.name(), "models/1");
  EXPECT_EQ(model.artifact_size_bytes(), 2'500'000);
  EXPECT_DOUBLE_EQ(model.metrics().top_k_accuracy(0), 0.75);

  grpc::ClientContext ctx;
  v1::DownloadModelRequest request;
  request.set_name("models/1");
  auto reader = stub_->DownloadModel(&ctx, request);
  v1::DownloadModelResponse m;
  std::string bytes;
  ASSERT_TRUE(reader->Read(&m));
  EXPECT_EQ(m.model().artifact_sha256(), Sha256Hex(artifact));
  while (reader->Read(&m)) bytes += m.chunk();
  ASSERT_TRUE(reader->Finish().ok());
  EXPECT_EQ(bytes, artifact);
}

TEST_P(ModelRegistryTest, ChecksumMismatchIsRefused) {
  v1::Model model;
  grpc::Status s = Upload("weights", Sha256Hex("other"), false, &model);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("artifact checksum mismatch"));
}

TEST_P(ModelRegistryTest, ProductionIsNotFoundUntilPromoted) {
  grpc::ClientContext ctx;
  v1::GetModelRequest request;
  request.set_name("models/production");
  v1::Model model;
  EXPECT_EQ(stub_->GetModel(&ctx, request, &model).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_P(ModelRegistryTest, WatchSeesEachPromotionAtOnce) {
  v1::Model m1, m2;
  ASSERT_TRUE(Upload("one", Sha256Hex("one"), true, &m1).ok());
  ASSERT_TRUE(Upload("two", Sha256Hex("two"), false, &m2).ok());

  grpc::ClientContext watch_ctx;
  auto reader = stub_->WatchProductionModel(&watch_ctx, {});
  v1::Model seen;
  ASSERT_TRUE(reader->Read(&seen));
  EXPECT_EQ(seen.name(), "models/1");

  auto start = std::chrono::steady_clock::now();
  {
    grpc::ClientContext ctx;
    v1::PromoteModelRequest promote;
    promote.set_name("models/2");
    v1::Model out;
    ASSERT_TRUE(stub_->PromoteModel(&ctx, promote, &out).ok());
    EXPECT_TRUE(out.production());
  }
  ASSERT_TRUE(reader->Read(&seen));
  EXPECT_EQ(seen.name(), "models/2");
  EXPECT_TRUE(seen.production());
  // Pushed on promotion, not found by a slow poll (generous bound for a loaded machine).
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(2));
  watch_ctx.TryCancel();
  reader->Finish().ok();

  grpc::ClientContext ctx;
  v1::GetModelRequest get;
  get.set_name("models/1");
  v1::Model old;
  ASSERT_TRUE(stub_->GetModel(&ctx, get, &old).ok());
  EXPECT_FALSE(old.production());
}

TEST_P(ModelRegistryTest, ShutdownEndsWatchStreams) {
  grpc::ClientContext watch_ctx;
  auto reader = stub_->WatchProductionModel(&watch_ctx, {});
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  auto start = std::chrono::steady_clock::now();
  host_->Shutdown();
  v1::Model m;
  EXPECT_FALSE(reader->Read(&m));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(5));
}

TEST_P(DemostoreTest, StatisticsCountAndMeasureAgreement) {
  // Three people build the same tower the only way it can be built; two others a wall in
  // opposite orders.
  for (const char* p : {"a", "b", "c"}) ASSERT_TRUE(Submit(Tower(p)).ok());
  v1::Demonstration wall;
  wall.set_grid("xxx../...../.....");
  wall.set_demonstrator("d");
  wall.set_source(v1::AR_TABLET);
  for (int c = 0; c < 3; ++c) *wall.add_actions() = A(0, 0, c);
  ASSERT_TRUE(Submit(wall).ok());
  std::reverse(wall.mutable_actions()->begin(), wall.mutable_actions()->end());
  wall.set_demonstrator("e");
  ASSERT_TRUE(Submit(wall).ok());

  grpc::ClientContext ctx;
  v1::Statistics stats;
  ASSERT_TRUE(stub_->GetStatistics(&ctx, {}, &stats).ok());
  EXPECT_EQ(stats.demonstrations(), 5);
  EXPECT_EQ(stats.structures(), 2);
  EXPECT_EQ(stats.demonstrators(), 5);
  EXPECT_EQ(stats.state_action_pairs(), 3 * 2 + 2 * 3);
  EXPECT_EQ(stats.by_source().at("SIMULATOR"), 3);
  EXPECT_EQ(stats.by_source().at("AR_TABLET"), 2);
  EXPECT_EQ(stats.by_block_count().at("2"), 3);
  ASSERT_EQ(stats.per_structure_size(), 2);
  EXPECT_DOUBLE_EQ(stats.per_structure(0).pairwise_order_agreement(), 1.0);
  EXPECT_DOUBLE_EQ(stats.per_structure(1).pairwise_order_agreement(), 0.0);
  EXPECT_DOUBLE_EQ(stats.per_structure(1).modal_order_share(), 0.5);
  EXPECT_EQ(stats.per_structure(1).grid(), "xxx../...../.....");
  EXPECT_DOUBLE_EQ(stats.mean_pairwise_order_agreement(), 0.5);
}

TEST_P(DemostoreTest, ReflectionListsTheStoreAndHealth) {
  EXPECT_THAT(testing::ReflectionListServices(channel_),
              ::testing::IsSupersetOf({"robotteam.v1.DemonstrationStore", "grpc.health.v1.Health"}));
}

// Two store processes' worth of service on one PostgreSQL database, as replicas behind a
// balancer: what one stores the other reads, and a promotion through one reaches a watch open on
// the other (each watch polls the registry every 200 ms: the bound is generous for a loaded
// machine).
TEST(DemostoreReplicasTest, TwoServicesOnOnePostgresDatabaseShareSubmitsAndPromotions) {
  std::string skip;
  testing::PostgresCluster* cluster = testing::PostgresCluster::Shared(&skip);
  if (cluster == nullptr) GTEST_SKIP() << "PostgreSQL: " << skip;
  const std::string db = cluster->CreateDatabase();
  struct Replica {
    std::unique_ptr<storage::Store> store;
    std::unique_ptr<server::ServiceHost> host;
    std::unique_ptr<demostore::DemostoreService> service;
    std::unique_ptr<v1::DemonstrationStore::Stub> stub;
  };
  auto start = [&](Replica* r) {
    auto store = storage::Store::Open(db);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    r->store = std::move(*store);
    r->host = std::make_unique<server::ServiceHost>("demostore", server::ServerOptions{});
    r->service = std::make_unique<demostore::DemostoreService>(*r->store, r->host->authorizer());
    r->host->AddService(r->service.get(), v1::DemonstrationStore::service_full_name());
    r->host->OnShutdown([r] { r->service->Shutdown(); });
    ASSERT_TRUE(r->host->Start().ok());
    r->stub = v1::DemonstrationStore::NewStub(
        grpc::CreateChannel(r->host->address(), grpc::InsecureChannelCredentials()));
  };
  Replica a, b;
  start(&a);
  start(&b);

  {
    grpc::ClientContext ctx;
    v1::SubmitDemonstrationRequest request;
    *request.mutable_demonstration() = Tower();
    request.set_client_request_id("tablet-1");
    v1::Demonstration stored;
    ASSERT_TRUE(a.stub->SubmitDemonstration(&ctx, request, &stored).ok());
    grpc::ClientContext again;
    v1::Demonstration retried;
    ASSERT_TRUE(b.stub->SubmitDemonstration(&again, request, &retried).ok());
    EXPECT_EQ(retried.name(), stored.name());  // the retry through the other replica stored nothing
    grpc::ClientContext get;
    v1::GetDemonstrationRequest get_request;
    get_request.set_name(stored.name());
    v1::Demonstration back;
    ASSERT_TRUE(b.stub->GetDemonstration(&get, get_request, &back).ok());
    EXPECT_EQ(back.demonstrator(), Tower().demonstrator());
  }

  storage::ModelRecord meta;
  meta.artifact_sha256 = Sha256Hex("one");
  ASSERT_TRUE(a.store->PutModel(meta, "one", /*promote=*/true).ok());
  meta.artifact_sha256 = Sha256Hex("two");
  ASSERT_TRUE(a.store->PutModel(meta, "two", /*promote=*/false).ok());

  grpc::ClientContext watch_ctx;
  auto reader = b.stub->WatchProductionModel(&watch_ctx, {});
  v1::Model seen;
  ASSERT_TRUE(reader->Read(&seen));
  EXPECT_EQ(seen.name(), "models/1");
  const auto promoted = std::chrono::steady_clock::now();
  {
    grpc::ClientContext ctx;
    v1::PromoteModelRequest promote;
    promote.set_name("models/2");
    v1::Model out;
    ASSERT_TRUE(a.stub->PromoteModel(&ctx, promote, &out).ok());
  }
  ASSERT_TRUE(reader->Read(&seen));
  EXPECT_EQ(seen.name(), "models/2");
  const auto latency = std::chrono::steady_clock::now() - promoted;
  EXPECT_LT(latency, std::chrono::seconds(2));
  std::printf("promotion through one replica seen by the other's watch after %lld ms\n",
              static_cast<long long>(
                  std::chrono::duration_cast<std::chrono::milliseconds>(latency).count()));
  watch_ctx.TryCancel();
  reader->Finish().ok();
  for (Replica* r : {&a, &b}) {
    r->host->Shutdown();
    r->host.reset();
    r->service.reset();
    r->store.reset();
  }
  cluster->DropDatabase(db);
}

INSTANTIATE_TEST_SUITE_P(Backends, DemostoreTest,
                         ::testing::Values(Backend::kSqlite, Backend::kPostgres), BackendName);
INSTANTIATE_TEST_SUITE_P(Backends, ModelRegistryTest,
                         ::testing::Values(Backend::kSqlite, Backend::kPostgres), BackendName);

}  // namespace
}  // namespace robotteam
