// The simulator's rules, layout, drawing and event handling, without a window or a store.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <set>
#include <sstream>

#include "clients/simulator/simulator_app.h"
#include "clients/simulator/simulator_model.h"
#include "clients/simulator/simulator_view.h"
#include "core/replay.h"

namespace robotteam::simulator {
namespace {

using ::testing::HasSubstr;

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }
constexpr int kCube = 0;
constexpr int kCylinder = 1;

Structure Grid(std::string_view text) { return *Structure::ParseValid(Spec(), text); }

// Two cubes on the ground, a cylinder on the first.
constexpr std::string_view kTower = "xx.../...../.....|o..../...../.....";

Session TowerSession(std::optional<std::vector<int>> material = std::nullopt) {
  return Session(Spec(), {Target{"t1", Grid(kTower)}}, std::move(material));
}

// ---- targets and material

TEST(ReadTargets, ReadsGridsAndJsonSkippingRepeatsBlanksAndComments) {
  std::istringstream in(
      "# structures\n"
      "xx.../...../.....\n"
      "\n"
      "{\"structure_id\": \"s2\", \"grid\": \"o..../...../.....\", \"demonstrator\": \"p1\"}\n"
      "{\"grid\": \"xx.../...../.....\"}\n"  // the first grid again
      "  x..../...../.....  \r\n");
  StatusOr<std::vector<Target>> targets = ReadTargets(in, Spec(), "f.jsonl");
  ASSERT_TRUE(targets.ok()) << targets.status().ToString();
  ASSERT_EQ(targets->size(), 3u);
  EXPECT_EQ((*targets)[0].label, "");
  EXPECT_EQ((*targets)[0].structure.ToText(), "xx.../...../.....");
  EXPECT_EQ((*targets)[1].label, "s2");
  EXPECT_EQ((*targets)[1].structure.ToText(), "o..../...../.....");
  EXPECT_EQ((*targets)[2].structure.ToText(), "x..../...../.....");
}

TEST(ReadTargets, NamesTheLineOfABadGrid) {
  std::istringstream unsupported("xx.../...../.....\n...../...../.....|x..../...../.....\n");
  StatusOr<std::vector<Target>> t = ReadTargets(unsupported, Spec(), "f");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().message(),
            "f: line 2: CUBE at (level 1, row 0, col 0) has nothing beneath it");

  std::istringstream bad_json("{\"grid\": 3}\n");
  EXPECT_EQ(ReadTargets(bad_json, Spec(), "f").status().message(),
            "f: line 1: expected a \"grid\" string");
  std::istringstream empty("# nothing\n\n");
  EXPECT_EQ(ReadTargets(empty, Spec(), "f").status().message(), "f: no structures");
  EXPECT_EQ(ReadTargetsFile("/nonexistent/x.jsonl", Spec()).status().message(),
            "cannot read /nonexistent/x.jsonl");
}

TEST(ParseMaterial, OneCountPerBlockType) {
  EXPECT_EQ(*ParseMaterial(Spec(), "10,6"), (std::vector<int>{10, 6}));
  EXPECT_EQ(*ParseMaterial(Spec(), "0,99"), (std::vector<int>{0, 99}));
  EXPECT_EQ(ParseMaterial(Spec(), "10").status().message(),
            "material \"10\": expected 2 counts (CUBE,CYLINDER)");
  EXPECT_EQ(ParseMaterial(Spec(), "a,3").status().message(),
            "material \"a,3\": \"a\" is not a count from 0 to 99");
  EXPECT_FALSE(ParseMaterial(Spec(), "1,100").ok());
  EXPECT_FALSE(ParseMaterial(Spec(), "1,-1").ok());
  EXPECT_FALSE(ParseMaterial(Spec(), "1,").ok());
}

// ---- building

