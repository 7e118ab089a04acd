#include "core/replay.h"

#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;

constexpr int kCube = 0;
constexpr int kCylinder = 1;

Structure MustParse(const WorkspaceSpec& spec, const char* text) {
  StatusOr<Structure> s = Structure::Parse(spec, text);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? *s : Structure(spec);
}

// Cubes at (0,0,0), (0,0,1); a cylinder on the first.
Demonstration SmallDemo() {
  Demonstration d;
  d.structure_id = "s001";
  d.structure = MustParse(WorkspaceSpec::Default(), "xx.../...../.....|o..../...../.....");
  d.demonstrator = "p01";
  d.source = DemoSource::kSimulator;
  d.actions = {Action{Cell{0, 0, 0}, kCube}, Action{Cell{1, 0, 0}, kCylinder},
               Action{Cell{0, 0, 1}, kCube}};
  return d;
}

TEST(DemoSourceTest, NamesRoundTrip) {
  EXPECT_EQ(DemoSourceName(DemoSource::kArTablet), "AR_TABLET");
  EXPECT_EQ(DemoSourceName(DemoSource::kSimulator), "SIMULATOR");
  EXPECT_EQ(DemoSourceName(DemoSource::kSynthetic), "SYNTHETIC");
  EXPECT_EQ(DemoSourceName(DemoSource::kUnspecified), "UNSPECIFIED");
  EXPECT_EQ(ParseDemoSource("AR_TABLET"), DemoSource::kArTablet);
  EXPECT_EQ(ParseDemoSource("SIMULATOR"), DemoSource::kSimulator);
  EXPECT_EQ(ParseDemoSource("SYNTHETIC"), DemoSource::kSynthetic);
  EXPECT_EQ(ParseDemoSource("UNSPECIFIED"), std::nullopt);
  EXPECT_EQ(ParseDemoSource("simulator"), std::nullopt);
  EXPECT_EQ(ParseDemoSource(""), std::nullopt);
}

TEST(ReplayTest, ProducesOnePairPerActionWithStateBeforeIt) {
  const Demonstration d = SmallDemo();
  StatusOr<std::vector<StateActionPair>> pairs = Replay(d);
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  ASSERT_EQ(pairs->size(), 3u);
  const WorkspaceSpec& spec = d.structure.spec();
  State st(d.structure);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ((*pairs)[i].state, st.Encoding()) << "step " << i + 1;
    EXPECT_EQ((*pairs)[i].action, spec.ActionId(d.actions[i]));
    ASSERT_TRUE(st.Apply(d.actions[i]).ok());
  }
  // The first state is the whole target as +1.
  EXPECT_EQ((*pairs)[0].state[0], 1);
  EXPECT_EQ((*pairs)[0].state[45 + 15], 1);
}

TEST(ReplayTest, VisitSeesStepsFromOne) {
  std::vector<int> steps;
  std::vector<int> placed;
  Status s = ReplayDemonstration(SmallDemo(), [&](const State& before, int, int step) {
    steps.push_back(step);
    placed.push_back(before.placed_count());
  });
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(steps, (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(placed, (std::vector<int>{0, 1, 2}));
  EXPECT_TRUE(ValidateDemonstration(SmallDemo()).ok());
}

TEST(ReplayTest, SkippedBlockLeavesStructureIncomplete) {
  Demonstration d = SmallDemo();
  d.actions.pop_back();
  Status s = ValidateDemonstration(d);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(),
            "after step 2 the structure is incomplete: 1 block missing, first CUBE at (level 0, "
            "row 0, col 1)");
  d.actions.resize(1);
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "after step 1 the structure is incomplete: 2 blocks missing, first CUBE at (level 0, "
            "row 0, col 1)");
}

TEST(ReplayTest, RepeatedActionIsAlreadyFilled) {
  Demonstration d = SmallDemo();
  d.actions.insert(d.actions.begin() + 1, d.actions[0]);
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 2: CUBE at (level 0, row 0, col 0): the cell is already filled");
}

TEST(ReplayTest, MisorderedActionHasNothingBeneath) {
  Demonstration d = SmallDemo();
  std::swap(d.actions[0], d.actions[1]);
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 1: CYLINDER at (level 1, row 0, col 0): nothing beneath it yet");
}

TEST(ReplayTest, WrongBlockTypeIsNamed) {
  Demonstration d = SmallDemo();
  d.actions[2].block = kCylinder;
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 3: CYLINDER at (level 0, row 0, col 1): the structure needs a CUBE there");
}

