#include "core/vision/internal/label_layout.h"

#include <array>
#include <cstddef>

namespace robotteam::vision {
namespace {

struct Rect {
  int left, top, right, bottom;  // right and bottom exclusive
  bool Overlaps(const Rect& o) const {
    return left < o.right && o.left < right && top < o.bottom && o.top < bottom;
  }
};

}  // namespace

std::vector<LabelSpot> PlaceLabels(const std::vector<LabelBox>& boxes, int image_width,
                                   int image_height) {
  constexpr int kGap = 8;    // between the point and its label
  constexpr int kPad = 2;    // kept clear around each label (the text's outline)
  std::vector<LabelSpot> spots(boxes.size());
  std::vector<Rect> taken;
  for (size_t i = 0; i < boxes.size(); ++i) {
    const LabelBox& b = boxes[i];
    // Text origins: right-up, right-down, left-up, left-down, then one and two lines further
    // up and down on either side.
    const int right = b.anchor_x + kGap, left = b.anchor_x - kGap - b.width;
    const int up = b.anchor_y - kGap, down = b.anchor_y + kGap + b.height;
    const int line = b.height + 2 * kPad + 1;
    const std::array<std::array<int, 2>, 12> origins{{{right, up},
                                                      {right, down},
                                                      {left, up},
                                                      {left, down},
                                                      {right, up - line},
                                                      {right, down + line},
                                                      {left, up - line},
                                                      {left, down + line},
                                                      {right, up - 2 * line},
                                                      {right, down + 2 * line},
                                                      {left, up - 2 * line},
                                                      {left, down + 2 * line}}};
    for (const auto& [x, y] : origins) {
      const Rect r{x - kPad, y - b.height - kPad, x + b.width + kPad, y + kPad + 2};
      if (r.left < 0 || r.top < 0 || r.right > image_width || r.bottom > image_height) continue;
      bool clear = true;
      for (const Rect& t : taken) clear = clear && !r.Overlaps(t);
      if (!clear) continue;
      taken.push_back(r);
      spots[i] = {.placed = true, .x = x, .y = y};
      break;
    }
  }
  return spots;
}

}  // namespace robotteam::vision
