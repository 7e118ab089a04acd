#include "core/structure.h"

#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;

constexpr int kCube = 0;
constexpr int kCylinder = 1;

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

TEST(StructureTest, DefaultConstructedIsEmptyOnDefaultSpec) {
  Structure s;
  EXPECT_EQ(s.spec(), Spec());
  EXPECT_EQ(s.block_count(), 0);
  EXPECT_TRUE(s.empty());
  EXPECT_EQ(s.ToText(), "...../...../.....");
}

TEST(StructureTest, ParsesInterchangeExample) {
  StatusOr<Structure> s =
      Structure::Parse(Spec(), "xxxxx/x...x/xxxxx|o...o/...../o...o|...../...../.....");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->block_count(), 16);
  EXPECT_EQ(s->BlockAt(Cell{0, 0, 0}), kCube);
  EXPECT_EQ(s->BlockAt(Cell{0, 1, 1}), std::nullopt);
  EXPECT_EQ(s->BlockAt(Cell{0, 1, 4}), kCube);
  EXPECT_EQ(s->BlockAt(Cell{1, 0, 0}), kCylinder);
  EXPECT_EQ(s->BlockAt(Cell{1, 2, 4}), kCylinder);
  EXPECT_EQ(s->BlockAt(Cell{1, 1, 0}), std::nullopt);
  EXPECT_EQ(s->BlockAt(Cell{2, 0, 0}), std::nullopt);
  EXPECT_TRUE(s->Validate().ok());
  // The empty top level is dropped from the canonical form.
  EXPECT_EQ(s->ToText(), "xxxxx/x...x/xxxxx|o...o/...../o...o");
}

TEST(StructureTest, OneLevelExampleMeansUpperLevelsEmpty) {
  StatusOr<Structure> s = Structure::ParseValid(Spec(), "xxxxx/x...x/xxxxx");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->block_count(), 12);
  for (int i = Spec().cells_per_level(); i < Spec().cell_count(); ++i) {
    EXPECT_EQ(s->BlockAtIndex(i), std::nullopt);
  }
  EXPECT_EQ(s->ToText(), "xxxxx/x...x/xxxxx");
}

TEST(StructureTest, TrailingEmptyLevelsAreOptionalButMiddleOnesKept) {
  StatusOr<Structure> full =
      Structure::Parse(Spec(), "x..../...../.....|...../...../.....|...../...../.....");
  StatusOr<Structure> short_form = Structure::Parse(Spec(), "x..../...../.....");
  ASSERT_TRUE(full.ok());
  ASSERT_TRUE(short_form.ok());
  EXPECT_EQ(*full, *short_form);
  EXPECT_EQ(full->ToText(), "x..../...../.....");
  // A block on level 2 needs all three levels written, including the empty-looking middle one
  // (invalid, but the text form still round-trips).
  StatusOr<Structure> gap =
      Structure::Parse(Spec(), "x..../...../.....|...../...../.....|x..../...../.....");
  ASSERT_TRUE(gap.ok());
  EXPECT_EQ(gap->ToText(), "x..../...../.....|...../...../.....|x..../...../.....");
}

TEST(StructureTest, ParsesThreeTypeLayout) {
  StatusOr<Structure> s = Structure::ParseValid(WorkspaceSpec::PaperThreeTypes(),
                                                "xov../...../.....|v..../...../.....");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->BlockAt(Cell{0, 0, 2}), 2);
  EXPECT_EQ(s->BlockAt(Cell{1, 0, 0}), 2);
  EXPECT_EQ(s->ToText(), "xov../...../.....|v..../...../.....");
  // 'v' is not a symbol of the default spec.
  StatusOr<Structure> d = Structure::Parse(Spec(), "xov../...../.....");
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(
      d.status().message(),
      "character 2 (level 0, row 0, col 2): unknown block symbol 'v' (expected '.', 'x' or 'o')");
}

// Every syntax error, with where it is.
struct SyntaxCase {
  const char* text;
  const char* message;
  friend void PrintTo(const SyntaxCase& c, std::ostream* os) { *os << '"' << c.text << '"'; }
};

class StructureSyntaxErrorTest : public ::testing::TestWithParam<SyntaxCase> {};

TEST_P(StructureSyntaxErrorTest, SaysWhere) {
  StatusOr<Structure> s = Structure::Parse(Spec(), GetParam().text);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.status().message(), GetParam().message);
}

INSTANTIATE_TEST_SUITE_P(
    All, StructureSyntaxErrorTest,
    ::testing::Values(
        SyntaxCase{"", "empty text"},
        SyntaxCase{"x..../...../.....|...../...../.....|...../...../.....|...../...../.....",
                   "4 levels, the workspace has 3"},
        SyntaxCase{"xxxxx/xxxxx", "level 0 has 2 rows, the workspace has 3"},
        SyntaxCase{"xxxxx/xxxxx/xxxxx/xxxxx", "level 0 has 4 rows, the workspace has 3"},
        SyntaxCase{"xxxxx/...../.....|", "level 1 has 1 row, the workspace has 3"},
        SyntaxCase{"xxxxx/x..x/xxxxx", "level 0, row 1 has 4 cells, the workspace has 5 columns"},
        SyntaxCase{"xxxxx/x...x/xxxxx ", "level 0, row 2 has 6 cells, the workspace has 5 columns"},
        SyntaxCase{"xxxxx/x...x/xxxxx|//",
                   "level 1, row 0 has 0 cells, the workspace has 5 columns"},
        SyntaxCase{"xxxxx/xq..x/xxxxx",
                   "character 7 (level 0, row 1, col 1): unknown block symbol 'q' (expected '.', "
                   "'x' or 'o')"},
        SyntaxCase{"xxxxx/x...x/xxxxx|o...o/...X./o...o",
                   "character 27 (level 1, row 1, col 3): unknown block symbol 'X' (expected '.', "
                   "'x' or 'o')"},
        SyntaxCase{"xxxxx/x...x/xxxx\t",
                   "character 16 (level 0, row 2, col 4): unknown block symbol byte 0x09 (expected "
                   "'.', 'x' or 'o')"},
        SyntaxCase{"\xc3\xa9xxxx/...../.....",
                   "level 0, row 0 has 6 cells, the workspace has 5 columns"},
        SyntaxCase{"\xc3xxxx/...../.....",
                   "character 0 (level 0, row 0, col 0): unknown block symbol byte 0xc3 (expected "
                   "'.', 'x' or 'o')"}));

