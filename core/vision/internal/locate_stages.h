// Internal to core/vision (and its tests): the stages of Locator::Locate, each callable alone.
//
//   DetectMarkers -> RefineCorners -> SelectReferences -> OrientReferences <-> the outlier check
//   (FindInconsistentReference; a reference left out means orienting the rest again) ->
//   FitPlaneMapping -> MapMarker for every detection.
//
// "Working space" below: the 2-D coordinates the reference geometry is solved in, pixels without
// intrinsics, normalized undistorted camera coordinates (x/z, y/z) with them.
#pragma once

#include <array>
#include <opencv2/aruco.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/vision/markers_config.h"

namespace robotteam::vision::internal {

// ---- Detection ----

struct Detections {
  std::vector<int> ids;
  std::vector<std::vector<cv::Point2f>> corners;  // 4 per marker, OpenCV's order, pixels
};

struct Detector {
  cv::Ptr<cv::aruco::Dictionary> dictionary;
  // The passes, merged in order (a later pass adds only markers the earlier ones missed): on the
  // image, then on a sharpened copy (SharpenForDetection) when `sharpened_passes` is not empty and
// the frame is blurred (EstimateBlurSigma >= kSharpenAboveBlurSigma).
  std::vector<cv::Ptr<cv::aruco::DetectorParameters>> passes;
  std::vector<cv::Ptr<cv::aruco::DetectorParameters>> sharpened_passes;
  // More passes on the sharpened copy, after those, only when the blur estimate is at least
  // kStrongBlurSigma.
  std::vector<cv::Ptr<cv::aruco::DetectorParameters>> strong_blur_passes;
  int bits = 6;  // cells across a marker, border included
};
// The locator's passes for a predefined dictionary (locator.h describes them).
Detector MakeDetector(int dictionary_id);
// The defocus blur (Gaussian sigma, px) on the outer edges of the largest detected markers: the
// spread of the dark-to-light gradient across each side (the sampling's own spread taken off);
// -1 when nothing was detected.
double EstimateBlurSigma(const cv::Mat& gray, const Detections& detections);
// The sharpened passes run only on frames at least this blurred (or with nothing detected):
// on rendered frames the estimate reads 0.3-0.4 at no blur, 0.6-0.7 at sigma 0.6, 0.9-1.05 at
// 1.0, 1.3-1.4 at 1.5 and 1.6-1.7 at 2.0 (it underestimates wide blurs, which does not matter
// here); from sigma 1 on, the sharpened passes find markers the others miss.
inline constexpr double kSharpenAboveBlurSigma = 0.85;
// The strong-blur passes: an estimate of 1.5 is a blur sigma of about 1.8 px. Below it the extra
// pass found nothing more and misread ids (blur sigma 1.0, vision_benchmark's levels).
inline constexpr double kStrongBlurSigma = 1.5;

// Every marker the passes find; a quad that encloses another detected marker is dropped (a
// robot's top or a block face read as a marker around the real one: markers never nest).
Detections DetectMarkers(const cv::Mat& gray, const Detector& detector);
// The image for the sharpened passes: two unsharp masks (sigma 2 px x 4, then sigma 1.5 px x 2),
// a crude inverse of a defocus blur; it restores the bits of small markers that a blur of
// sigma 1.5-2 px merges, and only feeds detection (corners are refined on the image itself).
cv::Mat SharpenForDetection(const cv::Mat& gray);

// ---- Corner refinement ----

// RefineCornersByEdges on every marker, cornerSubPix (window matched to the cell) where the edges
// are too weak.
void RefineCorners(const cv::Mat& gray, int bits, Detections* detections);

// ---- Reference selection ----

struct ReferenceObservation {
  int id = 0;
  std::size_t detection = 0;  // index into Detections
  const ReferenceMarker* config = nullptr;
  std::array<cv::Point2d, 4> pixels;  // the detected corners
  std::array<cv::Point2d, 4> points;  // the same in the working space (filled by the caller)
};
// The configured references among the detections, in detection order; an id detected twice is
// left out (listed in *dropped). FAILED_PRECONDITION when fewer than 3 distinct ones remain:
// "only 2 of 4 reference markers seen (ids 0, 2); need at least 3".
StatusOr<std::vector<ReferenceObservation>> SelectReferences(const Detections& detections,
                                                             const MarkersConfig& config,
                                                             std::vector<std::string>* dropped);

// ---- Reference orientation ----

struct ReferenceOrientation {
  std::vector<double> heading_deg;  // per observation, in [0, 360), as the image shows it
  std::vector<std::string> warnings;  // file headings the image contradicts
  int iterations = 0;
  cv::Matx33d table_to_points = cv::Matx33d::eye();  // the last homography (table z = 0 -> space)
};
// Each reference's printed rotation from the image: a first table -> working-space mapping from
// the references' centres alone (the diagonals' intersection of the detected corners; a
// homography from 4 or more, an affine map from 3), then alternately each reference's heading
// (the rotation that best aligns its square with its corners mapped onto the table) and a
// homography from all the corners, until the headings settle. A heading given in the file is
// checked: more than `warn_deg` away is a warning naming the reference and both angles.
// FAILED_PRECONDITION "flip guard: ..." when the references map the image onto the table
// mirrored, or when no consistent mapping exists.
StatusOr<ReferenceOrientation> OrientReferences(const std::vector<ReferenceObservation>& refs,
                                                double warn_deg = 10);

// The table-frame corners of the references with the given headings, 4 per reference in order.
std::vector<cv::Point3d> ReferenceTableCorners(const std::vector<ReferenceObservation>& refs,
                                               const std::vector<double>& heading_deg);

// ---- Lens distortion without a calibration ----

// Radial undistortion in pixels: p_u = c + (p_d - c) (1 + k1 r^2 + k2 r^4), r = |p_d - c| / scale
// (c the image centre, scale its half diagonal).
struct RadialUndistortion {
  double k1 = 0, k2 = 0;
  cv::Point2d centre;
  double scale = 1;
  cv::Point2d Undistort(const cv::Point2d& distorted) const;
  cv::Point2d Distort(const cv::Point2d& undistorted) const;  // the inverse (Newton)
};
struct DistortionEstimate {
  RadialUndistortion model;
  double rms_before_px = 0;  // the residual below at k1 = k2 = 0
  double rms_after_px = 0;
  int markers_used = 0;
  // The fitted model explains the misfit: rms_after_px below kDistortionGain x rms_before_px.
  // Otherwise the model is k1 = k2 = 0 (on a distortion-free lens the fit only follows the
  // corners' noise: k ~ 0.005, up to 5 mm at the image's edge).
  bool applied = false;
};
inline constexpr double kDistortionGain = 0.8;
// k1, k2 such that, undistorted, the references fit a homography with the table (their corners,
// at the headings the image shows) and every other marker maps through it onto a square (a
// square on any plane parallel to the table does: the planes differ by a scaling about the
// camera's foot point); Gauss-Newton from k = 0. Markers with fewer than 12 px sides are left
// out. `refs` with points = pixels.
DistortionEstimate EstimateRadialDistortion(const Detections& detections,
                                            const std::vector<ReferenceObservation>& refs,
                                            cv::Size image_size);

// ---- The outlier check ----

struct HeldOut {
  std::size_t index = 0;  // into refs
  double error_px = 0;    // RMS of its corners as the others predict them
  double rest_rms_px = 0; // RMS of the others' own fit
};
// With 4 or more references, each is held out in turn and the others fitted (a pose when
// `calibrated`, working space normalized; else a homography in pixels); the one whose absence
// leaves the best fit is returned if that fit predicts it more than max(1 px, 4x the fit's error)
// off. `px_per_unit` converts working-space distances to pixels (fx, or 1).
std::optional<HeldOut> FindInconsistentReference(const std::vector<ReferenceObservation>& refs,
                                                 const std::vector<double>& heading_deg,
                                                 bool calibrated, double px_per_unit);

// ---- The plane mapping ----

struct PlaneMapping {
  bool calibrated = false;
  // Calibrated: camera -> table rotation, camera centre (table frame), OpenCV rvec/tvec.
  cv::Matx33d r_tc = cv::Matx33d::eye();
  cv::Vec3d camera;
  cv::Vec3d rvec, tvec;
  // Uncalibrated: image -> table (z = 0) and table -> image (normalized so [8] = 1).
  cv::Matx33d h_it = cv::Matx33d::eye();
  cv::Matx33d h_ti = cv::Matx33d::eye();
  double reference_rms_px = 0;
};
// The camera (k, d given: PnP on the reference corners with the flip guard) or the homography
// (k empty: with the flip guard on the Jacobian's sign at `image_centre`). FAILED_PRECONDITION
// "flip guard: ..." or "the camera (z = ...) is not above the highest marker plane".
StatusOr<PlaneMapping> FitPlaneMapping(const std::vector<ReferenceObservation>& refs,
                                       const std::vector<cv::Point3d>& table_corners,
                                       const cv::Mat& k, const cv::Mat& d,
                                       cv::Point2d image_centre, double max_marker_z);

// One marker's table corners on the plane z from its corners in the working space (normalized
// when calibrated, else pixels); nullopt when a ray misses the plane (in front of the camera).
std::optional<std::array<cv::Point2d, 4>> MapToPlane(const PlaneMapping& mapping,
                                                     const std::array<cv::Point2d, 4>& points,
                                                     double z);

// The smaller angle between two headings, in degrees, in [0, 180].
double AngleDiffDeg(double a, double b);

}  // namespace robotteam::vision::internal
