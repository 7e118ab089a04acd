// The Predictor service through real gRPC channels, against a real store holding real trained
// models.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <random>
#include <thread>

#include "core/generate.h"
#include "core/sha256.h"
#include "robotteam/v1/predictor.grpc.pb.h"
#include "tests/services/service_fixtures.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
using testing::PredictorServer;
namespace v1 = robotteam::v1;

// Places `steps` in order on an empty construction of `grid`; true when each is valid and the
// result is exactly the structure.
::testing::AssertionResult BuildsExactly(const std::string& grid, const v1::Plan& plan) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  auto target = Structure::ParseValid(spec, grid);
  if (!target.ok()) return ::testing::AssertionFailure() << target.status().ToString();
  State state(*target);
  for (int i = 0; i < plan.steps_size(); ++i) {
    auto a = convert::ActionFromProto(spec, plan.steps(i).action());
    if (!a.ok()) return ::testing::AssertionFailure() << a.status().ToString();
    if (Status s = state.Apply(*a); !s.ok()) {
      return ::testing::AssertionFailure() << "step " << i + 1 << ": " << s.ToString();
    }
  }
  if (!state.IsComplete()) return ::testing::AssertionFailure() << "incomplete";
  return ::testing::AssertionSuccess();
}

class PredictorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data_ = store_.SubmitSynthetic(
        {.structures = 16, .test_structures = 8, .demonstrators = 4, .demos_per_structure = 2});
  }
  std::string Train(bool promote, uint64_t seed = 7) {
    return testing::TrainAndUpload(client_, data_.train, testing::SmallNetwork(3, seed), promote);
  }
  grpc::Status Plan(PredictorServer& p, const std::string& grid, v1::PlanResponse* out,
                    int beam = 0) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::PlanRequest request;
    request.set_grid(grid);
    if (beam > 0) {
      request.set_strategy(v1::BEAM);
      request.set_beam_width(beam);
    }
    return p.stub().Plan(&ctx, request, out);
  }

  testing::StoreServer store_;
  server::StoreClient client_{{.address = store_.address(), .max_message_bytes = 64 << 20}};
  synth::SynthDataset data_;
};

TEST_F(PredictorTest, NotServingUntilAModelIsPromotedThenValidTopK) {
  PredictorServer predictor(store_.address());
  EXPECT_EQ(predictor.Health(), grpc::health::v1::HealthCheckResponse::NOT_SERVING);
  v1::PredictNextRequest request;
  request.set_grid(data_.test_structures[0].structure.ToText());
  {
    grpc::ClientContext ctx;
    v1::PredictNextResponse response;
    EXPECT_EQ(predictor.stub().PredictNext(&ctx, request, &response).error_code(),
              grpc::StatusCode::UNAVAILABLE);
  }
  const std::string model = Train(/*promote=*/true);
  ASSERT_TRUE(predictor.WaitForModel(model));
  EXPECT_EQ(predictor.Health(), grpc::health::v1::HealthCheckResponse::SERVING);

  grpc::ClientContext ctx;
  v1::PredictNextResponse response;
  request.set_top_k(3);
  ASSERT_TRUE(predictor.stub().PredictNext(&ctx, request, &response).ok());
  EXPECT_EQ(response.model(), model);
  ASSERT_GE(response.actions_size(), 1);
  ASSERT_LE(response.actions_size(), 3);
  State empty(data_.test_structures[0].structure);
  double sum = 0;
  for (int i = 0; i < response.actions_size(); ++i) {
    const auto& a = response.actions(i);
    EXPECT_TRUE(a.valid());
    EXPECT_TRUE(empty.CanApply(a.action_id()));
    if (i > 0) {
      EXPECT_GE(response.actions(i - 1).probability(), a.probability());
    }
    sum += a.probability();
  }
  EXPECT_LE(sum, 1.0 + 1e-6);
}

TEST_F(PredictorTest, RawDistributionIncludesInvalidActionsMarkedSo) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  grpc::ClientContext ctx;
  v1::PredictNextRequest request;
  request.set_grid(data_.test_structures[0].structure.ToText());
  request.set_raw_distribution(true);
  request.set_top_k(90);
  v1::PredictNextResponse response;
  ASSERT_TRUE(predictor.stub().PredictNext(&ctx, request, &response).ok());
  EXPECT_EQ(response.actions_size(), 90);
  int invalid = 0;
  double sum = 0;
  for (const auto& a : response.actions()) {
    invalid += a.valid() ? 0 : 1;
    sum += a.probability();
  }
  EXPECT_GT(invalid, 0);
  EXPECT_NEAR(sum, 1.0, 1e-4);
}

