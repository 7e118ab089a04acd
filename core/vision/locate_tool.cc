// The library behind `rtctl camera locate`: files in, JSON out. OpenCV only for its thread count.
#include "core/vision/locate_tool.h"

#include <malloc.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>

namespace robotteam::vision {
namespace {

// Rounds to `digits` decimals so that the JSON shows them exactly (0.62564, not
// 0.6256400000000001): an integer divided by an exact power of ten is the double nearest the
// decimal, which nlohmann prints in its shortest form.
double Round(double v, int digits) {
  const double scale = std::pow(10.0, digits);
  return std::round(v * scale) / scale;
}

}  // namespace

StatusOr<LocateFileResult> LocateImageFile(const std::string& image_path,
                                           const std::string& markers_path,
                                           const std::string& calibration_path) {
  MarkersConfig config = MarkersConfig::Default();
  if (!markers_path.empty()) {
    StatusOr<MarkersConfig> c = LoadMarkersConfig(markers_path);
    if (!c.ok()) return c.status();
    config = std::move(*c);
  }
  std::optional<CameraIntrinsics> intrinsics;
  if (!calibration_path.empty()) {
    StatusOr<CameraIntrinsics> k = LoadCalibration(calibration_path);
    if (!k.ok()) return k.status();
    intrinsics = std::move(*k);
  }
  StatusOr<Image> image = LoadImage(image_path);
  if (!image.ok()) return image.status();
  // One frame: OpenCV's worker pool costs more than it saves. Its threads start, then spin in
  // sched_yield for work, and on a busy machine take the core the main thread needs (perf: a
  // fifth of `rtctl camera locate`'s samples).
  cv::setNumThreads(1);
  // Frame-sized buffers from the heap, kept after free: glibc maps each allocation above 128 KB
  // afresh and unmaps it on free, so every image OpenCV allocates, frees and allocates again is
  // page-faulted in anew (~1,800 of the command's 5,500 page faults, each costly in a VM).
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  StatusOr<Locator> locator = Locator::Create(std::move(config), std::move(intrinsics));
  if (!locator.ok()) return locator.status();
  StatusOr<Localization> loc = locator->Locate(*image);
  if (!loc.ok()) return loc.status().WithContext("image '" + image_path + "'");
  LocateFileResult out;
  out.image = std::move(*image);
  out.localization = std::move(*loc);
  return out;
}

std::string LocalizationToJson(const Localization& l, int indent) {
  // Keys in the fixed point's order: "markers" first, each marker's id, x, y, heading_deg first.
  using json = nlohmann::ordered_json;
  json markers = json::array();
  for (const LocatedMarker& m : l.markers) {
    json corners = json::array();
    for (const Point2& p : m.image_corners) {
      corners.push_back({Round(p.x, 2), Round(p.y, 2)});
    }
    markers.push_back({
        {"id", m.id},
        {"x", Round(m.x, 5)},
        {"y", Round(m.y, 5)},
        {"heading_deg", Round(m.heading_deg, 3)},
        {"z", Round(m.z, 5)},
        {"reference", m.reference},
        {"side_m", Round(m.side_m, 5)},
        {"corners_px", corners},
        {"centre_px", {Round(m.image_centre.x, 2), Round(m.image_centre.y, 2)}},
    });
    if (m.reference) markers.back()["reprojection_error_px"] = Round(m.reprojection_error_px, 3);
  }
  json doc = {{"markers", markers},
              {"references_seen", l.references_seen},
              {"method", l.method},
              {"reference_rms_px", Round(l.reference_rms_px, 3)}};
  if (l.camera_position) {
    const auto& c = *l.camera_position;
    doc["camera"] = {{"x", Round(c[0], 5)}, {"y", Round(c[1], 5)}, {"z", Round(c[2], 5)}};
  }
  if (l.distortion) {
    const EstimatedDistortion& d = *l.distortion;
    doc["distortion"] = {{"source", "estimated"},
                         {"applied", d.applied},
                         {"model",
                          "undistorted = c + (d - c)(1 + k1 r^2 + k2 r^4), r = |d - c| / scale_px"},
                         {"k1", Round(d.k1, 5)},
                         {"k2", Round(d.k2, 5)},
                         {"centre_px", {Round(d.cx, 2), Round(d.cy, 2)}},
                         {"scale_px", Round(d.scale_px, 2)},
                         {"rms_before_px", Round(d.rms_before_px, 3)},
                         {"rms_after_px", Round(d.rms_after_px, 3)},
                         {"markers_used", d.markers_used}};
  } else if (l.intrinsics) {
    doc["distortion"] = {{"source", "calibration"}, {"coefficients", l.intrinsics->distortion}};
  }
  if (!l.dropped.empty()) doc["dropped"] = l.dropped;
  if (!l.warnings.empty()) doc["warnings"] = l.warnings;
  return doc.dump(indent);
}

Status WriteAnnotatedImage(const Image& image, const Localization& localization,
                           const std::string& out_path) {
  return SaveImage(AnnotateImage(image, localization), out_path);
}

}  // namespace robotteam::vision