TEST(ReplayTest, CellOutsideStructureIsRejected) {
  Demonstration d = SmallDemo();
  d.actions.push_back(Action{Cell{0, 2, 4}, kCube});
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 4: CUBE at (level 0, row 2, col 4): the structure has no block there");
}

TEST(ReplayTest, CellOutsideWorkspaceIsRejected) {
  Demonstration d = SmallDemo();
  d.actions[1].cell.level = 5;
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 2: CYLINDER at (level 5, row 0, col 0): outside the 3x3x5 workspace");
}

TEST(ReplayTest, UnknownBlockTypeIsRejected) {
  Demonstration d = SmallDemo();
  d.actions[0].block = 2;
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "step 1: block type 2 unknown at (level 0, row 0, col 0)");
}

TEST(ReplayTest, EmptySequenceIsRejected) {
  Demonstration d = SmallDemo();
  d.actions.clear();
  EXPECT_EQ(ValidateDemonstration(d), Status::InvalidArgument("the demonstration has no actions"));
  StatusOr<std::vector<StateActionPair>> pairs = Replay(d);
  EXPECT_EQ(pairs.status().message(), "the demonstration has no actions");
}

TEST(ReplayTest, InvalidStructureIsRejectedBeforeActions) {
  Demonstration d = SmallDemo();
  d.structure = MustParse(WorkspaceSpec::Default(), "x..../...../.....|.o.../...../.....");
  EXPECT_EQ(ValidateDemonstration(d).message(),
            "structure: CYLINDER at (level 1, row 0, col 1) has nothing beneath it");
  d.structure = Structure();
  d.actions.clear();
  EXPECT_EQ(ValidateDemonstration(d).message(), "structure: the structure has no blocks");
}

TEST(ReplayTest, VisitIsNotCalledForTheFailingStep) {
  Demonstration d = SmallDemo();
  d.actions[2].block = kCylinder;
  int calls = 0;
  Status s = ReplayDemonstration(d, [&](const State&, int, int) { ++calls; });
  EXPECT_THAT(s.message(), HasSubstr("step 3: "));
  EXPECT_EQ(calls, 2);
}

TEST(ReplayTest, PaperThreeTypeLayoutEndToEnd) {
  const WorkspaceSpec& spec = WorkspaceSpec::PaperThreeTypes();
  StatusOr<Structure> s =
      Structure::ParseValid(spec, "xxvvx/o...o/xxvxx|v...v/...../o...o|o...o/...../v...v");
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  Demonstration d;
  d.structure = *s;
  d.demonstrator = "paper";
  d.source = DemoSource::kArTablet;
  std::mt19937_64 rng(135);
  d.actions = RandomValidOrder(d.structure, rng);
  ASSERT_EQ(d.actions.size(), 20u);
  StatusOr<std::vector<StateActionPair>> pairs = Replay(d);
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  ASSERT_EQ(pairs->size(), 20u);
  for (const StateActionPair& p : *pairs) {
    ASSERT_EQ(p.state.size(), 135u);
    ASSERT_GE(p.action, 0);
    ASSERT_LT(p.action, 135);
  }
  State st(d.structure);
  EXPECT_EQ(st.ValidActionMask().size(), 135u);
}

// Property: every random valid order of a random structure replays to exactly that structure.
TEST(ReplayPropertyTest, RandomValidOrdersReplayToTheStructure) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    std::mt19937_64 rng(99);
    for (int i = 0; i < 1000; ++i) {
      Demonstration d;
      d.structure = RandomValidStructure(*spec, rng, 0.2 + 0.8 * (i % 5) / 4.0);
      d.actions = RandomValidOrder(d.structure, rng);
      State last(d.structure);
      int steps = 0;
      Status s = ReplayDemonstration(d, [&](const State& before, int action_id, int step) {
        ASSERT_EQ(step, steps + 1);
        steps = step;
        last = before;
        last.ApplyUnchecked(action_id);
      });
      ASSERT_TRUE(s.ok()) << d.structure.ToText() << ": " << s.ToString();
      ASSERT_EQ(steps, d.structure.block_count());
      ASSERT_TRUE(last.IsComplete());
      ASSERT_EQ(last.built(), d.structure);
    }
  }
}

}  // namespace
}  // namespace robotteam
