// The annotated picture of a localization (rtctl camera locate --annotate).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>
#include <opencv2/imgproc.hpp>

#include "core/vision/internal/label_layout.h"
#include "core/vision/locate_tool.h"
#include "core/vision/opencv_interop.h"

namespace robotteam::vision {
namespace {

cv::Point2d P(const Point2& p) { return cv::Point2d(p.x, p.y); }

void Text(cv::Mat& img, const std::string& s, cv::Point org, double scale, cv::Scalar color) {
  cv::putText(img, s, org, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(img, s, org, cv::FONT_HERSHEY_SIMPLEX, scale, color, 1, cv::LINE_AA);
}

}  // namespace

Image AnnotateImage(const Image& image, const Localization& l, double table_length,
                    double table_width) {
  Image out = image;
  if (out.empty()) return out;
  cv::Mat img = AsMat(out);
  auto project = [&](double x, double y, double z) -> std::optional<cv::Point> {
    auto p = l.ProjectToImage(x, y, z);
    if (!p || !std::isfinite(p->x) || !std::isfinite(p->y) || std::abs(p->x) > 1e5 ||
        std::abs(p->y) > 1e5) {
      return std::nullopt;
    }
    return cv::Point(static_cast<int>(std::lround(p->x)), static_cast<int>(std::lround(p->y)));
  };
  auto line = [&](double x0, double y0, double x1, double y1, cv::Scalar c, int w) {
    // Through several points so that lens distortion bends it like the image.
    std::optional<cv::Point> prev;
    for (int i = 0; i <= 20; ++i) {
      const double t = i / 20.0;
      auto p = project(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, 0);
      if (p && prev) cv::line(img, *prev, *p, c, w, cv::LINE_AA);
      prev = p;
    }
  };
  // Table outline and axes (x red, y green) with 10 cm ticks.
  const cv::Scalar outline(255, 255, 0);
  line(0, 0, table_length, 0, outline, 1);
  line(table_length, 0, table_length, table_width, outline, 1);
  line(table_length, table_width, 0, table_width, outline, 1);
  line(0, table_width, 0, 0, outline, 1);
  line(0, 0, 0.5, 0, cv::Scalar(0, 0, 255), 3);
  line(0, 0, 0, 0.5, cv::Scalar(0, 255, 0), 3);
  for (int i = 1; i <= 5; ++i) {
    line(i * 0.1, 0, i * 0.1, 0.02, cv::Scalar(0, 0, 255), 2);
    line(0, i * 0.1, 0.02, i * 0.1, cv::Scalar(0, 255, 0), 2);
  }
  if (auto p = project(0.52, 0.0, 0)) Text(img, "x", *p, 0.6, cv::Scalar(0, 0, 255));
  if (auto p = project(0.0, 0.52, 0)) Text(img, "y", *p, 0.6, cv::Scalar(0, 255, 0));

  for (const LocatedMarker& m : l.markers) {
    const cv::Scalar c = m.reference ? cv::Scalar(255, 128, 0) : cv::Scalar(0, 200, 255);
    std::vector<cv::Point> poly;
    for (const Point2& q : m.image_corners) {
      poly.push_back(cv::Point(static_cast<int>(std::lround(q.x)), static_cast<int>(std::lround(q.y))));
    }
    cv::polylines(img, poly, true, c, 2, cv::LINE_AA);
    cv::circle(img, poly[0], 3, cv::Scalar(0, 0, 255), -1, cv::LINE_AA);  // corner 0
    // Heading arrow from the centre, as long as the marker's side.
    const double h = m.heading_deg * M_PI / 180.0;
    auto from = project(m.x, m.y, m.z);
    auto to = project(m.x + m.side_m * std::cos(h), m.y + m.side_m * std::sin(h), m.z);
    if (from && to) cv::arrowedLine(img, *from, *to, cv::Scalar(0, 0, 255), 2, cv::LINE_AA, 0, 0.25);
  }
  // Labels beside their markers where they fit clear of each other; the others listed in the
  // lower left corner, their marker marked with its id alone (where markers crowd, such as
  // the unloading area, full labels would overwrite each other).
  constexpr double kLabelScale = 0.4;
  std::vector<std::string> labels;
  std::vector<LabelBox> boxes;
  for (const LocatedMarker& m : l.markers) {
    double heading = std::fmod(m.heading_deg, 360.0);
    if (heading < 0) heading += 360.0;
    if (heading >= 359.95) heading = 0;  // would print as 360.0
    char label[96];
    std::snprintf(label, sizeof(label), "%d (%.3f, %.3f) %.1f", m.id, m.x, m.y, heading);
    labels.push_back(label);
    int baseline = 0;
    const cv::Size size =
        cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, kLabelScale, 1, &baseline);
    const cv::Point2d centre = P(m.image_centre);
    boxes.push_back({.anchor_x = static_cast<int>(centre.x), .anchor_y = static_cast<int>(centre.y),
                     .width = size.width, .height = size.height});
  }
  const std::vector<LabelSpot> spots = PlaceLabels(boxes, img.cols, img.rows);
  std::vector<std::string> listed;
  for (size_t i = 0; i < spots.size(); ++i) {
    if (spots[i].placed) {
      Text(img, labels[i], cv::Point(spots[i].x, spots[i].y), kLabelScale,
           cv::Scalar(255, 255, 255));
      continue;
    }
    Text(img, std::to_string(l.markers[i].id),
         cv::Point(boxes[i].anchor_x + 6, boxes[i].anchor_y - 6), kLabelScale,
         cv::Scalar(255, 255, 255));
    listed.push_back(labels[i]);
  }
  for (size_t i = 0; i < listed.size(); ++i) {
    const int y = img.rows - 10 - static_cast<int>(listed.size() - 1 - i) * 16;
    Text(img, listed[i], cv::Point(10, y), kLabelScale, cv::Scalar(255, 255, 255));
  }
  char status[128];
  std::snprintf(status, sizeof(status), "%s, %d references, rms %.2f px, %zu markers",
                l.method.c_str(), l.references_seen, l.reference_rms_px, l.markers.size());
  Text(img, status, cv::Point(10, 22), 0.55, cv::Scalar(255, 255, 255));
  return out;
}

}  // namespace robotteam::vision
