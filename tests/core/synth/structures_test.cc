#include "core/synth/structures.h"

#include <algorithm>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace robotteam::synth {
namespace {

// Specs the generators must serve: the default, the paper's three types, the smallest one the
// brief names (2 levels x 2 rows x 3 cols) and a larger one.
std::vector<WorkspaceSpec> Specs() {
  return {WorkspaceSpec::Default(), WorkspaceSpec::PaperThreeTypes(),
          *WorkspaceSpec::Create(2, 2, 3, {{"CUBE", 'x'}, {"CYLINDER", 'o'}}),
          *WorkspaceSpec::Create(4, 4, 6, {{"CUBE", 'x'}, {"CYLINDER", 'o'}})};
}

int Height(const Structure& s, int r, int c) {
  int h = 0;
  while (h < s.spec().levels() && s.BlockAt({h, r, c})) ++h;
  return h;
}

std::vector<int> OccupiedRows(const Structure& s) {
  std::vector<int> rows;
  for (int r = 0; r < s.spec().rows(); ++r) {
    for (int c = 0; c < s.spec().cols(); ++c) {
      if (Height(s, r, c) > 0) {
        rows.push_back(r);
        break;
      }
    }
  }
  return rows;
}

// Every level's blocks have one type (the "one type" and "one type per level" schemes).
bool OneTypePerLevel(const Structure& s) {
  for (int l = 0; l < s.spec().levels(); ++l) {
    std::set<int> types;
    for (int r = 0; r < s.spec().rows(); ++r) {
      for (int c = 0; c < s.spec().cols(); ++c) {
        if (auto b = s.BlockAt({l, r, c})) types.insert(*b);
      }
    }
    if (types.size() > 1) return false;
  }
  return true;
}

template <typename Check>
void ForEachOfKind(StructureKind kind, Check check) {
  for (const WorkspaceSpec& spec : Specs()) {
    if (!KindFits(spec, kind)) continue;
    std::mt19937_64 rng(17);
    for (int i = 0; i < 200; ++i) {
      const Structure s = MakeStructure(spec, kind, rng);
      ASSERT_TRUE(s.Validate().ok()) << KindName(kind) << " " << s.ToText();
      ASSERT_EQ(s.spec(), spec);
      check(s);
      if (::testing::Test::HasFailure()) {
        ADD_FAILURE() << KindName(kind) << " in " << spec.ToString() << ": " << s.ToText();
        return;
      }
    }
  }
}

TEST(SynthStructuresTest, EveryKindFitsTheSpecsTheBriefNames) {
  for (const WorkspaceSpec& spec : Specs()) {
    for (StructureKind k : PatternedKinds()) EXPECT_TRUE(KindFits(spec, k)) << KindName(k);
    EXPECT_TRUE(KindFits(spec, StructureKind::kPatternless));
  }
  const WorkspaceSpec flat = *WorkspaceSpec::Create(1, 1, 2, {{"CUBE", 'x'}});
  EXPECT_FALSE(KindFits(flat, StructureKind::kTower));
  EXPECT_FALSE(KindFits(flat, StructureKind::kAlternating));
  EXPECT_FALSE(KindFits(flat, StructureKind::kArch));
  EXPECT_TRUE(KindFits(flat, StructureKind::kWall));
}

TEST(SynthStructuresTest, KindNamesRoundTrip) {
  std::set<std::string> names;
  for (StructureKind k : PatternedKinds()) {
    EXPECT_EQ(ParseKind(KindName(k)), k);
    names.insert(std::string(KindName(k)));
  }
  EXPECT_EQ(ParseKind("patternless"), StructureKind::kPatternless);
  EXPECT_EQ(ParseKind("pyramid"), std::nullopt);
  EXPECT_EQ(names.size(), 7u);
}

TEST(SynthStructuresTest, WallsAreFullRowsOfOneHeight) {
  ForEachOfKind(StructureKind::kWall, [](const Structure& s) {
    const std::vector<int> rows = OccupiedRows(s);
    ASSERT_GE(rows.size(), 1u);
    ASSERT_LE(rows.size(), 2u);
    const int h = Height(s, rows[0], 0);
    for (int r : rows) {
      for (int c = 0; c < s.spec().cols(); ++c) EXPECT_EQ(Height(s, r, c), h);
    }
    EXPECT_EQ(s.block_count(), static_cast<int>(rows.size()) * s.spec().cols() * h);
    EXPECT_TRUE(OneTypePerLevel(s));
  });
}

TEST(SynthStructuresTest, UShapesAreABoxWithANotchOnOneSide) {
  ForEachOfKind(StructureKind::kUShape, [](const Structure& s) {
    const WorkspaceSpec& spec = s.spec();
    int r0 = spec.rows(), r1 = -1, c0 = spec.cols(), c1 = -1, h = 0;
    for (int r = 0; r < spec.rows(); ++r) {
      for (int c = 0; c < spec.cols(); ++c) {
        const int hc = Height(s, r, c);
        if (hc == 0) continue;
        if (h == 0) h = hc;
        EXPECT_EQ(hc, h) << "every column of a U has the same height";
        r0 = std::min(r0, r), r1 = std::max(r1, r), c0 = std::min(c0, c), c1 = std::max(c1, c);
      }
    }
    for (int r : {r0, r1}) {
      for (int c : {c0, c1}) EXPECT_GT(Height(s, r, c), 0) << "corner " << r << "," << c;
    }
    // The notch: the box's empty cells, a rectangle touching exactly one side of the box.
    int nr0 = spec.rows(), nr1 = -1, nc0 = spec.cols(), nc1 = -1, empty = 0;
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        if (Height(s, r, c) > 0) continue;
        ++empty;
        nr0 = std::min(nr0, r), nr1 = std::max(nr1, r);
        nc0 = std::min(nc0, c), nc1 = std::max(nc1, c);
      }
    }
    ASSERT_GT(empty, 0);
    EXPECT_EQ(empty, (nr1 - nr0 + 1) * (nc1 - nc0 + 1));
    const int sides = (nr0 == r0) + (nr1 == r1) + (nc0 == c0) + (nc1 == c1);
    EXPECT_EQ(sides, 1);
    EXPECT_TRUE(OneTypePerLevel(s));
  });
}

