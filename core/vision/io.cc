// Calibration files, the camera model and Mat conversion (the OpenCV core part of the public
// API). Image files are image_files.cc, on libpng and libjpeg without OpenCV.
#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/vision/camera.h"
#include "core/vision/image.h"
#include "core/vision/opencv_interop.h"

namespace robotteam::vision {

Image FromMat(const cv::Mat& mat) {
  cv::Mat bgr;
  if (mat.empty()) return Image();
  cv::Mat src = mat;
  if (src.depth() != CV_8U) src.convertTo(src, CV_8U);
  if (src.channels() == 1) {
    cv::cvtColor(src, bgr, cv::COLOR_GRAY2BGR);
  } else if (src.channels() == 4) {
    cv::cvtColor(src, bgr, cv::COLOR_BGRA2BGR);
  } else {
    bgr = src;
  }
  Image out(bgr.cols, bgr.rows);
  bgr.copyTo(AsMat(out));
  return out;
}

CameraIntrinsics DefaultIntrinsics() { return CameraIntrinsics{}; }
CameraPose DefaultCameraPose() { return CameraPose{}; }

std::array<double, 9> RotationTableFromCamera(const CameraPose& p) {
  const double d = M_PI / 180.0;
  const double cy = std::cos(p.yaw_deg * d), sy = std::sin(p.yaw_deg * d);
  const double cp = std::cos(p.pitch_deg * d), sp = std::sin(p.pitch_deg * d);
  const double cr = std::cos(p.roll_deg * d), sr = std::sin(p.roll_deg * d);
  cv::Matx33d rz(cy, -sy, 0, sy, cy, 0, 0, 0, 1);
  cv::Matx33d rx(1, 0, 0, 0, cp, -sp, 0, sp, cp);
  cv::Matx33d ry(cr, 0, sr, 0, 1, 0, -sr, 0, cr);
  cv::Matx33d down(1, 0, 0, 0, -1, 0, 0, 0, -1);
  cv::Matx33d r = rz * rx * ry * down;
  std::array<double, 9> out;
  for (int i = 0; i < 9; ++i) out[i] = r.val[i];
  return out;
}

std::optional<Point2> ProjectPoint(const CameraIntrinsics& k, const CameraPose& pose, double x,
                                   double y, double z) {
  const std::array<double, 9> r = RotationTableFromCamera(pose);
  const double dx = x - pose.x, dy = y - pose.y, dz = z - pose.z;
  // Xc = R^T (P - C)
  const double xc = r[0] * dx + r[3] * dy + r[6] * dz;
  const double yc = r[1] * dx + r[4] * dy + r[7] * dz;
  const double zc = r[2] * dx + r[5] * dy + r[8] * dz;
  if (zc <= 1e-9) return std::nullopt;
  double xn = xc / zc, yn = yc / zc;
  const std::vector<double>& dc = k.distortion;
  if (!dc.empty()) {
    auto c = [&](std::size_t i) { return i < dc.size() ? dc[i] : 0.0; };
    const double r2 = xn * xn + yn * yn, r4 = r2 * r2, r6 = r4 * r2;
    const double radial =
        (1 + c(0) * r2 + c(1) * r4 + c(4) * r6) / (1 + c(5) * r2 + c(6) * r4 + c(7) * r6);
    const double xd = xn * radial + 2 * c(2) * xn * yn + c(3) * (r2 + 2 * xn * xn);
    const double yd = yn * radial + c(2) * (r2 + 2 * yn * yn) + 2 * c(3) * xn * yn;
    xn = xd;
    yn = yd;
  }
  return Point2{k.fx * xn + k.cx, k.fy * yn + k.cy};
}

Status ValidateIntrinsics(const CameraIntrinsics& k) {
  if (k.width <= 0 || k.height <= 0) {
    return Status::InvalidArgument("image size must be positive, got " + std::to_string(k.width) +
                                   "x" + std::to_string(k.height));
  }
  if (!(k.fx > 0) || !(k.fy > 0) || !std::isfinite(k.fx) || !std::isfinite(k.fy)) {
    return Status::InvalidArgument("camera_matrix: fx and fy must be positive and finite");
  }
  if (!std::isfinite(k.cx) || !std::isfinite(k.cy)) {
    return Status::InvalidArgument("camera_matrix: cx and cy must be finite");
  }
  const std::size_t n = k.distortion.size();
  if (n != 0 && n != 4 && n != 5 && n != 8) {
    return Status::InvalidArgument(
        "distortion_coefficients: need 4, 5 or 8 values (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got " +
        std::to_string(n));
  }
  for (double v : k.distortion) {
    if (!std::isfinite(v)) {
      return Status::InvalidArgument("distortion_coefficients: values must be finite");
    }
  }
  return Status::Ok();
}

namespace {

Status ReadInt(const cv::FileStorage& fs, const std::string& field, const std::string& where,
               int* out) {
  cv::FileNode n = fs[field];
  if (n.empty() || n.isNone()) return Status::InvalidArgument(where + field + " is missing");
  if (!n.isInt() && !n.isReal()) {
    return Status::InvalidArgument(where + field + " must be a number");
  }
  const double v = n.real();
  if (!(v > 0) || v != std::floor(v) || v > 100000) {
    return Status::InvalidArgument(where + field + " must be a positive integer");
  }
  *out = static_cast<int>(v);
  return Status::Ok();
}

Status ReadMat(const cv::FileStorage& fs, const std::string& field, const std::string& where,
               bool required, cv::Mat* out) {
  cv::FileNode n = fs[field];
  if (n.empty() || n.isNone()) {
    if (required) return Status::InvalidArgument(where + field + " is missing");
    *out = cv::Mat();
    return Status::Ok();
  }
  cv::Mat m;
  try {
    if (n.isSeq()) {  // a plain list of numbers
      std::vector<double> v;
      n >> v;
      m = cv::Mat(v, true).reshape(1, 1);
    } else {
      n >> m;
    }
  } catch (const cv::Exception&) {
    return Status::InvalidArgument(where + field + " is not a matrix (!!opencv-matrix)");
  }
  if (m.empty()) return Status::InvalidArgument(where + field + " is not a matrix (!!opencv-matrix)");
  if (m.channels() != 1) return Status::InvalidArgument(where + field + " must have one channel");
  m.convertTo(*out, CV_64F);
  return Status::Ok();
}

}  // namespace

StatusOr<CameraIntrinsics> LoadCalibration(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return Status::NotFound("calibration file '" + path + "' does not exist");
  }
  const std::string where = "calibration file '" + path + "': ";
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) {
      return Status::InvalidArgument(where + "cannot be opened as an OpenCV FileStorage file");
    }
  } catch (const cv::Exception& e) {
    std::string what = e.err.empty() ? e.what() : e.err;
    return Status::InvalidArgument(where + "not a valid OpenCV YAML/XML/JSON file: " + what);
  }
  CameraIntrinsics k;
  k.distortion.clear();
  cv::Mat cm, dc;
  RT_RETURN_IF_ERROR(ReadMat(fs, "camera_matrix", where, true, &cm));
  if (cm.rows != 3 || cm.cols != 3) {
    return Status::InvalidArgument(where + "camera_matrix must be 3x3, got " +
                                   std::to_string(cm.rows) + "x" + std::to_string(cm.cols));
  }
  RT_RETURN_IF_ERROR(ReadMat(fs, "distortion_coefficients", where, false, &dc));
  RT_RETURN_IF_ERROR(ReadInt(fs, "image_width", where, &k.width));
  RT_RETURN_IF_ERROR(ReadInt(fs, "image_height", where, &k.height));
  k.fx = cm.at<double>(0, 0);
  k.fy = cm.at<double>(1, 1);
  k.cx = cm.at<double>(0, 2);
  k.cy = cm.at<double>(1, 2);
  if (std::abs(cm.at<double>(0, 1)) > 1e-9 || std::abs(cm.at<double>(1, 0)) > 1e-9 ||
      std::abs(cm.at<double>(2, 0)) > 1e-9 || std::abs(cm.at<double>(2, 1)) > 1e-9 ||
      std::abs(cm.at<double>(2, 2) - 1) > 1e-9) {
    return Status::InvalidArgument(where +
                                   "camera_matrix must be [fx 0 cx; 0 fy cy; 0 0 1] (no skew)");
  }
  if (!dc.empty()) {
    if (dc.rows != 1 && dc.cols != 1) {
      return Status::InvalidArgument(where + "distortion_coefficients must be a vector, got " +
                                     std::to_string(dc.rows) + "x" + std::to_string(dc.cols));
    }
    for (int i = 0; i < static_cast<int>(dc.total()); ++i) {
      k.distortion.push_back(dc.at<double>(i));
    }
    // A calibration that wrote zeros for every coefficient means no distortion.
    bool all_zero = true;
    for (double v : k.distortion) all_zero = all_zero && v == 0;
    if (all_zero) k.distortion.clear();
  }
  Status valid = ValidateIntrinsics(k);
  if (!valid.ok()) return Status::InvalidArgument(where + valid.message());
  return k;
}

Status SaveCalibration(const CameraIntrinsics& k, const std::string& path) {
  RT_RETURN_IF_ERROR(ValidateIntrinsics(k));
  try {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) return Status::Internal("cannot write calibration file '" + path + "'");
    fs << "image_width" << k.width << "image_height" << k.height;
    cv::Mat cm = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    fs << "camera_matrix" << cm;
    std::vector<double> d = k.distortion;
    if (d.empty()) d.assign(5, 0.0);
    fs << "distortion_coefficients" << cv::Mat(d, true).reshape(1, 1);
  } catch (const cv::Exception& e) {
    return Status::Internal("cannot write calibration file '" + path + "': " + e.what());
  }
  return Status::Ok();
}

}  // namespace robotteam::vision
