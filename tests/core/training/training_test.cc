#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "core/generate.h"
#include "core/replay.h"
#include "core/training/evaluation.h"
#include "core/training/training.h"

namespace robotteam::training {
namespace {

using ::testing::HasSubstr;

// A demonstration placing blocks bottom-up in row-major order (what OrderingRule::RowMajor() predicts).
Demonstration RowMajorDemo(const Structure& s) {
  Demonstration d;
  d.structure = s;
  d.demonstrator = "p01";
  d.source = DemoSource::kSynthetic;
  bool complete = false;
  for (int id : GreedyRollout(OrderingRulePolicy(OrderingRule::RowMajor()), s, true, &complete)) {
    d.actions.push_back(s.spec().ActionAt(id));
  }
  return d;
}

std::vector<Demonstration> RowMajorDemos(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Demonstration> out;
  for (int i = 0; i < n; ++i) out.push_back(RowMajorDemo(RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3)));
  return out;
}

std::vector<TrainingExample> Examples(const std::vector<Demonstration>& demos) {
  std::vector<TrainingExample> out;
  for (size_t i = 0; i < demos.size(); ++i) {
    auto pairs = Replay(demos[i]);
    for (auto& p : *pairs) out.push_back({p.state, p.action, static_cast<int64_t>(i)});
  }
  return out;
}

TrainingOptions Small() {
  TrainingOptions o;
  o.conv_channels = {8, 8};
  o.dense_units = {32};
  o.epochs = 12;
  o.batch_size = 32;
  o.learning_rate = 3e-3;
  o.validation_fraction = 0.25;
  o.seed = 5;
  return o;
}

TEST(EvaluationTest, RowMajorRuleIsPerfectOnRowMajorDemonstrations) {
  auto demos = RowMajorDemos(20, 1);
  auto r = Evaluate(OrderingRulePolicy(OrderingRule::RowMajor()), demos);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_DOUBLE_EQ(r->top_k[0], 1.0);
  EXPECT_EQ(r->structures, 20);
  EXPECT_EQ(r->structures_all_correct, 20);
  EXPECT_EQ(r->structures_over_75, 20);
  EXPECT_EQ(r->rollout_complete_masked, 20);
  EXPECT_EQ(r->rollout_complete_unmasked, 20);
  EXPECT_NEAR(r->nll, 0.0, 1e-9);
}

TEST(EvaluationTest, TopKIsMonotoneAndUniformRolloutsComplete) {
  std::mt19937_64 rng(2);
  std::vector<Demonstration> demos;
  for (int i = 0; i < 15; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.5);
    d.actions = RandomValidOrder(d.structure, rng);
    d.demonstrator = "p";
    d.source = DemoSource::kSynthetic;
    demos.push_back(d);
  }
  auto r = Evaluate(UniformValidPolicy(), demos);
  ASSERT_TRUE(r.ok());
  for (int k = 1; k < 5; ++k) EXPECT_GE(r->top_k[k], r->top_k[k - 1]);
  EXPECT_LT(r->top_k[0], 0.7);
  EXPECT_EQ(r->rollout_complete_masked, 15);
  EXPECT_GT(r->nll, 0.0);
}

TEST(EvaluationTest, SameStructureIsOneStructure) {
  auto demos = RowMajorDemos(3, 3);
  demos.push_back(demos[0]);
  auto r = Evaluate(OrderingRulePolicy(OrderingRule::RowMajor()), demos);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->structures, 3);
  EXPECT_EQ(r->per_structure[0].demonstrations, 2);
}

TEST(EvaluationTest, InvalidDemonstrationNamesItsIndexAndStep) {
  auto demos = RowMajorDemos(3, 4);
  std::swap(demos[2].actions[0], demos[2].actions.back());
  auto r = Evaluate(OrderingRulePolicy(OrderingRule::RowMajor()), demos);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("demonstration 2: step"));
}

TEST(TrainingTest, FitsItsDataAndBeatsChanceOnUnseenStructures) {
  auto demos = RowMajorDemos(80, 6);
  TrainingOptions o = Small();
  o.epochs = 40;
  auto out = Train(WorkspaceSpec::Default(), Examples(demos), {}, o, nullptr);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_EQ(out->history.size(), 40u);
  EXPECT_EQ(out->validation_groups.size(), 20u);
  // It fits the training states (the paper's network memorises them) ...
  EXPECT_GT(out->history.back().train_top1, 0.95);
  // ... and generalises far beyond chance (1/90) on held-out structures, raw distribution.
  EXPECT_GT(out->best_validation_top1, 0.2);
  NetworkPolicy net(out->model);
  auto unseen = RowMajorDemos(20, 99);
  auto r = Evaluate(net, unseen);
  ASSERT_TRUE(r.ok());
  auto uniform = Evaluate(UniformValidPolicy(), unseen);
  EXPECT_GT(r->top_k[0], uniform->top_k[0] + 0.1);
  EXPECT_EQ(r->rollout_complete_masked, 20);  // masking guarantees complete builds
}

