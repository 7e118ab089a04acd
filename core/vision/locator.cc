// Marker localization (see locator.h for the method). The only translation unit that includes
// the aruco and calib3d headers for detection.
#include "core/vision/locator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "core/vision/internal/locate_stages.h"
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

// The line through `pts` minimising the Huber loss of the perpendicular distances (c = 1.345 px,
// cv::fitLine's DIST_HUBER default), by iteratively reweighted total least squares from the plain
// fit. Same estimator as cv::fitLine(DIST_HUBER), at a fraction of the time (fitLine restarts its
// iterations many times; it took 80 % of the corner refinement). {x0, y0} on the line, {dx, dy}
// its unit direction, as fitLine's Vec4f.
cv::Vec4d FitLineHuber(const std::vector<cv::Point2d>& pts) {
  constexpr double kC = 1.345;
  std::vector<double> w(pts.size(), 1.0);
  cv::Vec4d line(1, 0, 0, 0);
  for (int iter = 0; iter < 12; ++iter) {
    double sw = 0, sx = 0, sy = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      sw += w[i];
      sx += w[i] * pts[i].x;
      sy += w[i] * pts[i].y;
    }
    const double mx = sx / sw, my = sy / sw;
    double sxx = 0, syy = 0, sxy = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double dx = pts[i].x - mx, dy = pts[i].y - my;
      sxx += w[i] * dx * dx;
      syy += w[i] * dy * dy;
      sxy += w[i] * dx * dy;
    }
    const double angle = 0.5 * std::atan2(2 * sxy, sxx - syy);
    const cv::Vec4d next(std::cos(angle), std::sin(angle), mx, my);
    const bool settled = iter > 0 && std::abs(next[0] * line[1] - next[1] * line[0]) < 1e-6 &&
                         std::abs((next[2] - line[2]) * next[1] - (next[3] - line[3]) * next[0]) <
                             1e-5;
    line = next;
    if (settled) break;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const double d = std::abs((pts[i].x - mx) * line[1] - (pts[i].y - my) * line[0]);
      w[i] = d <= kC ? 1.0 : kC / d;
    }
  }
  return line;
}

}  // namespace