TEST(SynthStructuresTest, TowersAreFreeStandingSingleColumns) {
  ForEachOfKind(StructureKind::kTower, [](const Structure& s) {
    std::vector<std::pair<int, int>> towers;
    for (int r = 0; r < s.spec().rows(); ++r) {
      for (int c = 0; c < s.spec().cols(); ++c) {
        if (Height(s, r, c) == 0) continue;
        EXPECT_GE(Height(s, r, c), 2) << "a tower is at least 2 levels high";
        towers.emplace_back(r, c);
      }
    }
    ASSERT_GE(towers.size(), 1u);
    EXPECT_LE(towers.size(), 3u);
    for (size_t i = 0; i < towers.size(); ++i) {
      for (size_t j = i + 1; j < towers.size(); ++j) {
        const int d = std::abs(towers[i].first - towers[j].first) +
                      std::abs(towers[i].second - towers[j].second);
        EXPECT_GE(d, 2) << "two towers side by side would be one building";
      }
    }
  });
}

TEST(SynthStructuresTest, FacadesAreMirrorSymmetricAlongTheColumns) {
  ForEachOfKind(StructureKind::kFacade, [](const Structure& s) {
    const WorkspaceSpec& spec = s.spec();
    for (int l = 0; l < spec.levels(); ++l) {
      for (int r = 0; r < spec.rows(); ++r) {
        for (int c = 0; c < spec.cols(); ++c) {
          EXPECT_EQ(s.BlockAt({l, r, c}), s.BlockAt({l, r, spec.cols() - 1 - c}));
        }
      }
    }
    const std::vector<int> rows = OccupiedRows(s);
    ASSERT_GE(rows.size(), 1u);
    EXPECT_LE(rows.size(), 2u);
    for (int r : rows) {
      for (int c = 0; c < spec.cols(); ++c) EXPECT_GE(Height(s, r, c), 1) << "a full-width face";
    }
  });
}

TEST(SynthStructuresTest, AlternatingStructuresAlternateTwoTypes) {
  ForEachOfKind(StructureKind::kAlternating, [](const Structure& s) {
    const WorkspaceSpec& spec = s.spec();
    // For each rule, the type seen at each parity; the rule holds if no parity sees two types.
    auto holds = [&](auto parity_of) {
      std::map<int, std::set<int>> seen;
      for (int ci = 0; ci < spec.cell_count(); ++ci) {
        if (auto b = s.BlockAtIndex(ci)) seen[parity_of(spec.CellAt(ci))].insert(*b);
      }
      if (seen.size() != 2) return false;
      return seen[0].size() == 1 && seen[1].size() == 1 && *seen[0].begin() != *seen[1].begin();
    };
    const bool checkerboard = holds([](Cell c) { return (c.level + c.row + c.col) % 2; });
    const bool rows = holds([](Cell c) { return c.row % 2; });
    EXPECT_TRUE(checkerboard || rows);
  });
}

TEST(SynthStructuresTest, SteppedStructuresAreStaircases) {
  ForEachOfKind(StructureKind::kStepped, [](const Structure& s) {
    const std::vector<int> rows = OccupiedRows(s);
    ASSERT_GE(rows.size(), 1u);
    for (int r : rows) {
      std::vector<int> heights;
      for (int c = 0; c < s.spec().cols(); ++c) {
        if (Height(s, r, c) > 0) heights.push_back(Height(s, r, c));
      }
      int first = 0;
      while (Height(s, r, first) == 0) ++first;
      for (size_t j = 0; j < heights.size(); ++j) {
        EXPECT_GT(Height(s, r, first + static_cast<int>(j)), 0) << "the run is contiguous";
      }
      ASSERT_GE(heights.size(), 2u);
      bool down = true, up = true;
      for (size_t j = 1; j < heights.size(); ++j) {
        const int d = heights[j] - heights[j - 1];
        down = down && (d == 0 || d == -1);
        up = up && (d == 0 || d == 1);
      }
      EXPECT_TRUE(down || up) << "one step at a time, one way";
      EXPECT_NE(heights.front(), heights.back()) << "at least one step";
    }
    EXPECT_TRUE(OneTypePerLevel(s));
  });
}

