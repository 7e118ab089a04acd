#include "core/workspace.h"

#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace robotteam {
namespace {

using ::testing::HasSubstr;

TEST(WorkspaceSpecTest, DefaultIsThreeByThreeByFiveWithNinetyActions) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_EQ(spec.levels(), 3);
  EXPECT_EQ(spec.rows(), 3);
  EXPECT_EQ(spec.cols(), 5);
  EXPECT_EQ(spec.cell_count(), 45);
  EXPECT_EQ(spec.type_count(), 2);
  EXPECT_EQ(spec.action_count(), 90);
  EXPECT_EQ(spec.ToString(), "3x3x5 [CUBE x, CYLINDER o]");
}

TEST(WorkspaceSpecTest, PaperThreeTypesHas135Actions) {
  const WorkspaceSpec& spec = WorkspaceSpec::PaperThreeTypes();
  EXPECT_EQ(spec.action_count(), 135);
  EXPECT_EQ(spec.ToString(), "3x3x5 [CUBE x, CYLINDER o, PRISM v]");
  EXPECT_EQ(spec.BlockBySymbol('v'), 2);
  EXPECT_EQ(spec.BlockByName("PRISM"), 2);
}

TEST(WorkspaceSpecTest, LookupByNameAndSymbol) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_EQ(spec.BlockByName("CUBE"), 0);
  EXPECT_EQ(spec.BlockByName("CYLINDER"), 1);
  EXPECT_EQ(spec.BlockByName("cube"), std::nullopt);
  EXPECT_EQ(spec.BlockByName("PRISM"), std::nullopt);
  EXPECT_EQ(spec.BlockBySymbol('x'), 0);
  EXPECT_EQ(spec.BlockBySymbol('o'), 1);
  EXPECT_EQ(spec.BlockBySymbol('.'), std::nullopt);
  EXPECT_EQ(spec.BlockBySymbol(static_cast<char>(0xc3)), std::nullopt);
}

TEST(WorkspaceSpecTest, CellIndexIsLevelMajorAndRoundTrips) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_EQ(spec.CellIndex(Cell{0, 0, 0}), 0);
  EXPECT_EQ(spec.CellIndex(Cell{0, 1, 2}), 7);
  EXPECT_EQ(spec.CellIndex(Cell{2, 2, 4}), 44);
  for (int i = 0; i < spec.cell_count(); ++i) {
    const Cell c = spec.CellAt(i);
    EXPECT_TRUE(spec.Contains(c));
    EXPECT_EQ(spec.CellIndex(c), i);
  }
}

TEST(WorkspaceSpecTest, ActionIdsAreTypeMajorAndRoundTrip) {
  const WorkspaceSpec& spec = WorkspaceSpec::PaperThreeTypes();
  EXPECT_EQ(spec.ActionId(Action{Cell{0, 0, 0}, 1}), 45);
  EXPECT_EQ(spec.ActionId(Action{Cell{0, 1, 2}, 2}), 2 * 45 + 7);
  std::set<int> seen;
  for (int id = 0; id < spec.action_count(); ++id) {
    const Action a = spec.ActionAt(id);
    EXPECT_TRUE(spec.Contains(a.cell));
    EXPECT_EQ(spec.ActionId(a), id);
    seen.insert(id);
  }
  EXPECT_EQ(seen.size(), 135u);
}

TEST(WorkspaceSpecTest, ContainsRejectsEveryOutOfRangeCoordinate) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_TRUE(spec.Contains(Cell{2, 2, 4}));
  EXPECT_FALSE(spec.Contains(Cell{3, 0, 0}));
  EXPECT_FALSE(spec.Contains(Cell{0, 3, 0}));
  EXPECT_FALSE(spec.Contains(Cell{0, 0, 5}));
  EXPECT_FALSE(spec.Contains(Cell{-1, 0, 0}));
  EXPECT_FALSE(spec.Contains(Cell{0, -1, 0}));
  EXPECT_FALSE(spec.Contains(Cell{0, 0, -1}));
}

TEST(WorkspaceSpecTest, DescribeNamesBlockAndCell) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  EXPECT_EQ(spec.Describe(Action{Cell{0, 1, 2}, 0}), "CUBE at (level 0, row 1, col 2)");
  EXPECT_EQ(spec.Describe(Action{Cell{2, 0, 4}, 1}), "CYLINDER at (level 2, row 0, col 4)");
  EXPECT_EQ(spec.Describe(Action{Cell{0, 0, 0}, 7}), "block type 7 at (level 0, row 0, col 0)");
  EXPECT_EQ(DescribeCell(Cell{0, 1, 2}), "(level 0, row 1, col 2)");
}

