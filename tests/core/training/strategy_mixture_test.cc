#include "core/training/strategy_mixture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <numeric>

#include "core/generate.h"
#include "core/training/evaluation.h"

namespace robotteam::training {
namespace {

// A person who keeps to "nearest last, then -col +level +row" never slipping: after a few of
// their actions the mixture of every rule follows them, where its prior alone could not.
TEST(StrategyMixtureTest, TheOrderSoFarPicksOutTheRuleAPersonFollows) {
  std::mt19937_64 rng(4);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.8);
  OrderingRule followed;
  followed.nearest_last = true;
  followed.priority = {OrderingRule::kCol, OrderingRule::kLevel, OrderingRule::kRow};
  followed.descending[OrderingRule::kCol] = true;
  bool complete = false;
  const std::vector<int> order = GreedyRollout(OrderingRulePolicy(followed), target, true, &complete);
  ASSERT_TRUE(complete);
  ASSERT_GE(order.size(), 12u);
  const StrategyMixturePolicy mixture(
      nullptr, {.rules = AllOrderingRules(), .slip = 0.1, .switch_rate = 0.01});
  State state(target);
  std::vector<float> probs(90);
  for (size_t t = 0; t < order.size(); ++t) {
    mixture.Distribution(state, {.history = std::span(order).subspan(0, t)}, true, probs.data());
    EXPECT_NEAR(std::accumulate(probs.begin(), probs.end(), 0.0), 1.0, 1e-4) << t;
    for (int a = 0; a < 90; ++a) {
      if (!state.CanApply(a)) {
        EXPECT_EQ(probs[a], 0.0f) << t;
      }
    }
    if (t >= 8) {
      EXPECT_GT(probs[order[t]], 0.8f) << "step " << t;
    }
    state.ApplyUnchecked(order[t]);
  }
}

// Walks a row-major build of a random structure (seed `seed`, fill `fill`) and checks at every
// step that policies `a` and `b` give the same distribution, within 1e-6.
void ExpectSameAlongARowMajorBuild(uint64_t seed, double fill, const NextActionPolicy& a,
                                   const NextActionPolicy& b) {
  std::mt19937_64 rng(seed);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, fill);
  bool complete = false;
  const std::vector<int> order =
      GreedyRollout(OrderingRulePolicy(OrderingRule::RowMajor()), target, true, &complete);
  ASSERT_TRUE(complete);
  State state(target);
  std::vector<float> pa(90), pb(90);
  for (size_t t = 0; t < order.size(); ++t) {
    const PolicyContext context{.history = std::span(order).subspan(0, t)};
    a.Distribution(state, context, true, pa.data());
    b.Distribution(state, context, true, pb.data());
    for (int i = 0; i < 90; ++i) EXPECT_NEAR(pa[i], pb[i], 1e-6) << "step " << t;
    state.ApplyUnchecked(order[t]);
  }
}

// A mixture whose every answer is computed afresh: asked, it forgets what it has cached.
class UncachedMixture final : public NextActionPolicy {
 public:
  UncachedMixture(const NextActionPolicy* network, StrategyMixture mixture,
                  std::vector<const NextActionPolicy*> learned = {})
      : network_(network), mixture_(std::move(mixture)), learned_(std::move(learned)) {}
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override {
    const StrategyMixturePolicy fresh(network_, mixture_, learned_);  // nothing cached
    fresh.Distribution(state, context, masked, probs);
  }

 private:
  const NextActionPolicy* network_;
  StrategyMixture mixture_;
  std::vector<const NextActionPolicy*> learned_;
};

// Asked step by step along a build, the mixture continues from the last prefix's posterior
// (its prefix cache); the result is the same as filtering the whole order afresh.
TEST(StrategyMixtureTest, AskingStepByStepGivesWhatTheWholeOrderGives) {
  const UniformValidPolicy uniform;
  const StrategyMixture mixture{.rules = AllOrderingRules(), .slip = 0.2, .switch_rate = 0.05,
                                .network_prior = 0.4};
  const StrategyMixturePolicy stepwise(&uniform, mixture);
  ExpectSameAlongARowMajorBuild(8, 0.7, stepwise, UncachedMixture(&uniform, mixture));
}

