// Where to draw text labels beside points of an image so that no two overlap: each label tries
// a few spots around its point (right and up first) and takes the first that stays inside the
// image and clear of the labels placed before it; a label with no such spot is left to the
// caller to list elsewhere.
//
//   std::vector<LabelBox> boxes = {{.anchor_x = 400, .anchor_y = 300, .width = 120, .height = 12}};
//   std::vector<LabelSpot> spots = PlaceLabels(boxes, 1280, 720);
//   if (spots[0].placed) DrawAt(spots[0].x, spots[0].y);   // the text's bottom-left corner
//
// Internal to core/vision (annotate.cc); a pure function, safe from any thread.
#pragma once

#include <vector>

namespace robotteam::vision {

struct LabelBox {
  int anchor_x = 0, anchor_y = 0;  // the point the label belongs to
  int width = 0, height = 0;       // of its text
};

struct LabelSpot {
  bool placed = false;
  int x = 0, y = 0;  // bottom-left corner of the text (OpenCV's text origin), when placed
};

// One spot per box, in the boxes' order (earlier boxes get the better spots).
std::vector<LabelSpot> PlaceLabels(const std::vector<LabelBox>& boxes, int image_width,
                                   int image_height);

}  // namespace robotteam::vision