TEST(Session, PlacesValidBlocksAndRefusesWithStateChecksMessage) {
  Session s = TowerSession();
  EXPECT_EQ(s.mode(), Mode::kBuild);
  EXPECT_EQ(s.target_label(), "t1");

  s.SelectBlock(kCylinder);
  Status nothing_beneath = s.Place(Cell{1, 0, 0});
  EXPECT_EQ(nothing_beneath.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(nothing_beneath.message(),
            "CYLINDER at (level 1, row 0, col 0): nothing beneath it yet");
  EXPECT_EQ(s.Place(Cell{0, 0, 0}).message(),
            "CYLINDER at (level 0, row 0, col 0): the structure needs a CUBE there");
  EXPECT_EQ(s.Place(Cell{0, 2, 2}).message(),
            "CYLINDER at (level 0, row 2, col 2): the structure has no block there");

  s.SelectBlock(kCube);
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  EXPECT_EQ(s.Place(Cell{0, 0, 0}).message(),
            "CUBE at (level 0, row 0, col 0): the cell is already filled");
  EXPECT_EQ(s.placements().size(), 1u);
  EXPECT_EQ(s.StepAt(Cell{0, 0, 0}), 1);
  EXPECT_EQ(s.StepAt(Cell{0, 0, 1}), 0);
}

TEST(Session, RefusesATypeWithNoneLeftInTheMaterialArea) {
  Session s = TowerSession(std::vector<int>{1, 1});
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  EXPECT_EQ(s.material_left(kCube), 0);
  Status none = s.Place(Cell{0, 0, 1});
  EXPECT_EQ(none.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(none.message(), "no CUBE left in the material area (all 1 used)");
  EXPECT_EQ(s.MaterialShortfall(), "the material area has 1 CUBE, the target needs 2");
}

TEST(Session, UndoTakesTheLastPlacementBackAndReturnsItsBlock) {
  Session s = TowerSession();
  EXPECT_EQ(s.Undo().message(), "nothing to undo");
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  ASSERT_TRUE(s.Place(Cell{0, 0, 1}).ok());
  EXPECT_EQ(s.material_left(kCube), 0);
  ASSERT_TRUE(s.Undo().ok());
  EXPECT_EQ(s.placements(), (std::vector<Action>{{Cell{0, 0, 0}, kCube}}));
  EXPECT_EQ(s.material_left(kCube), 1);
  EXPECT_FALSE(s.state().built().BlockAt(Cell{0, 0, 1}).has_value());
  // The state is exactly the one the remaining placements give.
  State expected(Grid(kTower));
  ASSERT_TRUE(expected.Apply(Action{Cell{0, 0, 0}, kCube}).ok());
  EXPECT_EQ(s.state(), expected);
}

TEST(Session, MaterialFollowsTheTargetUntilThePersonChoosesAndIsFixedOnceBuilding) {
  Session s(Spec(), {Target{"a", Grid(kTower)}, Target{"b", Grid("ooo../...../.....")}},
            std::nullopt);
  EXPECT_EQ(s.material_total(kCube), 2);
  EXPECT_EQ(s.material_total(kCylinder), 1);
  ASSERT_TRUE(s.NextTarget().ok());
  EXPECT_EQ(s.material_total(kCube), 0);
  EXPECT_EQ(s.material_total(kCylinder), 3);

  ASSERT_TRUE(s.AdjustMaterial(kCube, +1).ok());
  ASSERT_TRUE(s.NextTarget().ok());  // chosen now: stays when the target changes
  EXPECT_EQ(s.material_total(kCube), 1);
  EXPECT_EQ(s.material_total(kCylinder), 3);
  EXPECT_EQ(s.MaterialShortfall(), "the material area has 1 CUBE, the target needs 2");

  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  Status fixed = s.AdjustMaterial(kCube, +1);
  EXPECT_EQ(fixed.code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(fixed.message(), HasSubstr("fixed once building has started"));
  ASSERT_TRUE(s.Reset().ok());
  ASSERT_TRUE(s.AdjustMaterial(kCube, -1).ok());
  EXPECT_EQ(s.AdjustMaterial(kCube, -1).message(), "the material area holds no CUBE");
  Session full = TowerSession(std::vector<int>{99, 0});
  EXPECT_EQ(full.AdjustMaterial(kCube, +1).message(), "the material area holds at most 99 CUBE");
}

TEST(Session, TargetsCycleBothWays) {
  Session s(Spec(),
            {Target{"a", Grid("x..../...../.....")}, Target{"b", Grid("o..../...../.....")},
             Target{"c", Grid("xx.../...../.....")}},
            std::nullopt);
  ASSERT_TRUE(s.PreviousTarget().ok());
  EXPECT_EQ(s.target_label(), "c");
  ASSERT_TRUE(s.NextTarget().ok());
  EXPECT_EQ(s.target_label(), "a");
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  ASSERT_TRUE(s.NextTarget().ok());  // a new target starts from scratch
  EXPECT_TRUE(s.placements().empty());
  EXPECT_EQ(s.target().ToText(), "o..../...../.....");

  Session none(Spec(), {}, std::nullopt);
  EXPECT_EQ(none.NextTarget().code(), StatusCode::kFailedPrecondition);
}

// ---- submission

TEST(Session, OnlyACompleteBuildBecomesADemonstration) {
  Session s = TowerSession();
  ASSERT_TRUE(s.Place(Cell{0, 0, 1}).ok());
  StatusOr<Demonstration> early = s.Finished("alice");
  EXPECT_EQ(early.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(early.status().message(), "the build is not complete: 1 of 3 blocks placed");

  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.Place(Cell{1, 0, 0}).ok());
  ASSERT_TRUE(s.complete());
  EXPECT_EQ(s.Finished("").status().code(), StatusCode::kInvalidArgument);

  StatusOr<Demonstration> d = s.Finished("alice");
  ASSERT_TRUE(d.ok()) << d.status().ToString();
  EXPECT_EQ(d->structure_id, "t1");
  EXPECT_EQ(d->structure.ToText(), kTower);
  EXPECT_EQ(d->demonstrator, "alice");
  EXPECT_EQ(d->source, DemoSource::kSimulator);
  EXPECT_EQ(d->actions,
            (std::vector<Action>{
                {Cell{0, 0, 1}, kCube}, {Cell{0, 0, 0}, kCube}, {Cell{1, 0, 0}, kCylinder}}));
  EXPECT_TRUE(ValidateDemonstration(*d).ok());
}

void BuildTower(Session& s) {
  s.SelectBlock(kCube);
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  ASSERT_TRUE(s.Place(Cell{0, 0, 1}).ok());
  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.Place(Cell{1, 0, 0}).ok());
}

TEST(Session, RequestIdIsStableForARetryAndNewForANewAttempt) {
  Session s = TowerSession();
  BuildTower(s);
  const Demonstration d = *s.Finished("alice");
  const std::string id = s.RequestId(d);
  EXPECT_EQ(s.RequestId(d), id);
  EXPECT_LE(id.size(), 128u);
  EXPECT_EQ(id.rfind("simulator-", 0), 0u);

  // Another person's demonstration of the same build is another request.
  EXPECT_NE(s.RequestId(*s.Finished("bob")), id);
  // Undo and redo the same: the same demonstration, the same id.
  ASSERT_TRUE(s.Undo().ok());
  ASSERT_TRUE(s.Place(Cell{1, 0, 0}).ok());
  EXPECT_EQ(s.RequestId(*s.Finished("alice")), id);

  s.MarkStored("demonstrations/7");
  EXPECT_EQ(s.stored_name(), "demonstrations/7");
  EXPECT_THAT(s.Finished("alice").status().message(),
              HasSubstr("already stored as demonstrations/7"));
  EXPECT_EQ(s.Undo().code(), StatusCode::kFailedPrecondition);

  // Building the same again after a reset is a new demonstration.
  ASSERT_TRUE(s.Reset().ok());
  EXPECT_EQ(s.stored_name(), "");
  BuildTower(s);
  EXPECT_NE(s.RequestId(*s.Finished("alice")), id);

  // Two sittings never share ids.
  Session other = TowerSession();
  BuildTower(other);
  EXPECT_NE(other.RequestId(*other.Finished("alice")), id);
}

// ---- design

TEST(Session, DesignPaintsCellsAndStartsOnlyAValidStructure) {
  Session s(Spec(), {}, std::nullopt);
  EXPECT_EQ(s.mode(), Mode::kDesign);
  EXPECT_EQ(s.Place(Cell{0, 0, 0}).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(s.StartBuilding().message(), "the structure has no blocks");

  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.ToggleDesignCell(Cell{1, 0, 0}).ok());
  EXPECT_EQ(s.StartBuilding().message(),
            "CYLINDER at (level 1, row 0, col 0) has nothing beneath it");
  EXPECT_EQ(s.mode(), Mode::kDesign);

  s.SelectBlock(kCube);
  ASSERT_TRUE(s.ToggleDesignCell(Cell{0, 0, 0}).ok());
  ASSERT_TRUE(s.ToggleDesignCell(Cell{0, 0, 1}).ok());
  ASSERT_TRUE(s.ToggleDesignCell(Cell{0, 0, 1}).ok());  // the same type again clears it
  EXPECT_FALSE(s.target().BlockAt(Cell{0, 0, 1}).has_value());
  ASSERT_TRUE(s.ToggleDesignCell(Cell{0, 0, 1}).ok());
  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.ToggleDesignCell(Cell{0, 0, 1}).ok());  // another type replaces it
  EXPECT_EQ(s.target().BlockAt(Cell{0, 0, 1}), kCylinder);
  EXPECT_EQ(s.material_total(kCylinder), 2);  // following the draft
  EXPECT_EQ(s.ToggleDesignCell(Cell{3, 0, 0}).code(), StatusCode::kInvalidArgument);

  ASSERT_TRUE(s.StartBuilding().ok());
  EXPECT_EQ(s.mode(), Mode::kBuild);
  EXPECT_EQ(s.target_label(), "designed");
  EXPECT_EQ(s.target().ToText(), "xo.../...../.....|o..../...../.....");
  s.SelectBlock(kCube);
  ASSERT_TRUE(s.Place(Cell{0, 0, 0}).ok());
  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.Place(Cell{0, 0, 1}).ok());
  ASSERT_TRUE(s.Place(Cell{1, 0, 0}).ok());
  StatusOr<Demonstration> d = s.Finished("carol");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->structure_id, "");  // a designed structure has no data-set label

  // Designing again starts from the current target; clearing empties the draft.
  s.EnterDesign();
  EXPECT_EQ(s.target().ToText(), "xo.../...../.....|o..../...../.....");
  EXPECT_TRUE(s.placements().empty());
  ASSERT_TRUE(s.ClearDesign().ok());
  EXPECT_TRUE(s.target().empty());
}