// With the network's prior at 1 the rules never get weight: the mixture is the network.
TEST(StrategyMixtureTest, ANetworkPriorOfOneIsTheNetworkAlone) {
  const UniformValidPolicy uniform;
  const StrategyMixturePolicy mixture(
      &uniform,
      {.rules = AllOrderingRules(), .slip = 0.2, .switch_rate = 0.05, .network_prior = 1});
  ExpectSameAlongARowMajorBuild(5, 0.6, mixture, uniform);
}

// On people who follow one rule each with slips, the fitted mixture beats a network that knows
// nothing (uniform), and says so; bad settings and an empty set are refused by name.
TEST(StrategyMixtureTest, FittedOnHeldOutBuildsItBeatsAnUninformedNetworkAndSaysSo) {
  std::mt19937_64 rng(6);
  const std::vector<OrderingRule> family = AllOrderingRules();
  std::vector<Demonstration> demos;
  for (int i = 0; i < 12; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.6);
    const OrderingRulePolicy rule(family[static_cast<size_t>(UniformInt(rng, 96))]);
    State state(d.structure);
    std::vector<int> ids;
    std::vector<float> p(90);
    std::vector<int> valid;
    while (!state.IsComplete()) {
      rule.Distribution(state, {.history = ids}, true, p.data());
      int a = static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin());
      if (UniformDouble(rng) < 0.1) {  // a slip
        valid.clear();
        state.AppendValidActionIds(&valid);
        a = valid[static_cast<size_t>(UniformInt(rng, static_cast<int>(valid.size())))];
      }
      ids.push_back(a);
      d.actions.push_back(d.structure.spec().ActionAt(a));
      state.ApplyUnchecked(a);
    }
    demos.push_back(d);
  }
  const UniformValidPolicy uniform;
  StatusOr<FittedMixture> fit = FitStrategyMixture(uniform, demos);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_TRUE(fit->better);
  EXPECT_GT(fit->top1, fit->network_top1 + 0.2);
  EXPECT_EQ(fit->mixture.rules.size(), 96u);
  EXPECT_TRUE(fit->mixture.Validate().ok());
  // The fitted figure is the policy's own, through Evaluate.
  const StrategyMixturePolicy policy(&uniform, fit->mixture);
  StatusOr<EvaluationResult> evaluated = Evaluate(policy, demos);
  ASSERT_TRUE(evaluated.ok());
  EXPECT_NEAR(evaluated->top_k[0], fit->top1, 0.02);

  EXPECT_THAT(FitStrategyMixture(uniform, {}).status().message(),
              ::testing::HasSubstr("no demonstrations"));
  StrategyMixture bad = fit->mixture;
  bad.slip = 0;
  EXPECT_THAT(bad.Validate().message(), ::testing::HasSubstr("slip: 0 is not in range"));
  bad = fit->mixture;
  bad.switch_rate = 1;
  EXPECT_THAT(bad.Validate().message(), ::testing::HasSubstr("switch_rate: 1"));
}

// Learned strategies are strategies of the mixture like the rules: with two of them and
// nothing else, the posterior follows the one a person keeps to.
TEST(StrategyMixtureTest, TheOrderSoFarPicksOutTheLearnedStrategyAPersonFollows) {
  std::mt19937_64 rng(9);
  const Structure target = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.8);
  OrderingRule other;
  other.priority = {OrderingRule::kLevel, OrderingRule::kCol, OrderingRule::kRow};
  other.descending[OrderingRule::kCol] = true;
  const OrderingRulePolicy followed(OrderingRule::RowMajor()), unfollowed(other);
  bool complete = false;
  const std::vector<int> order = GreedyRollout(followed, target, true, &complete);
  ASSERT_TRUE(complete);
  // A strategy that slips: the rule's choice with 0.9, the rest spread over the valid actions.
  class Slipping final : public NextActionPolicy {
   public:
    explicit Slipping(const NextActionPolicy& rule) : rule_(rule) {}
    void Distribution(const State& state, const PolicyContext& context, bool masked,
                      float* probs) const override {
      UniformValidPolicy().Distribution(state, context, masked, probs);
      std::vector<float> r(90);
      rule_.Distribution(state, context, masked, r.data());
      for (int a = 0; a < 90; ++a) probs[a] = 0.1f * probs[a] + 0.9f * r[a];
    }

   private:
    const NextActionPolicy& rule_;
  };
  const Slipping a(unfollowed), b(followed);
  const StrategyMixture only_learned{
      .slip = 0.1, .switch_rate = 0.01, .network_prior = 0, .learned_prior = 1};
  ASSERT_TRUE(only_learned.Validate().ok());
  const StrategyMixturePolicy mixture(nullptr, only_learned, {&a, &b});
  State state(target);
  std::vector<float> probs(90);
  for (size_t t = 0; t < order.size(); ++t) {
    mixture.Distribution(state, {.history = std::span(order).subspan(0, t)}, true, probs.data());
    EXPECT_NEAR(std::accumulate(probs.begin(), probs.end(), 0.0), 1.0, 1e-4) << t;
    if (t >= 6) {
      EXPECT_GT(probs[order[t]], 0.85f) << "step " << t;
    }
    state.ApplyUnchecked(order[t]);
  }
  // Asked step by step it is what the whole order gives, learned strategies and all.
  const UniformValidPolicy uniform;
  const StrategyMixture all{.rules = AllOrderingRules(), .slip = 0.2, .switch_rate = 0.05,
                            .network_prior = 0.3, .learned_prior = 0.4};
  ExpectSameAlongARowMajorBuild(
      10, 0.7, StrategyMixturePolicy(&uniform, all, {&a, &b}),
      UncachedMixture(&uniform, all, {&a, &b}));
}

