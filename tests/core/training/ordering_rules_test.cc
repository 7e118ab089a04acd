#include "core/training/ordering_rules.h"

#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "core/training/evaluation.h"

namespace robotteam::training {
namespace {

using ::testing::HasSubstr;

// `n` demonstrations of random structures, each built by `rule`.
std::vector<Demonstration> DemonstrationsBy(const OrderingRule& rule, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Demonstration> out;
  for (int i = 0; i < n; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.5);
    d.demonstrator = "p01";
    bool complete = false;
    for (int id : GreedyRollout(OrderingRulePolicy(rule), d.structure, true, &complete)) {
      d.actions.push_back(d.structure.spec().ActionAt(id));
    }
    EXPECT_TRUE(complete);
    out.push_back(std::move(d));
  }
  return out;
}

TEST(OrderingRulesTest, TheFamilyHas96DistinctRulesWhoseNamesRoundTrip) {
  const std::vector<OrderingRule> rules = AllOrderingRules();
  ASSERT_EQ(rules.size(), 96u);
  EXPECT_EQ(rules.front(), OrderingRule::RowMajor());
  EXPECT_EQ(rules.front().Name(), "lexicographic +level +row +col");
  std::set<std::string> names;
  for (const OrderingRule& r : rules) {
    names.insert(r.Name());
    StatusOr<OrderingRule> parsed = OrderingRule::Parse(r.Name());
    ASSERT_TRUE(parsed.ok()) << r.Name() << ": " << parsed.status().ToString();
    EXPECT_EQ(*parsed, r) << r.Name();
  }
  EXPECT_EQ(names.size(), 96u);
}

TEST(OrderingRulesTest, BadNamesAreRefusedSayingWhy) {
  EXPECT_THAT(OrderingRule::Parse("zigzag +level").status().message(),
              HasSubstr("starts with neither"));
  EXPECT_THAT(OrderingRule::Parse("lexicographic +level +row").status().message(),
              HasSubstr("\"lexicographic +level +row\": 2 axes, 3 expected"));
  EXPECT_THAT(OrderingRule::Parse("lexicographic +level +row +row").status().message(),
              HasSubstr("row is named twice"));
  EXPECT_THAT(OrderingRule::Parse("lexicographic +level +row *col").status().message(),
              HasSubstr("\"*col\" is not +AXIS or -AXIS"));
  EXPECT_THAT(OrderingRule::Parse("lexicographic +level +row +height").status().message(),
              HasSubstr("\"height\" is not level, row or col"));
}

TEST(OrderingRulesTest, RowMajorPlacesBottomUpRowByRow) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  State state(*Structure::ParseValid(spec, "x.x../..o../.....|x..../...../....."));
  OrderingRulePolicy policy(OrderingRule::RowMajor());
  std::vector<float> probs(spec.action_count());
  std::vector<int> order;
  while (!state.IsComplete()) {
    policy.Distribution(state, {}, true, probs.data());
    const int id = static_cast<int>(std::max_element(probs.begin(), probs.end()) - probs.begin());
    ASSERT_EQ(probs[id], 1.0f);
    order.push_back(id % spec.cell_count());
    state.ApplyUnchecked(id);
  }
  // Level 0: (0,0), (0,2), (1,2); then level 1: (0,0).
  EXPECT_EQ(order, (std::vector<int>{0, 2, 7, 15}));
}

TEST(OrderingRulesTest, NearestLastFollowsTheLastBlock) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  StatusOr<OrderingRule> rule = OrderingRule::Parse("nearest last, then +level +row +col");
  ASSERT_TRUE(rule.ok());
  State state(*Structure::ParseValid(spec, "xxxxx/...../....."));
  OrderingRulePolicy policy(*rule);
  std::vector<float> probs(spec.action_count());
  const int last = 3;  // (row 0, col 3) placed last: its neighbours (0,2) and (0,4) are nearest
  state.ApplyUnchecked(last);
  const std::vector<int> history{last};
  policy.Distribution(state, {.history = history}, true, probs.data());
  EXPECT_EQ(probs[2], 1.0f);  // the tie between cols 2 and 4 goes to the smaller key
}

// Fitting picks the rule that built the demonstrations, whichever of the family it is.
TEST(OrderingRulesTest, FittingRecoversTheRuleThatBuiltTheDemonstrations) {
  for (const char* name : {"lexicographic +col -row +level", "nearest last, then -level +row -col",
                           "lexicographic +level -row -col"}) {
    StatusOr<OrderingRule> rule = OrderingRule::Parse(name);
    ASSERT_TRUE(rule.ok());
    StatusOr<FittedRule> fitted = FitOrderingRule(DemonstrationsBy(*rule, 30, 4));
    ASSERT_TRUE(fitted.ok()) << fitted.status().ToString();
    EXPECT_DOUBLE_EQ(fitted->top1, 1.0) << name;
    // Another rule may agree on every state of these structures; then it must score the same.
    auto again = Evaluate(OrderingRulePolicy(fitted->rule), DemonstrationsBy(*rule, 30, 4));
    ASSERT_TRUE(again.ok());
    EXPECT_DOUBLE_EQ(again->top_k[0], 1.0) << name << " fitted as " << fitted->rule.Name();
  }
  EXPECT_THAT(FitOrderingRule({}).status().message(), HasSubstr("no demonstrations"));
}

TEST(OrderingRulesTest, EvaluateWithBaselinesReportsEveryRuleOnTheSameDemonstrations) {
  StatusOr<OrderingRule> rule = OrderingRule::Parse("lexicographic -row +col +level");
  ASSERT_TRUE(rule.ok());
  const std::vector<Demonstration> demos = DemonstrationsBy(*rule, 12, 9);
  auto r = EvaluateWithBaselines(UniformValidPolicy(), demos, *rule);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_DOUBLE_EQ(r->baselines.best_rule_result.top_k[0], 1.0);
  EXPECT_EQ(r->baselines.best_rule_result.demonstrations_all_correct, 12);
  EXPECT_EQ(r->baselines.best_rule->Name(), "lexicographic -row +col +level");
  EXPECT_LT(r->baselines.row_major.top_k[0], 1.0);
  EXPECT_EQ(r->model.demonstrations, 12);
  EXPECT_DOUBLE_EQ(r->model.top_k[0], r->baselines.uniform_valid.top_k[0]);
  // No fitted rule: its figures are left out.
  auto without = EvaluateWithBaselines(UniformValidPolicy(), demos, std::nullopt);
  ASSERT_TRUE(without.ok());
  EXPECT_FALSE(without->baselines.best_rule.has_value());
  // A demonstration that does not replay is named, whichever policy meets it.
  std::vector<Demonstration> bad = demos;
  bad[3].actions.pop_back();
  EXPECT_THAT(EvaluateWithBaselines(UniformValidPolicy(), bad, *rule).status().message(),
              HasSubstr("demonstration 3"));
}

}  // namespace
}  // namespace robotteam::training