double internal::AngleDiffDeg(double a, double b) {
  double d = std::fmod(std::abs(a - b), 360.0);
  return d > 180 ? 360 - d : d;
}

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
    std::array<cv::Vec4d, 4> lines;
    for (int k = 0; k < 4; ++k) {
      const cv::Point2d a = c[k], b = c[(k + 1) % 4];
      const double len = cv::norm(b - a);
      if (len < 4) return false;
      const cv::Point2d dir = (b - a) / len;
      const cv::Point2d normal = cv::Point2d(dir.y, -dir.x) * sign;
      const int n = std::clamp(static_cast<int>(len), 6, 80);
      std::vector<cv::Point2d> pts;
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
        pts.push_back(e);
      }
      if (pts.size() < 4) return false;
      lines[k] = FitLineHuber(pts);
    }
    std::array<cv::Point2d, 4> next;
    for (int k = 0; k < 4; ++k) {
      // Corner k joins side k-1 (into it) and side k (out of it).
      const cv::Vec4d& l1 = lines[(k + 3) % 4];
      const cv::Vec4d& l2 = lines[k];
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

// ---- The stages (internal/locate_stages.h) ----

namespace {

cv::Point2d Apply(const cv::Matx33d& h, const cv::Point2d& p) {
  const cv::Vec3d q = h * cv::Vec3d(p.x, p.y, 1);
  return cv::Point2d(q[0] / q[2], q[1] / q[2]);
}

// A square's centre in a perspective image: where its diagonals meet.
cv::Point2d DiagonalsMeet(const std::array<cv::Point2d, 4>& p) {
  const cv::Point2d d1 = p[2] - p[0], d2 = p[3] - p[1], w = p[1] - p[0];
  const double den = d1.x * d2.y - d1.y * d2.x;
  if (std::abs(den) < 1e-18) return (p[0] + p[1] + p[2] + p[3]) * 0.25;
  return p[0] + d1 * ((w.x * d2.y - w.y * d2.x) / den);
}

std::string Deg(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", v);
  return buf;
}

std::string IdsOf(const std::vector<internal::ReferenceObservation>& refs) {
  std::vector<int> ids;
  for (const internal::ReferenceObservation& r : refs) ids.push_back(r.id);
  std::sort(ids.begin(), ids.end());
  return IdList(ids);
}

}  // namespace

internal::Detector internal::MakeDetector(int dictionary_id) {
  Detector d;
  d.dictionary = cv::aruco::getPredefinedDictionary(dictionary_id);
  d.bits = d.dictionary->markerSize + 2;
  cv::Ptr<cv::aruco::DetectorParameters> p = cv::aruco::DetectorParameters::create();
  // Our own corner refinement follows (from the edges, see RefineCornersByEdges).
  p->cornerRefinementMethod = cv::aruco::CORNER_REFINE_NONE;
  p->adaptiveThreshWinSizeMin = 5;
  p->adaptiveThreshWinSizeMax = 21;
  p->adaptiveThreshWinSizeStep = 8;
  p->minMarkerPerimeterRate = 0.02;
  // Small markers (block markers are ~3 px per cell): read the bits at 8 px per cell from each
  // cell's middle.
  p->perspectiveRemovePixelPerCell = 8;
  p->perspectiveRemoveIgnoredMarginPerCell = 0.3;
  // A second pass with a high adaptive-threshold offset separates the black border from mid-tone
  // surroundings (a cylinder's marker nearly touches its cap's edge, and the coloured side wall
  // beyond would otherwise merge with the border's contour). Its windows 5 and 13 px only: the
  // 21 px window found nothing the others missed (100 % found at blur 0.6 either way, 99.80 %
  // instead of 99.69 % with 0.75x markers; vision_benchmark level scenes), and each window costs
  // ~1.3 ms of a sharp frame's ~10.
  cv::Ptr<cv::aruco::DetectorParameters> high = cv::aruco::DetectorParameters::create();
  *high = *p;
  high->adaptiveThreshConstant = 30;
  high->adaptiveThreshWinSizeMax = 13;
  d.passes = {p, high};
  // On the sharpened image the usual offset (7) finds mostly amplified noise, slowly. Offsets 30
  // and 60, then 45 on strongly blurred frames only, find 90.7 % of the markers at blur sigma
  // 2 px (blocks 76.2 %) against 89.5 % with 30 and 60 alone, none false; run at every blur,
  // offset 45 misread ids at sigma 1.0. Offsets 70 and 80 found more still (up to 94.5 % at 2 px)
  // but read ids that are not there; so did a wider bit margin (0.4 of a cell).
  auto sharp = [&](double offset) {
    cv::Ptr<cv::aruco::DetectorParameters> q = cv::aruco::DetectorParameters::create();
    *q = *p;
    q->adaptiveThreshConstant = offset;
    return q;
  };
  d.sharpened_passes = {sharp(30), sharp(60)};
  d.strong_blur_passes = {sharp(45)};
  return d;
}

double internal::EstimateBlurSigma(const cv::Mat& gray, const Detections& detections) {
  // The four largest markers: their sides are long and their quiet zones wide.
  std::vector<std::pair<double, std::size_t>> by_size;
  for (std::size_t i = 0; i < detections.corners.size(); ++i) {
    const auto& c = detections.corners[i];
    by_size.push_back({cv::norm(c[2] - c[0]) + cv::norm(c[3] - c[1]), i});
  }
  if (by_size.empty()) return -1;
  std::sort(by_size.rbegin(), by_size.rend());
  std::vector<double> spreads;
  for (std::size_t n = 0; n < by_size.size() && n < 4; ++n) {
    const auto& c = detections.corners[by_size[n].second];
    double area = 0;
    for (int i = 0; i < 4; ++i) area += c[i].x * c[(i + 1) % 4].y - c[(i + 1) % 4].x * c[i].y;
    const double sign = area > 0 ? 1.0 : -1.0;
    for (int k = 0; k < 4; ++k) {
      const cv::Point2d a(c[k].x, c[k].y), b(c[(k + 1) % 4].x, c[(k + 1) % 4].y);
      const double len = cv::norm(b - a);
      if (len < 12) continue;
      const cv::Point2d dir = (b - a) / len;
      const cv::Point2d normal = cv::Point2d(dir.y, -dir.x) * sign;  // outward
      const double reach = std::min(4.0, len / 8);
      for (int i = 0; i < 8; ++i) {
        const cv::Point2d p = a + dir * (len * (0.2 + 0.6 * (i + 0.5) / 8));
        constexpr double kStep = 0.25;
        double sw = 0, swd = 0, swdd = 0;
        float prev = Sample(gray, p.x - normal.x * reach, p.y - normal.y * reach);
        bool inside = prev >= 0;
        for (double d = -reach + kStep; d <= reach + 1e-9 && inside; d += kStep) {
          const float v = Sample(gray, p.x + normal.x * d, p.y + normal.y * d);
          if (v < 0) inside = false;
          const double grad = v - prev;
          if (grad > 0) {
            sw += grad;
            swd += grad * (d - kStep / 2);
            swdd += grad * (d - kStep / 2) * (d - kStep / 2);
          }
          prev = v;
        }
        if (!inside || sw < 30) continue;
        const double mean = swd / sw;
        spreads.push_back(swdd / sw - mean * mean);
      }
    }
  }
  if (spreads.empty()) return -1;
  std::nth_element(spreads.begin(), spreads.begin() + spreads.size() / 2, spreads.end());
  // A sharp antialiased edge sampled bilinearly spreads by about 0.45 px by itself.
  return std::sqrt(std::max(0.0, spreads[spreads.size() / 2] - 0.2));
}

cv::Mat internal::SharpenForDetection(const cv::Mat& gray) {
  auto unsharp = [](const cv::Mat& in, double sigma, double amount) {
    cv::Mat blurred, out;
    cv::GaussianBlur(in, blurred, cv::Size(0, 0), sigma);
    cv::addWeighted(in, 1 + amount, blurred, -amount, 0, out);
    return out;
  };
  return unsharp(unsharp(gray, 2.0, 4.0), 1.5, 2.0);
}

internal::Detections internal::DetectMarkers(const cv::Mat& gray, const Detector& detector) {
  Detections out;
  auto centre = [](const std::vector<cv::Point2f>& c) {
    return (c[0] + c[1] + c[2] + c[3]) * 0.25f;
  };
  auto run = [&](const cv::Mat& image, const cv::Ptr<cv::aruco::DetectorParameters>& params) {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(image, detector.dictionary, corners, ids, params);
    const std::size_t first = out.ids.size();
    for (std::size_t i = 0; i < ids.size(); ++i) {
      bool known = false;
      for (std::size_t j = 0; j < first && !known; ++j) {
        known = out.ids[j] == ids[i] && cv::norm(centre(out.corners[j]) - centre(corners[i])) < 10;
      }
      if (!known) {
        out.ids.push_back(ids[i]);
        out.corners.push_back(corners[i]);
      }
    }
  };
  for (const auto& params : detector.passes) run(gray, params);
  const double blur = EstimateBlurSigma(gray, out);
  if (!detector.sharpened_passes.empty() &&
      blur >= kSharpenAboveBlurSigma - (out.ids.empty() ? 1e9 : 0)) {
    const cv::Mat sharp = SharpenForDetection(gray);
    for (const auto& params : detector.sharpened_passes) run(sharp, params);
    if (blur >= kStrongBlurSigma) {
      for (const auto& params : detector.strong_blur_passes) run(sharp, params);
    }
  }
  // Markers never nest: a quad around another detected marker's corners is a false read.
  std::vector<bool> encloses(out.ids.size(), false);
  for (std::size_t i = 0; i < out.ids.size(); ++i) {
    for (std::size_t j = 0; j < out.ids.size() && !encloses[i]; ++j) {
      if (i == j) continue;
      bool all_inside = true;
      for (const cv::Point2f& p : out.corners[j]) {
        all_inside = all_inside && cv::pointPolygonTest(out.corners[i], p, false) > 0;
      }
      encloses[i] = all_inside;
    }
  }
  Detections kept;
  for (std::size_t i = 0; i < out.ids.size(); ++i) {
    if (encloses[i]) continue;
    kept.ids.push_back(out.ids[i]);
    kept.corners.push_back(std::move(out.corners[i]));
  }
  return kept;
}

void internal::RefineCorners(const cv::Mat& gray, int bits, Detections* detections) {
  for (std::vector<cv::Point2f>& c : detections->corners) {
    if (RefineCornersByEdges(gray, c, bits)) continue;
    double perimeter = 0;
    for (int i = 0; i < 4; ++i) perimeter += cv::norm(c[i] - c[(i + 1) % 4]);
    const double cell = perimeter / 4 / bits;
    const int win = std::clamp(static_cast<int>(std::lround(cell * 0.5)), 2, 6);
    cv::cornerSubPix(gray, c, cv::Size(win, win), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01));
  }
}

