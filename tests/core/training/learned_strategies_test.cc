#include "core/training/learned_strategies.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "core/generate.h"
#include "core/training/evaluation.h"
#include "core/training/ordering_rules.h"

namespace robotteam::training {
namespace {

using ::testing::HasSubstr;

// Bottom-up row by row, and bottom-up column by column from the far side: two people whose
// orders differ on almost every structure.
OrderingRule RuleA() { return OrderingRule::RowMajor(); }
OrderingRule RuleB() {
  OrderingRule r;
  r.priority = {OrderingRule::kLevel, OrderingRule::kCol, OrderingRule::kRow};
  r.descending[OrderingRule::kCol] = true;
  r.descending[OrderingRule::kRow] = true;
  return r;
}

Demonstration Follow(const OrderingRule& rule, const Structure& s, const std::string& person) {
  Demonstration d;
  d.structure = s;
  d.demonstrator = person;
  d.source = DemoSource::kSynthetic;
  bool complete = false;
  for (int id : GreedyRollout(OrderingRulePolicy(rule), s, true, &complete)) {
    d.actions.push_back(s.spec().ActionAt(id));
  }
  return d;
}

// `structures` random structures, each built once by person A and once by person B:
// demonstrations 2i are A's, 2i + 1 B's.
std::vector<Demonstration> TwoPeople(int structures, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Demonstration> demos;
  for (int i = 0; i < structures; ++i) {
    const Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.5);
    demos.push_back(Follow(RuleA(), s, "a"));
    demos.push_back(Follow(RuleB(), s, "b"));
  }
  return demos;
}

// The fraction of demonstrations whose cluster is the majority cluster of their person (A:
// even, B: odd), with the two people in different clusters; 0 when they share one.
double Purity(const std::vector<int>& assignment) {
  std::vector<int> a(4, 0), b(4, 0);
  for (size_t d = 0; d < assignment.size(); ++d) {
    ++(d % 2 == 0 ? a : b)[static_cast<size_t>(assignment[d])];
  }
  const int ma = static_cast<int>(std::max_element(a.begin(), a.end()) - a.begin());
  const int mb = static_cast<int>(std::max_element(b.begin(), b.end()) - b.begin());
  if (ma == mb) return 0;
  return static_cast<double>(a[static_cast<size_t>(ma)] + b[static_cast<size_t>(mb)]) /
         static_cast<double>(assignment.size());
}

// The E-step on a hand-made matrix: each demonstration goes to the network it is likeliest
// under, the cluster's share tipping only a near tie.
TEST(LearnedStrategiesTest, TheEStepMovesEachDemonstrationToItsLikeliestNetwork) {
  const std::vector<std::vector<double>> ll = {
      {-1, -9}, {-8, -2}, {-3, -3.1}, {-3.1, -3}, {-10, -1}, {-2, -20}};
  // Cluster 1 holds 4 of the 6 now, so in the near ties (rows 2 and 3, 0.1 apart) its larger
  // share (log 5/8 against log 3/8, 0.51 apart) wins.
  const std::vector<int> current = {1, 1, 0, 1, 1, 0};
  const std::vector<int> states(6, 10);
  EXPECT_EQ(AssignDemonstrations(ll, current, states), (std::vector<int>{0, 1, 1, 1, 1, 0}));
}

// A cluster the E-step would leave empty takes the demonstrations explained worst per state.
TEST(LearnedStrategiesTest, AClusterLeftEmptyTakesTheWorstExplainedDemonstrations) {
  const std::vector<std::vector<double>> ll = {
      {-1, -50, -50}, {-2, -50, -50}, {-30, -50, -50}, {-3, -50, -50},
      {-50, -1, -50}, {-50, -2, -50}, {-50, -3, -50}, {-50, -4, -50}};
  const std::vector<int> current(8, 0);
  const std::vector<int> states(8, 10);
  const std::vector<int> assignment = AssignDemonstrations(ll, current, states);
  // n / (4k) = 0, so at least one: demonstration 2, the worst explained (-3 per state).
  EXPECT_EQ(assignment, (std::vector<int>{0, 0, 2, 0, 1, 1, 1, 1}));
}

// With the two people's rules as the networks, each demonstration's whole sequence is certain
// under its own rule (log 1 = 0) and near impossible under the other; the E-step then sorts the
// demonstrations by person exactly.
TEST(LearnedStrategiesTest, SequenceLikelihoodsUnderTheTrueStrategiesSortThePeople) {
  const std::vector<Demonstration> demos = TwoPeople(6, 3);
  const OrderingRulePolicy a(RuleA()), b(RuleB());
  const std::vector<const NextActionPolicy*> policies = {&a, &b};
  StatusOr<std::vector<std::vector<double>>> ll = SequenceLogLikelihoods(policies, demos);
  ASSERT_TRUE(ll.ok()) << ll.status().ToString();
  for (size_t d = 0; d < demos.size(); ++d) {
    EXPECT_NEAR((*ll)[d][d % 2], 0.0, 1e-3) << d;
    EXPECT_LT((*ll)[d][1 - d % 2], -10.0) << d;
  }
  std::vector<int> states;
  for (const Demonstration& d : demos) states.push_back(static_cast<int>(d.actions.size()));
  const std::vector<int> wrong(demos.size(), 0);
  const std::vector<int> sorted = AssignDemonstrations(*ll, wrong, states);
  for (size_t d = 0; d < demos.size(); ++d) EXPECT_EQ(sorted[d], static_cast<int>(d % 2)) << d;
}

// The initialisation alone, from which rules agree with each demonstration, separates two
// people who follow different rules.
TEST(LearnedStrategiesTest, ClusteringByRulesSeparatesTwoPeople) {
  const std::vector<Demonstration> demos = TwoPeople(10, 4);
  StatusOr<std::vector<int>> clusters = ClusterByRules(demos, 2, 1);
  ASSERT_TRUE(clusters.ok()) << clusters.status().ToString();
  EXPECT_EQ(Purity(*clusters), 1.0);
  EXPECT_THAT(ClusterByRules(demos, 0, 1).status().message(), HasSubstr("strategies: 0"));
  EXPECT_THAT(ClusterByRules({demos[0]}, 2, 1).status().message(), HasSubstr("too few"));
}

TrainingOptions Tiny() {
  TrainingOptions o;
  o.conv_channels = {8, 8};
  o.dense_units = {8};
  o.head = nn::Head::kPerCell;
  o.global_context = true;
  o.cell_features = true;
  o.masked_loss = true;
  o.input_encoding = InputEncoding::kStateAndHistory;
  o.batch_size = 32;
  o.learning_rate = 3e-3;
  o.validation_fraction = 0;
  o.seed = 7;
  return o;
}

std::vector<TrainingExample> Examples(const std::vector<Demonstration>& demos) {
  std::vector<TrainingExample> examples;
  for (size_t d = 0; d < demos.size(); ++d) {
    State state(demos[d].structure);
    std::vector<int> history;
    for (const Action& a : demos[d].actions) {
      const int id = demos[d].structure.spec().ActionId(a);
      examples.push_back({.state = state.Encoding(), .action = id,
                          .group = static_cast<int64_t>(d / 2), .history = history});
      state.ApplyUnchecked(id);
      history.push_back(id);
    }
  }
  return examples;
}

// The whole EM on two people's demonstrations, started as the trainer starts it from a network
// trained on everyone: the two networks end up one per person, each explaining its person's
// demonstrations better than the other's.
TEST(LearnedStrategiesTest, EmLearnsOneNetworkPerPerson) {
  const std::vector<Demonstration> demos = TwoPeople(12, 5);
  TrainingOptions o = Tiny();
  o.epochs = 6;
  StatusOr<TrainingOutcome> everyone =
      Train(WorkspaceSpec::Default(), Examples(demos), {}, o, nullptr);
  ASSERT_TRUE(everyone.ok()) << everyone.status().ToString();
  const std::span<const float> start = everyone->model.flat_parameters();
  StatusOr<LearnedStrategies> learned = LearnStrategies(
      WorkspaceSpec::Default(), demos, Tiny(), start,
      {.strategies = 2, .iterations = 1, .epochs = 6}, nullptr);
  ASSERT_TRUE(learned.ok()) << learned.status().ToString();
  ASSERT_EQ(learned->networks.size(), 2u);
  ASSERT_EQ(learned->assignment.size(), demos.size());
  EXPECT_GE(Purity(learned->assignment), 0.9);
  ASSERT_FALSE(learned->mean_log_likelihood.empty());
  EXPECT_LT(learned->mean_log_likelihood.back(), 0.0);

  std::vector<NetworkPolicy> networks;
  for (const TrainingOutcome& n : learned->networks) networks.emplace_back(n.model, n.input);
  const std::vector<const NextActionPolicy*> pointers = {&networks[0], &networks[1]};
  StatusOr<std::vector<std::vector<double>>> ll = SequenceLogLikelihoods(pointers, demos);
  ASSERT_TRUE(ll.ok());
  int right = 0;
  for (size_t d = 0; d < demos.size(); ++d) {
    const int own = learned->assignment[d];
    right += (*ll)[d][static_cast<size_t>(own)] > (*ll)[d][static_cast<size_t>(1 - own)] ? 1 : 0;
  }
  EXPECT_EQ(right, static_cast<int>(demos.size()));

  // Deterministic: the same inputs give the same assignment.
  StatusOr<LearnedStrategies> again = LearnStrategies(
      WorkspaceSpec::Default(), demos, Tiny(), start,
      {.strategies = 2, .iterations = 1, .epochs = 6}, nullptr);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->assignment, learned->assignment);
}

