// Marker localization (see locator.h for the method). The only translation unit that includes
// the aruco and calib3d headers for detection.
#include "core/vision/locator.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "core/vision/internal/planar_pose.h"
#include "core/vision/opencv_interop.h"

namespace robotteam::vision {
namespace {

std::string IdList(const std::vector<int>& ids) {
  std::string s;
  for (int id : ids) s += (s.empty() ? "" : ", ") + std::to_string(id);
  return s;
}

double NormalizeDeg(double d) {
  d = std::fmod(d, 360.0);
  if (d < 0) d += 360.0;
  if (d >= 360.0) d -= 360.0;
  return d;
}

// Signed area (shoelace) of a quadrilateral; negative = clockwise in a y-up frame.
double SignedArea(const std::array<cv::Point2d, 4>& p) {
  double a = 0;
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d& u = p[i];
    const cv::Point2d& v = p[(i + 1) % 4];
    a += u.x * v.y - v.x * u.y;
  }
  return a / 2;
}

}  // namespace

std::array<cv::Point3d, 4> internal::MarkerTableCorners(double x, double y, double side,
                                                       double heading_deg, double z) {
  const double h = heading_deg * M_PI / 180.0;
  const cv::Point2d up(std::cos(h), std::sin(h));
  const cv::Point2d right(std::sin(h), -std::cos(h));  // up turned clockwise
  const double s = side / 2;
  const cv::Point2d c(x, y);
  const cv::Point2d p[4] = {c + (-right + up) * s, c + (right + up) * s, c + (right - up) * s,
                            c + (-right - up) * s};
  std::array<cv::Point3d, 4> out;
  for (int i = 0; i < 4; ++i) out[i] = cv::Point3d(p[i].x, p[i].y, z);
  return out;
}

internal::PoseChoice internal::ChoosePlanarPose(const std::vector<cv::Mat>& rvecs,
                                               const std::vector<cv::Mat>& tvecs,
                                               const std::vector<double>& errors_px,
                                               const std::vector<cv::Point3d>& object_points,
                                               double min_camera_height) {
  PoseChoice choice;
  std::ostringstream why;
  struct Ok {
    int index;
    double error;
    double down;  // -(optical axis . z): 1 = straight down
  };
  std::vector<Ok> ok;
  for (std::size_t i = 0; i < rvecs.size() && i < tvecs.size(); ++i) {
    cv::Matx33d r;
    cv::Rodrigues(rvecs[i], r);
    const cv::Vec3d t(tvecs[i].at<double>(0), tvecs[i].at<double>(1), tvecs[i].at<double>(2));
    const cv::Vec3d c = -(r.t() * t);
    bool in_front = true;
    for (const cv::Point3d& p : object_points) {
      const cv::Vec3d pc = r * cv::Vec3d(p.x, p.y, p.z) + t;
      if (pc[2] <= 0) in_front = false;
    }
    const double down = -(r.t() * cv::Vec3d(0, 0, 1))[2];
    const bool above = c[2] > min_camera_height;
    if (above && in_front && down > 0) {
      ok.push_back({static_cast<int>(i), i < errors_px.size() ? errors_px[i] : 0.0, down});
    } else {
      why << (why.tellp() > 0 ? "; " : "") << "candidate " << i << " puts the camera at z = "
          << c[2] << " m" << (in_front ? "" : " with table points behind it")
          << (down > 0 ? "" : " looking up");
    }
  }
  choice.rejected_reasons = why.str();
  if (ok.empty()) return choice;
  std::sort(ok.begin(), ok.end(), [](const Ok& a, const Ok& b) { return a.error < b.error; });
  choice.index = ok[0].index;
  if (ok.size() > 1 && ok[1].error <= 1.5 * ok[0].error + 0.3) {
    choice.ambiguous = true;
    if (ok[1].down > ok[0].down) choice.index = ok[1].index;
  }
  return choice;
}

namespace {

float Sample(const cv::Mat& g, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= g.cols || y0 + 1 >= g.rows) return -1;
  const double fx = x - x0, fy = y - y0;
  const std::uint8_t* r0 = g.ptr<std::uint8_t>(y0) + x0;
  const std::uint8_t* r1 = g.ptr<std::uint8_t>(y0 + 1) + x0;
  return static_cast<float>((r0[0] * (1 - fx) + r0[1] * fx) * (1 - fy) +
                            (r1[0] * (1 - fx) + r1[1] * fx) * fy);
}

}  // namespace

