#include "core/robots/geometry.h"

#include <set>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

TEST(RobotsGeometryTest, AreasAreInsideTheTableAndDisjoint) {
  const Rect t = TableRect();
  for (const Rect& r : {MaterialArea(), UnloadingArea(), ConstructionArea(), ArmKeepOut()}) {
    EXPECT_TRUE(Inside(Obb::FromRect(r), t));
  }
  EXPECT_FALSE(Intersects(Obb::FromRect(MaterialArea()), Obb::FromRect(UnloadingArea())));
  EXPECT_FALSE(Intersects(Obb::FromRect(MaterialArea()), Obb::FromRect(ArmKeepOut())));
  EXPECT_FALSE(Intersects(Obb::FromRect(UnloadingArea()), Obb::FromRect(ArmKeepOut())));
  EXPECT_TRUE(Inside(Obb::FromRect(ConstructionArea()), ArmKeepOut()));
  EXPECT_TRUE(ArmKeepOut().Contains(kArmBase));
  for (const DropSlot& s : UnloadingSlots()) {
    EXPECT_TRUE(Inside(BlockFootprint({s.position.x, s.position.y, 0}), UnloadingArea()));
    // A robot docked at the slot stays out of the keep-out and inside the table.
    const Pose2 grip = GripPose(s.position, s.approach_heading);
    EXPECT_FALSE(Intersects(RobotFootprint(grip), Obb::FromRect(ArmKeepOut())));
  }
}

TEST(RobotsGeometryTest, CellCentresFollowTheFrameConvention) {
  const Vec3 a = *CellCentre(Cell{0, 0, 0});
  EXPECT_DOUBLE_EQ(a.x, kGridOriginX);
  EXPECT_DOUBLE_EQ(a.y, kGridOriginY);
  EXPECT_DOUBLE_EQ(a.z, 0.025);
  const Vec3 b = *CellCentre(Cell{2, 2, 4});
  EXPECT_NEAR(b.x, kGridOriginX + 2 * kCellPitch, 1e-12);
  EXPECT_NEAR(b.y, kGridOriginY + 4 * kCellPitch, 1e-12);
  EXPECT_NEAR(b.z, 0.125, 1e-12);
  EXPECT_NEAR(CellTop(Cell{1, 0, 0})->z, 0.10, 1e-12);
  for (int l = 0; l < 3; ++l)
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 5; ++c) {
        const Vec3 p = *CellCentre(Cell{l, r, c});
        EXPECT_TRUE(ConstructionArea().Contains({p.x, p.y}));
      }
  StatusOr<Vec3> bad = CellCentre(Cell{3, 0, 0});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("(level 3, row 0, col 0)"));
}

TEST(RobotsGeometryTest, MarkersAreTheSingleDefinition) {
  EXPECT_STREQ(kArucoDictionary, "DICT_4X4_100");
  EXPECT_EQ(kMaxBlocks, 90);
  EXPECT_EQ(ReferenceMarkerCentre(0), (Vec2{0.06, 0.06}));
  EXPECT_EQ(ReferenceMarkerCentre(2), (Vec2{1.94, 1.14}));
  EXPECT_EQ(kRobotMarkerIds[0], 4);
  EXPECT_EQ(kRobotMarkerIds[1], 5);
  // No area covers a reference marker.
  for (int i = 0; i < 4; ++i) {
    const Vec2 c = ReferenceMarkerCentre(i);
    const Obb m{c, 0, kReferenceMarkerSize / 2, kReferenceMarkerSize / 2};
    EXPECT_FALSE(Intersects(m, Obb::FromRect(MaterialArea())));
    EXPECT_FALSE(Intersects(m, Obb::FromRect(ArmKeepOut())));
  }
}

TEST(RobotsGeometryTest, ObbIntersection) {
  const Obb a{{0, 0}, 0, 0.1, 0.05};
  EXPECT_TRUE(Intersects(a, Obb{{0.15, 0}, 0, 0.1, 0.05}));
  EXPECT_FALSE(Intersects(a, Obb{{0.2, 0}, 0, 0.1, 0.05}));  // touching
  EXPECT_FALSE(Intersects(a, Obb{{0.0, 0.2}, kPi / 4, 0.1, 0.05}));
  EXPECT_TRUE(Intersects(a, Obb{{0.0, 0.1}, kPi / 2, 0.1, 0.05}));
  EXPECT_NEAR(DistanceTo(a, {0.3, 0}), 0.2, 1e-12);
  EXPECT_NEAR(WrapAngle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(WrapAngle(-kPi), kPi, 1e-12);
}

TEST(RobotsGeometryTest, LayoutsAreSeededNonOverlappingAndKeepLanes) {
  for (uint64_t seed = 0; seed < 300; ++seed) {
    StatusOr<std::vector<BlockInfo>> blocks = GenerateMaterialLayout(DefaultBlockCounts(), seed);
    ASSERT_TRUE(blocks.ok()) << blocks.status().ToString();
    ASSERT_EQ(blocks->size(), 24u);
    EXPECT_EQ(CountAvailable(*blocks, 2), (std::vector<int>{12, 12}));
    std::set<int> ids;
    for (size_t i = 0; i < blocks->size(); ++i) {
      const BlockInfo& b = (*blocks)[i];
      ids.insert(b.id);
      ASSERT_GE(b.id, kFirstBlockMarkerId);
      ASSERT_LE(b.id, kLastBlockMarkerId);
      ASSERT_TRUE(Inside(BlockFootprint(b.pose), MaterialArea()));
      for (size_t j = i + 1; j < blocks->size(); ++j) {
        ASSERT_FALSE(Intersects(BlockFootprint(b.pose).Inflated(0.005),
                                BlockFootprint((*blocks)[j].pose).Inflated(0.005)));
      }
    }
    EXPECT_EQ(ids.size(), blocks->size());
  }
  EXPECT_EQ(GenerateMaterialLayout({12, 12}, 5)->front().pose,
            GenerateMaterialLayout({12, 12}, 5)->front().pose);
  EXPECT_NE(GenerateMaterialLayout({12, 12}, 5)->front().pose,
            GenerateMaterialLayout({12, 12}, 6)->front().pose);
}

TEST(RobotsGeometryTest, LayoutErrors) {
  StatusOr<std::vector<BlockInfo>> many = GenerateMaterialLayout({50, 45}, 1);
  EXPECT_EQ(many.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(many.status().message(), HasSubstr("at most 90"));
  StatusOr<std::vector<BlockInfo>> full = GenerateMaterialLayout({30, 15}, 1);
  EXPECT_EQ(full.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(GenerateMaterialLayout({-1}, 1).status().code(), StatusCode::kInvalidArgument);
}

TEST(RobotsGeometryTest, InventoryShortageIsNamed) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const Structure s = *Structure::ParseValid(spec, "xxxxx/xxxxx/xxxxx|ooooo/....o/.....");
  EXPECT_EQ(CountByType(s), (std::vector<int>{15, 6}));
  const std::vector<Shortage> sh = FindShortages(CountByType(s), {12, 12});
  ASSERT_EQ(sh.size(), 1u);
  EXPECT_EQ(sh[0].type, 0);
  EXPECT_EQ(sh[0].missing(), 3);
  Status st = CheckInventory(s, {12, 12});
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(st.message(), "material area lacks blocks: CUBE needed 15, available 12 (short by 3)");
  EXPECT_TRUE(CheckInventory(s, {15, 6}).ok());
  EXPECT_EQ(FindShortages({1, 2}, {}).size(), 2u);
}

}  // namespace
}  // namespace robotteam::robots
