#include "core/synth/demonstrator.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "core/replay.h"
#include "core/synth/structures.h"

namespace robotteam::synth {
namespace {

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

Structure Parse(const char* text) { return *Structure::ParseValid(Spec(), text); }

// The cells of a demonstration, in order.
std::vector<Cell> Cells(const std::vector<Action>& actions) {
  std::vector<Cell> cells;
  for (const Action& a : actions) cells.push_back(a.cell);
  return cells;
}

// A state of `s` after `steps` uniformly random valid actions, and its history.
State RandomPrefix(const Structure& s, int steps, std::mt19937_64& rng, std::vector<int>* history) {
  State state(s);
  history->clear();
  for (int i = 0; i < steps && !state.IsComplete(); ++i) {
    const std::vector<int> valid = state.ValidActionIds();
    const int id = valid[static_cast<size_t>(UniformInt(rng, static_cast<int>(valid.size())))];
    state.ApplyUnchecked(id);
    history->push_back(id);
  }
  return state;
}

TEST(SynthDemonstratorTest, StrategyNamesRoundTripAndAreDistinct) {
  std::set<std::string> names;
  for (Strategy s : AllStrategies()) {
    EXPECT_EQ(ParseStrategy(StrategyName(s)), s);
    names.insert(std::string(StrategyName(s)));
  }
  EXPECT_EQ(names.size(), static_cast<size_t>(kStrategyCount));
  EXPECT_EQ(ParseStrategy("zigzag"), std::nullopt);
  const Demonstrator p("p01", Strategy::kOutsideIn, 0.1);
  EXPECT_EQ(p.StrategyName(), "outside_in");
}

TEST(SynthDemonstratorTest, DeviationIsClampedAndHigherOnPatternless) {
  EXPECT_EQ(Demonstrator("a", Strategy::kRowByRow, -1).deviation_rate(), 0.0);
  EXPECT_EQ(Demonstrator("a", Strategy::kRowByRow, 7).deviation_rate(), 1.0);
  EXPECT_EQ(Demonstrator("a", Strategy::kRowByRow, std::nan("")).deviation_rate(), 0.0);
  const Demonstrator p("p", Strategy::kRowByRow, 0.1);
  EXPECT_DOUBLE_EQ(p.EffectiveDeviation(true), 0.1);
  EXPECT_DOUBLE_EQ(p.EffectiveDeviation(false), 0.6);
  EXPECT_DOUBLE_EQ(Demonstrator("q", Strategy::kRowByRow, 0.8).EffectiveDeviation(false), 1.0);
}

TEST(SynthDemonstratorTest, EveryDemonstrationReplaysValidly) {
  std::mt19937_64 rng(2);
  const std::vector<GeneratedStructure> structures =
      GenerateStructures(Spec(), 300, 0.2, rng);
  std::vector<Demonstrator> people = MakePopulation(30, rng);
  for (Strategy s : AllStrategies()) people.emplace_back("zero", s, 0.0);
  for (Strategy s : AllStrategies()) people.emplace_back("one", s, 1.0);
  int demos = 0;
  for (const GeneratedStructure& g : structures) {
    for (size_t k = 0; k < 4; ++k) {
      const Demonstrator& p =
          people[static_cast<size_t>(UniformInt(rng, static_cast<int>(people.size())))];
      Demonstration d;
      d.structure = g.structure;
      d.demonstrator = p.name();
      d.actions = p.Demonstrate(g.structure, g.patterned, rng);
      ASSERT_TRUE(ValidateDemonstration(d).ok())
          << p.StrategyName() << " on " << g.structure.ToText() << ": "
          << ValidateDemonstration(d).ToString();
      ++demos;
    }
  }
  EXPECT_EQ(demos, 1200);
}

TEST(SynthDemonstratorTest, DistributionSumsToOneAndIsZeroOnInvalidActions) {
  std::mt19937_64 rng(3);
  const std::vector<GeneratedStructure> structures = GenerateStructures(Spec(), 40, 0.3, rng);
  std::vector<double> probs(static_cast<size_t>(Spec().action_count()));
  std::vector<int> history;
  for (const GeneratedStructure& g : structures) {
    for (Strategy strategy : AllStrategies()) {
      const Demonstrator p("p", strategy, 0.15);
      const int steps = UniformInt(rng, g.structure.block_count());
      const State state = RandomPrefix(g.structure, steps, rng, &history);
      for (bool patterned : {true, false}) {
        p.NextActionDistribution(state, history, patterned, probs.data());
        double sum = 0;
        for (int id = 0; id < Spec().action_count(); ++id) {
          sum += probs[static_cast<size_t>(id)];
          if (state.CanApply(id)) {
            EXPECT_GT(probs[static_cast<size_t>(id)], 0.0);
          } else {
            EXPECT_EQ(probs[static_cast<size_t>(id)], 0.0);
          }
        }
        EXPECT_NEAR(sum, 1.0, 1e-12);
        const int pref = p.PreferredAction(state, history);
        ASSERT_TRUE(state.CanApply(pref));
        const double n = static_cast<double>(state.ValidActionIds().size());
        const double e = p.EffectiveDeviation(patterned);
        EXPECT_NEAR(probs[static_cast<size_t>(pref)], 1 - e + e / n, 1e-12);
      }
    }
  }
}

TEST(SynthDemonstratorTest, CompleteStateHasNoNextAction) {
  const Structure s = Parse("xo.../...../.....");
  State state(s);
  ASSERT_TRUE(state.Apply({{0, 0, 0}, 0}).ok());
  ASSERT_TRUE(state.Apply({{0, 0, 1}, 1}).ok());
  const Demonstrator p("p", Strategy::kRowByRow, 0.1);
  std::vector<double> probs(static_cast<size_t>(Spec().action_count()), 0.5);
  p.NextActionDistribution(state, {}, true, probs.data());
  EXPECT_THAT(probs, ::testing::Each(0.0));
  std::mt19937_64 rng(1);
  EXPECT_EQ(p.SampleNext(state, {}, true, rng), -1);
  EXPECT_EQ(p.PreferredAction(state, {}), -1);
}

TEST(SynthDemonstratorTest, DistributionMatchesSampleNextFrequencies) {
  std::mt19937_64 rng(4);
  const Structure s = Parse("xxoxx/o...o/xoxox|x...x/o...o/x.o.x|....x/...../x...x");
  constexpr int kDraws = 20000;
  std::vector<double> probs(static_cast<size_t>(Spec().action_count()));
  std::vector<int> history;
  for (Strategy strategy : {Strategy::kRowByRow, Strategy::kOutsideIn, Strategy::kNearestNext,
                            Strategy::kTallestFirst}) {
    for (int steps : {0, 5, 12}) {
      const Demonstrator p("p", strategy, 0.2);
      const State state = RandomPrefix(s, steps, rng, &history);
      const bool patterned = steps != 5;  // one state at the patternless rate
      p.NextActionDistribution(state, history, patterned, probs.data());
      std::map<int, int> counts;
      for (int i = 0; i < kDraws; ++i) ++counts[p.SampleNext(state, history, patterned, rng)];
      double chi2 = 0;
      int cells = 0;
      for (int id = 0; id < Spec().action_count(); ++id) {
        const double expected = probs[static_cast<size_t>(id)] * kDraws;
        const int observed = counts.count(id) ? counts[id] : 0;
        if (expected == 0) {
          EXPECT_EQ(observed, 0) << "drew an action of probability 0";
          continue;
        }
        chi2 += (observed - expected) * (observed - expected) / expected;
        ++cells;
      }
      // Chi-square with cells-1 degrees of freedom: mean df, sd sqrt(2 df); 6 sd is far out.
      const double df = cells - 1;
      EXPECT_LT(chi2, df + 6 * std::sqrt(2 * df) + 10)
          << StrategyName(strategy) << " after " << steps << " steps";
    }
  }
}

TEST(SynthDemonstratorTest, ZeroDeviationAlwaysFollowsTheStrategy) {
  std::mt19937_64 rng(5);
  const std::vector<GeneratedStructure> structures = GenerateStructures(Spec(), 60, 0.2, rng);
  for (Strategy strategy : AllStrategies()) {
    const Demonstrator p("p", strategy, 0.0);
    for (const GeneratedStructure& g : structures) {
      const std::vector<Action> order = p.Demonstrate(g.structure, /*patterned=*/true, rng);
      State state(g.structure);
      std::vector<int> history;
      for (const Action& a : order) {
        const int id = Spec().ActionId(a);
        ASSERT_EQ(id, p.PreferredAction(state, history)) << StrategyName(strategy);
        state.ApplyUnchecked(id);
        history.push_back(id);
      }
      EXPECT_TRUE(state.IsComplete());
      // The same person always builds a structure the same way.
      EXPECT_EQ(order, p.Demonstrate(g.structure, true, rng));
    }
  }
}

// The documented orders, on a full first level with a few blocks above.
TEST(SynthDemonstratorTest, StrategiesFollowTheirDocumentedOrders) {
  const Structure s = Parse("xxxxx/xxxxx/ooooo|x...x/...../.....");
  std::mt19937_64 rng(1);
  auto order = [&](Strategy strategy) {
    return Cells(Demonstrator("p", strategy, 0.0).Demonstrate(s, true, rng));
  };
  auto level0 = [](std::vector<std::pair<int, int>> rc) {
    std::vector<Cell> cells;
    for (auto [r, c] : rc) cells.push_back(Cell{0, r, c});
    return cells;
  };
  auto first15 = [](std::vector<Cell> v) { return std::vector<Cell>(v.begin(), v.begin() + 15); };

  const std::vector<Cell> row = order(Strategy::kRowByRow);
  EXPECT_TRUE(std::is_sorted(row.begin(), row.end()));
  EXPECT_EQ(first15(order(Strategy::kColumnByColumn)),
            level0({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}, {0, 2}, {1, 2}, {2, 2},
                    {0, 3}, {1, 3}, {2, 3}, {0, 4}, {1, 4}, {2, 4}}));
  EXPECT_EQ(first15(order(Strategy::kOutsideIn)),
            level0({{0, 0}, {0, 1}, {0, 2}, {0, 3}, {0, 4}, {1, 4}, {2, 4}, {2, 3}, {2, 2},
                    {2, 1}, {2, 0}, {1, 0}, {1, 1}, {1, 2}, {1, 3}}));
  EXPECT_EQ(first15(order(Strategy::kInsideOut)),
            level0({{1, 1}, {1, 2}, {1, 3}, {0, 0}, {0, 1}, {0, 2}, {0, 3}, {0, 4}, {1, 4},
                    {2, 4}, {2, 3}, {2, 2}, {2, 1}, {2, 0}, {1, 0}}));
  EXPECT_EQ(first15(order(Strategy::kBackToFront)),
            level0({{2, 0}, {2, 1}, {2, 2}, {2, 3}, {2, 4}, {1, 0}, {1, 1}, {1, 2}, {1, 3},
                    {1, 4}, {0, 0}, {0, 1}, {0, 2}, {0, 3}, {0, 4}}));
  // Nearest next snakes: row 0 left to right, row 1 back, row 2 forward.
  EXPECT_EQ(first15(order(Strategy::kNearestNext)),
            level0({{0, 0}, {0, 1}, {0, 2}, {0, 3}, {0, 4}, {1, 4}, {1, 3}, {1, 2}, {1, 1},
                    {1, 0}, {2, 0}, {2, 1}, {2, 2}, {2, 3}, {2, 4}}));
  // Left to right: vertical slices; column 0 includes its level-1 block before column 1.
  const std::vector<Cell> ltr = order(Strategy::kLeftToRight);
  EXPECT_EQ(std::vector<Cell>(ltr.begin(), ltr.begin() + 4),
            (std::vector<Cell>{{0, 0, 0}, {0, 1, 0}, {0, 2, 0}, {1, 0, 0}}));
  const std::vector<Cell> rtl = order(Strategy::kRightToLeft);
  EXPECT_EQ(std::vector<Cell>(rtl.begin(), rtl.begin() + 4),
            (std::vector<Cell>{{0, 0, 4}, {0, 1, 4}, {0, 2, 4}, {1, 0, 4}}));
  // Tallest first: the two 2-high columns, each to its top, then the rest row-major.
  const std::vector<Cell> tall = order(Strategy::kTallestFirst);
  EXPECT_EQ(std::vector<Cell>(tall.begin(), tall.begin() + 5),
            (std::vector<Cell>{{0, 0, 0}, {1, 0, 0}, {0, 0, 4}, {1, 0, 4}, {0, 0, 1}}));
  // Type first: every cube that can be placed (including level 1's) before any cylinder.
  const std::vector<Action> typed =
      Demonstrator("p", Strategy::kTypeFirst, 0.0).Demonstrate(s, true, rng);
  for (size_t i = 0; i < 12; ++i) EXPECT_EQ(typed[i].block, 0) << i;
  for (size_t i = 12; i < typed.size(); ++i) EXPECT_EQ(typed[i].block, 1) << i;
}

TEST(SynthDemonstratorTest, OnlyNearestNextDependsOnTheHistory) {
  std::mt19937_64 rng(6);
  const Structure s = Parse("xxoxx/o.x.o/xoxox|x.x.x/o...o/..o..");
  std::vector<double> with(static_cast<size_t>(Spec().action_count()));
  std::vector<double> without(with.size());
  std::vector<int> history;
  bool nearest_differs = false;
  for (int trial = 0; trial < 30; ++trial) {
    const State state = RandomPrefix(s, 1 + UniformInt(rng, 10), rng, &history);
    for (Strategy strategy : AllStrategies()) {
      const Demonstrator p("p", strategy, 0.1);
      EXPECT_EQ(p.UsesHistory(), strategy == Strategy::kNearestNext);
      p.NextActionDistribution(state, history, true, with.data());
      p.NextActionDistribution(state, {}, true, without.data());
      // Only the last action is read.
      std::vector<double> last_only(with.size());
      p.NextActionDistribution(state, std::span<const int>(&history.back(), 1), true,
                               last_only.data());
      EXPECT_EQ(with, last_only);
      if (!p.UsesHistory()) {
        EXPECT_EQ(with, without) << StrategyName(strategy);
      }
      if (p.UsesHistory() && with != without) nearest_differs = true;
    }
  }
  EXPECT_TRUE(nearest_differs);
}

TEST(SynthDemonstratorTest, PreferredAmongAgreesWithPreferredAction) {
  std::mt19937_64 rng(7);
  const Structure s = Parse("xxoxx/o.x.o/xoxox|x.x.x/o...o/..o..|x...x/...../.....");
  std::vector<int> history;
  for (int trial = 0; trial < 40; ++trial) {
    const State state = RandomPrefix(s, UniformInt(rng, s.block_count()), rng, &history);
    std::vector<int> valid = state.ValidActionIds();
    std::reverse(valid.begin(), valid.end());  // any order
    for (Strategy strategy : AllStrategies()) {
      const Demonstrator p("p", strategy, 0.1);
      EXPECT_EQ(p.PreferredAmong(s, valid, history.empty() ? -1 : history.back()),
                p.PreferredAction(state, history));
    }
  }
  EXPECT_EQ(Demonstrator("p", Strategy::kRowByRow, 0).PreferredAmong(s, {}, -1), -1);
}

TEST(SynthDemonstratorTest, MakePopulationSpreadsStrategiesAndRates) {
  std::mt19937_64 rng(8);
  const std::vector<Demonstrator> people = MakePopulation(50, rng);
  ASSERT_EQ(people.size(), 50u);
  EXPECT_EQ(people.front().name(), "p01");
  EXPECT_EQ(people[6].name(), "p07");
  EXPECT_EQ(people.back().name(), "p50");
  std::map<Strategy, int> per_strategy;
  for (const Demonstrator& p : people) {
    ++per_strategy[p.strategy()];
    EXPECT_GE(p.deviation_rate(), kMinDeviation);
    EXPECT_LT(p.deviation_rate(), kMaxDeviation);
  }
  EXPECT_EQ(per_strategy.size(), static_cast<size_t>(kStrategyCount));
  for (const auto& [s, n] : per_strategy) EXPECT_EQ(n, 5) << StrategyName(s);

  std::mt19937_64 again(8);
  const std::vector<Demonstrator> same = MakePopulation(50, again);
  for (size_t i = 0; i < people.size(); ++i) {
    EXPECT_EQ(same[i].name(), people[i].name());
    EXPECT_EQ(same[i].strategy(), people[i].strategy());
    EXPECT_EQ(same[i].deviation_rate(), people[i].deviation_rate());
  }
  EXPECT_EQ(MakePopulation(120, rng)[4].name(), "p005");
  EXPECT_TRUE(MakePopulation(0, rng).empty());
}

}  // namespace
}  // namespace robotteam::synth