// The same with the strategies as rows of one network's strategy embedding.
TEST(LearnedStrategiesTest, EmWithAStrategyEmbeddingLearnsOneRowPerPerson) {
  const std::vector<Demonstration> demos = TwoPeople(12, 5);
  TrainingOptions o = Tiny();
  o.epochs = 8;
  StatusOr<LearnedStrategies> learned = LearnStrategies(
      WorkspaceSpec::Default(), demos, o, {},
      {.strategies = 2, .iterations = 1, .epochs = 4, .embedding_dim = 4}, nullptr);
  ASSERT_TRUE(learned.ok()) << learned.status().ToString();
  ASSERT_EQ(learned->networks.size(), 1u);
  EXPECT_EQ(learned->persons, (std::vector<std::string>{"strategy 1", "strategy 2"}));
  EXPECT_GE(Purity(learned->assignment), 0.9);
  const std::vector<StrategyPolicy> policies = learned->Policies();
  ASSERT_EQ(policies.size(), 2u);
  const std::vector<const NextActionPolicy*> pointers = {&policies[0], &policies[1]};
  StatusOr<std::vector<std::vector<double>>> ll = SequenceLogLikelihoods(pointers, demos);
  ASSERT_TRUE(ll.ok());
  int right = 0;
  for (size_t d = 0; d < demos.size(); ++d) {
    const int own = learned->assignment[d];
    right += (*ll)[d][static_cast<size_t>(own)] > (*ll)[d][static_cast<size_t>(1 - own)] ? 1 : 0;
  }
  EXPECT_GE(right, static_cast<int>(demos.size()) - 1);
}

