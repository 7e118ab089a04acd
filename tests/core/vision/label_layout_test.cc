#include "core/vision/internal/label_layout.h"

#include <gtest/gtest.h>

namespace robotteam::vision {
namespace {

bool Overlap(const LabelSpot& a, const LabelSpot& b, int w, int h) {
  return a.x < b.x + w && b.x < a.x + w && a.y - h < b.y && b.y - h < a.y;
}

// Markers crowded within a few pixels (as at the unloading area) get labels that do not overlap,
// each near its marker; those that cannot fit are left for the caller to list.
TEST(LabelLayoutTest, CrowdedLabelsDoNotOverlapAndTheRestAreLeftToList) {
  std::vector<LabelBox> boxes;
  for (int i = 0; i < 14; ++i) {
    boxes.push_back({.anchor_x = 600 + 3 * i, .anchor_y = 300 + 2 * i, .width = 120, .height = 10});
  }
  const std::vector<LabelSpot> spots = PlaceLabels(boxes, 1280, 720);
  ASSERT_EQ(spots.size(), boxes.size());
  int placed = 0;
  for (size_t i = 0; i < spots.size(); ++i) {
    if (!spots[i].placed) continue;
    ++placed;
    EXPECT_LT(std::abs(spots[i].x - boxes[i].anchor_x), 140) << i;
    EXPECT_LT(std::abs(spots[i].y - boxes[i].anchor_y), 70) << i;
    for (size_t j = 0; j < i; ++j) {
      if (spots[j].placed) {
        EXPECT_FALSE(Overlap(spots[i], spots[j], 120, 10)) << i << " " << j;
      }
    }
  }
  EXPECT_GE(placed, 8);
  EXPECT_LT(placed, 14);  // twelve spots around one point cannot hold fourteen labels
}

TEST(LabelLayoutTest, ALabelStaysInsideTheImage) {
  const std::vector<LabelSpot> spots =
      PlaceLabels({{.anchor_x = 1275, .anchor_y = 4, .width = 100, .height = 10}}, 1280, 720);
  ASSERT_TRUE(spots[0].placed);
  EXPECT_LE(spots[0].x + 100, 1280);
  EXPECT_GE(spots[0].y - 10, 0);
  // A label wider than the image has nowhere to go.
  EXPECT_FALSE(PlaceLabels({{.anchor_x = 10, .anchor_y = 10, .width = 2000, .height = 10}}, 1280,
                           720)[0]
                   .placed);
}

}  // namespace
}  // namespace robotteam::vision