// ---- layout and drawing

TEST(Layout, EveryCellAndButtonIsHitAtItsCentreAndNothingOverlaps) {
  const Layout layout(Spec());
  std::set<std::pair<int, int>> centres;
  for (int ci = 0; ci < Spec().cell_count(); ++ci) {
    const Cell c = Spec().CellAt(ci);
    const Rect r = layout.CellRect(c);
    EXPECT_EQ(r.width, layout.cell_size());
    EXPECT_LE(r.x + r.width, layout.width());
    const Hit hit = layout.HitTest(r.center());
    ASSERT_EQ(hit.kind, Hit::Kind::kCell);
    EXPECT_EQ(hit.cell, c);
    EXPECT_EQ(layout.HitTest(Point{r.x, r.y}).cell, c);
    EXPECT_EQ(layout.HitTest(Point{r.x + r.width - 1, r.y + r.height - 1}).cell, c);
  }
  // Levels stand side by side, level 0 on the left.
  EXPECT_LT(layout.LevelRect(0).x + layout.LevelRect(0).width, layout.LevelRect(1).x);
  EXPECT_EQ(layout.LevelRect(0).y, layout.LevelRect(2).y);

  ASSERT_EQ(layout.buttons().size(), 7u + 2u * Spec().type_count());
  for (const Button& b : layout.buttons()) {
    const Hit hit = layout.HitTest(b.rect.center());
    ASSERT_EQ(hit.kind, Hit::Kind::kButton) << ControlName(b.control);
    EXPECT_EQ(hit.button.control, b.control);
    EXPECT_EQ(hit.button.block, b.block);
    EXPECT_LE(b.rect.y + b.rect.height, layout.height());
    EXPECT_LE(b.rect.x + b.rect.width, layout.width());
  }
  EXPECT_EQ(layout.HitTest(Point{1, 1}).kind, Hit::Kind::kNothing);
  EXPECT_EQ(layout.HitTest(Point{-5, 100}).kind, Hit::Kind::kNothing);
  EXPECT_TRUE(layout.ControlRect(Control::kMaterialMore, kCylinder).has_value());
  EXPECT_FALSE(layout.ControlRect(Control::kMaterialMore).has_value());
  for (Control c :
       {Control::kBlockType, Control::kUndo, Control::kReset, Control::kSubmit, Control::kMode,
        Control::kPrevious, Control::kNext, Control::kMaterialLess, Control::kMaterialMore}) {
    EXPECT_EQ(ControlByName(ControlName(c)), c);
  }
}