// Row-major order is a fixed preference among the valid actions, so a network trained on the
// masked softmax has only that to learn, and it carries over to structures it never saw.
TEST(TrainingTest, MaskedLossLearnsARankingThatCarriesOverToUnseenStructures) {
  const auto examples = Examples(RowMajorDemos(80, 6));
  const auto unseen = RowMajorDemos(20, 99);
  double top1[2] = {};
  for (bool masked : {false, true}) {
    TrainingOptions o = Small();
    o.epochs = 20;
    o.masked_loss = masked;
    auto out = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
    ASSERT_TRUE(out.ok()) << out.status().ToString();
    auto r = Evaluate(NetworkPolicy(out->model), unseen);
    ASSERT_TRUE(r.ok());
    top1[masked] = r->top_k[0];
  }
  printf("unseen top-1: all-action loss %.3f, masked loss %.3f\n", top1[0], top1[1]);
  EXPECT_GT(top1[1], 0.85);
  EXPECT_GT(top1[1], top1[0] + 0.05);
}

TEST(TrainingTest, SameSeedGivesTheSameModel) {
  auto examples = Examples(RowMajorDemos(20, 7));
  TrainingOptions o = Small();
  o.epochs = 3;
  auto a = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
  auto b = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
  ASSERT_TRUE(a.ok() && b.ok());
  for (size_t e = 0; e < a->history.size(); ++e) {
    EXPECT_EQ(a->history[e].train_loss, b->history[e].train_loss) << "epoch " << e;
    EXPECT_EQ(a->history[e].validation_top1, b->history[e].validation_top1) << "epoch " << e;
  }
  // Bit-identical weights, whatever the heap layout (see EIGEN_FAST_MATH in CMakeLists.txt).
  ASSERT_EQ(a->model.parameter_count(), b->model.parameter_count());
  for (int64_t i = 0; i < a->model.parameter_count(); ++i) {
    ASSERT_EQ(a->model.flat_parameters()[i], b->model.flat_parameters()[i]) << "parameter " << i;
  }
  o.seed = 6;
  auto c = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
  EXPECT_FALSE(std::equal(a->model.flat_parameters().begin(), a->model.flat_parameters().end(),
                          c->model.flat_parameters().begin()));
}

TEST(TrainingTest, SelfTrainingAddsValidPairsFromUnlabelledStructures) {
  auto examples = Examples(RowMajorDemos(40, 8));
  std::mt19937_64 rng(9);
  std::vector<Structure> unlabelled;
  for (int i = 0; i < 10; ++i) unlabelled.push_back(RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3));
  TrainingOptions o = Small();
  o.epochs = 6;
  o.self_training_rounds = 2;
  std::vector<int> rounds;
  auto out = Train(WorkspaceSpec::Default(), examples, unlabelled, o, [&](const EpochReport& r) {
    rounds.push_back(r.round);
    return true;
  });
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  EXPECT_GT(out->self_training_pairs, 0);
  EXPECT_EQ(rounds.size(), 18u);
  EXPECT_EQ(rounds.back(), 2);
}

// Two people build the same row, "pa" as c0 c2 c1 c3 c4 and "pb" as c2 c0 c4 c1 c3. After
// {c0, c2} the state is the same but the next block is not: only the order tells (pa's last
// block was c2, pb's c0). The first step is a coin toss for anyone who does not know the person.
// So the best top-1 is 0.8 from the state, 0.9 with the history, 1.0 knowing the person.
std::vector<Demonstration> TwoOrdersOfOneRow(int copies) {
  const Structure row = *Structure::ParseValid(WorkspaceSpec::Default(), "xxxxx/...../.....");
  std::vector<Demonstration> demos;
  for (int i = 0; i < copies; ++i) {
    for (const auto& [person, order] : {std::pair{"pa", std::vector<int>{0, 2, 1, 3, 4}},
                                        std::pair{"pb", std::vector<int>{2, 0, 4, 1, 3}}}) {
      Demonstration d{.structure = row, .demonstrator = person};
      for (int col : order) d.actions.push_back(Action{Cell{0, 0, col}, 0});
      demos.push_back(std::move(d));
    }
  }
  return demos;
}

std::vector<TrainingExample> ExamplesWithHistory(const std::vector<Demonstration>& demos) {
  std::vector<TrainingExample> out;
  for (size_t i = 0; i < demos.size(); ++i) {
    auto pairs = Replay(demos[i]);
    std::vector<int> history;
    for (auto& p : *pairs) {
      out.push_back({.state = p.state, .action = p.action, .group = static_cast<int64_t>(i),
                     .history = history, .person = demos[i].demonstrator});
      history.push_back(p.action);
    }
  }
  return out;
}

