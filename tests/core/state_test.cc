#include "core/state.h"

#include <algorithm>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr int kCube = 0;
constexpr int kCylinder = 1;

Structure MustParse(const WorkspaceSpec& spec, const char* text) {
  StatusOr<Structure> s = Structure::Parse(spec, text);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? *s : Structure(spec);
}

// Two cubes on level 0 with a cylinder on the first: the smallest structure that has every rule.
State SmallState() {
  return State(MustParse(WorkspaceSpec::Default(), "xx.../...../.....|o..../...../....."));
}

TEST(StateTest, StartsEmpty) {
  State st = SmallState();
  EXPECT_EQ(st.placed_count(), 0);
  EXPECT_EQ(st.remaining_count(), 3);
  EXPECT_FALSE(st.IsComplete());
  EXPECT_TRUE(st.built().empty());
  EXPECT_EQ(st.target().block_count(), 3);
}

TEST(StateTest, ApplyPlacesAndCompletes) {
  State st = SmallState();
  ASSERT_TRUE(st.Apply(Action{Cell{0, 0, 0}, kCube}).ok());
  ASSERT_TRUE(st.Apply(Action{Cell{1, 0, 0}, kCylinder}).ok());
  ASSERT_TRUE(st.Apply(Action{Cell{0, 0, 1}, kCube}).ok());
  EXPECT_TRUE(st.IsComplete());
  EXPECT_EQ(st.placed_count(), 3);
  EXPECT_EQ(st.remaining_count(), 0);
  EXPECT_EQ(st.built(), st.target());
}

struct CheckCase {
  Action action;
  const char* message;
  friend void PrintTo(const CheckCase& c, std::ostream* os) { *os << c.message; }
};

class StateCheckErrorTest : public ::testing::TestWithParam<CheckCase> {};

// Each rule's message, after the cube at (0,0,0) is placed.
TEST_P(StateCheckErrorTest, SaysWhichRuleFailed) {
  State st = SmallState();
  ASSERT_TRUE(st.Apply(Action{Cell{0, 0, 0}, kCube}).ok());
  const State before = st;
  const Action a = GetParam().action;
  Status s = st.Check(a);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), GetParam().message);
  if (a.block >= 0 && a.block < 2 && st.spec().Contains(a.cell)) {
    EXPECT_FALSE(st.CanApply(st.spec().ActionId(a)));
  }
  // Apply fails the same way and leaves the state as it was.
  EXPECT_EQ(st.Apply(a), s);
  EXPECT_EQ(st, before);
}

INSTANTIATE_TEST_SUITE_P(
    All, StateCheckErrorTest,
    ::testing::Values(
        CheckCase{Action{Cell{0, 0, 0}, 7}, "block type 7 unknown at (level 0, row 0, col 0)"},
        CheckCase{Action{Cell{0, 0, 0}, -1}, "block type -1 unknown at (level 0, row 0, col 0)"},
        CheckCase{Action{Cell{3, 0, 0}, kCube},
                  "CUBE at (level 3, row 0, col 0): outside the 3x3x5 workspace"},
        CheckCase{Action{Cell{0, -1, 0}, kCube},
                  "CUBE at (level 0, row -1, col 0): outside the 3x3x5 workspace"},
        CheckCase{Action{Cell{0, 0, 5}, kCylinder},
                  "CYLINDER at (level 0, row 0, col 5): outside the 3x3x5 workspace"},
        CheckCase{Action{Cell{0, 1, 1}, kCube},
                  "CUBE at (level 0, row 1, col 1): the structure has no block there"},
        CheckCase{Action{Cell{0, 0, 1}, kCylinder},
                  "CYLINDER at (level 0, row 0, col 1): the structure needs a CUBE there"},
        CheckCase{Action{Cell{1, 0, 0}, kCube},
                  "CUBE at (level 1, row 0, col 0): the structure needs a CYLINDER there"},
        CheckCase{Action{Cell{0, 0, 0}, kCube},
                  "CUBE at (level 0, row 0, col 0): the cell is already filled"}));

TEST(StateTest, CheckRejectsBlockWithNothingBeneath) {
  State st = SmallState();
  Status s = st.Check(Action{Cell{1, 0, 0}, kCylinder});
  EXPECT_EQ(s,
            Status::InvalidArgument("CYLINDER at (level 1, row 0, col 0): nothing beneath it yet"));
  EXPECT_FALSE(st.CanApply(st.spec().ActionId(Action{Cell{1, 0, 0}, kCylinder})));
}

TEST(StateTest, CanApplyRejectsIdsOutsideActionSpace) {
  State st = SmallState();
  EXPECT_FALSE(st.CanApply(-1));
  EXPECT_FALSE(st.CanApply(90));
  EXPECT_TRUE(st.CanApply(0));
}

TEST(StateTest, ValidActionsFollowConstruction) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  State st = SmallState();
  const int cube00 = spec.ActionId(Action{Cell{0, 0, 0}, kCube});
  const int cube01 = spec.ActionId(Action{Cell{0, 0, 1}, kCube});
  const int cyl10 = spec.ActionId(Action{Cell{1, 0, 0}, kCylinder});
  EXPECT_THAT(st.ValidActionIds(), ElementsAre(cube00, cube01));
  st.ApplyUnchecked(cube00);
  EXPECT_THAT(st.ValidActionIds(), ElementsAre(cube01, cyl10));
  std::vector<uint8_t> mask = st.ValidActionMask();
  ASSERT_EQ(mask.size(), 90u);
  EXPECT_EQ(std::count(mask.begin(), mask.end(), 1), 2);
  EXPECT_EQ(mask[static_cast<size_t>(cube01)], 1);
  EXPECT_EQ(mask[static_cast<size_t>(cyl10)], 1);
  st.ApplyUnchecked(cyl10);
  st.ApplyUnchecked(cube01);
  EXPECT_TRUE(st.IsComplete());
  EXPECT_TRUE(st.ValidActionIds().empty());
}