StatusOr<std::vector<internal::ReferenceObservation>> internal::SelectReferences(
    const Detections& detections, const MarkersConfig& config, std::vector<std::string>* dropped) {
  std::map<int, int> count_by_id;
  for (int id : detections.ids) ++count_by_id[id];
  std::vector<ReferenceObservation> out;
  for (std::size_t i = 0; i < detections.ids.size(); ++i) {
    const ReferenceMarker* ref = config.FindReference(detections.ids[i]);
    if (ref == nullptr || count_by_id[detections.ids[i]] > 1) continue;
    ReferenceObservation o;
    o.id = detections.ids[i];
    o.detection = i;
    o.config = ref;
    for (int j = 0; j < 4; ++j) {
      o.pixels[j] = cv::Point2d(detections.corners[i][j].x, detections.corners[i][j].y);
    }
    o.points = o.pixels;
    out.push_back(o);
  }
  for (const auto& [id, n] : count_by_id) {
    if (n > 1 && config.FindReference(id) != nullptr) {
      dropped->push_back("reference id " + std::to_string(id) + ": seen " + std::to_string(n) +
                         " times, not used");
    }
  }
  if (out.size() < 3) {
    return Status::FailedPrecondition(
        "only " + std::to_string(out.size()) + " of " + std::to_string(config.references.size()) +
        " reference markers seen" + (out.empty() ? std::string() : " (ids " + IdsOf(out) + ")") +
        "; need at least 3");
  }
  return out;
}

std::vector<cv::Point3d> internal::ReferenceTableCorners(
    const std::vector<ReferenceObservation>& refs, const std::vector<double>& heading_deg) {
  std::vector<cv::Point3d> out;
  for (std::size_t i = 0; i < refs.size(); ++i) {
    const ReferenceMarker& r = *refs[i].config;
    for (const cv::Point3d& p : MarkerTableCorners(r.x, r.y, r.side, heading_deg[i], 0)) {
      out.push_back(p);
    }
  }
  return out;
}