TEST(StructureTest, ThreeTypeErrorListsAllSymbols) {
  StatusOr<Structure> s = Structure::Parse(WorkspaceSpec::PaperThreeTypes(), "q");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().message(), "level 0 has 1 row, the workspace has 3");
  s = Structure::Parse(WorkspaceSpec::PaperThreeTypes(), "....q/...../.....");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("character 4 (level 0, row 0, col 4)"));
  EXPECT_THAT(s.status().message(), HasSubstr("(expected '.', 'x', 'o' or 'v')"));
}

TEST(StructureTest, ValidateRejectsEmpty) {
  StatusOr<Structure> s = Structure::Parse(Spec(), "...../...../.....");
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->Validate(), Status::InvalidArgument("the structure has no blocks"));
  StatusOr<Structure> v = Structure::ParseValid(Spec(), "...../...../.....");
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().message(), "the structure has no blocks");
}

TEST(StructureTest, ValidateRejectsBlockWithoutSupport) {
  StatusOr<Structure> s = Structure::Parse(Spec(), "xx.../...../.....|..o../...../.....");
  ASSERT_TRUE(s.ok());
  Status v = s->Validate();
  EXPECT_EQ(v.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(v.message(), "CYLINDER at (level 1, row 0, col 2) has nothing beneath it");
  // Level 2 resting on an empty level 1 cell.
  s = Structure::Parse(Spec(), "x..../...../.....|...../...../.....|x..../...../.....");
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->Validate().message(), "CUBE at (level 2, row 0, col 0) has nothing beneath it");
}

TEST(StructureTest, ParseValidReportsSyntaxBeforeValidity) {
  StatusOr<Structure> s = Structure::ParseValid(Spec(), "xxxx");
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.status().message(), HasSubstr("level 0 has 1 row"));
  s = Structure::ParseValid(Spec(), "...../...../.....|o..../...../.....");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().message(), "CYLINDER at (level 1, row 0, col 0) has nothing beneath it");
}

TEST(StructureTest, SetUpdatesCellsAndCount) {
  Structure s(Spec());
  s.Set(Cell{0, 2, 4}, kCylinder);
  s.Set(Cell{1, 2, 4}, kCube);
  EXPECT_EQ(s.block_count(), 2);
  EXPECT_EQ(s.BlockAt(Cell{0, 2, 4}), kCylinder);
  s.Set(Cell{0, 2, 4}, kCube);  // replacing keeps the count
  EXPECT_EQ(s.block_count(), 2);
  s.Set(Cell{1, 2, 4}, std::nullopt);
  EXPECT_EQ(s.block_count(), 1);
  s.Set(Cell{1, 2, 4}, std::nullopt);  // clearing an empty cell keeps the count
  EXPECT_EQ(s.block_count(), 1);
  EXPECT_EQ(s.ToText(), "...../...../....x");
}

TEST(StructureTest, EqualityNeedsSameSpecAndCells) {
  StatusOr<Structure> a = Structure::Parse(Spec(), "xo");
  StatusOr<Structure> b = Structure::Parse(Spec(), "xo.../...../.....");
  StatusOr<Structure> c = Structure::Parse(Spec(), "ox.../...../.....");
  StatusOr<Structure> d = Structure::Parse(WorkspaceSpec::PaperThreeTypes(), "xo.../...../.....");
  ASSERT_FALSE(a.ok());  // a one-row text is a shape error, not a shorthand
  ASSERT_TRUE(b.ok() && c.ok() && d.ok());
  EXPECT_FALSE(*b == *c);
  EXPECT_FALSE(*b == *d);
  Structure e(Spec());
  e.Set(Cell{0, 0, 0}, kCube);
  e.Set(Cell{0, 0, 1}, kCylinder);
  EXPECT_EQ(*b, e);
}

// Property: the canonical text form parses back to the same structure, on both specs.
TEST(StructurePropertyTest, TextFormRoundTripsForRandomStructures) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    std::mt19937_64 rng(20240601);
    for (int i = 0; i < 1000; ++i) {
      const Structure s = RandomValidStructure(*spec, rng, 0.1 + 0.9 * (i % 10) / 9.0);
      const std::string text = s.ToText();
      StatusOr<Structure> back = Structure::ParseValid(*spec, text);
      ASSERT_TRUE(back.ok()) << text << ": " << back.status().ToString();
      ASSERT_EQ(*back, s) << text;
      ASSERT_EQ(back->ToText(), text);
    }
  }
}

}  // namespace
}  // namespace robotteam