TEST(StateTest, AppendValidActionIdsKeepsExistingEntries) {
  State st = SmallState();
  std::vector<int> ids = {-5};
  st.AppendValidActionIds(&ids);
  EXPECT_THAT(ids, ElementsAre(-5, 0, 1));
}

TEST(StateTest, EncodingMarksNeededAndPlaced) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  State st = SmallState();
  st.ApplyUnchecked(spec.ActionId(Action{Cell{0, 0, 0}, kCube}));
  std::vector<int8_t> e = st.Encoding();
  ASSERT_EQ(e.size(), 90u);
  EXPECT_EQ(e[0], -1);       // cube placed at (0,0,0)
  EXPECT_EQ(e[1], 1);        // cube still needed at (0,0,1)
  EXPECT_EQ(e[45 + 15], 1);  // cylinder needed at (1,0,0)
  EXPECT_EQ(e[45 + 0], 0);   // no cylinder at (0,0,0)
  EXPECT_EQ(std::count(e.begin(), e.end(), 0), 87);
  std::vector<float> f(90, 99.0f);
  st.Encode(f.data());
  for (size_t i = 0; i < 90; ++i) ASSERT_EQ(f[i], static_cast<float>(e[i])) << i;
}

TEST(StateTest, PaperThreeTypeLayoutHas135MaskEntries) {
  const WorkspaceSpec& spec = WorkspaceSpec::PaperThreeTypes();
  State st(MustParse(spec, "vx.../...../.....|o..../...../....."));
  std::vector<uint8_t> mask = st.ValidActionMask();
  ASSERT_EQ(mask.size(), 135u);
  EXPECT_THAT(st.ValidActionIds(), ElementsAre(spec.ActionId(Action{Cell{0, 0, 1}, 0}),
                                               spec.ActionId(Action{Cell{0, 0, 0}, 2})));
  EXPECT_EQ(st.Check(Action{Cell{0, 0, 0}, 0}).message(),
            "CUBE at (level 0, row 0, col 0): the structure needs a PRISM there");
  EXPECT_EQ(st.Encoding().size(), 135u);
}

// Property, over random structures and random build orders on both specs: at every step the mask
// is exactly what Check accepts, it never allows a block without support, of the wrong type, on
// a filled cell or outside the target, the encoding matches its definition, and the mask read
// off the encoding (what training uses) is the same mask.
TEST(StatePropertyTest, MaskMatchesCheckAndEncodingMatchesDefinition) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    std::mt19937_64 rng(7);
    const int n = spec->action_count();
    const int cc = spec->cell_count();
    std::vector<uint8_t> mask(static_cast<size_t>(n));
    std::vector<int8_t> enc(static_cast<size_t>(n));
    for (int i = 0; i < 1000; ++i) {
      const Structure target = RandomValidStructure(*spec, rng, 0.15 + 0.85 * (i % 8) / 7.0);
      const std::vector<Action> order = RandomValidOrder(target, rng);
      ASSERT_EQ(static_cast<int>(order.size()), target.block_count());
      State st(target);
      for (size_t step = 0; step <= order.size(); ++step) {
        st.FillValidActionMask(mask.data());
        for (int id = 0; id < n; ++id) {
          const Action a = spec->ActionAt(id);
          const bool allowed = mask[static_cast<size_t>(id)] == 1;
          ASSERT_EQ(allowed, st.Check(a).ok())
              << target.ToText() << " step " << step << " " << spec->Describe(a);
          ASSERT_EQ(allowed, st.CanApply(id));
          if (!allowed) continue;
          ASSERT_EQ(target.BlockAt(a.cell), a.block);           // in the target, right type
          ASSERT_EQ(st.built().BlockAt(a.cell), std::nullopt);  // not filled
          if (a.cell.level > 0) {                               // supported
            ASSERT_NE(st.built().BlockAt(Cell{a.cell.level - 1, a.cell.row, a.cell.col}),
                      std::nullopt);
          }
        }
        st.Encode(enc.data());
        int plus = 0, minus = 0;
        for (int id = 0; id < n; ++id) {
          const int8_t v = enc[static_cast<size_t>(id)];
          const int block = id / cc;
          const int ci = id % cc;
          const int8_t want = st.built().cells()[static_cast<size_t>(ci)] == block ? -1
                              : (target.cells()[static_cast<size_t>(ci)] == block &&
                                 st.built().cells()[static_cast<size_t>(ci)] == Structure::kEmpty)
                                  ? 1
                                  : 0;
          ASSERT_EQ(v, want) << "id " << id;
          plus += v == 1;
          minus += v == -1;
        }
        ASSERT_EQ(plus, st.remaining_count());
        ASSERT_EQ(minus, st.placed_count());
        std::vector<uint8_t> from_encoding(static_cast<size_t>(n));
        FillValidActionMask(*spec, enc, from_encoding.data());
        ASSERT_EQ(from_encoding, mask) << target.ToText() << " step " << step;
        if (step < order.size()) {
          ASSERT_TRUE(st.Apply(order[step]).ok());
        }
      }
      ASSERT_TRUE(st.IsComplete());
      ASSERT_EQ(st.built(), target);
    }
  }
}

}  // namespace
}  // namespace robotteam