StatusOr<internal::ReferenceOrientation> internal::OrientReferences(
    const std::vector<ReferenceObservation>& refs, double warn_deg) {
  const std::size_t n = refs.size();
  if (n < 3) {
    return Status::FailedPrecondition("need at least 3 references to orient them, got " +
                                      std::to_string(n));
  }
  std::vector<cv::Point2d> table_centres, image_centres;
  for (const ReferenceObservation& r : refs) {
    table_centres.push_back(cv::Point2d(r.config->x, r.config->y));
    image_centres.push_back(DiagonalsMeet(r.points));
  }
  const Status no_fit = Status::FailedPrecondition(
      "the reference markers' centres (ids " + IdsOf(refs) + ") give no mapping onto the table");
  cv::Matx33d h;  // table -> working space
  if (n >= 4) {
    cv::Mat m = cv::findHomography(table_centres, image_centres, 0);
    if (m.empty()) return no_fit;
    h = cv::Matx33d(m);
  } else {
    cv::Point2f a[3], b[3];
    for (int i = 0; i < 3; ++i) {
      a[i] = cv::Point2f(static_cast<float>(table_centres[i].x),
                         static_cast<float>(table_centres[i].y));
      b[i] = cv::Point2f(static_cast<float>(image_centres[i].x),
                         static_cast<float>(image_centres[i].y));
    }
    cv::Mat m = cv::getAffineTransform(a, b);
    h = cv::Matx33d(m.at<double>(0, 0), m.at<double>(0, 1), m.at<double>(0, 2), m.at<double>(1, 0),
                    m.at<double>(1, 1), m.at<double>(1, 2), 0, 0, 1);
  }
  if (!(std::abs(cv::determinant(h)) > 0) || !std::isfinite(cv::determinant(h))) return no_fit;

  ReferenceOrientation out;
  out.heading_deg.assign(n, 90.0);
  for (int iter = 0; iter < 12; ++iter) {
    const cv::Matx33d inv = h.inv();
    std::size_t mirrored = 0;
    double change = 0;
    for (std::size_t i = 0; i < n; ++i) {
      std::array<cv::Point2d, 4> q;
      cv::Point2d mean(0, 0);
      for (int j = 0; j < 4; ++j) {
        q[j] = Apply(inv, refs[i].points[j]);
        mean += q[j] * 0.25;
      }
      if (SignedArea(q) >= 0) ++mirrored;
      // The rotation that best aligns the square printed at heading 90 with the mapped corners.
      const double s = refs[i].config->side / 2;
      const cv::Point2d u[4] = {{-s, s}, {s, s}, {s, -s}, {-s, -s}};
      double cross = 0, dot = 0;
      for (int j = 0; j < 4; ++j) {
        const cv::Point2d d = q[j] - mean;
        cross += u[j].x * d.y - u[j].y * d.x;
        dot += u[j].x * d.x + u[j].y * d.y;
      }
      const double heading = NormalizeDeg(90.0 + std::atan2(cross, dot) * 180.0 / M_PI);
      change = std::max(change, internal::AngleDiffDeg(heading, out.heading_deg[i]));
      out.heading_deg[i] = heading;
    }
    if (2 * mirrored > n) {
      return Status::FailedPrecondition(
          "flip guard: the reference markers map the image onto the table mirrored; the "
          "configured reference positions may be mirrored relative to the image");
    }
    out.iterations = iter + 1;
    if (iter > 0 && change < 1e-4) break;
    const std::vector<cv::Point3d> tc = ReferenceTableCorners(refs, out.heading_deg);
    std::vector<cv::Point2d> t2, p2;
    for (std::size_t i = 0; i < tc.size(); ++i) {
      t2.push_back(cv::Point2d(tc[i].x, tc[i].y));
      p2.push_back(refs[i / 4].points[i % 4]);
    }
    cv::Mat m = cv::findHomography(t2, p2, 0);
    if (m.empty()) return no_fit;
    h = cv::Matx33d(m);
  }
  out.table_to_points = h;
  for (std::size_t i = 0; i < n; ++i) {
    const std::optional<double>& given = refs[i].config->heading_deg;
    if (!given) continue;
    const double file = NormalizeDeg(*given);
    if (internal::AngleDiffDeg(file, out.heading_deg[i]) > warn_deg) {
      out.warnings.push_back("reference id " + std::to_string(refs[i].id) +
                             ": the markers file gives heading_deg " + Deg(file) +
                             " but the image shows " + Deg(out.heading_deg[i]) +
                             "; the image's is used");
    }
  }
  return out;
}

cv::Point2d internal::RadialUndistortion::Undistort(const cv::Point2d& p) const {
  const cv::Point2d d = p - centre;
  const double r2 = (d.x * d.x + d.y * d.y) / (scale * scale);
  return centre + d * (1 + k1 * r2 + k2 * r2 * r2);
}

cv::Point2d internal::RadialUndistortion::Distort(const cv::Point2d& u) const {
  // Solve rd (1 + k1 rd^2 + k2 rd^4) = ru along the ray (radii in units of `scale`).
  const cv::Point2d d = u - centre;
  const double ru = std::hypot(d.x, d.y) / scale;
  if (ru < 1e-12) return u;
  double rd = ru;
  for (int i = 0; i < 20; ++i) {
    const double f = rd * (1 + k1 * rd * rd + k2 * rd * rd * rd * rd) - ru;
    const double df = 1 + 3 * k1 * rd * rd + 5 * k2 * rd * rd * rd * rd;
    if (std::abs(df) < 1e-9) break;
    const double step = f / df;
    rd -= step;
    if (std::abs(step) < 1e-12) break;
  }
  return centre + d * (rd / ru);
}