bool internal::RefineCornersByEdges(const cv::Mat& g, std::vector<cv::Point2f>& corners, int bits) {
  if (corners.size() != 4) return false;
  std::array<cv::Point2d, 4> c;
  for (int i = 0; i < 4; ++i) c[i] = cv::Point2d(corners[i].x, corners[i].y);
  double perimeter = 0;
  for (int i = 0; i < 4; ++i) perimeter += cv::norm(c[(i + 1) % 4] - c[i]);
  const double cell = perimeter / 4 / bits;
  // Image-clockwise corners (y down) have their outward normal at (dir.y, -dir.x).
  double area = 0;
  for (int i = 0; i < 4; ++i) area += c[i].x * c[(i + 1) % 4].y - c[(i + 1) % 4].x * c[i].y;
  const double sign = area > 0 ? 1.0 : -1.0;
  const std::array<cv::Point2d, 4> start = c;
  for (int pass = 0; pass < 2; ++pass) {
    const double reach = pass == 0 ? std::min(2.5, 0.75 * cell) : std::min(1.5, 0.5 * cell);
    std::array<cv::Vec4f, 4> lines;
    for (int k = 0; k < 4; ++k) {
      const cv::Point2d a = c[k], b = c[(k + 1) % 4];
      const double len = cv::norm(b - a);
      if (len < 4) return false;
      const cv::Point2d dir = (b - a) / len;
      const cv::Point2d normal = cv::Point2d(dir.y, -dir.x) * sign;
      const int n = std::clamp(static_cast<int>(len), 6, 80);
      std::vector<cv::Point2f> pts;
      constexpr double kStep = 0.25;
      for (int i = 0; i < n; ++i) {
        const double t = 0.12 + 0.76 * (i + 0.5) / n;
        const cv::Point2d p = a + dir * (t * len);
        double sw = 0, swd = 0;
        float prev = Sample(g, p.x - normal.x * reach, p.y - normal.y * reach);
        bool inside = prev >= 0;
        for (double d = -reach + kStep; d <= reach + 1e-9 && inside; d += kStep) {
          const float v = Sample(g, p.x + normal.x * d, p.y + normal.y * d);
          if (v < 0) {
            inside = false;
            break;
          }
          const double grad = v - prev;
          if (grad > 0) {
            sw += grad;
            swd += grad * (d - kStep / 2);
          }
          prev = v;
        }
        if (!inside || sw < 20) continue;  // too weak an edge here
        const cv::Point2d e = p + normal * (swd / sw);
        pts.push_back(cv::Point2f(static_cast<float>(e.x), static_cast<float>(e.y)));
      }
      if (pts.size() < 4) return false;
      cv::fitLine(pts, lines[k], cv::DIST_HUBER, 0, 0.01, 0.01);
    }
    std::array<cv::Point2d, 4> next;
    for (int k = 0; k < 4; ++k) {
      // Corner k joins side k-1 (into it) and side k (out of it).
      const cv::Vec4f& l1 = lines[(k + 3) % 4];
      const cv::Vec4f& l2 = lines[k];
      const double det = l1[0] * (-l2[1]) - l1[1] * (-l2[0]);
      if (std::abs(det) < 1e-6) return false;
      const double dx = l2[2] - l1[2], dy = l2[3] - l1[3];
      const double s1 = (dx * (-l2[1]) - dy * (-l2[0])) / det;
      next[k] = cv::Point2d(l1[2] + s1 * l1[0], l1[3] + s1 * l1[1]);
      if (cv::norm(next[k] - start[k]) > 3.0) return false;
    }
    c = next;
  }
  for (int i = 0; i < 4; ++i) corners[i] = cv::Point2f(static_cast<float>(c[i].x), static_cast<float>(c[i].y));
  return true;
}