TEST(SynthStructuresTest, ArchesArePillarsWithASpanOnTop) {
  ForEachOfKind(StructureKind::kArch, [](const Structure& s) {
    const WorkspaceSpec& spec = s.spec();
    const std::vector<int> rows = OccupiedRows(s);
    ASSERT_GE(rows.size(), 1u);
    for (int r : rows) {
      int ca = -1, cb = -1;
      for (int c = 0; c < spec.cols(); ++c) {
        if (Height(s, r, c) == 0) continue;
        if (ca < 0) ca = c;
        cb = c;
      }
      ASSERT_GE(cb - ca, 2);
      const int span = Height(s, r, ca) - 1;
      ASSERT_GE(span, 1);
      const int pillar = *s.BlockAt({0, r, ca});
      for (int c = ca; c <= cb; ++c) {
        ASSERT_EQ(Height(s, r, c), span + 1) << "the span covers the run at one level";
        EXPECT_EQ(s.BlockAt({span, r, c}), pillar) << "the span has the pillars' type";
        for (int l = 0; l < span; ++l) {
          const int b = *s.BlockAt({l, r, c});
          if (c == ca || c == cb) {
            EXPECT_EQ(b, pillar);
          } else if (spec.type_count() >= 2) {
            EXPECT_NE(b, pillar) << "the centering differs from the pillars";
          }
        }
      }
    }
  });
}

TEST(SynthStructuresTest, PatternlessStructuresAreValid) {
  ForEachOfKind(StructureKind::kPatternless,
                [](const Structure& s) { EXPECT_GE(s.block_count(), 1); });
}

TEST(SynthStructuresTest, GenerateStructuresGivesDistinctMixedStructures) {
  std::mt19937_64 rng(1);
  const std::vector<GeneratedStructure> set =
      GenerateStructures(WorkspaceSpec::Default(), 350, 0.2, rng);
  ASSERT_EQ(set.size(), 350u);
  std::set<std::string> texts;
  std::map<std::string, int> per_kind;
  for (const GeneratedStructure& g : set) {
    ASSERT_TRUE(g.structure.Validate().ok());
    texts.insert(g.structure.ToText());
    ++per_kind[g.kind];
    ASSERT_TRUE(ParseKind(g.kind).has_value()) << g.kind;
    EXPECT_EQ(g.patterned, g.kind != "patternless");
  }
  EXPECT_EQ(texts.size(), 350u) << "no two structures equal";
  EXPECT_EQ(per_kind["patternless"], 70);
  EXPECT_EQ(per_kind.size(), 8u);
  for (const auto& [kind, n] : per_kind) {
    if (kind != "patternless") {
      EXPECT_EQ(n, 40) << kind;  // 280 over 7 kinds, round robin
    }
  }
}

TEST(SynthStructuresTest, GenerateStructuresIsDeterministicForASeed) {
  auto texts = [](uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::vector<std::string> out;
    for (const GeneratedStructure& g : GenerateStructures(WorkspaceSpec::Default(), 60, 0.3, rng)) {
      out.push_back(g.kind + ":" + g.structure.ToText());
    }
    return out;
  };
  EXPECT_EQ(texts(5), texts(5));
  EXPECT_NE(texts(5), texts(6));
}

TEST(SynthStructuresTest, GenerateStructuresStaysDistinctInTheSmallestSpec) {
  const WorkspaceSpec spec = *WorkspaceSpec::Create(2, 2, 3, {{"CUBE", 'x'}, {"CYLINDER", 'o'}});
  std::mt19937_64 rng(3);
  const std::vector<GeneratedStructure> set = GenerateStructures(spec, 200, 0.0, rng);
  ASSERT_EQ(set.size(), 200u);
  std::set<std::string> texts;
  for (const GeneratedStructure& g : set) texts.insert(g.structure.ToText());
  EXPECT_EQ(texts.size(), 200u);
}

TEST(SynthStructuresTest, GenerateStructuresHandlesEdgeCounts) {
  std::mt19937_64 rng(1);
  EXPECT_TRUE(GenerateStructures(WorkspaceSpec::Default(), 0, 0.2, rng).empty());
  EXPECT_TRUE(GenerateStructures(WorkspaceSpec::Default(), -3, 0.2, rng).empty());
  for (const GeneratedStructure& g : GenerateStructures(WorkspaceSpec::Default(), 10, 5.0, rng)) {
    EXPECT_EQ(g.kind, "patternless");
  }
  for (const GeneratedStructure& g : GenerateStructures(WorkspaceSpec::Default(), 10, -1.0, rng)) {
    EXPECT_TRUE(g.patterned);
  }
}

}  // namespace
}  // namespace robotteam::synth