internal::DistortionEstimate internal::EstimateRadialDistortion(
    const Detections& detections, const std::vector<ReferenceObservation>& refs,
    cv::Size image_size) {
  DistortionEstimate est;
  est.model.centre = cv::Point2d((image_size.width - 1) / 2.0, (image_size.height - 1) / 2.0);
  est.model.scale = std::hypot(image_size.width, image_size.height) / 2;
  std::vector<bool> is_ref(detections.ids.size(), false);
  for (const ReferenceObservation& r : refs) is_ref[r.detection] = true;
  std::vector<std::size_t> squares;  // other markers big enough to show their shape
  for (std::size_t i = 0; i < detections.ids.size(); ++i) {
    if (is_ref[i]) continue;
    const auto& c = detections.corners[i];
    double shortest = 1e9;
    for (int j = 0; j < 4; ++j) {
      shortest = std::min(shortest, static_cast<double>(cv::norm(c[(j + 1) % 4] - c[j])));
    }
    if (shortest >= 12) squares.push_back(i);
  }
  est.markers_used = static_cast<int>(refs.size() + squares.size());
  const cv::Point2d unit[4] = {{-1, 1}, {1, 1}, {1, -1}, {-1, -1}};
  // Residuals (px) for a model: the references' corners against the homography's prediction,
  // every other marker's corners against the best square (similarity) after mapping.
  auto residuals = [&](const RadialUndistortion& m, std::vector<double>* r) {
    r->clear();
    std::vector<ReferenceObservation> u = refs;
    for (ReferenceObservation& o : u) {
      for (cv::Point2d& p : o.points) p = m.Undistort(p);
    }
    StatusOr<ReferenceOrientation> o = OrientReferences(u);
    if (!o.ok()) return false;
    const cv::Matx33d h = o->table_to_points;
    const std::vector<cv::Point3d> tc = ReferenceTableCorners(u, o->heading_deg);
    for (std::size_t i = 0; i < tc.size(); ++i) {
      const cv::Point2d e = Apply(h, cv::Point2d(tc[i].x, tc[i].y)) - u[i / 4].points[i % 4];
      r->push_back(e.x);
      r->push_back(e.y);
    }
    const cv::Matx33d inv = h.inv();
    for (std::size_t i : squares) {
      std::array<cv::Point2d, 4> q;
      cv::Point2d mean(0, 0);
      double side_px = 0;
      for (int j = 0; j < 4; ++j) {
        const cv::Point2d a(detections.corners[i][j].x, detections.corners[i][j].y);
        const cv::Point2d b(detections.corners[i][(j + 1) % 4].x,
                            detections.corners[i][(j + 1) % 4].y);
        side_px += cv::norm(m.Undistort(b) - m.Undistort(a)) / 4;
        q[j] = Apply(inv, m.Undistort(a));
        mean += q[j] * 0.25;
      }
      double dot = 0, cross = 0;
      for (int j = 0; j < 4; ++j) {
        const cv::Point2d d = q[j] - mean;
        dot += unit[j].x * d.x + unit[j].y * d.y;
        cross += unit[j].x * d.y - unit[j].y * d.x;
      }
      const double a = dot / 8, b = cross / 8;  // the square: a * unit + b * perp(unit)
      const double side_table = 2 * std::hypot(a, b);
      if (!(side_table > 0)) continue;
      const double to_px = side_px / side_table;
      for (int j = 0; j < 4; ++j) {
        const cv::Point2d fit(a * unit[j].x - b * unit[j].y, a * unit[j].y + b * unit[j].x);
        const cv::Point2d e = (q[j] - mean - fit) * to_px;
        r->push_back(e.x);
        r->push_back(e.y);
      }
    }
    return true;
  };
  auto cost = [](const std::vector<double>& r) {
    double s = 0;
    for (double v : r) s += v * v;
    return s;
  };
  RadialUndistortion m = est.model;
  std::vector<double> r0;
  if (!residuals(m, &r0) || r0.empty()) return est;
  est.rms_before_px = std::sqrt(cost(r0) / r0.size() * 2);
  double c0 = cost(r0);
  constexpr double kDelta = 1e-4;
  for (int iter = 0; iter < 8; ++iter) {
    std::vector<double> r1, r2;
    RadialUndistortion m1 = m, m2 = m;
    m1.k1 += kDelta;
    m2.k2 += kDelta;
    if (!residuals(m1, &r1) || !residuals(m2, &r2) || r1.size() != r0.size() ||
        r2.size() != r0.size()) {
      break;
    }
    // Normal equations of the 2-parameter linearised problem.
    double a11 = 0, a12 = 0, a22 = 0, b1 = 0, b2 = 0;
    for (std::size_t i = 0; i < r0.size(); ++i) {
      const double j1 = (r1[i] - r0[i]) / kDelta, j2 = (r2[i] - r0[i]) / kDelta;
      a11 += j1 * j1;
      a12 += j1 * j2;
      a22 += j2 * j2;
      b1 -= j1 * r0[i];
      b2 -= j2 * r0[i];
    }
    const double det = a11 * a22 - a12 * a12;
    if (!(std::abs(det) > 1e-18)) break;
    double d1 = (b1 * a22 - b2 * a12) / det, d2 = (a11 * b2 - a12 * b1) / det;
    bool improved = false;  // by more than a rounding's worth
    for (int halve = 0; halve < 6; ++halve, d1 /= 2, d2 /= 2) {
      RadialUndistortion t = m;
      t.k1 += d1;
      t.k2 += d2;
      std::vector<double> rt;
      if (!residuals(t, &rt) || rt.size() != r0.size() || !(cost(rt) < c0)) continue;
      improved = c0 - cost(rt) > 1e-9 * c0;
      m = t;
      r0 = rt;
      c0 = cost(rt);
      break;
    }
    if (!improved || (std::abs(d1) < 1e-6 && std::abs(d2) < 1e-6)) break;
  }
  est.rms_after_px = std::sqrt(c0 / r0.size() * 2);
  est.applied = est.rms_after_px < kDistortionGain * est.rms_before_px;
  if (est.applied) est.model = m;
  return est;
}

