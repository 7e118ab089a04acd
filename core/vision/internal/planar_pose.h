// Internal to core/vision (and its tests): the pieces of the planar-pose flip guard.
#pragma once

#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace robotteam::vision::internal {

// The table-frame corners (OpenCV's order: top-left, top-right, bottom-right, bottom-left of the
// marker image) of a square marker lying in the plane z, centred at (x, y), with its top edge
// toward heading_deg.
std::array<cv::Point3d, 4> MarkerTableCorners(double x, double y, double side, double heading_deg,
                                              double z);

// Sub-pixel refinement of a detected marker's corners from its four edges: along each side,
// the outer edge of the black border is located on intensity profiles across it (the centroid
// of the dark-to-light gradient, unbiased for a symmetric blur), a line is fitted to those edge
// points, and the corners become the intersections of adjacent lines. Uses the whole side
// instead of a window at the corner, so it works for markers only ~15 px wide whose corner
// windows would reach into the inner bits or a block's edge. Returns false (corners unchanged)
// when an edge is too weak or a corner would move more than 3 px.
bool RefineCornersByEdges(const cv::Mat& gray, std::vector<cv::Point2f>& corners, int bits);

struct PoseChoice {
  int index = -1;                // the chosen candidate, -1 if none is acceptable
  bool ambiguous = false;        // two acceptable candidates fit about equally well
  std::string rejected_reasons;  // why the others were rejected
};
// The flip guard on planar-pose candidates (rvec/tvec table -> camera, as solvePnPGeneric with
// SOLVEPNP_IPPE returns them, with their reprojection errors in px):
// - a candidate is acceptable only if its camera centre is above the table (z >
//   min_camera_height), every object point is in front of the camera, and the camera looks down
//   (its optical axis has a negative z component in the table frame);
// - of the acceptable ones the lowest reprojection error wins, unless the next one fits about as
//   well (within 1.5x + 0.3 px): then the pose flip is ambiguous and the more downward-looking
//   camera (the overhead prior) is chosen.
PoseChoice ChoosePlanarPose(const std::vector<cv::Mat>& rvecs, const std::vector<cv::Mat>& tvecs,
                            const std::vector<double>& errors_px,
                            const std::vector<cv::Point3d>& object_points,
                            double min_camera_height);

}  // namespace robotteam::vision::internal
