// Marker localization: ArUco markers in an overhead image -> table-frame positions and headings.
//
//   StatusOr<Locator> loc = Locator::Create(MarkersConfig::Default(), intrinsics);  // or nullopt
//   StatusOr<Localization> r = loc->Locate(image);
//   if (!r.ok()) { log(r.status()); keep the old map; }     // e.g. "only 2 of 4 reference ..."
//   for (const LocatedMarker& m : r->markers) use(m.id, m.x, m.y, m.heading_deg);
//
// Method (docs/vision.md):
// - Detection: cv::aruco::detectMarkers in two passes (adaptive-threshold offsets 7 and 30), then
//   sub-pixel corners from lines fitted to each side's edge (internal::RefineCornersByEdges).
// - References: at least 3 distinct ones. Each one's printed rotation is read from the image (a
//   first mapping from the references' centres, then alternately each marker's heading from its
//   corners and a homography from all the corners); the markers file's `heading_deg`, when given,
//   is only checked (more than 10 degrees off: a warning in `warnings`). With 4 or more, one
//   that the others predict more than 1 px off (bumped, partly occluded) is left out and listed
//   in `dropped`, and the rest is oriented again.
// - With intrinsics ("pnp"): the corners are undistorted; the camera pose comes from the
//   reference markers' corners (all of them together, SOLVEPNP_IPPE's two candidates, then
//   Levenberg-Marquardt refinement), and each marker's four corner rays are intersected with the
//   plane z = its height; the marker's centre is the mean of those four table points and its
//   heading the mean direction of its edges. The flip guard: of the planar-pose candidates only
//   one with the camera above the table, looking down, with every reference point in front of
//   it is accepted (near ties go to the more downward-looking camera); a marker whose
//   table-frame corners run counterclockwise (its face turned away from the camera, or a
//   mirrored image) is dropped. No per-marker pose is ever used.
// - Without intrinsics ("homography"): the lens's radial distortion (k1, k2) is estimated from
//   the markers' shapes and every corner undistorted (LocatorOptions::estimate_distortion); then
//   a homography from the reference corners, plane z = 0. A
//   raised marker is then displaced away from the camera's foot point by about z / camera height
//   of its distance to it (approximate; use a calibration for robots and blocks). A mirrored
//   homography is rejected the same way.
// - A frame with fewer than 3 distinct reference markers is rejected (FAILED_PRECONDITION "only 2
//   of 4 reference markers seen (ids 0, 2); need at least 3"); so is a frame whose reference
//   corners do not fit one camera (reprojection RMS above max_reference_rms_px) or map the image
//   onto the table mirrored ("flip guard: ...").
// The stages are internal/locate_stages.h.
//
// A Locator is immutable once made; Locate is safe to call from several threads at once.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/vision/camera.h"
#include "core/vision/image.h"
#include "core/vision/markers_config.h"

namespace robotteam::vision {

struct LocatedMarker {
  int id = 0;
  double x = 0;  // m, table frame: the marker's centre
  double y = 0;
  double z = 0;  // m, the height used (from the configuration or LocateOptions)
  double heading_deg = 0;  // in [0, 360)
  bool reference = false;
  std::array<Point2, 4> image_corners;  // as detected (distorted pixels), OpenCV's order
  Point2 image_centre;                  // where the centre projects (distorted pixels)
  // The mean side of the marker measured in the plane z = `z` (m): a check of the assumed height
  // when the marker's real side is known (a marker assumed lower than it is measures bigger).
  double side_m = 0;
  // References: RMS distance (px) between the detected corners and the fitted camera's
  // projection of their known table positions. Others: 0.
  double reprojection_error_px = 0;
};

// Without a calibration: the lens's radial distortion as estimated from the markers' shapes
// (internal::EstimateRadialDistortion): undistorted = c + (d - c) (1 + k1 r^2 + k2 r^4), with
// r = |d - c| / scale_px, c = (cx, cy) the image centre and scale_px its half diagonal.
struct EstimatedDistortion {
  double k1 = 0;
  double k2 = 0;
  double cx = 0;
  double cy = 0;
  double scale_px = 1;
  double rms_before_px = 0;  // the markers' misfit (px) without, then with the correction
  double rms_after_px = 0;
  int markers_used = 0;
  // false: the correction did not explain the misfit (rms_after_px not below 0.8 x
  // rms_before_px, a distortion-free lens); k1 = k2 = 0 were used.
  bool applied = false;
};

struct Localization {
  std::vector<LocatedMarker> markers;  // every accepted marker, references included, by id
  int references_seen = 0;
  std::vector<int> references_used;    // ids
  std::string method;                  // "pnp" or "homography"
  double reference_rms_px = 0;         // RMS reprojection error over the reference corners
  // "pnp" only: the camera's centre in the table frame (m) and its pose (OpenCV rvec/tvec, table
  // to camera).
  std::optional<std::array<double, 3>> camera_position;
  std::array<double, 3> rvec{};
  std::array<double, 3> tvec{};
  std::optional<CameraIntrinsics> intrinsics;
  // "homography": table (z = 0, m) -> pixels, row-major (undistorted pixels when `distortion`).
  std::array<double, 9> homography{};
  // "homography" with LocatorOptions::estimate_distortion: the estimated lens.
  std::optional<EstimatedDistortion> distortion;
  int image_width = 0;
  int image_height = 0;
  // Markers detected but dropped, with the reason ("id 7: face turned away from the camera").
  std::vector<std::string> dropped;
  // What the image contradicts in the markers file, e.g. "reference id 2: the markers file gives
  // heading_deg 90.0 but the image shows 181.3; the image's is used".
  std::vector<std::string> warnings;

  // Where a table-frame point appears in the image (pixels, distorted), using the fitted camera
  // ("pnp") or the homography (z ignored). nullopt behind the camera.
  std::optional<Point2> ProjectToImage(double x, double y, double z = 0) const;
  const LocatedMarker* Find(int id) const;
};

struct LocateOptions {
  // Per-frame heights overriding the configuration (e.g. the gateway knows block 17 is on level 2:
  // {17, 0.15}).
  std::map<int, double> height_by_id;
};

struct LocatorOptions {
  // Frames whose reference corners fit the camera worse than this are rejected.
  double max_reference_rms_px = 3.0;
  // Sub-pixel corners (edge lines, cornerSubPix as the fallback); false = aruco's raw corners
  // (about 1 px off).
  bool subpixel_refinement = true;
  // Without intrinsics: estimate the lens's radial distortion from the markers and undistort
  // every corner before the homography (Localization::distortion).
  bool estimate_distortion = true;
};

class Locator {
 public:
  // INVALID_ARGUMENT for an unknown dictionary or bad intrinsics.
  static StatusOr<Locator> Create(MarkersConfig config,
                                  std::optional<CameraIntrinsics> intrinsics = std::nullopt,
                                  LocatorOptions options = {});
  Locator(Locator&&) noexcept;
  Locator& operator=(Locator&&) noexcept;
  ~Locator();

  // INVALID_ARGUMENT for an empty image or one whose size differs from the calibration's;
  // FAILED_PRECONDITION when the frame is rejected (too few references, flipped or inconsistent
  // camera).
  StatusOr<Localization> Locate(const Image& image, const LocateOptions& options = {}) const;

  const MarkersConfig& config() const;
  const std::optional<CameraIntrinsics>& intrinsics() const;

  struct Impl;

 private:
  explicit Locator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace robotteam::vision
