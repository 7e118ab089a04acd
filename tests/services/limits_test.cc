// Issue 9, item 3: every limit breached over a real loopback channel gets RESOURCE_EXHAUSTED or
// INVALID_ARGUMENT with the limit named, and the service goes on serving other calls.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <thread>

#include "robotteam/v1/gateway.grpc.pb.h"
#include "services/common/limits.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/team_control.h"
#include "tests/services/service_fixtures.h"
#include "tests/services/trainer_fixture.h"
#include "tests/util/store_util.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using testing::OwnChannel;
namespace v1 = robotteam::v1;

// A channel with its own connection: gRPC shares one connection between channels to the same
// address by default, and the stream limit counts per connection.
v1::SubmitDemonstrationRequest ValidSubmit(uint64_t seed) {
  std::mt19937_64 rng(seed);
  return testing::RandomSubmission(rng, 0.4, "p01");
}

grpc::Status Submit(v1::DemonstrationStore::Stub& stub, const v1::SubmitDemonstrationRequest& r) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  v1::Demonstration out;
  return stub.SubmitDemonstration(&ctx, r, &out);
}

// Waits up to 5 s for `condition`.
template <typename F>
bool Eventually(F condition) {
  for (int i = 0; i < 500; ++i) {
    if (condition()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return condition();
}

TEST(LimitsTest, MessageOverMaxMessageBytesIsResourceExhaustedNamingTheLimit) {
  testing::StoreServer store(server::ServerOptions{.max_message_bytes = 64 << 10});
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  v1::SubmitDemonstrationRequest big = ValidSubmit(1);
  big.mutable_demonstration()->set_demonstrator(std::string(100 << 10, 'p'));
  grpc::Status s = Submit(*stub, big);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  // gRPC's own message names the limit: "...larger than max (102453 vs. 65536)".
  EXPECT_THAT(s.error_message(), HasSubstr("65536"));
  EXPECT_TRUE(Submit(*stub, ValidSubmit(2)).ok()) << "the store stopped serving";
}

TEST(LimitsTest, MoreActionsThanCellsIsInvalidArgumentNamingTheLimit) {
  testing::StoreServer store;
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  v1::SubmitDemonstrationRequest padded = ValidSubmit(3);
  const v1::Action first = padded.demonstration().actions(0);
  while (padded.demonstration().actions_size() <= WorkspaceSpec::Default().cell_count()) {
    *padded.mutable_demonstration()->add_actions() = first;
  }
  grpc::Status s = Submit(*stub, padded);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("max_actions_per_demonstration"));
  EXPECT_THAT(s.error_message(), HasSubstr("over the limit of 45"));
  EXPECT_TRUE(Submit(*stub, ValidSubmit(4)).ok());
}

TEST(LimitsTest, ValidatePageSizeNamesTheFieldAndTheLimit) {
  EXPECT_TRUE(server::ValidatePageSize("page_size", 0).ok());
  EXPECT_TRUE(server::ValidatePageSize("page_size", server::kMaxPageSize).ok());
  Status over = server::ValidatePageSize("page_size", server::kMaxPageSize + 1);
  EXPECT_EQ(over.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(over.message(), "page_size: 1001 is over the limit of 1000 (max_page_size)");
  EXPECT_EQ(server::ValidatePageSize("page_size", -1).message(),
            "page_size: -1 must not be negative");
  EXPECT_EQ(server::EffectivePageSize(0), server::kDefaultPageSize);
}

TEST(LimitsTest, PageOverTheLimitIsInvalidArgumentOnStoreTrainerAndGateway) {
  testing::StoreServer store;
  testing::TempDir dir;
  testing::TrainerServer trainer(store.address(), dir.File("trainer"));
  auto team = robots::TeamExecutor::Create(robots::TeamConfig{});
  ASSERT_TRUE(team.ok());
  gateway::PredictorPlanSource planner({.address = "127.0.0.1:1"});
  server::StoreClient store_client({.address = store.address()});
  gateway::StoreSink sink(store_client);
  gateway::TeamControl control({.data_dir = dir.File("gateway")}, std::move(*team), &planner,
                               &sink, nullptr);
  ASSERT_TRUE(control.Start().ok());
  server::ServiceHost gateway_host("gateway", {});
  gateway::GatewayService gateway_service(control, gateway_host.authorizer());
  gateway_host.AddService(&gateway_service, v1::RobotGateway::service_full_name());
  gateway_host.OnShutdown([&] { control.Shutdown(); });
  ASSERT_TRUE(gateway_host.Start().ok());

  auto store_stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  auto gateway_stub = v1::RobotGateway::NewStub(OwnChannel(gateway_host.address()));
  for (int page_size : {server::kMaxPageSize + 1, 1 << 30}) {
    SCOPED_TRACE(page_size);
    std::vector<grpc::Status> answers;
    {
      grpc::ClientContext ctx;
      v1::ListDemonstrationsRequest r;
      r.set_page_size(page_size);
      v1::ListDemonstrationsResponse out;
      answers.push_back(store_stub->ListDemonstrations(&ctx, r, &out));
    }
    {
      grpc::ClientContext ctx;
      v1::ListTrainingJobsRequest r;
      r.set_page_size(page_size);
      v1::ListTrainingJobsResponse out;
      answers.push_back(trainer.stub().ListTrainingJobs(&ctx, r, &out));
    }
    {
      grpc::ClientContext ctx;
      v1::ListJobsRequest r;
      r.set_page_size(page_size);
      v1::ListJobsResponse out;
      answers.push_back(gateway_stub->ListJobs(&ctx, r, &out));
    }
    for (const grpc::Status& s : answers) {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
      EXPECT_THAT(s.error_message(), HasSubstr("over the limit of 1000 (max_page_size)"));
    }
  }
  grpc::ClientContext ctx;
  v1::ListJobsRequest r;
  r.set_page_size(server::kMaxPageSize);
  v1::ListJobsResponse out;
  EXPECT_TRUE(gateway_stub->ListJobs(&ctx, r, &out).ok());
  EXPECT_TRUE(Submit(*store_stub, ValidSubmit(5)).ok());
}

// An open WatchProductionModel stream: it stays open until cancelled (no model is promoted).
struct Watch {
  explicit Watch(v1::DemonstrationStore::Stub& stub) {
    v1::WatchProductionModelRequest request;
    request.set_workspace("workspaces/default");
    reader = stub.WatchProductionModel(&ctx, request);
  }
  grpc::Status End() {
    ctx.TryCancel();
    v1::Model m;
    while (reader->Read(&m)) {
    }
    return reader->Finish();
  }
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientReader<v1::Model>> reader;
};

TEST(LimitsTest, StreamsBeyondMaxStreamsPerClientAreResourceExhaustedAndSlotsComeBack) {
  testing::StoreServer store(server::ServerOptions{.max_streams_per_client = 2});
  const server::StreamLimiter& streams = store.host().streams();
  auto a = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  auto b = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  auto first = std::make_unique<Watch>(*a);
  Watch second(*a);
  ASSERT_TRUE(Eventually([&] { return streams.open() == 2; })) << streams.open();

  Watch refused(*a);
  v1::Model m;
  EXPECT_FALSE(refused.reader->Read(&m));
  grpc::Status s = refused.reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("max_streams_per_client 2"));
  EXPECT_THAT(s.error_message(), HasSubstr("WatchProductionModel"));

  // The same client's unary calls and another client's streams go on.
  EXPECT_TRUE(Submit(*a, ValidSubmit(6)).ok());
  Watch other(*b);
  EXPECT_TRUE(Eventually([&] { return streams.open() == 3; })) << streams.open();

  // A stream that ends gives its slot back, and the client may open another.
  first->End();
  first.reset();
  ASSERT_TRUE(Eventually([&] { return streams.open() == 2; })) << streams.open();
  Watch again(*a);
  EXPECT_TRUE(Eventually([&] { return streams.open() == 3; })) << streams.open();
  for (Watch* w : {&second, &other, &again}) EXPECT_EQ(w->End().error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_TRUE(Eventually([&] { return streams.open() == 0; })) << streams.open();
}

TEST(LimitsTest, FullJobQueueIsResourceExhaustedNamingTheLimitAndTheTrainerServesOn) {
  testing::StoreServer store;
  store.SubmitSynthetic({.structures = 6, .test_structures = 0, .demonstrators = 2,
                         .demos_per_structure = 1});
  testing::TempDir dir;
  testing::TrainerServer trainer(store.address(), dir.path(), /*max_queued=*/1);
  v1::TrainingJob job;
  *job.mutable_config() = testing::TinyConfig(500);  // keeps the worker busy
  std::vector<std::string> created;
  grpc::Status refused;
  // The worker takes the first job off the queue; the next fills it; one more is refused.
  for (int i = 0; i < 4 && refused.ok(); ++i) {
    v1::TrainingJob out;
    refused = trainer.Create(job, &out);
    if (refused.ok()) created.push_back(out.name());
    Eventually([&] { return trainer.Get(created.front()).state() != v1::TrainingJob::QUEUED; });
  }
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), HasSubstr("max_queued_jobs 1"));
  grpc::ClientContext ctx;
  v1::ListTrainingJobsResponse listed;
  EXPECT_TRUE(trainer.stub().ListTrainingJobs(&ctx, {}, &listed).ok());
  EXPECT_EQ(listed.jobs_size(), static_cast<int>(created.size()));
  for (const std::string& name : created) {
    grpc::ClientContext cancel_ctx;
    v1::CancelTrainingJobRequest request;
    request.set_name(name);
    v1::TrainingJob out;
    EXPECT_TRUE(trainer.stub().CancelTrainingJob(&cancel_ctx, request, &out).ok());
  }
}

}  // namespace
}  // namespace robotteam