cv::Vec3b PixelAt(const cv::Mat& img, Point p) { return img.at<cv::Vec3b>(p.y, p.x); }

TEST(Render, DrawsGhostsGreyAndPlacedBlocksSolidInTheirShape) {
  Session s = TowerSession();
  BuildTower(s);
  ASSERT_TRUE(s.Undo().ok());  // the cylinder is a ghost again
  const Layout layout(Spec());
  cv::Mat img;
  Render(s, layout, Screen{.demonstrator = "alice", .store = "127.0.0.1:1"}, &img);
  ASSERT_EQ(img.cols, layout.width());
  ASSERT_EQ(img.rows, layout.height());
  ASSERT_EQ(img.type(), CV_8UC3);

  // A placed cube fills its square up to the corner; a ghost is light grey; an empty cell white.
  const Rect cube = layout.CellRect(Cell{0, 0, 0});
  const cv::Vec3b cube_colour = PixelAt(img, Point{cube.x + 7, cube.y + 7});
  EXPECT_EQ(cube_colour, cv::Vec3b(180, 110, 40));
  const Rect ghost = layout.CellRect(Cell{1, 0, 0});
  EXPECT_EQ(PixelAt(img, Point{ghost.x + 5, ghost.y + ghost.height / 2}), cv::Vec3b(228, 228, 228));
  const Rect empty = layout.CellRect(Cell{0, 2, 4});
  EXPECT_EQ(PixelAt(img, empty.center()), cv::Vec3b(255, 255, 255));

  // A placed cylinder is a circle: solid near the centre, background in the corner.
  s.SelectBlock(kCylinder);
  ASSERT_TRUE(s.Place(Cell{1, 0, 0}).ok());
  Render(s, layout, Screen{}, &img);
  EXPECT_EQ(PixelAt(img, Point{ghost.center().x, ghost.center().y - 14}), cv::Vec3b(40, 140, 230));
  EXPECT_EQ(PixelAt(img, Point{ghost.x + 6, ghost.y + 6}), cv::Vec3b(255, 255, 255));
}

