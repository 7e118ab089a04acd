#include "core/generate.h"

#include <map>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "core/replay.h"
#include "core/state.h"

namespace robotteam {
namespace {

TEST(GenerateTest, SameSeedSameStructureAndOrder) {
  std::mt19937_64 a(123), b(123);
  for (int i = 0; i < 50; ++i) {
    const Structure sa = RandomValidStructure(WorkspaceSpec::Default(), a);
    const Structure sb = RandomValidStructure(WorkspaceSpec::Default(), b);
    ASSERT_EQ(sa, sb);
    ASSERT_EQ(RandomValidOrder(sa, a), RandomValidOrder(sb, b));
  }
}

// Pins the generator's output: a seed must name the same data on every platform and release.
constexpr const char* kPinnedText = "xx.ox/xx..o/.xo..|x...x/ox..x/.o...|o..../x..../.o...";

TEST(GenerateTest, OutputIsPinnedForAFixedSeed) {
  std::mt19937_64 rng(1);
  const Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.5);
  EXPECT_EQ(s.ToText(), kPinnedText);
}

TEST(GenerateTest, StructuresAreValidAndNeverEmpty) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    std::mt19937_64 rng(5);
    for (double fill : {1e-6, 0.01, 0.3, 0.7, 1.0}) {
      for (int i = 0; i < 200; ++i) {
        const Structure s = RandomValidStructure(*spec, rng, fill);
        ASSERT_TRUE(s.Validate().ok()) << s.ToText();
        ASSERT_GE(s.block_count(), 1);
      }
    }
  }
}

TEST(GenerateTest, FullFillFillsEveryCell) {
  std::mt19937_64 rng(9);
  const Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 1.0);
  EXPECT_EQ(s.block_count(), 45);
}

TEST(GenerateTest, OutOfRangeFillIsClamped) {
  std::mt19937_64 rng(9);
  EXPECT_EQ(RandomValidStructure(WorkspaceSpec::Default(), rng, 7.0).block_count(), 45);
  EXPECT_GE(RandomValidStructure(WorkspaceSpec::Default(), rng, -1.0).block_count(), 1);
}

TEST(GenerateTest, StructuresUseEveryBlockType) {
  std::mt19937_64 rng(11);
  const WorkspaceSpec& spec = WorkspaceSpec::PaperThreeTypes();
  std::set<int> types;
  for (int i = 0; i < 20; ++i) {
    const Structure s = RandomValidStructure(spec, rng, 0.8);
    for (int8_t b : s.cells()) {
      if (b != Structure::kEmpty) types.insert(b);
    }
  }
  EXPECT_EQ(types, (std::set<int>{0, 1, 2}));
}

TEST(GenerateTest, OrderIsValidAndComplete) {
  std::mt19937_64 rng(17);
  for (int i = 0; i < 100; ++i) {
    Demonstration d;
    d.structure = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.6);
    d.actions = RandomValidOrder(d.structure, rng);
    ASSERT_EQ(static_cast<int>(d.actions.size()), d.structure.block_count());
    ASSERT_TRUE(ValidateDemonstration(d).ok()) << ValidateDemonstration(d).ToString();
  }
}

// Two free cubes: both orders are equally likely.
TEST(GenerateTest, OrderIsUniformOverValidChoices) {
  StatusOr<Structure> s = Structure::ParseValid(WorkspaceSpec::Default(), "xx.../...../.....");
  ASSERT_TRUE(s.ok());
  std::mt19937_64 rng(3);
  int first_is_col0 = 0;
  constexpr int kTrials = 4000;
  for (int i = 0; i < kTrials; ++i) {
    const std::vector<Action> order = RandomValidOrder(*s, rng);
    ASSERT_EQ(order.size(), 2u);
    first_is_col0 += order[0].cell.col == 0;
  }
  EXPECT_NEAR(first_is_col0, kTrials / 2, 200);  // > 6 standard deviations
}

TEST(GenerateTest, OrderOfInvalidStructureStopsWhenStuck) {
  StatusOr<Structure> s =
      Structure::Parse(WorkspaceSpec::Default(), "x..../...../.....|.x.../...../.....");
  ASSERT_TRUE(s.ok());
  std::mt19937_64 rng(3);
  const std::vector<Action> order = RandomValidOrder(*s, rng);
  ASSERT_EQ(order.size(), 1u);
  EXPECT_EQ(order[0], (Action{Cell{0, 0, 0}, 0}));
}

TEST(GenerateTest, UniformIntStaysInRangeAndCoversIt) {
  std::mt19937_64 rng(1);
  std::map<int, int> counts;
  for (int i = 0; i < 7000; ++i) {
    const int v = UniformInt(rng, 7);
    ASSERT_GE(v, 0);
    ASSERT_LT(v, 7);
    ++counts[v];
  }
  ASSERT_EQ(counts.size(), 7u);
  for (const auto& [v, c] : counts) EXPECT_NEAR(c, 1000, 150) << v;
  for (int i = 0; i < 1000; ++i) {
    const double d = UniformDouble(rng);
    ASSERT_GE(d, 0.0);
    ASSERT_LT(d, 1.0);
  }
  EXPECT_EQ(UniformInt(rng, 1), 0);
}

}  // namespace
}  // namespace robotteam
