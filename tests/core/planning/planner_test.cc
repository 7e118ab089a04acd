// Planning over valid actions: the guarantee that every plan builds exactly its structure,
// property-tested over thousands of random (patternless) structures.
#include "core/planning/planner.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "core/generate.h"
#include "core/nn/model.h"
#include "core/training/evaluation.h"

namespace robotteam::planning {
namespace {

using ::testing::HasSubstr;

// An untrained network: its preferences have nothing to do with support rules, the hardest
// case for the guarantee.
nn::Model RandomNetwork(uint64_t seed) {
  nn::Architecture arch = nn::Architecture::ForWorkspace(WorkspaceSpec::Default());
  arch.conv_channels = {4};
  arch.dense_units = {16};
  return *nn::Model::Create(arch, seed);
}

::testing::AssertionResult BuildsExactly(const Structure& target, const std::vector<int>& plan) {
  State state(target);
  for (size_t i = 0; i < plan.size(); ++i) {
    if (!state.CanApply(plan[i])) {
      return ::testing::AssertionFailure() << "step " << i + 1 << " is invalid";
    }
    state.ApplyUnchecked(plan[i]);
  }
  if (!state.IsComplete()) return ::testing::AssertionFailure() << "incomplete";
  return ::testing::AssertionSuccess();
}

TEST(PlannerTest, EveryGreedyAndBeamPlanBuildsItsStructureExactly) {
  nn::Model model = RandomNetwork(3);
  training::NetworkPolicy policy(model);
  std::mt19937_64 rng(11);
  for (int i = 0; i < 3000; ++i) {
    Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, UniformDouble(rng));
    const int beam = i % 20 == 0 ? 8 : 1;
    StatusOr<PlanResult> plan = Plan(policy, s, {.beam_width = beam});
    ASSERT_TRUE(plan.ok()) << plan.status().ToString();
    ASSERT_EQ(plan->actions.size(), static_cast<size_t>(s.block_count()));
    ASSERT_EQ(plan->probabilities.size(), plan->actions.size());
    ASSERT_TRUE(BuildsExactly(s, plan->actions)) << s.ToText();
  }
}

TEST(PlannerTest, APolicyThatNeverProposesAValidActionStillGetsAValidPlan) {
  // Row-major ignores masking requests but a uniform-zero policy is the worst case.
  class Nothing final : public training::NextActionPolicy {
   public:
    void Distribution(const State& s, const training::PolicyContext&, bool, float* p) const override {
      std::fill(p, p + s.spec().action_count(), 0.0f);
    }
  } nothing;
  std::mt19937_64 rng(5);
  Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.6);
  StatusOr<PlanResult> plan = Plan(nothing, s, {});
  ASSERT_TRUE(plan.ok());
  EXPECT_TRUE(BuildsExactly(s, plan->actions));
}

TEST(PlannerTest, BeamIsAtLeastAsLikelyAsGreedyAndWidthOneIsGreedy) {
  nn::Model model = RandomNetwork(9);
  training::NetworkPolicy policy(model);
  std::mt19937_64 rng(13);
  for (int i = 0; i < 50; ++i) {
    Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.5);
    auto greedy = Plan(policy, s, {});
    auto beam = Plan(policy, s, {.beam_width = 8});
    ASSERT_TRUE(greedy.ok() && beam.ok());
    EXPECT_GE(beam->log_likelihood, greedy->log_likelihood - 1e-9);
    bool complete = false;
    EXPECT_EQ(greedy->actions, training::GreedyRollout(policy, s, true, &complete));
  }
}

TEST(PlannerTest, InvalidStructureAndWidthAreRefusedWithTheReason) {
  nn::Model model = RandomNetwork(1);
  training::NetworkPolicy policy(model);
  auto floating = Structure::Parse(WorkspaceSpec::Default(), "...../...../.....|x..../...../.....");
  ASSERT_TRUE(floating.ok());
  auto plan = Plan(policy, *floating, {});
  EXPECT_EQ(plan.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(plan.status().message(), HasSubstr("structure: CUBE at (level 1, row 0, col 0) has nothing beneath it"));
  auto s = Structure::ParseValid(WorkspaceSpec::Default(), "x..../...../.....");
  EXPECT_THAT(Plan(policy, *s, {.beam_width = 65}).status().message(), HasSubstr("beam_width: 65"));
}

TEST(PlannerTest, DeadlineInThePastIsDeadlineExceeded) {
  nn::Model model = RandomNetwork(1);
  training::NetworkPolicy policy(model);
  auto s = Structure::ParseValid(WorkspaceSpec::Default(), "xxxxx/xxxxx/xxxxx");
  auto plan = Plan(policy, *s, {.deadline = std::chrono::steady_clock::now() - std::chrono::seconds(1)});
  EXPECT_EQ(plan.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_THAT(plan.status().message(), HasSubstr("step 1 of 15"));
}

TEST(PlannerTest, ScorePlanRanksStepsAndNamesTheFirstBadOne) {
  training::OrderingRulePolicy row_major(training::OrderingRule::RowMajor());
  auto s = Structure::ParseValid(WorkspaceSpec::Default(), "xx.../...../.....|x..../...../.....");
  const WorkspaceSpec& spec = s->spec();
  const int a00 = spec.ActionId({{0, 0, 0}, 0}), a01 = spec.ActionId({{0, 0, 1}, 0}),
            a10 = spec.ActionId({{1, 0, 0}, 0});
  auto score = ScorePlan(row_major, *s, {a00, a01, a10});
  ASSERT_TRUE(score.ok()) << score.status().ToString();
  EXPECT_EQ(score->steps[0].rank, 1);
  EXPECT_DOUBLE_EQ(score->top1_fraction, 1.0);
  EXPECT_NEAR(score->log_likelihood, 0, 1e-9);
  auto other = ScorePlan(row_major, *s, {a01, a00, a10});
  ASSERT_TRUE(other.ok());
  EXPECT_EQ(other->steps[0].rank, 2);
  auto bad = ScorePlan(row_major, *s, {a10});
  EXPECT_THAT(bad.status().message(), HasSubstr("step 1: CUBE at (level 1, row 0, col 0)"));
  auto short_plan = ScorePlan(row_major, *s, {a00});
  EXPECT_THAT(short_plan.status().message(), HasSubstr("incomplete: 2 blocks missing"));
}

TEST(PlannerTest, StateFromBuiltAcceptsPartialBuildsAndNamesAFloatingBlock) {
  auto target = Structure::ParseValid(WorkspaceSpec::Default(), "xx.../...../.....|x..../...../.....");
  auto built = Structure::Parse(WorkspaceSpec::Default(), "x..../...../.....|x..../...../.....");
  auto state = StateFromBuilt(*target, *built);
  ASSERT_TRUE(state.ok()) << state.status().ToString();
  EXPECT_EQ(state->placed_count(), 2);
  auto floating = Structure::Parse(WorkspaceSpec::Default(), ".x.../...../.....|x..../...../.....");
  auto bad = StateFromBuilt(*target, *floating);
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("built: CUBE at (level 1, row 0, col 0)"));
}

}  // namespace
}  // namespace robotteam::planning