double TrainedTop1(InputEncoding encoding, int embedding_dim) {
  const auto demos = TwoOrdersOfOneRow(16);
  TrainingOptions o = Small();
  o.validation_fraction = 0;
  o.epochs = 60;
  o.input_encoding = encoding;
  o.embedding_dim = embedding_dim;
  auto out = Train(WorkspaceSpec::Default(), ExamplesWithHistory(demos), {}, o, nullptr);
  EXPECT_TRUE(out.ok()) << out.status().ToString();
  if (!out.ok()) return 0;
  EXPECT_EQ(out->input.uses_person(), embedding_dim > 0);
  if (embedding_dim > 0) {
    EXPECT_EQ(out->input.demonstrators, (std::vector<std::string>{"pa", "pb"}));
  }
  auto r = Evaluate(NetworkPolicy(out->model, out->input), demos);
  EXPECT_TRUE(r.ok());
  return r.ok() ? r->top_k[0] : 0;
}

TEST(TrainingTest, AStateOnlyModelCannotTellTwoOrdersApart) {
  EXPECT_LE(TrainedTop1(InputEncoding::kStateOnly, 0), 0.8 + 1e-9);
}

TEST(TrainingTest, AHistoryAwareModelReadsTheOrderSoFar) {
  EXPECT_GE(TrainedTop1(InputEncoding::kStateAndHistory, 0), 0.9 - 1e-9);
}

TEST(TrainingTest, APersonalisedModelKnowsWhoIsBuilding) {
  EXPECT_GE(TrainedTop1(InputEncoding::kStateOnly, 4), 1.0 - 1e-9);
}

TEST(TrainingTest, AnUnknownPersonGetsThePopulationsPrediction) {
  const auto demos = TwoOrdersOfOneRow(16);
  TrainingOptions o = Small();
  o.validation_fraction = 0;
  o.epochs = 60;
  o.embedding_dim = 4;
  auto out = Train(WorkspaceSpec::Default(), ExamplesWithHistory(demos), {}, o, nullptr);
  ASSERT_TRUE(out.ok());
  NetworkPolicy net(out->model, out->input);
  const State empty(demos[0].structure);
  std::vector<float> pa(90), pb(90), nobody(90), stranger(90);
  net.Distribution(empty, {.person = "pa"}, true, pa.data());
  net.Distribution(empty, {.person = "pb"}, true, pb.data());
  net.Distribution(empty, {}, true, nobody.data());
  net.Distribution(empty, {.person = "p99"}, true, stranger.data());
  EXPECT_GT(pa[0], 0.9);  // pa starts at c0
  EXPECT_GT(pb[2], 0.9);  // pb at c2
  // Row 0 saw both: neither start dominates, and every unknown name is row 0.
  EXPECT_GT(nobody[0], 0.2);
  EXPECT_GT(nobody[2], 0.2);
  EXPECT_EQ(nobody, stranger);
}

TEST(TrainingTest, AHistoryOutsideTheWorkspaceIsRefusedNamingTheStep) {
  auto examples = ExamplesWithHistory(TwoOrdersOfOneRow(1));
  examples[3].history[1] = 500;
  auto out = Train(WorkspaceSpec::Default(), examples, {}, Small(), nullptr);
  EXPECT_EQ(out.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(out.status().message(), HasSubstr("example 3: history[1]: 500 is not an action id"));
}

TEST(TrainingTest, CallbackCancels) {
  auto out = Train(WorkspaceSpec::Default(), Examples(RowMajorDemos(10, 10)), {}, Small(),
                   [](const EpochReport& r) { return r.epoch < 2; });
  EXPECT_EQ(out.status().code(), StatusCode::kCancelled);
}

TEST(TrainingTest, BadOptionsAreNamed) {
  auto examples = Examples(RowMajorDemos(5, 11));
  TrainingOptions o = Small();
  o.batch_size = 0;
  EXPECT_THAT(Train(WorkspaceSpec::Default(), examples, {}, o, nullptr).status().message(),
              HasSubstr("batch_size: 0"));
  o = Small();
  o.validation_fraction = 1.5;
  EXPECT_THAT(Train(WorkspaceSpec::Default(), examples, {}, o, nullptr).status().message(),
              HasSubstr("validation_fraction"));
  EXPECT_THAT(Train(WorkspaceSpec::Default(), {}, {}, Small(), nullptr).status().message(),
              HasSubstr("no training examples"));
  auto wrong = examples;
  wrong[0].action = 500;
  EXPECT_THAT(Train(WorkspaceSpec::Default(), wrong, {}, Small(), nullptr).status().message(),
              HasSubstr("example 0: state or action does not fit"));
}

}  // namespace
}  // namespace robotteam::training