// ---- the controller

struct FakeStore {
  std::vector<std::pair<Demonstration, std::string>> calls;
  Status next_error;
  Submitter submitter() {
    return [this](const Demonstration& d, const std::string& id) -> StatusOr<std::string> {
      calls.emplace_back(d, id);
      if (!next_error.ok()) {
        Status e = next_error;
        next_error = Status::Ok();
        return e;
      }
      return std::string("demonstrations/") + std::to_string(calls.size());
    };
  }
};

Point CellCentre(const Controller& app, Cell c) { return app.layout().CellRect(c).center(); }
Point ButtonCentre(const Controller& app, Control c, int block = -1) {
  return app.layout().ControlRect(c, block)->center();
}

TEST(Controller, ClicksPlaceBlocksAndRefusalsShowTheReason) {
  FakeStore store;
  Controller app(TowerSession(), Layout(Spec()), Screen{.demonstrator = "alice"},
                 store.submitter());
  const int v0 = app.version();
  app.Click(CellCentre(app, Cell{1, 0, 0}));
  EXPECT_EQ(app.screen().notice.kind, Notice::Kind::kRefused);
  EXPECT_EQ(app.screen().notice.text,
            "Refused: CUBE at (level 1, row 0, col 0): the structure needs a CYLINDER there");
  EXPECT_GT(app.version(), v0);

  app.Click(CellCentre(app, Cell{0, 0, 0}));
  EXPECT_EQ(app.screen().notice.text, "Placed CUBE at (level 0, row 0, col 0) (step 1)");
  app.Key('s');
  EXPECT_EQ(app.screen().notice.text, "Refused: the build is not complete: 1 of 3 blocks placed");
  EXPECT_TRUE(store.calls.empty());

  app.Click(ButtonCentre(app, Control::kUndo));
  EXPECT_TRUE(app.session().placements().empty());
  EXPECT_EQ(app.screen().notice.text, "Undone: CUBE at (level 0, row 0, col 0)");
  app.Key('u');
  EXPECT_EQ(app.screen().notice.text, "Refused: nothing to undo");

  app.Click(Point{1, 1});  // nowhere: nothing changes
  EXPECT_EQ(app.screen().notice.text, "Refused: nothing to undo");
}