std::optional<internal::HeldOut> internal::FindInconsistentReference(
    const std::vector<ReferenceObservation>& refs, const std::vector<double>& heading_deg,
    bool calibrated, double px_per_unit) {
  if (refs.size() < 4) return std::nullopt;
  const std::vector<cv::Point3d> obj = ReferenceTableCorners(refs, heading_deg);
  std::vector<cv::Point2d> seen;
  for (const ReferenceObservation& r : refs) {
    for (const cv::Point2d& p : r.points) seen.push_back(p);
  }
  double worst_err = 0, worst_fit = 1e300;
  std::size_t worst = 0;
  for (std::size_t g = 0; g < refs.size(); ++g) {
    std::vector<cv::Point3d> o;
    std::vector<cv::Point2d> p;
    for (std::size_t i = 0; i < obj.size(); ++i) {
      if (i / 4 != g) {
        o.push_back(obj[i]);
        p.push_back(seen[i]);
      }
    }
    std::vector<cv::Point2d> pred;
    if (calibrated) {
      cv::Mat rv, tv;
      if (!cv::solvePnP(o, p, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), rv, tv, false,
                        cv::SOLVEPNP_IPPE)) {
        continue;
      }
      cv::projectPoints(obj, rv, tv, cv::Mat::eye(3, 3, CV_64F), cv::Mat(), pred);
    } else {
      std::vector<cv::Point2d> t2;
      for (const cv::Point3d& q : o) t2.push_back(cv::Point2d(q.x, q.y));
      cv::Mat hm = cv::findHomography(t2, p, 0);
      if (hm.empty()) continue;
      const cv::Matx33d h(hm);
      for (const cv::Point3d& q : obj) pred.push_back(Apply(h, cv::Point2d(q.x, q.y)));
    }
    double held = 0, fit = 0;
    for (std::size_t i = 0; i < obj.size(); ++i) {
      const double e = cv::norm(pred[i] - seen[i]) * px_per_unit;
      (i / 4 == g ? held : fit) += e * e;
    }
    held = std::sqrt(held / 4);
    fit = std::sqrt(fit / static_cast<double>(obj.size() - 4));
    // The reference whose absence leaves the best-fitting rest is the suspect.
    if (fit < worst_fit) {
      worst_err = held;
      worst_fit = fit;
      worst = g;
    }
  }
  if (worst_err <= std::max(1.0, 4 * worst_fit)) return std::nullopt;
  return HeldOut{worst, worst_err, worst_fit};
}

StatusOr<internal::PlaneMapping> internal::FitPlaneMapping(
    const std::vector<ReferenceObservation>& refs, const std::vector<cv::Point3d>& obj,
    const cv::Mat& k, const cv::Mat& d, cv::Point2d image_centre, double max_marker_z) {
  PlaneMapping pm;
  std::vector<cv::Point2d> img, pts;
  for (const ReferenceObservation& r : refs) {
    for (int j = 0; j < 4; ++j) {
      img.push_back(r.pixels[j]);
      pts.push_back(r.points[j]);
    }
  }
  if (!k.empty()) {
    pm.calibrated = true;
    std::vector<cv::Mat> rvecs, tvecs;
    cv::Mat eye = cv::Mat::eye(3, 3, CV_64F);
    cv::Mat errs;
    cv::solvePnPGeneric(obj, pts, eye, cv::Mat(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE,
                        cv::noArray(), cv::noArray(), errs);
    std::vector<double> errors_px;
    errs.convertTo(errs, CV_64F);
    for (int i = 0; i < static_cast<int>(errs.total()); ++i) {
      errors_px.push_back(errs.at<double>(i) * k.at<double>(0, 0));  // normalized -> px
    }
    // IPPE can return two poor solutions when the references form an exactly symmetric pattern
    // seen straight from above (all at heading 90.0000 on a rendered frame: 88 and 619 px);
    // SQPnP, a global solver, then adds a third candidate.
    if (errors_px.empty() || *std::min_element(errors_px.begin(), errors_px.end()) > 2.0) {
      std::vector<cv::Mat> rv2, tv2;
      cv::Mat errs2;
      cv::solvePnPGeneric(obj, pts, eye, cv::Mat(), rv2, tv2, false, cv::SOLVEPNP_SQPNP,
                          cv::noArray(), cv::noArray(), errs2);
      errs2.convertTo(errs2, CV_64F);
      for (std::size_t i = 0; i < rv2.size() && i < errs2.total(); ++i) {
        rvecs.push_back(rv2[i]);
        tvecs.push_back(tv2[i]);
        errors_px.push_back(errs2.at<double>(static_cast<int>(i)) * k.at<double>(0, 0));
      }
    }
    PoseChoice choice = ChoosePlanarPose(rvecs, tvecs, errors_px, obj, 0.0);
    if (choice.index < 0) {
      return Status::FailedPrecondition(
          "flip guard: no camera pose above the table fits the reference markers (" +
          choice.rejected_reasons +
          "); the configured reference positions may be mirrored relative to the image");
    }
    cv::Mat rv = rvecs[choice.index].clone(), tv = tvecs[choice.index].clone();
    cv::solvePnPRefineLM(obj, pts, eye, cv::Mat(), rv, tv);
    // Re-check after refinement (LM cannot cross the table plane, but be sure).
    {
      std::vector<cv::Mat> rr = {rv}, tt = {tv};
      if (ChoosePlanarPose(rr, tt, {}, obj, 0.0).index != 0) {
        return Status::FailedPrecondition("flip guard: the refined camera pose is below the table");
      }
    }
    std::vector<cv::Point2d> proj;
    cv::projectPoints(obj, rv, tv, k, d, proj);
    double sum = 0;
    for (std::size_t i = 0; i < img.size(); ++i) {
      const double e = cv::norm(proj[i] - img[i]);
      sum += e * e;
    }
    pm.reference_rms_px = std::sqrt(sum / img.size());
    cv::Matx33d r;
    cv::Rodrigues(rv, r);
    const cv::Vec3d t(tv.at<double>(0), tv.at<double>(1), tv.at<double>(2));
    pm.r_tc = r.t();
    pm.camera = -(pm.r_tc * t);
    pm.rvec = cv::Vec3d(rv.at<double>(0), rv.at<double>(1), rv.at<double>(2));
    pm.tvec = t;
    if (pm.camera[2] <= max_marker_z) {
      return Status::FailedPrecondition("the camera (z = " + std::to_string(pm.camera[2]) +
                                        " m) is not above the highest marker plane (" +
                                        std::to_string(max_marker_z) + " m)");
    }
    return pm;
  }
  // In the working space: the pixels, or undistorted pixels when the lens was estimated.
  std::vector<cv::Point2d> table_pts;
  for (const cv::Point3d& p : obj) table_pts.push_back(cv::Point2d(p.x, p.y));
  cv::Mat h = cv::findHomography(pts, table_pts, 0);
  if (h.empty()) return Status::FailedPrecondition("the reference corners give no homography");
  pm.h_it = cv::Matx33d(h);
  pm.h_ti = pm.h_it.inv();
  pm.h_ti *= 1.0 / pm.h_ti(2, 2);
  // Flip guard: seen from above, the image (y down) and the table (y up) have opposite
  // handedness, so the mapping's Jacobian must reverse orientation.
  const cv::Point2d o = Apply(pm.h_it, image_centre),
                    ex = Apply(pm.h_it, image_centre + cv::Point2d(1, 0)),
                    ey = Apply(pm.h_it, image_centre + cv::Point2d(0, 1));
  const double det = (ex.x - o.x) * (ey.y - o.y) - (ex.y - o.y) * (ey.x - o.x);
  if (det >= 0) {
    return Status::FailedPrecondition(
        "flip guard: the reference markers map the image onto the table mirrored; the "
        "configured reference positions may be mirrored relative to the image");
  }
  double sum = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const double e = cv::norm(Apply(pm.h_ti, table_pts[i]) - pts[i]);
    sum += e * e;
  }
  pm.reference_rms_px = std::sqrt(sum / pts.size());
  return pm;
}