TEST(WorkspaceSpecTest, QuoteSymbolShowsUnprintableBytesByValue) {
  EXPECT_EQ(QuoteSymbol('x'), "'x'");
  EXPECT_EQ(QuoteSymbol('\t'), "byte 0x09");
  EXPECT_EQ(QuoteSymbol(static_cast<char>(0xff)), "byte 0xff");
}

TEST(WorkspaceSpecTest, CreateAcceptsCustomLayout) {
  StatusOr<WorkspaceSpec> spec = WorkspaceSpec::Create(2, 4, 16, {{"CUBE", 'x'}, {"ARCH_2", 'A'}});
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  EXPECT_EQ(spec->cell_count(), 128);
  EXPECT_EQ(spec->action_count(), 256);
  EXPECT_EQ(spec->ToString(), "2x4x16 [CUBE x, ARCH_2 A]");
}

TEST(WorkspaceSpecTest, EqualityComparesSizesAndTypes) {
  StatusOr<WorkspaceSpec> same = WorkspaceSpec::Create(3, 3, 5, {{"CUBE", 'x'}, {"CYLINDER", 'o'}});
  ASSERT_TRUE(same.ok());
  EXPECT_TRUE(*same == WorkspaceSpec::Default());
  EXPECT_FALSE(WorkspaceSpec::PaperThreeTypes() == WorkspaceSpec::Default());
  StatusOr<WorkspaceSpec> other_symbol =
      WorkspaceSpec::Create(3, 3, 5, {{"CUBE", 'c'}, {"CYLINDER", 'o'}});
  ASSERT_TRUE(other_symbol.ok());
  EXPECT_FALSE(*other_symbol == WorkspaceSpec::Default());
  StatusOr<WorkspaceSpec> other_size =
      WorkspaceSpec::Create(3, 3, 4, {{"CUBE", 'x'}, {"CYLINDER", 'o'}});
  ASSERT_TRUE(other_size.ok());
  EXPECT_FALSE(*other_size == WorkspaceSpec::Default());
}

// Each invalid argument is rejected with a message naming the field and the value.
struct BadSpec {
  int levels, rows, cols;
  std::vector<BlockType> types;
  std::string message;
  friend void PrintTo(const BadSpec& c, std::ostream* os) { *os << c.message; }
};

class WorkspaceSpecCreateErrorTest : public ::testing::TestWithParam<BadSpec> {};

TEST_P(WorkspaceSpecCreateErrorTest, NamesTheOffendingFieldAndValue) {
  const BadSpec& p = GetParam();
  StatusOr<WorkspaceSpec> spec = WorkspaceSpec::Create(p.levels, p.rows, p.cols, p.types);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(spec.status().message(), p.message);
}

const std::vector<BlockType> kTwo = {{"CUBE", 'x'}, {"CYLINDER", 'o'}};

INSTANTIATE_TEST_SUITE_P(
    All, WorkspaceSpecCreateErrorTest,
    ::testing::Values(
        BadSpec{0, 3, 5, kTwo, "levels: 0 is outside 1..16"},
        BadSpec{3, 17, 5, kTwo, "rows: 17 is outside 1..16"},
        BadSpec{3, 3, -1, kTwo, "cols: -1 is outside 1..16"},
        BadSpec{3, 3, 5, {}, "block types: 0 given, 1..8 allowed"},
        BadSpec{3,
                3,
                5,
                {{"A", 'a'},
                 {"B", 'b'},
                 {"C", 'c'},
                 {"D", 'd'},
                 {"E", 'e'},
                 {"F", 'f'},
                 {"G", 'g'},
                 {"H", 'h'},
                 {"I", 'i'}},
                "block types: 9 given, 1..8 allowed"},
        BadSpec{3, 3, 5, {{"CUBE", 'x'}, {"", 'o'}}, "block type 1: name is empty"},
        BadSpec{3, 3, 5, {{"cube", 'x'}}, "block type 0: name \"cube\" must match [A-Z0-9_]+"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", 'x'}, {"CUBE", 'o'}},
                "block type 1 (CUBE): name is already used by block type 0"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", '.'}},
                "block type 0 (CUBE): symbol '.' is reserved by the text form"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", '|'}},
                "block type 0 (CUBE): symbol '|' is reserved by the text form"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", '/'}},
                "block type 0 (CUBE): symbol '/' is reserved by the text form"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", ' '}},
                "block type 0 (CUBE): symbol ' ' is reserved by the text form"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", '\n'}},
                "block type 0 (CUBE): symbol byte 0x0a is not printable ASCII"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", static_cast<char>(0xe9)}},
                "block type 0 (CUBE): symbol byte 0xe9 is not printable ASCII"},
        BadSpec{3,
                3,
                5,
                {{"CUBE", 'x'}, {"PRISM", 'x'}},
                "block type 1 (PRISM): symbol 'x' is already used by CUBE"}));

}  // namespace
}  // namespace robotteam
