// The camera model: pinhole intrinsics with OpenCV's lens distortion, and a camera pose in the
// table frame.
//
//   StatusOr<CameraIntrinsics> k = LoadCalibration("camera.yaml");   // OpenCV calibration YAML
//   CameraIntrinsics d = DefaultIntrinsics();                         // 1280x720, f = 1000 px
//   CameraPose pose = DefaultCameraPose();                             // 2.1 m above the centre
//   std::optional<Point2> px = ProjectPoint(d, pose, 1.0, 0.6, 0.0);  // (639.5, 359.5)
//
// Pixel coordinates: x right, y down, the centre of the top-left pixel is (0, 0).
// Camera frame (OpenCV's): x right, y down in the image, z along the optical axis.
// CameraPose: the camera's centre in the table frame and its orientation as yaw/pitch/roll from a
// camera looking straight down with the image's "up" toward table +y (image x = table +x):
//   R_table_from_camera = Rz(yaw) * Rx(pitch) * Ry(roll) * diag(1, -1, -1)
// so yaw turns the camera about the vertical (counterclockwise seen from above), pitch and roll
// tilt it. Angles in degrees.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"

namespace robotteam::vision {

struct Point2 {
  double x = 0;
  double y = 0;
  friend bool operator==(const Point2&, const Point2&) = default;
};

struct CameraIntrinsics {
  int width = 1280;
  int height = 720;
  double fx = 1000;
  double fy = 1000;
  double cx = 639.5;
  double cy = 359.5;
  // OpenCV's order: k1 k2 p1 p2 [k3 [k4 k5 k6]]; empty = no distortion.
  std::vector<double> distortion;
};

struct CameraPose {
  double x = 1.0;  // m, table frame
  double y = 0.6;
  double z = 2.1;
  double yaw_deg = 0;
  double pitch_deg = 0;
  double roll_deg = 0;
};

// 1280 x 720, fx = fy = 1000 px, principal point at the centre, no distortion: with
// DefaultCameraPose the 2.0 x 1.2 m table covers about 952 x 571 px (0.476 px per mm), leaving
// room for a few degrees of tilt.
CameraIntrinsics DefaultIntrinsics();
// 2.1 m above the table's centre, looking straight down, image up = table +y.
CameraPose DefaultCameraPose();

// R_table_from_camera (row-major 3x3) of a pose.
std::array<double, 9> RotationTableFromCamera(const CameraPose& pose);

// Projects a table-frame point through the (distorted) camera; nullopt when it is behind the
// camera. The result may lie outside the image.
std::optional<Point2> ProjectPoint(const CameraIntrinsics& k, const CameraPose& pose, double x,
                                   double y, double z);

// Reads an OpenCV calibration file (YAML/XML/JSON as cv::FileStorage writes them, e.g. the output
// of OpenCV's calibration sample): camera_matrix (3x3), distortion_coefficients (1x4, 1x5, 1x8,
// or the transposes; may be absent = none), image_width, image_height. Errors name the file and
// the field: NOT_FOUND "calibration file 'x.yaml' does not exist", INVALID_ARGUMENT
// "calibration file 'x.yaml': camera_matrix is missing", "...: camera_matrix must be 3x3, got
// 2x3", "...: image_width is missing", "...: fx must be positive", ...
StatusOr<CameraIntrinsics> LoadCalibration(const std::string& path);
// Writes the same format (YAML by the extension .yaml/.yml).
Status SaveCalibration(const CameraIntrinsics& k, const std::string& path);
// Checks sizes and values (positive size and focal lengths, 0, 4, 5 or 8 coefficients, finite).
Status ValidateIntrinsics(const CameraIntrinsics& k);

}  // namespace robotteam::vision