std::optional<std::array<cv::Point2d, 4>> internal::MapToPlane(
    const PlaneMapping& mapping, const std::array<cv::Point2d, 4>& points, double z) {
  std::array<cv::Point2d, 4> tp;
  for (int j = 0; j < 4; ++j) {
    if (!mapping.calibrated) {
      tp[j] = Apply(mapping.h_it, points[j]);
      continue;
    }
    const cv::Vec3d d = mapping.r_tc * cv::Vec3d(points[j].x, points[j].y, 1.0);
    const double s = (z - mapping.camera[2]) / d[2];
    if (!(s > 0) || !std::isfinite(s)) return std::nullopt;
    const cv::Vec3d p = mapping.camera + s * d;
    tp[j] = cv::Point2d(p[0], p[1]);
  }
  return tp;
}

// ---- Locator ----

struct Locator::Impl {
  MarkersConfig config;
  std::optional<CameraIntrinsics> intrinsics;
  LocatorOptions options;
  internal::Detector detector;
  cv::Mat k;  // 3x3, empty without intrinsics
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
    if (!intrinsics->distortion.empty())
      impl->d = cv::Mat(intrinsics->distortion, true).reshape(1, 1);
  }
  impl->config = std::move(config);
  impl->intrinsics = std::move(intrinsics);
  impl->options = options;
  impl->detector = internal::MakeDetector(*dict);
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
    const CameraIntrinsics& k = *intrinsics;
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
  const Point2 p{(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w};
  if (!distortion) return p;
  internal::RadialUndistortion lens;
  lens.k1 = distortion->k1;
  lens.k2 = distortion->k2;
  lens.centre = cv::Point2d(distortion->cx, distortion->cy);
  lens.scale = distortion->scale_px;
  const cv::Point2d d = lens.Distort(cv::Point2d(p.x, p.y));
  return Point2{d.x, d.y};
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
  const bool calibrated = im.intrinsics.has_value();
  cv::Mat gray;
  cv::cvtColor(AsMat(image), gray, cv::COLOR_BGR2GRAY);

  // Detection and corner refinement.
  internal::Detections det = internal::DetectMarkers(gray, im.detector);
  if (im.options.subpixel_refinement) internal::RefineCorners(gray, im.detector.bits, &det);
  // Every corner in the working space (one undistortion call).
  std::vector<cv::Point2d> all_px, all_pts;
  for (const std::vector<cv::Point2f>& c : det.corners) {
    for (const cv::Point2f& p : c) all_px.push_back(cv::Point2d(p.x, p.y));
  }
  if (calibrated && !all_px.empty()) {
    cv::undistortPoints(all_px, all_pts, im.k, im.d);
  } else {
    all_pts = all_px;
  }

  Localization out;
  out.image_width = image.width();
  out.image_height = image.height();

  // Reference selection, orientation and the outlier check: a reference left out (bumped, partly
  // occluded) may have skewed the others' orientation, so the rest is oriented again.
  StatusOr<std::vector<internal::ReferenceObservation>> refs =
      internal::SelectReferences(det, im.config, &out.dropped);
  if (!refs.ok()) return refs.status();
  for (internal::ReferenceObservation& r : *refs) {
    for (int j = 0; j < 4; ++j) r.points[j] = all_pts[r.detection * 4 + j];
  }
  out.references_seen = static_cast<int>(refs->size());
  if (!calibrated && im.options.estimate_distortion) {
    // An uncalibrated lens: its radial distortion from the markers' shapes, then every corner
    // undistorted (the working space becomes undistorted pixels).
    const internal::DistortionEstimate est = internal::EstimateRadialDistortion(
        det, *refs, cv::Size(image.width(), image.height()));
    out.distortion = EstimatedDistortion{est.model.k1,           est.model.k2,
                                         est.model.centre.x,     est.model.centre.y,
                                         est.model.scale,        est.rms_before_px,
                                         est.rms_after_px,       est.markers_used,
                                         est.applied};
    for (cv::Point2d& p : all_pts) p = est.model.Undistort(p);
    for (internal::ReferenceObservation& r : *refs) {
      for (int j = 0; j < 4; ++j) r.points[j] = all_pts[r.detection * 4 + j];
    }
  }
  std::map<int, double> heading_by_id;  // as the image shows each reference
  internal::ReferenceOrientation orientation;
  while (true) {
    StatusOr<internal::ReferenceOrientation> o = internal::OrientReferences(*refs);
    if (!o.ok()) return o.status();
    orientation = std::move(*o);
    for (std::size_t i = 0; i < refs->size(); ++i) {
      heading_by_id[(*refs)[i].id] = orientation.heading_deg[i];
    }
    std::optional<internal::HeldOut> bad = internal::FindInconsistentReference(
        *refs, orientation.heading_deg, calibrated, calibrated ? im.intrinsics->fx : 1.0);
    if (!bad) break;
    out.dropped.push_back("reference id " + std::to_string((*refs)[bad->index].id) +
                          ": fits the other references badly (" + std::to_string(bad->error_px) +
                          " px off), not used (moved or occluded?)");
    refs->erase(refs->begin() + static_cast<long>(bad->index));
  }
  out.warnings = orientation.warnings;
  for (const internal::ReferenceObservation& r : *refs) out.references_used.push_back(r.id);
  std::sort(out.references_used.begin(), out.references_used.end());

  // The plane mapping.
  double max_z = 0;
  for (const HeightRule& h : im.config.heights) max_z = std::max(max_z, h.z);
  StatusOr<internal::PlaneMapping> mapping = internal::FitPlaneMapping(
      *refs, internal::ReferenceTableCorners(*refs, orientation.heading_deg), im.k, im.d,
      cv::Point2d(image.width() / 2.0, image.height() / 2.0), max_z);
  if (!mapping.ok()) return mapping.status();
  out.reference_rms_px = mapping->reference_rms_px;
  if (calibrated) {
    out.method = "pnp";
    out.intrinsics = im.intrinsics;
    out.camera_position = std::array<double, 3>{mapping->camera[0], mapping->camera[1],
                                                mapping->camera[2]};
    for (int i = 0; i < 3; ++i) {
      out.rvec[i] = mapping->rvec[i];
      out.tvec[i] = mapping->tvec[i];
    }
  } else {
    out.method = "homography";
    for (int i = 0; i < 9; ++i) out.homography[i] = mapping->h_ti.val[i];
  }
  if (out.reference_rms_px > im.options.max_reference_rms_px) {
    return Status::FailedPrecondition(
        "the reference markers do not fit one camera: reprojection RMS " +
        std::to_string(out.reference_rms_px) + " px > " +
        std::to_string(im.options.max_reference_rms_px) + " px (ids " +
        IdList(out.references_used) + ")");
  }

  // Every detected marker onto its plane.
  for (std::size_t i = 0; i < det.ids.size(); ++i) {
    const int id = det.ids[i];
    const ReferenceMarker* ref = im.config.FindReference(id);
    LocatedMarker m;
    m.id = id;
    m.reference = ref != nullptr;
    auto over = options.height_by_id.find(id);
    m.z = m.reference ? 0.0 : (over != options.height_by_id.end() ? over->second
                                                                  : im.config.HeightFor(id));
    std::array<cv::Point2d, 4> points;
    for (int j = 0; j < 4; ++j) {
      m.image_corners[j] = Point2{det.corners[i][j].x, det.corners[i][j].y};
      points[j] = all_pts[i * 4 + j];
    }
    const std::optional<std::array<cv::Point2d, 4>> table =
        internal::MapToPlane(*mapping, points, m.z);
    if (!table) {
      out.dropped.push_back("id " + std::to_string(id) + ": its rays miss the plane z = " +
                            std::to_string(m.z));
      continue;
    }
    const std::array<cv::Point2d, 4>& tp = *table;
    if (!calibrated) m.z = 0;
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
    auto heading = heading_by_id.find(id);
    if (m.reference && heading != heading_by_id.end()) {
      std::array<cv::Point3d, 4> tc =
          internal::MarkerTableCorners(ref->x, ref->y, ref->side, heading->second, 0);
      double sum = 0;
      for (int j = 0; j < 4; ++j) {
        auto p = out.ProjectToImage(tc[j].x, tc[j].y, 0);
        const double e =
            p ? std::hypot(p->x - det.corners[i][j].x, p->y - det.corners[i][j].y) : 1e9;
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