// One learned strategy with the whole prior is that strategy alone.
TEST(StrategyMixtureTest, ALearnedPriorOfOneIsTheLearnedStrategyAlone) {
  const UniformValidPolicy uniform;
  const OrderingRulePolicy rule(OrderingRule::RowMajor());
  class Half final : public NextActionPolicy {  // half the rule, half uniform
   public:
    void Distribution(const State& state, const PolicyContext& context, bool masked,
                      float* probs) const override {
      std::vector<float> r(90);
      UniformValidPolicy().Distribution(state, context, masked, probs);
      OrderingRulePolicy(OrderingRule::RowMajor()).Distribution(state, context, masked, r.data());
      for (int a = 0; a < 90; ++a) probs[a] = 0.5f * (probs[a] + r[a]);
    }
  } half;
  const StrategyMixturePolicy mixture(
      &uniform, {.slip = 0.2, .switch_rate = 0.05, .network_prior = 0, .learned_prior = 1},
      {&half});
  ExpectSameAlongARowMajorBuild(11, 0.6, mixture, half);
}

TEST(StrategyMixtureTest, LearnedPriorsOutOfRangeAreRefusedByName) {
  StrategyMixture m{.rules = AllOrderingRules(), .network_prior = 0.7, .learned_prior = 0.5};
  EXPECT_THAT(m.Validate().message(), ::testing::HasSubstr("learned_prior: 0.5"));
  m.learned_prior = -0.1;
  EXPECT_THAT(m.Validate().message(), ::testing::HasSubstr("learned_prior: -0.1"));
  m = {.network_prior = 0.5, .learned_prior = 0.4};
  EXPECT_THAT(m.Validate().message(), ::testing::HasSubstr("rules: none"));
  m.learned_prior = 0.5;
  EXPECT_TRUE(m.Validate().ok());
}

// Fitted with learned strategies, the mixture is at least as good on the demonstrations as
// without them (the grid holds the mixtures without), and the fitted figure is the policy's.
TEST(StrategyMixtureTest, FittedWithLearnedStrategiesItScoresWhatThePolicyScores) {
  std::mt19937_64 rng(12);
  std::vector<Demonstration> demos;
  const OrderingRulePolicy row_major(OrderingRule::RowMajor());
  for (int i = 0; i < 8; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.6);
    bool complete = false;
    for (int id : GreedyRollout(row_major, d.structure, true, &complete)) {
      d.actions.push_back(d.structure.spec().ActionAt(id));
    }
    demos.push_back(d);
  }
  const UniformValidPolicy uniform;
  const std::vector<const NextActionPolicy*> learned = {&row_major, &uniform};
  StatusOr<FittedMixture> fit = FitStrategyMixture(uniform, demos, learned);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_GE(fit->top1, fit->without_learned_top1);
  EXPECT_TRUE(fit->better);
  EXPECT_TRUE(fit->mixture.Validate().ok());
  const StrategyMixturePolicy policy(&uniform, fit->mixture, learned);
  StatusOr<EvaluationResult> evaluated = Evaluate(policy, demos);
  ASSERT_TRUE(evaluated.ok());
  EXPECT_NEAR(evaluated->top_k[0], fit->top1, 0.02);
}

}  // namespace
}  // namespace robotteam::training