TEST_F(PredictorTest, EveryPlanBuildsItsStructureExactlyOverManyRandomStructures) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  std::mt19937_64 rng(2024);
  for (int i = 0; i < 300; ++i) {
    // Patternless structures of every size, from one block to a full workspace.
    const std::string grid =
        RandomValidStructure(WorkspaceSpec::Default(), rng, UniformDouble(rng)).ToText();
    v1::PlanResponse response;
    const int beam = i % 10 == 0 ? 8 : 0;
    grpc::Status s = Plan(predictor, grid, &response, beam);
    ASSERT_TRUE(s.ok()) << grid << ": " << s.error_message();
    ASSERT_TRUE(BuildsExactly(grid, response.plan())) << grid;
    EXPECT_EQ(response.plan().model(), "models/1");
    EXPECT_LE(response.plan().log_likelihood(), 0);
  }
}

TEST_F(PredictorTest, BeamPlanIsAtLeastAsLikelyAsGreedy) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  for (const auto& s : data_.test_structures) {
    v1::PlanResponse greedy, beam;
    ASSERT_TRUE(Plan(predictor, s.structure.ToText(), &greedy).ok());
    ASSERT_TRUE(Plan(predictor, s.structure.ToText(), &beam, 8).ok());
    EXPECT_GE(beam.plan().log_likelihood(), greedy.plan().log_likelihood() - 1e-6);
  }
}

TEST_F(PredictorTest, InvalidStructureAndBadStepsAreInvalidArgumentWithTheReason) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  v1::PlanResponse plan;
  grpc::Status s = Plan(predictor, "...../...../.....|x..../...../.....", &plan);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("nothing beneath it"));

  grpc::ClientContext ctx;
  v1::PredictNextRequest request;
  request.set_grid("xx.../...../.....");
  auto* a = request.add_actions_so_far();
  a->set_level(0);
  a->set_row(0);
  a->set_col(3);
  a->set_block("CUBE");
  v1::PredictNextResponse response;
  s = predictor.stub().PredictNext(&ctx, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("actions_so_far: step 1"));

  grpc::ClientContext ctx2;
  request.clear_actions_so_far();
  request.set_built_grid("...x./...../.....");
  s = predictor.stub().PredictNext(&ctx2, request, &response);
  EXPECT_THAT(s.error_message(), HasSubstr("built"));
}

TEST_F(PredictorTest, BuiltGridAndActionsSoFarGiveTheSameAnswer) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  const Demonstration& demo = data_.test[0];
  v1::Demonstration proto;
  convert::DemonstrationToProto(demo, &proto);
  v1::PredictNextRequest by_actions, by_grid;
  by_actions.set_grid(proto.grid());
  by_grid.set_grid(proto.grid());
  Structure built(WorkspaceSpec::Default());
  for (int i = 0; i < 3; ++i) {
    *by_actions.add_actions_so_far() = proto.actions(i);
    built.Set(demo.actions[i].cell, demo.actions[i].block);
  }
  by_grid.set_built_grid(built.ToText());
  v1::BatchPredictNextRequest batch;
  *batch.add_requests() = by_actions;
  *batch.add_requests() = by_grid;
  grpc::ClientContext ctx;
  v1::BatchPredictNextResponse response;
  ASSERT_TRUE(predictor.stub().BatchPredictNext(&ctx, batch, &response).ok());
  ASSERT_EQ(response.responses_size(), 2);
  ASSERT_EQ(response.responses(0).actions_size(), response.responses(1).actions_size());
  for (int i = 0; i < response.responses(0).actions_size(); ++i) {
    EXPECT_EQ(response.responses(0).actions(i).action_id(),
              response.responses(1).actions(i).action_id());
  }
  // The batched answer equals the single one.
  grpc::ClientContext single_ctx;
  v1::PredictNextResponse single;
  ASSERT_TRUE(predictor.stub().PredictNext(&single_ctx, by_actions, &single).ok());
  EXPECT_EQ(single.actions(0).action_id(), response.responses(0).actions(0).action_id());
  EXPECT_NEAR(single.actions(0).probability(), response.responses(0).actions(0).probability(), 1e-5);
}

TEST_F(PredictorTest, ScorePlanOfThePlanMatchesItsLikelihoodAndNamesABadStep) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  const std::string grid = data_.test_structures[1].structure.ToText();
  v1::PlanResponse plan;
  ASSERT_TRUE(Plan(predictor, grid, &plan).ok());
  v1::ScorePlanRequest request;
  request.set_grid(grid);
  for (const auto& step : plan.plan().steps()) *request.add_actions() = step.action();
  {
    grpc::ClientContext ctx;
    v1::ScorePlanResponse score;
    ASSERT_TRUE(predictor.stub().ScorePlan(&ctx, request, &score).ok());
    EXPECT_NEAR(score.log_likelihood(), plan.plan().log_likelihood(), 1e-3);
    EXPECT_DOUBLE_EQ(score.top1_fraction(), 1.0);  // greedy takes each step's first choice
  }
  std::swap(*request.mutable_actions(0), *request.mutable_actions(request.actions_size() - 1));
  grpc::ClientContext ctx;
  v1::ScorePlanResponse score;
  grpc::Status s = predictor.stub().ScorePlan(&ctx, request, &score);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("actions: step"));
}