struct Locator::Impl {
  MarkersConfig config;
  std::optional<CameraIntrinsics> intrinsics;
  LocatorOptions options;
  cv::Ptr<cv::aruco::Dictionary> dictionary;
  // Two detection passes: the usual adaptive-threshold offset, and a high one that separates the
  // black border from mid-tone surroundings (a cylinder's marker nearly touches its cap's edge,
  // and the coloured side wall beyond would otherwise merge with the border's contour).
  cv::Ptr<cv::aruco::DetectorParameters> params;
  cv::Ptr<cv::aruco::DetectorParameters> params_high;
  cv::Mat k;  // 3x3
  cv::Mat d;  // 1xN or empty
};

Locator::Locator(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Locator::Locator(Locator&&) noexcept = default;
Locator& Locator::operator=(Locator&&) noexcept = default;
Locator::~Locator() = default;
const MarkersConfig& Locator::config() const { return impl_->config; }
const std::optional<CameraIntrinsics>& Locator::intrinsics() const { return impl_->intrinsics; }

StatusOr<Locator> Locator::Create(MarkersConfig config, std::optional<CameraIntrinsics> intrinsics,
                                  LocatorOptions options) {
  std::optional<int> dict = DictionaryIdByName(config.dictionary);
  if (!dict) {
    std::string names;
    for (const std::string& n : DictionaryNames()) names += (names.empty() ? "" : ", ") + n;
    return Status::InvalidArgument("unknown dictionary \"" + config.dictionary + "\"; valid: " +
                                   names);
  }
  if (config.references.size() < 3) {
    return Status::InvalidArgument("need at least 3 reference markers, got " +
                                   std::to_string(config.references.size()));
  }
  auto impl = std::make_unique<Impl>();
  if (intrinsics) {
    Status valid = ValidateIntrinsics(*intrinsics);
    if (!valid.ok()) return Status::InvalidArgument("intrinsics: " + valid.message());
    impl->k = (cv::Mat_<double>(3, 3) << intrinsics->fx, 0, intrinsics->cx, 0, intrinsics->fy,
               intrinsics->cy, 0, 0, 1);
    if (!intrinsics->distortion.empty()) impl->d = cv::Mat(intrinsics->distortion, true).reshape(1, 1);
  }
  impl->config = std::move(config);
  impl->intrinsics = std::move(intrinsics);
  impl->options = options;
  impl->dictionary = cv::aruco::getPredefinedDictionary(*dict);
  impl->params = cv::aruco::DetectorParameters::create();
  // Our own corner refinement follows (from the edges, see RefineCornersByEdges).
  impl->params->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  impl->params->adaptiveThreshWinSizeMin = 5;
  impl->params->adaptiveThreshWinSizeMax = 21;
  impl->params->adaptiveThreshWinSizeStep = 8;
  impl->params->minMarkerPerimeterRate = 0.02;
  // Small markers (block markers are ~3 px per cell): read the bits at 8 px per cell from each
  // cell's middle.
  impl->params->perspectiveRemovePixelPerCell = 8;
  impl->params->perspectiveRemoveIgnoredMarginPerCell = 0.3;
  impl->params_high = cv::aruco::DetectorParameters::create();
  *impl->params_high = *impl->params;
  impl->params_high->adaptiveThreshConstant = 30;
  return Locator(std::move(impl));
}

const LocatedMarker* Localization::Find(int id) const {
  for (const LocatedMarker& m : markers) {
    if (m.id == id) return &m;
  }
  return nullptr;
}

std::optional<Point2> Localization::ProjectToImage(double x, double y, double z) const {
  if (method == "pnp" && intrinsics) {
    cv::Matx33d r;
    cv::Rodrigues(cv::Vec3d(rvec[0], rvec[1], rvec[2]), r);
    const cv::Vec3d pc = r * cv::Vec3d(x, y, z) + cv::Vec3d(tvec[0], tvec[1], tvec[2]);
    if (pc[2] <= 1e-9) return std::nullopt;
    CameraIntrinsics k = *intrinsics;
    // ProjectPoint works from a CameraPose; project directly here instead.
    std::vector<cv::Point3d> obj = {cv::Point3d(x, y, z)};
    std::vector<cv::Point2d> img;
    cv::Mat km = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    cv::Mat dm = k.distortion.empty() ? cv::Mat() : cv::Mat(k.distortion, true).reshape(1, 1);
    cv::projectPoints(obj, cv::Vec3d(rvec[0], rvec[1], rvec[2]),
                      cv::Vec3d(tvec[0], tvec[1], tvec[2]), km, dm, img);
    return Point2{img[0].x, img[0].y};
  }
  const std::array<double, 9>& h = homography;
  const double w = h[6] * x + h[7] * y + h[8];
  if (std::abs(w) < 1e-12) return std::nullopt;
  return Point2{(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w};
}

StatusOr<Localization> Locator::Locate(const Image& image, const LocateOptions& options) const {
  const Impl& im = *impl_;
  if (image.empty()) return Status::InvalidArgument("the image is empty");
  if (im.intrinsics &&
      (image.width() != im.intrinsics->width || image.height() != im.intrinsics->height)) {
    return Status::InvalidArgument(
        "the image is " + std::to_string(image.width()) + "x" + std::to_string(image.height()) +
        " but the calibration is for " + std::to_string(im.intrinsics->width) + "x" +
        std::to_string(im.intrinsics->height));
  }
  cv::Mat gray;
  cv::cvtColor(AsMat(image), gray, cv::COLOR_BGR2GRAY);

  std::vector<std::vector<cv::Point2f>> corners, rejected;
  std::vector<int> ids;
  cv::aruco::detectMarkers(gray, im.dictionary, corners, ids, im.params, rejected);
  {
    std::vector<std::vector<cv::Point2f>> more;
    std::vector<int> more_ids;
    cv::aruco::detectMarkers(gray, im.dictionary, more, more_ids, im.params_high);
    auto centre = [](const std::vector<cv::Point2f>& c) {
      return (c[0] + c[1] + c[2] + c[3]) * 0.25f;
    };
    const std::size_t first = ids.size();
    for (std::size_t i = 0; i < more_ids.size(); ++i) {
      bool known = false;
      for (std::size_t j = 0; j < first && !known; ++j) {
        known = ids[j] == more_ids[i] && cv::norm(centre(corners[j]) - centre(more[i])) < 10;
      }
      if (!known) {
        ids.push_back(more_ids[i]);
        corners.push_back(more[i]);
      }
    }
  }

  Localization out;
  out.image_width = image.width();
  out.image_height = image.height();

  // Sub-pixel refinement from the marker's edges; where that fails (a weak or broken edge),
  // cornerSubPix with a window matched to the marker's cell size.
  const int bits = im.dictionary->markerSize + 2;
  for (std::vector<cv::Point2f>& c : corners) {
    if (!im.options.subpixel_refinement) break;
    if (internal::RefineCornersByEdges(gray, c, bits)) continue;
    double perimeter = 0;
    for (int i = 0; i < 4; ++i) perimeter += cv::norm(c[i] - c[(i + 1) % 4]);
    const double cell = perimeter / 4 / bits;
    const int win = std::clamp(static_cast<int>(std::lround(cell * 0.5)), 2, 6);
    cv::cornerSubPix(gray, c, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01));
  }

  // References: distinct ids only (an id seen twice is ambiguous and not used).
  std::map<int, int> count_by_id;
  for (int id : ids) ++count_by_id[id];
  std::vector<int> ref_seen;
  std::vector<cv::Point3d> obj;
  std::vector<cv::Point2d> img;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const ReferenceMarker* ref = im.config.FindReference(ids[i]);
    if (ref == nullptr) continue;
    if (count_by_id[ids[i]] > 1) continue;
    ref_seen.push_back(ids[i]);
    std::array<cv::Point3d, 4> tc =
        internal::MarkerTableCorners(ref->x, ref->y, ref->side, ref->heading_deg, 0);
    for (int j = 0; j < 4; ++j) {
      obj.push_back(tc[j]);
      img.push_back(cv::Point2d(corners[i][j].x, corners[i][j].y));
    }
  }
  for (const auto& [id, n] : count_by_id) {
    if (n > 1 && im.config.FindReference(id) != nullptr) {
      out.dropped.push_back("reference id " + std::to_string(id) + ": seen " + std::to_string(n) +
                            " times, not used");
    }
  }
  std::vector<int> ref_order = ref_seen;  // the order of the groups of 4 in obj/img
  std::sort(ref_seen.begin(), ref_seen.end());
  out.references_seen = static_cast<int>(ref_seen.size());
  if (ref_seen.size() < 3) {
    return Status::FailedPrecondition(
        "only " + std::to_string(ref_seen.size()) + " of " +
        std::to_string(im.config.references.size()) + " reference markers seen" +
        (ref_seen.empty() ? std::string() : " (ids " + IdList(ref_seen) + ")") +
        "; need at least 3");
  }

  // An occluded or misread reference (a tall stack leaning into its quiet zone, a bumped marker)
  // must not spoil the camera: with 4 or more, each reference is held out in turn and the others
  // fitted (a pose when calibrated, else a homography); the one whose absence leaves the best fit
  // is dropped if that fit predicts it far off (over 1 px and 4x the fit's own error).
  while (ref_order.size() >= 4) {
    std::vector<cv::Point2d> seen;  // normalized (calibrated) or pixels
    double scale = 1;
    if (im.intrinsics) {
      cv::undistortPoints(img, seen, im.k, im.d);
      scale = im.intrinsics->fx;
    } else {
      seen = img;
    }
    double worst_err = 0, worst_fit = 1e300;
    std::size_t worst = 0;
    for (std::size_t g = 0; g < ref_order.size(); ++g) {
      std::vector<cv::Point3d> o;
      std::vector<cv::Point2d> p;
      for (std::size_t i = 0; i < obj.size(); ++i) {
        if (i / 4 != g) {
          o.push_back(obj[i]);
          p.push_back(seen[i]);
        }
      }
      std::vector<cv::Point3d> all3 = obj;
      std::vector<cv::Point2d> pred;
      if (im.intrinsics) {
        cv::Mat rv, tv;
        if (!cv::solvePnP(o, p, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rv, tv, false,
                          cv::SOLVEPNP_IPPE)) {
          continue;
        }
        cv::projectPoints(all3, rv, tv, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), pred);
      } else {
        std::vector<cv::Point2d> t2;
        for (const cv::Point3d& q : o) t2.push_back(cv::Point2d(q.x, q.y));
        cv::Mat hm = cv::findHomography(t2, p, 0);
        if (hm.empty()) continue;
        const cv::Matx33d h(hm);
        for (const cv::Point3d& q : all3) {
          const cv::Vec3d r = h * cv::Vec3d(q.x, q.y, 1);
          pred.push_back(cv::Point2d(r[0] / r[2], r[1] / r[2]));
        }
      }
      double held = 0, fit = 0;
      for (std::size_t i = 0; i < obj.size(); ++i) {
        const double e = cv::norm(pred[i] - seen[i]) * scale;
        (i / 4 == g ? held : fit) += e * e;
      }
      held = std::sqrt(held / 4);
      fit = std::sqrt(fit / (obj.size() - 4));
      // The reference whose absence leaves the best-fitting rest is the suspect.
      if (fit < worst_fit) {
        worst_err = held;
        worst_fit = fit;
        worst = g;
      }
    }
    if (worst_err <= std::max(1.0, 4 * worst_fit)) break;
    out.dropped.push_back("reference id " + std::to_string(ref_order[worst]) +
                          ": fits the other references badly (" + std::to_string(worst_err) +
                          " px off), not used (moved or occluded?)");
    const long w = static_cast<long>(worst);
    obj.erase(obj.begin() + w * 4, obj.begin() + w * 4 + 4);
    img.erase(img.begin() + w * 4, img.begin() + w * 4 + 4);
    ref_order.erase(ref_order.begin() + w);
  }
  out.references_used = ref_order;
  std::sort(out.references_used.begin(), out.references_used.end());

  // The mapping from a marker's detected corners to table points on the plane z.
  std::vector<cv::Point2d> all_img;  // every detected corner, for one undistortion call
  for (const auto& c : corners) {
    for (const cv::Point2f& p : c) all_img.push_back(cv::Point2d(p.x, p.y));
  }
  std::vector<cv::Point2d> all_norm;  // normalized camera coordinates (pnp)
  cv::Matx33d r_tc;                    // camera -> table rotation (pnp)
  cv::Vec3d cam;                       // camera centre, table frame (pnp)
  cv::Matx33d h_it;                    // image -> table homography (homography mode)

  if (im.intrinsics) {
    out.method = "pnp";
    out.intrinsics = im.intrinsics;
    std::vector<cv::Point2d> ref_norm;
    cv::undistortPoints(img, ref_norm, im.k, im.d);
    cv::undistortPoints(all_img, all_norm, im.k, im.d);
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat eye = cv::Mat::eye(3, 3, CV_64F);
    cv::Mat errs;
    cv::solvePnPGeneric(obj, ref_norm, eye, cv::Mat(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE,
                        cv::noArray(), cv::noArray(), errs);
    std::vector<double> errors_px;
    errs.convertTo(errs, CV_64F);
    for (int i = 0; i < static_cast<int>(errs.total()); ++i) {
      errors_px.push_back(errs.at<double>(i) * im.intrinsics->fx);  // normalized -> px
    }
    double max_z = 0;
    for (const HeightRule& h : im.config.heights) max_z = std::max(max_z, h.z);
    internal::PoseChoice choice = internal::ChoosePlanarPose(rvecs, tvecs, errors_px, obj, 0.0);
    if (choice.index < 0) {
      return Status::FailedPrecondition(
          "flip guard: no camera pose above the table fits the reference markers (" +
          choice.rejected_reasons +
          "); the configured reference positions may be mirrored relative to the image");
    }
    cv::Mat rv = rvecs[choice.index].clone(), tv = tvecs[choice.index].clone();
    cv::solvePnPRefineLM(obj, ref_norm, eye, cv::Mat(), rv, tv);
    // Re-check after refinement (LM cannot cross the table plane, but be sure).
    {
      std::vector<cv::Mat> rr = {rv}, tt = {tv};
      if (internal::ChoosePlanarPose(rr, tt, {}, obj, 0.0).index != 0) {
        return Status::FailedPrecondition("flip guard: the refined camera pose is below the table");
      }
    }
    std::vector<cv::Point2d> proj;
    cv::projectPoints(obj, rv, tv, im.k, im.d, proj);
    double sum = 0;
    for (std::size_t i = 0; i < img.size(); ++i) {
      const double e = cv::norm(proj[i] - img[i]);
      sum += e * e;
    }
    out.reference_rms_px = std::sqrt(sum / img.size());
    cv::Matx33d r;
    cv::Rodrigues(rv, r);
    const cv::Vec3d t(tv.at<double>(0), tv.at<double>(1), tv.at<double>(2));
    r_tc = r.t();
    cam = -(r_tc * t);
    out.camera_position = std::array<double, 3>{cam[0], cam[1], cam[2]};
    for (int i = 0; i < 3; ++i) {
      out.rvec[i] = rv.at<double>(i);
      out.tvec[i] = tv.at<double>(i);
    }
    if (cam[2] <= max_z) {
      return Status::FailedPrecondition("the camera (z = " + std::to_string(cam[2]) +
                                        " m) is not above the highest marker plane (" +
                                        std::to_string(max_z) + " m)");
    }
  } else {
    out.method = "homography";
    std::vector<cv::Point2d> table_pts;
    for (const cv::Point3d& p : obj) table_pts.push_back(cv::Point2d(p.x, p.y));
    cv::Mat h = cv::findHomography(img, table_pts, 0);
    if (h.empty()) return Status::FailedPrecondition("the reference corners give no homography");
    h_it = cv::Matx33d(h);
    cv::Matx33d h_ti = h_it.inv();
    for (int i = 0; i < 9; ++i) out.homography[i] = h_ti.val[i] / h_ti.val[8];
    // Flip guard: seen from above, the image (y down) and the table (y up) have opposite
    // handedness, so the mapping's Jacobian must reverse orientation.
    const cv::Point2d centre(image.width() / 2.0, image.height() / 2.0);
    auto map = [&](cv::Point2d p) {
      const cv::Vec3d q = h_it * cv::Vec3d(p.x, p.y, 1);
      return cv::Point2d(q[0] / q[2], q[1] / q[2]);
    };
    const cv::Point2d o = map(centre), ex = map(centre + cv::Point2d(1, 0)),
                      ey = map(centre + cv::Point2d(0, 1));
    const double det = (ex.x - o.x) * (ey.y - o.y) - (ex.y - o.y) * (ey.x - o.x);
    if (det >= 0) {
      return Status::FailedPrecondition(
          "flip guard: the reference markers map the image onto the table mirrored; the "
          "configured reference positions may be mirrored relative to the image");
    }
    double sum = 0;
    for (std::size_t i = 0; i < img.size(); ++i) {
      auto p = out.ProjectToImage(obj[i].x, obj[i].y);
      const double e = p ? std::hypot(p->x - img[i].x, p->y - img[i].y) : 1e9;
      sum += e * e;
    }
    out.reference_rms_px = std::sqrt(sum / img.size());
  }
  if (out.reference_rms_px > im.options.max_reference_rms_px) {
    return Status::FailedPrecondition(
        "the reference markers do not fit one camera: reprojection RMS " +
        std::to_string(out.reference_rms_px) + " px > " +
        std::to_string(im.options.max_reference_rms_px) + " px (ids " + IdList(out.references_used) + ")");
  }

  for (std::size_t i = 0; i < ids.size(); ++i) {
    const int id = ids[i];
    const ReferenceMarker* ref = im.config.FindReference(id);
    LocatedMarker m;
    m.id = id;
    m.reference = ref != nullptr;
    auto over = options.height_by_id.find(id);
    m.z = m.reference ? 0.0 : (over != options.height_by_id.end() ? over->second
                                                                  : im.config.HeightFor(id));
    std::array<cv::Point2d, 4> tp;
    bool ok = true;
    for (int j = 0; j < 4; ++j) {
      m.image_corners[j] = Point2{corners[i][j].x, corners[i][j].y};
      if (out.method == "pnp") {
        const cv::Point2d n = all_norm[i * 4 + j];
        const cv::Vec3d d = r_tc * cv::Vec3d(n.x, n.y, 1.0);
        const double s = (m.z - cam[2]) / d[2];
        if (!(s > 0) || !std::isfinite(s)) {
          ok = false;
          break;
        }
        const cv::Vec3d p = cam + s * d;
        tp[j] = cv::Point2d(p[0], p[1]);
      } else {
        const cv::Vec3d q = h_it * cv::Vec3d(corners[i][j].x, corners[i][j].y, 1);
        tp[j] = cv::Point2d(q[0] / q[2], q[1] / q[2]);
      }
    }
    if (!ok) {
      out.dropped.push_back("id " + std::to_string(id) + ": its rays miss the plane z = " +
                            std::to_string(m.z));
      continue;
    }
    if (out.method == "homography") m.z = 0;
    // Flip guard per marker: a marker lying face up, seen from above, has its corners 0..3
    // clockwise in the table frame.
    if (SignedArea(tp) >= 0) {
      out.dropped.push_back("id " + std::to_string(id) +
                            ": face turned away from the camera (corners counterclockwise)");
      continue;
    }
    const cv::Point2d c = (tp[0] + tp[1] + tp[2] + tp[3]) * 0.25;
    const cv::Point2d up = ((tp[0] + tp[1]) - (tp[2] + tp[3])) * 0.5;
    const cv::Point2d right = ((tp[1] + tp[2]) - (tp[0] + tp[3])) * 0.5;
    const cv::Point2d dir = up + cv::Point2d(-right.y, right.x);
    m.x = c.x;
    m.y = c.y;
    m.heading_deg = NormalizeDeg(std::atan2(dir.y, dir.x) * 180.0 / M_PI);
    m.side_m = (cv::norm(tp[1] - tp[0]) + cv::norm(tp[2] - tp[1]) + cv::norm(tp[3] - tp[2]) +
                cv::norm(tp[0] - tp[3])) / 4;
    if (auto pc = out.ProjectToImage(c.x, c.y, m.z)) m.image_centre = *pc;
    if (m.reference && count_by_id[id] == 1) {
      std::array<cv::Point3d, 4> tc =
          internal::MarkerTableCorners(ref->x, ref->y, ref->side, ref->heading_deg, 0);
      double sum = 0;
      for (int j = 0; j < 4; ++j) {
        auto p = out.ProjectToImage(tc[j].x, tc[j].y, 0);
        const double e = p ? std::hypot(p->x - corners[i][j].x, p->y - corners[i][j].y) : 1e9;
        sum += e * e;
      }
      m.reprojection_error_px = std::sqrt(sum / 4);
    }
    out.markers.push_back(m);
  }
  std::stable_sort(out.markers.begin(), out.markers.end(),
                   [](const LocatedMarker& a, const LocatedMarker& b) { return a.id < b.id; });
  return out;
}

}  // namespace robotteam::vision
