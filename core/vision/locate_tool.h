// What `rtctl camera locate IMAGE --json [--markers FILE] [--calibration FILE] [--annotate OUT]`
// runs, in one call each:
//
//   StatusOr<LocateFileResult> r = LocateImageFile(image, markers_path, calibration_path);
//   if (!r.ok()) { std::cerr << r.status().ToString() << "\n"; return 1; }
//   std::cout << LocalizationToJson(r->localization) << "\n";
//   if (!annotate.empty()) RT_RETURN_IF_ERROR(WriteAnnotatedImage(r->image, r->localization,
//                                                                 annotate));
//
// Empty paths mean: the default markers configuration (MarkersConfig::Default()) and no
// calibration (homography mode).
#pragma once

#include <string>

#include "core/status.h"
#include "core/vision/image.h"
#include "core/vision/locator.h"

namespace robotteam::vision {

struct LocateFileResult {
  Image image;
  Localization localization;
};

// Errors: the image's (NOT_FOUND / INVALID_ARGUMENT naming the path), the markers file's, the
// calibration's, or the frame's rejection (FAILED_PRECONDITION). Made for a one-shot command, it
// sets process-wide state: OpenCV to one thread (cv::setNumThreads(1)), and glibc malloc to keep
// frame-sized buffers on the heap (mallopt M_MMAP_THRESHOLD 32 MB, M_TRIM_THRESHOLD 256 MB).
StatusOr<LocateFileResult> LocateImageFile(const std::string& image_path,
                                           const std::string& markers_path = "",
                                           const std::string& calibration_path = "");

// {"markers": [{"id": 4, "x": 1.30012, "y": 0.40031, "heading_deg": 119.87, "z": 0.09,
//   "reference": false, "side_m": 0.12, "corners_px": [[u, v] x4], "centre_px": [u, v]}, ...],
//  "references_seen": 4, "method": "pnp", "reference_rms_px": 0.08,
//  "camera": {"x": .., "y": .., "z": ..} (pnp only),
//  "distortion": {"source": "calibration", "coefficients": [k1, k2, p1, p2, k3]} (pnp) or
//                {"source": "estimated", "applied", "model": "...", "k1", "k2", "centre_px",
//                 "scale_px", "rms_before_px", "rms_after_px", "markers_used"} (homography),
//  "dropped": [...], "warnings": [...]}
// ("dropped" and "warnings" only when not empty.)
// Markers by id; x, y, z in m (rounded to 0.01 mm), heading_deg to 0.001 degrees. One line when
// `indent` < 0, else pretty-printed with that indent.
std::string LocalizationToJson(const Localization& localization, int indent = -1);

// A copy of `image` with each marker's outline, id and table position (and heading arrow), the
// table frame's axes (x red, y green, 10 cm ticks) and the table outline drawn on it.
Image AnnotateImage(const Image& image, const Localization& localization,
                    double table_length = 2.0, double table_width = 1.2);
// AnnotateImage then SaveImage (PNG by the extension).
Status WriteAnnotatedImage(const Image& image, const Localization& localization,
                           const std::string& out_path);

}  // namespace robotteam::vision