TEST_F(PredictorTest, PromotionWhileRequestsRunFailsNoRequest) {
  const std::string first = Train(true, 1);
  const std::string second = Train(false, 2);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel(first));
  std::atomic<bool> stop{false};
  std::atomic<int> ok{0}, failed{0};
  std::set<std::string> seen;
  std::mutex seen_mu;
  std::vector<std::thread> clients;
  for (int t = 0; t < 3; ++t) {
    clients.emplace_back([&, t] {
      v1::PredictNextRequest request;
      request.set_grid(data_.test_structures[t].structure.ToText());
      while (!stop) {
        grpc::ClientContext ctx;
        v1::PredictNextResponse response;
        if (predictor.stub().PredictNext(&ctx, request, &response).ok()) {
          ++ok;
          std::lock_guard lock(seen_mu);
          seen.insert(response.model());
        } else {
          ++failed;
        }
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  grpc::ClientContext ctx;
  v1::PromoteModelRequest promote;
  promote.set_name(second);
  v1::Model promoted;
  ASSERT_TRUE(client_.stub().PromoteModel(&ctx, promote, &promoted).ok());
  EXPECT_TRUE(predictor.WaitForModel(second));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  stop = true;
  for (auto& c : clients) c.join();
  EXPECT_EQ(failed, 0);
  EXPECT_GT(ok, 20);
  EXPECT_EQ(seen, (std::set<std::string>{first, second}));
}

TEST_F(PredictorTest, CorruptPromotedModelIsRefusedAndTheOldOneKeepsServing) {
  const std::string good = Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel(good));
  // Bytes that the store accepts (their checksum is right) but that are no model artifact.
  auto bad = client_.UploadModel(std::string(4096, '\x07'), {}, /*promote=*/true);
  ASSERT_TRUE(bad.ok()) << bad.status().ToString();
  // The refusal is immediate on load; give the watch time to deliver and refuse it.
  auto refused = predictor.models().Load(bad->name());
  EXPECT_EQ(refused.status().code(), StatusCode::kDataLoss);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(predictor.ServingModel(), good);
  v1::PlanResponse plan;
  EXPECT_TRUE(Plan(predictor, data_.test_structures[0].structure.ToText(), &plan).ok());
}

TEST_F(PredictorTest, AVersionPinnedByFlagOrRequestServesIt) {
  const std::string first = Train(true, 1);
  const std::string second = Train(true, 2);  // production now
  PredictorServer pinned(store_.address(), first);
  ASSERT_TRUE(pinned.WaitForModel(first));
  grpc::ClientContext ctx;
  v1::ServingModel serving;
  ASSERT_TRUE(pinned.stub().GetServingModel(&ctx, {}, &serving).ok());
  EXPECT_TRUE(serving.pinned());

  PredictorServer following(store_.address());
  ASSERT_TRUE(following.WaitForModel(second));
  grpc::ClientContext ctx2;
  v1::PredictNextRequest request;
  request.set_grid(data_.test_structures[0].structure.ToText());
  request.mutable_selector()->set_model(first);
  v1::PredictNextResponse response;
  ASSERT_TRUE(following.stub().PredictNext(&ctx2, request, &response).ok());
  EXPECT_EQ(response.model(), first);
  grpc::ClientContext ctx3;
  request.mutable_selector()->set_model("models/99");
  EXPECT_EQ(following.stub().PredictNext(&ctx3, request, &response).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(PredictorTest, PlanHonoursTheCallsDeadline) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  Structure full(WorkspaceSpec::Default());
  for (int cell = 0; cell < full.spec().cell_count(); ++cell) full.SetIndex(cell, cell % 2);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::microseconds(300));
  v1::PlanRequest request;
  request.set_grid(full.ToText());
  request.set_strategy(v1::BEAM);
  request.set_beam_width(64);
  v1::PlanResponse response;
  EXPECT_EQ(predictor.stub().Plan(&ctx, request, &response).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
}

TEST_F(PredictorTest, OversizedBatchAndBeamAreRefusedNamingTheLimit) {
  Train(true);
  PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel("models/1"));
  v1::BatchPredictNextRequest batch;
  for (int i = 0; i < 1025; ++i) batch.add_requests()->set_grid("x..../...../.....");
  grpc::ClientContext ctx;
  v1::BatchPredictNextResponse response;
  grpc::Status s = predictor.stub().BatchPredictNext(&ctx, batch, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("max_batch"));
  v1::PlanResponse plan;
  s = Plan(predictor, "x..../...../.....", &plan, 65);
  EXPECT_THAT(s.error_message(), HasSubstr("beam_width: 65"));
}

}  // namespace
}  // namespace robotteam