TEST(LearnedStrategiesTest, BadOptionsAreRefusedByName) {
  const std::vector<Demonstration> demos = TwoPeople(2, 6);
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_THAT(LearnStrategies(spec, demos, Tiny(), {}, {.strategies = 1}, nullptr)
                  .status().message(),
              HasSubstr("strategies: 1 is not at least 2"));
  EXPECT_THAT(LearnStrategies(spec, demos, Tiny(), {}, {.strategies = 2, .epochs = 0}, nullptr)
                  .status().message(),
              HasSubstr("epochs: 0"));
  EXPECT_THAT(LearnStrategies(spec, demos, Tiny(), {}, {.strategies = 2, .iterations = -1},
                              nullptr)
                  .status().message(),
              HasSubstr("iterations: -1"));
  TrainingOptions person = Tiny();
  person.embedding_dim = 4;
  EXPECT_THAT(LearnStrategies(spec, demos, person, {}, {.strategies = 2}, nullptr)
                  .status().message(),
              HasSubstr("embedding_dim: 4"));
  EXPECT_THAT(LearnStrategies(spec, {demos[0]}, Tiny(), {}, {.strategies = 2}, nullptr)
                  .status().message(),
              HasSubstr("too few"));
  const std::vector<float> wrong(3, 0.0f);
  EXPECT_THAT(LearnStrategies(spec, demos, Tiny(), wrong, {.strategies = 2, .iterations = 0,
                                                           .epochs = 1},
                              nullptr)
                  .status().message(),
              HasSubstr("strategy 0: initial_parameters: 3 values"));
}

// Started from a network's weights with a learning rate too small to move them, training
// returns that network.
TEST(LearnedStrategiesTest, TrainingStartsFromTheGivenWeights) {
  const std::vector<TrainingExample> examples = Examples(TwoPeople(3, 8));
  TrainingOptions o = Tiny();
  o.epochs = 1;
  StatusOr<TrainingOutcome> first = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  o.seed = 99;  // another initialisation, which the given weights replace
  o.learning_rate = 1e-12;
  const auto params = first->model.flat_parameters();
  o.initial_parameters.assign(params.begin(), params.end());
  StatusOr<TrainingOutcome> again = Train(WorkspaceSpec::Default(), examples, {}, o, nullptr);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  const auto after = again->model.flat_parameters();
  ASSERT_EQ(after.size(), params.size());
  for (size_t i = 0; i < params.size(); ++i) EXPECT_NEAR(after[i], params[i], 1e-5) << i;
}

}  // namespace
}  // namespace robotteam::training