TEST(Controller, KeysAndButtonsSwitchTheTypeAndAdjustTheMaterial) {
  Controller app(TowerSession(), Layout(Spec()), Screen{}, nullptr);
  EXPECT_EQ(app.session().current_block(), kCube);
  app.Key('t');
  EXPECT_EQ(app.session().current_block(), kCylinder);
  app.Click(ButtonCentre(app, Control::kBlockType));
  EXPECT_EQ(app.session().current_block(), kCube);
  app.Key('o');  // a type's symbol selects it
  EXPECT_EQ(app.session().current_block(), kCylinder);
  app.Key('+');
  EXPECT_EQ(app.session().material_total(kCylinder), 2);
  app.Click(ButtonCentre(app, Control::kMaterialLess, kCube));
  EXPECT_EQ(app.session().material_total(kCube), 1);
  EXPECT_EQ(app.screen().notice.text, "Material area: 1 CUBE");
  EXPECT_FALSE(app.quit_requested());
  app.Key('q');
  EXPECT_TRUE(app.quit_requested());
}

TEST(Controller, SubmitsACompleteBuildOnceAndRetriesWithTheSameRequestId) {
  FakeStore store;
  Controller app(TowerSession(), Layout(Spec()), Screen{.demonstrator = "alice"},
                 store.submitter());
  app.Click(CellCentre(app, Cell{0, 0, 0}));
  app.Click(CellCentre(app, Cell{0, 0, 1}));
  app.Key('t');
  app.Click(CellCentre(app, Cell{1, 0, 0}));
  ASSERT_TRUE(app.session().complete());

  store.next_error = Status::Unavailable("SubmitDemonstration: connection refused");
  app.Click(ButtonCentre(app, Control::kSubmit));
  EXPECT_EQ(app.screen().notice.kind, Notice::Kind::kRefused);
  EXPECT_EQ(app.screen().notice.text,
            "Store error (press s to retry): UNAVAILABLE: SubmitDemonstration: connection refused");
  EXPECT_EQ(app.session().stored_name(), "");

  app.Key('s');
  ASSERT_EQ(store.calls.size(), 2u);
  EXPECT_EQ(store.calls[0].second, store.calls[1].second);  // the retry is idempotent
  EXPECT_EQ(store.calls[1].first.demonstrator, "alice");
  EXPECT_EQ(store.calls[1].first.source, DemoSource::kSimulator);
  EXPECT_EQ(store.calls[1].first.actions.size(), 3u);
  EXPECT_EQ(app.session().stored_name(), "demonstrations/2");
  EXPECT_EQ(app.screen().notice.kind, Notice::Kind::kSuccess);
  EXPECT_EQ(app.screen().notice.text, "Stored as demonstrations/2 (3 placements by alice)");

  app.Key('s');  // already stored: not sent again
  EXPECT_EQ(store.calls.size(), 2u);
  EXPECT_THAT(app.screen().notice.text, HasSubstr("already stored as demonstrations/2"));
}

TEST(Controller, DesignModeByKeysAndClicks) {
  Controller app(Session(Spec(), {}, std::nullopt), Layout(Spec()), Screen{}, nullptr);
  app.Click(CellCentre(app, Cell{0, 1, 2}));
  EXPECT_EQ(app.screen().notice.text, "Target: CUBE at (level 0, row 1, col 2)");
  app.Key('o');
  app.Click(CellCentre(app, Cell{2, 1, 2}));
  app.Key('b');
  EXPECT_EQ(app.screen().notice.text,
            "Refused: CYLINDER at (level 2, row 1, col 2) has nothing beneath it");
  app.Click(CellCentre(app, Cell{2, 1, 2}));
  EXPECT_EQ(app.screen().notice.text, "Target: cleared (level 2, row 1, col 2)");
  app.Click(ButtonCentre(app, Control::kMode));
  EXPECT_EQ(app.session().mode(), Mode::kBuild);
  EXPECT_EQ(app.session().target().ToText(), "...../..x../.....");
  app.Key('d');
  EXPECT_EQ(app.session().mode(), Mode::kDesign);
}

// ---- input scripts

TEST(InputScript, ParsesEveryCommand) {
  std::istringstream in(
      "# a comment\n"
      "cell 0 1 2\n"
      "click 10 20\n"
      "button undo\n"
      "button more CYLINDER\n"
      "key t\n"
      "key space\n"
      "\n"
      "wait 100\n"
      "expect Refused: CUBE at (level 1\n"
      "screenshot /tmp/x y.png\n"
      "quit\n");
  StatusOr<std::vector<ScriptEvent>> events = ParseInputScript(in, "s");
  ASSERT_TRUE(events.ok()) << events.status().ToString();
  ASSERT_EQ(events->size(), 10u);
  const auto& e = *events;
  EXPECT_EQ(e[0].kind, ScriptEvent::Kind::kCell);
  EXPECT_EQ(e[0].cell, (Cell{0, 1, 2}));
  EXPECT_EQ(e[0].line, 2);
  EXPECT_EQ(e[1].point, (Point{10, 20}));
  EXPECT_EQ(e[2].control, Control::kUndo);
  EXPECT_EQ(e[3].control, Control::kMaterialMore);
  EXPECT_EQ(e[3].block, "CYLINDER");
  EXPECT_EQ(e[4].key, 't');
  EXPECT_EQ(e[5].key, ' ');
  EXPECT_EQ(e[6].millis, 100);
  EXPECT_EQ(e[7].text, "Refused: CUBE at (level 1");
  EXPECT_EQ(e[8].text, "/tmp/x y.png");
  EXPECT_EQ(e[9].kind, ScriptEvent::Kind::kQuit);
}

TEST(InputScript, BadLinesAreNamed) {
  auto error = [](std::string text) {
    std::istringstream in(text);
    return ParseInputScript(in, "s").status().message();
  };
  EXPECT_EQ(error("cell 0 0 0\ntap 1 2\n"),
            "s: line 2: unknown command \"tap\" (cell, click, button, key, wait, expect, "
            "screenshot, quit)");
  EXPECT_EQ(error("cell 0 0\n"), "s: line 1: cell takes 3 numbers, got 2");
  EXPECT_EQ(error("click a 2\n"), "s: line 1: \"a\" is not a number");
  EXPECT_EQ(error("button fly\n"), "s: line 1: unknown button \"fly\"");
  EXPECT_EQ(error("button more\n"), "s: line 1: button more needs a block type, e.g. CUBE");
  EXPECT_EQ(error("button undo CUBE\n"), "s: line 1: button undo takes no block type");
  EXPECT_EQ(error("key shift\n"),
            "s: line 1: unknown key \"shift\" (one character, space, esc or enter)");
  EXPECT_EQ(error("wait 70000\n"), "s: line 1: wait: 70000 is outside 0..60000 ms");
  EXPECT_EQ(error("expect\n"), "s: line 1: expect needs a text");
}

TEST(InputScript, ResolvedClicksGoThroughTheSameHandlerAsTheMouse) {
  FakeStore store;
  Controller app(TowerSession(), Layout(Spec()), Screen{.demonstrator = "p"}, store.submitter());
  std::istringstream in("cell 0 0 0\ncell 0 0 1\nbutton type\ncell 1 0 0\nbutton submit\n");
  StatusOr<std::vector<ScriptEvent>> events = ParseInputScript(in, "s");
  ASSERT_TRUE(events.ok());
  for (const ScriptEvent& e : *events) {
    StatusOr<Point> p = ResolveClick(e, app.layout(), Spec());
    ASSERT_TRUE(p.ok()) << p.status().ToString();
    app.Click(*p);
  }
  ASSERT_EQ(store.calls.size(), 1u);
  EXPECT_EQ(store.calls[0].first.actions.back(), (Action{Cell{1, 0, 0}, kCylinder}));

  ScriptEvent outside;
  outside.kind = ScriptEvent::Kind::kCell;
  outside.line = 4;
  outside.cell = Cell{3, 0, 0};
  EXPECT_EQ(ResolveClick(outside, app.layout(), Spec()).status().message(),
            "line 4: (level 3, row 0, col 0) is outside the workspace");
  ScriptEvent sphere;
  sphere.kind = ScriptEvent::Kind::kButton;
  sphere.line = 5;
  sphere.control = Control::kMaterialMore;
  sphere.block = "SPHERE";
  EXPECT_EQ(ResolveClick(sphere, app.layout(), Spec()).status().message(),
            "line 5: unknown block type \"SPHERE\"");
}

}  // namespace
}  // namespace robotteam::simulator
