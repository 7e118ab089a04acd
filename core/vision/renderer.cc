// The synthetic overhead camera (see scene.h for the method).
#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/aruco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <tuple>

#include "core/vision/default_workspace.h"
#include "core/vision/internal/planar_pose.h"
#include "core/vision/markers_config.h"
#include "core/vision/opencv_interop.h"
#include "core/vision/scene.h"

namespace robotteam::vision {
namespace {

constexpr int kSuper = 4;       // supersampling of marker warps
constexpr int kShift = 4;       // fixed-point bits for polygon vertices (1/16 px)
constexpr double kWhite = 245;  // quiet zones and cylinder caps

cv::Scalar Bgr(const Color& c, double f = 1.0) {
  return cv::Scalar(std::min(255.0, c.b * f), std::min(255.0, c.g * f), std::min(255.0, c.r * f));
}

struct Marker3d {
  int id = 0;
  double x = 0, y = 0, z = 0, side = 0, heading = 0;
  double quiet = 0;  // white margin around the black square (m), 0 = none
};

struct Face {
  std::vector<cv::Point3d> poly;
  cv::Scalar color;
  double depth = 0;  // distance of its centroid from the camera
  std::optional<Marker3d> marker;
};

std::vector<cv::Point3d> Rect3d(double x, double y, double len, double wid, double heading_deg,
                                double z) {
  const double h = heading_deg * M_PI / 180.0;
  const cv::Point2d f(std::cos(h), std::sin(h)), l(-std::sin(h), std::cos(h));
  std::vector<cv::Point3d> out;
  const double s[4][2] = {{1, 1}, {-1, 1}, {-1, -1}, {1, -1}};
  for (const auto& k : s) {
    const cv::Point2d p = cv::Point2d(x, y) + f * (k[0] * len / 2) + l * (k[1] * wid / 2);
    out.push_back(cv::Point3d(p.x, p.y, z));
  }
  return out;
}

// Side faces of a prism whose top outline is `top` (counterclockwise seen from above) from z0 to
// z1, shaded by orientation.
void AddSides(const std::vector<cv::Point3d>& top, double z0, double z1, const Color& c,
              const cv::Vec3d& cam, std::vector<Face>* faces) {
  const std::size_t n = top.size();
  for (std::size_t i = 0; i < n; ++i) {
    const cv::Point3d& a = top[i];
    const cv::Point3d& b = top[(i + 1) % n];
    // Outward normal of edge a->b for a counterclockwise outline: (dy, -dx).
    cv::Vec3d normal(b.y - a.y, -(b.x - a.x), 0);
    const double len = cv::norm(normal);
    if (len < 1e-12) continue;
    normal /= len;
    const cv::Vec3d mid((a.x + b.x) / 2, (a.y + b.y) / 2, (z0 + z1) / 2);
    if ((cam - mid).dot(normal) <= 0) continue;  // back face
    Face f;
    f.poly = {cv::Point3d(a.x, a.y, z1), cv::Point3d(b.x, b.y, z1), cv::Point3d(b.x, b.y, z0),
              cv::Point3d(a.x, a.y, z0)};
    // Light from the upper left (-x, +y): 0.55..0.8 of the top's brightness.
    const double lit = 0.675 + 0.125 * normal.dot(cv::Vec3d(-0.7071, 0.7071, 0));
    f.color = Bgr(c, lit);
    f.depth = cv::norm(cam - mid);
    faces->push_back(std::move(f));
  }
}

struct Camera {
  cv::Matx33d r_ct;  // table -> camera rotation
  cv::Vec3d centre;
  double fx, fy, cx, cy;  // canvas intrinsics (principal point shifted by the margin)
  cv::Point2d Project(const cv::Point3d& p) const {
    const cv::Vec3d q = r_ct * (cv::Vec3d(p.x, p.y, p.z) - centre);
    const double z = std::max(q[2], 1e-6);
    return cv::Point2d(fx * q[0] / z + cx, fy * q[1] / z + cy);
  }
};

void FillPoly(cv::Mat& img, const std::vector<cv::Point2d>& pts, const cv::Scalar& color) {
  std::vector<cv::Point> p;
  p.reserve(pts.size());
  for (const cv::Point2d& q : pts) {
    p.push_back(cv::Point(static_cast<int>(std::lround(q.x * (1 << kShift))),
                          static_cast<int>(std::lround(q.y * (1 << kShift)))));
  }
  cv::fillConvexPoly(img, p, color, cv::LINE_AA, kShift);
}

}  // namespace

Scene Scene::DefaultWorkspace() {
  Scene s;
  s.table_length = world::kTableLength;
  s.table_width = world::kTableWidth;
  s.dictionary = world::kDictionary;
  for (const world::ReferenceMarkerSpec& r : world::kReferenceMarkers) {
    s.reference_markers.push_back({r.id, r.x, r.y, r.side, world::kReferenceMarkerHeadingDeg});
  }
  return s;
}

static double DefaultMarkerSide(const SceneBlock& b) {
  if (b.marker_side > 0) return b.marker_side;
  return b.shape == BlockShape::kCube ? world::kCubeMarkerSide * b.size / world::kBlockSize
                                      : world::kCylinderMarkerSide * b.size / world::kBlockSize;
}

static double BlockTop(const SceneBlock& b) { return b.size * (b.level + 1); }

// True when another block sits on top of `b` (one level up, footprints overlapping).
static bool Covered(const Scene& s, const SceneBlock& b) {
  for (const SceneBlock& o : s.blocks) {
    if (&o == &b || o.level != b.level + 1) continue;
    if (std::hypot(o.x - b.x, o.y - b.y) < (o.size + b.size) / 2 * 0.8) return true;
  }
  return false;
}

std::vector<TruthMarker> SceneMarkers(const Scene& scene) {
  std::vector<TruthMarker> out;
  for (const SceneMarker& m : scene.reference_markers) {
    out.push_back({m.id, m.x, m.y, 0.0, m.heading_deg, m.side});
  }
  for (const SceneBlock& b : scene.blocks) {
    if (!b.draw_marker || Covered(scene, b)) continue;
    out.push_back({b.id, b.x, b.y, BlockTop(b), std::fmod(b.heading_deg + 360.0, 360.0),
                   DefaultMarkerSide(b)});
  }
  for (const SceneRobot& r : scene.robots) {
    if (!r.draw_marker) continue;
    out.push_back({r.id, r.x, r.y, r.height, std::fmod(r.heading_deg + 360.0, 360.0),
                   r.marker_side});
  }
  return out;
}

// A `size` view of a reusable buffer: large temporaries are reused across markers and frames
// (fresh large allocations are fresh mappings whose pages fault in on first touch).
cv::Mat Scratch(cv::Mat& buf, cv::Size size, int type) {
  if (buf.type() != type || buf.rows < size.height || buf.cols < size.width) {
    buf.create(std::max(size.height, buf.type() == type ? buf.rows : 0),
               std::max(size.width, buf.type() == type ? buf.cols : 0), type);
  }
  return buf(cv::Rect(0, 0, size.width, size.height));
}

struct Renderer::Impl {
  cv::Mat canvas_buf, distorted_buf, warped_buf, mask_buf, small_buf, alpha_buf, float_buf, noise_buf;
  std::map<std::pair<int, int>, cv::Mat> full_masks;  // all-255 masks by bitmap size

  // Marker bitmaps by (dictionary, id, pixels per cell).
  std::map<std::tuple<int, int, int>, cv::Mat> bitmaps;
  // Lens maps for one set of intrinsics.
  bool have_maps = false;
  CameraIntrinsics map_key;
  cv::Mat map_x, map_y;
  cv::Rect canvas;  // the ideal canvas in undistorted pixel coordinates

  const cv::Mat& Bitmap(int dict, int id, int cell_px) {
    auto key = std::make_tuple(dict, id, cell_px);
    auto it = bitmaps.find(key);
    if (it != bitmaps.end()) return it->second;
    cv::Ptr<cv::aruco::Dictionary> d = cv::aruco::getPredefinedDictionary(dict);
    cv::Mat img;
    cv::aruco::drawMarker(d, id, (d->markerSize + 2) * cell_px, img, 1);
    cv::Mat bgr;
    cv::cvtColor(img, bgr, cv::COLOR_GRAY2BGR);
    // Printed black is not 0 and paper not 255.
    bgr.convertTo(bgr, CV_8UC3, (kWhite - 20) / 255.0, 20);
    return bitmaps.emplace(key, bgr).first->second;
  }

  void PrepareMaps(const CameraIntrinsics& k) {
    const bool same = have_maps && map_key.width == k.width && map_key.height == k.height &&
                      map_key.fx == k.fx && map_key.fy == k.fy && map_key.cx == k.cx &&
                      map_key.cy == k.cy && map_key.distortion == k.distortion;
    if (same) return;
    have_maps = true;
    map_key = k;
    if (k.distortion.empty()) {
      canvas = cv::Rect(0, 0, k.width, k.height);
      map_x.release();
      map_y.release();
      return;
    }
    // For every output (distorted) pixel, where it comes from in the ideal pinhole image.
    std::vector<cv::Point2f> pd;
    pd.reserve(static_cast<std::size_t>(k.width) * k.height);
    for (int y = 0; y < k.height; ++y) {
      for (int x = 0; x < k.width; ++x) pd.push_back(cv::Point2f(x, y));
    }
    cv::Mat km = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    cv::Mat dm = cv::Mat(k.distortion, true).reshape(1, 1);
    std::vector<cv::Point2f> pu;
    cv::undistortPoints(pd, pu, km, dm, cv::noArray(), km,
                        cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 1e-6));
    float x0 = 1e9f, y0 = 1e9f, x1 = -1e9f, y1 = -1e9f;
    for (const cv::Point2f& p : pu) {
      x0 = std::min(x0, p.x);
      y0 = std::min(y0, p.y);
      x1 = std::max(x1, p.x);
      y1 = std::max(y1, p.y);
    }
    // Bound the canvas (strong barrel distortion can send corners far out).
    const int left = std::clamp(static_cast<int>(std::floor(x0)) - 2, -k.width / 2, 0);
    const int top = std::clamp(static_cast<int>(std::floor(y0)) - 2, -k.height / 2, 0);
    const int right = std::clamp(static_cast<int>(std::ceil(x1)) + 3, k.width, k.width * 3 / 2);
    const int bottom = std::clamp(static_cast<int>(std::ceil(y1)) + 3, k.height, k.height * 3 / 2);
    canvas = cv::Rect(left, top, right - left, bottom - top);
    map_x.create(k.height, k.width, CV_32F);
    map_y.create(k.height, k.width, CV_32F);
    for (int y = 0; y < k.height; ++y) {
      float* mx = map_x.ptr<float>(y);
      float* my = map_y.ptr<float>(y);
      for (int x = 0; x < k.width; ++x) {
        const cv::Point2f& p = pu[static_cast<std::size_t>(y) * k.width + x];
        mx[x] = p.x - left;
        my[x] = p.y - top;
      }
    }
  }

  void DrawMarker(cv::Mat& img, const Camera& cam, int dict, const Marker3d& m) {
    if (m.quiet > 0) {
      std::array<cv::Point3d, 4> q =
          internal::MarkerTableCorners(m.x, m.y, m.side + 2 * m.quiet, m.heading, m.z);
      std::vector<cv::Point2d> qp;
      for (const cv::Point3d& p : q) qp.push_back(cam.Project(p));
      FillPoly(img, qp, cv::Scalar(kWhite, kWhite, kWhite));
    }
    std::array<cv::Point3d, 4> c = internal::MarkerTableCorners(m.x, m.y, m.side, m.heading, m.z);
    cv::Point2f dst[4];
    double longest = 0;
    double minx = 1e9, miny = 1e9, maxx = -1e9, maxy = -1e9;
    for (int i = 0; i < 4; ++i) {
      const cv::Point2d p = cam.Project(c[i]);
      dst[i] = cv::Point2f(static_cast<float>(p.x), static_cast<float>(p.y));
      minx = std::min(minx, p.x);
      miny = std::min(miny, p.y);
      maxx = std::max(maxx, p.x);
      maxy = std::max(maxy, p.y);
    }
    for (int i = 0; i < 4; ++i) longest = std::max(longest, cv::norm(dst[(i + 1) % 4] - dst[i]));
    cv::Ptr<cv::aruco::Dictionary> d = cv::aruco::getPredefinedDictionary(dict);
    const int cells = d->markerSize + 2;
    if (m.id < 0 || m.id >= d->bytesList.rows) return;
    const int cell_px = std::clamp(static_cast<int>(std::ceil(longest * kSuper / cells)), 2, 64);
    const cv::Mat& bmp = Bitmap(dict, m.id, cell_px);
    const int t = bmp.cols;
    cv::Rect roi(static_cast<int>(std::floor(minx)) - 2, static_cast<int>(std::floor(miny)) - 2, 0,
                 0);
    roi.width = static_cast<int>(std::ceil(maxx)) + 3 - roi.x;
    roi.height = static_cast<int>(std::ceil(maxy)) + 3 - roi.y;
    roi &= cv::Rect(0, 0, img.cols, img.rows);
    if (roi.width <= 0 || roi.height <= 0) return;
    // Bitmap pixel edges (-0.5 .. t-0.5) -> supersampled ROI pixel coordinates.
    const cv::Point2f src[4] = {{-0.5f, -0.5f}, {t - 0.5f, -0.5f}, {t - 0.5f, t - 0.5f},
                                {-0.5f, t - 0.5f}};
    cv::Point2f dss[4];
    for (int i = 0; i < 4; ++i) {
      dss[i] = cv::Point2f((dst[i].x - roi.x + 0.5f) * kSuper - 0.5f,
                           (dst[i].y - roi.y + 0.5f) * kSuper - 0.5f);
    }
    const cv::Mat h = cv::getPerspectiveTransform(src, dss);
    const cv::Size big(roi.width * kSuper, roi.height * kSuper);
    cv::Mat warped = Scratch(warped_buf, big, CV_8UC3);
    cv::Mat mask = Scratch(mask_buf, big, CV_8UC1);
    cv::warpPerspective(bmp, warped, h, big, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                        cv::Scalar::all(0));
    auto full = full_masks.find({bmp.rows, bmp.cols});
    if (full == full_masks.end()) {
      full = full_masks.emplace(std::make_pair(bmp.rows, bmp.cols),
                                cv::Mat(bmp.size(), CV_8UC1, cv::Scalar(255))).first;
    }
    cv::warpPerspective(full->second, mask, h, big, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                        cv::Scalar(0));
    cv::Mat small = Scratch(small_buf, roi.size(), CV_8UC3);
    cv::Mat alpha = Scratch(alpha_buf, roi.size(), CV_8UC1);
    cv::resize(warped, small, roi.size(), 0, 0, cv::INTER_AREA);
    cv::resize(mask, alpha, roi.size(), 0, 0, cv::INTER_AREA);
    cv::Mat dst_roi = img(roi);
    for (int y = 0; y < roi.height; ++y) {
      cv::Vec3b* o = dst_roi.ptr<cv::Vec3b>(y);
      const cv::Vec3b* w = small.ptr<cv::Vec3b>(y);
      const std::uint8_t* a = alpha.ptr<std::uint8_t>(y);
      for (int x = 0; x < roi.width; ++x) {
        const int ai = a[x];
        if (ai == 0) continue;
        for (int ch = 0; ch < 3; ++ch) {
          // `warped` is premultiplied by coverage (black outside the bitmap).
          o[x][ch] = cv::saturate_cast<std::uint8_t>(o[x][ch] * (255 - ai) / 255.0 + w[x][ch]);
        }
      }
    }
  }
};

Renderer::Renderer() : impl_(std::make_unique<Impl>()) {}
Renderer::Renderer(Renderer&&) noexcept = default;
Renderer& Renderer::operator=(Renderer&&) noexcept = default;
Renderer::~Renderer() = default;

Image Renderer::Render(const Scene& scene, const RenderOptions& opt) {
  Image out;
  RenderInto(scene, opt, &out);
  return out;
}

void Renderer::RenderInto(const Scene& scene, const RenderOptions& opt, Image* image) {
  const CameraIntrinsics& k = opt.intrinsics;
  if (image->width() != k.width || image->height() != k.height) *image = Image(k.width, k.height);
  Image& out = *image;
  if (k.width <= 0 || k.height <= 0) return;
  impl_->PrepareMaps(k);
  const cv::Rect canvas_rect = impl_->canvas;

  Camera cam;
  const std::array<double, 9> r = RotationTableFromCamera(opt.pose);
  cam.r_ct = cv::Matx33d(r.data()).t();
  cam.centre = cv::Vec3d(opt.pose.x, opt.pose.y, opt.pose.z);
  cam.fx = k.fx;
  cam.fy = k.fy;
  cam.cx = k.cx - canvas_rect.x;
  cam.cy = k.cy - canvas_rect.y;

  const std::optional<int> dict_opt = DictionaryIdByName(scene.dictionary);
  const int dict = dict_opt.value_or(-1);

  cv::Mat canvas = Scratch(impl_->canvas_buf, canvas_rect.size(), CV_8UC3);
  canvas.setTo(Bgr(scene.background_color));
  auto project = [&](const std::vector<cv::Point3d>& poly) {
    std::vector<cv::Point2d> p;
    p.reserve(poly.size());
    for (const cv::Point3d& q : poly) p.push_back(cam.Project(q));
    return p;
  };

  // Ground layer: table top, areas, markers lying on the table.
  FillPoly(canvas,
           project({{0, 0, 0}, {scene.table_length, 0, 0},
                    {scene.table_length, scene.table_width, 0}, {0, scene.table_width, 0}}),
           Bgr(scene.table_color));
  for (const SceneArea& a : scene.areas) {
    FillPoly(canvas, project({{a.x0, a.y0, 0}, {a.x1, a.y0, 0}, {a.x1, a.y1, 0}, {a.x0, a.y1, 0}}),
             Bgr(a.color));
  }
  if (dict >= 0) {
    for (const SceneMarker& m : scene.reference_markers) {
      const int cells = cv::aruco::getPredefinedDictionary(dict)->markerSize + 2;
      impl_->DrawMarker(canvas, cam, dict,
                        {m.id, m.x, m.y, 0.0, m.side, m.heading_deg, m.side / cells});
    }
  }

  // Objects: faces painted back to front.
  std::vector<Face> faces;
  const int cells = dict >= 0 ? cv::aruco::getPredefinedDictionary(dict)->markerSize + 2 : 6;
  for (const SceneBlock& b : scene.blocks) {
    const double top = BlockTop(b);
    const double bottom = top - b.size;
    std::vector<cv::Point3d> outline;
    Color top_color = b.color;
    if (b.shape == BlockShape::kCube) {
      outline = Rect3d(b.x, b.y, b.size, b.size, b.heading_deg, top);
    } else {
      constexpr int kSegments = 48;
      for (int i = 0; i < kSegments; ++i) {
        const double a = 2 * M_PI * i / kSegments;
        outline.push_back(
            cv::Point3d(b.x + b.size / 2 * std::cos(a), b.y + b.size / 2 * std::sin(a), top));
      }
      top_color = Color{static_cast<std::uint8_t>(kWhite), static_cast<std::uint8_t>(kWhite),
                        static_cast<std::uint8_t>(kWhite)};  // a white cap around the marker
    }
    AddSides(outline, bottom, top, b.color, cam.centre, &faces);
    Face f;
    f.poly = outline;
    f.color = Bgr(top_color);
    f.depth = cv::norm(cam.centre - cv::Vec3d(b.x, b.y, top));
    if (b.draw_marker && dict >= 0) {
      const double side = DefaultMarkerSide(b);
      const double quiet =
          b.shape == BlockShape::kCube ? std::min(side / cells, (b.size - side) / 2) : 0.0;
      f.marker = Marker3d{b.id, b.x, b.y, top, side, b.heading_deg, quiet};
    }
    faces.push_back(std::move(f));
  }
  for (const SceneRobot& rb : scene.robots) {
    std::vector<cv::Point3d> outline = Rect3d(rb.x, rb.y, rb.length, rb.width, rb.heading_deg,
                                              rb.height);
    AddSides(outline, 0.0, rb.height, rb.color, cam.centre, &faces);
    Face f;
    f.poly = outline;
    f.color = Bgr(rb.color);
    f.depth = cv::norm(cam.centre - cv::Vec3d(rb.x, rb.y, rb.height));
    if (rb.draw_marker && dict >= 0) {
      const double quiet = std::min(rb.marker_side / cells,
                                    (std::min(rb.length, rb.width) - rb.marker_side) / 2);
      f.marker = Marker3d{rb.id, rb.x, rb.y, rb.height, rb.marker_side, rb.heading_deg,
                          std::max(0.0, quiet)};
    }
    faces.push_back(std::move(f));
  }
  std::stable_sort(faces.begin(), faces.end(),
                   [](const Face& a, const Face& b) { return a.depth > b.depth; });
  for (const Face& f : faces) {
    FillPoly(canvas, project(f.poly), f.color);
    if (f.marker) impl_->DrawMarker(canvas, cam, dict, *f.marker);
  }

  // Lens distortion, then the optics' blur.
  cv::Mat frame = AsMat(out);
  cv::Mat sharp = canvas;
  if (!impl_->map_x.empty()) {
    sharp = Scratch(impl_->distorted_buf, frame.size(), CV_8UC3);
    cv::remap(canvas, sharp, impl_->map_x, impl_->map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT,
              Bgr(scene.background_color));
  }
  if (opt.blur_sigma > 0) {
    cv::GaussianBlur(sharp, frame, cv::Size(0, 0), opt.blur_sigma);
  } else {
    sharp.copyTo(frame);
  }
  // Lighting and sensor noise.
  const bool lighting = opt.contrast != 1 || opt.brightness != 0 || opt.gradient != 0;
  if (lighting || opt.noise_sigma > 0) {
    cv::Mat f = Scratch(impl_->float_buf, frame.size(), CV_32FC3);
    frame.convertTo(f, CV_32FC3, opt.contrast, opt.brightness);
    if (opt.gradient != 0) {
      const double a = opt.gradient_angle_deg * M_PI / 180.0;
      const double ca = std::cos(a), sa = std::sin(a);
      const double extent = std::abs(k.width * ca) + std::abs(k.height * sa);
      for (int y = 0; y < f.rows; ++y) {
        cv::Vec3f* p = f.ptr<cv::Vec3f>(y);
        for (int x = 0; x < f.cols; ++x) {
          const double t = ((x - k.width / 2.0) * ca + (y - k.height / 2.0) * sa) / extent;
          p[x] *= static_cast<float>(1 + opt.gradient * t);
        }
      }
    }
    if (opt.noise_sigma > 0) {
      cv::Mat noise = Scratch(impl_->noise_buf, f.size(), CV_32FC3);
      cv::RNG rng(opt.seed * 0x9E3779B97F4A7C15ULL + 1);
      rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0), cv::Scalar::all(opt.noise_sigma));
      f += noise;
    }
    f.convertTo(frame, CV_8UC3);
  }
}

Scene RandomScene(std::uint64_t seed, const RandomSceneOptions& o) {
  std::mt19937_64 rng(seed);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  Scene s = Scene::DefaultWorkspace();
  if (!o.dictionary.empty()) s.dictionary = o.dictionary;
  {
    // A stream of its own, so that the layout of a seed does not depend on these options.
    std::mt19937_64 ref_rng(seed ^ 0x7f4a7c159e3779b9ULL);
    for (SceneMarker& m : s.reference_markers) {
      if (o.reference_side > 0) m.side = o.reference_side;
      if (o.random_reference_headings) {
        m.heading_deg = std::uniform_real_distribution<double>(0, 360)(ref_rng);
      }
    }
  }
  s.areas = {{"material", 0.20, 0.20, 0.60, 1.00, {205, 225, 205}},
             {"unloading", 0.80, 0.20, 1.20, 0.45, {225, 215, 180}},
             {"construction", 1.35, 0.35, 1.80, 0.95, {200, 210, 230}}};
  struct Disc {
    double x, y, r;
  };
  std::vector<Disc> used;
  for (const SceneMarker& m : s.reference_markers) used.push_back({m.x, m.y, std::max(0.08, m.side)});
  auto free_at = [&](double x, double y, double r) {
    for (const Disc& d : used) {
      if (std::hypot(d.x - x, d.y - y) < d.r + r) return false;
    }
    return true;
  };
  const Color palette[] = {{235, 120, 110}, {120, 170, 235}, {240, 200, 90},
                           {130, 210, 140}, {220, 150, 220}, {240, 160, 90}};
  int id = world::kFirstBlockId;
  for (int robot = 0; robot < o.robots && robot < 2; ++robot) {
    for (int attempt = 0; attempt < 200; ++attempt) {
      const double x = uni(0.25, s.table_length - 0.25), y = uni(0.25, s.table_width - 0.25);
      if (!free_at(x, y, 0.19)) continue;
      used.push_back({x, y, 0.19});
      SceneRobot rb;
      rb.id = world::kRobotMarkerIds[robot];
      rb.x = x;
      rb.y = y;
      rb.heading_deg = uni(0, 360);
      rb.color = robot == 0 ? Color{70, 100, 210} : Color{200, 80, 70};
      rb.marker_side *= o.marker_scale;
      s.robots.push_back(rb);
      break;
    }
  }
  int remaining = o.blocks;
  while (remaining > 0 && id <= world::kLastBlockId) {
    const int height =
        std::min(remaining, 1 + static_cast<int>(rng() % static_cast<unsigned>(o.max_level + 1)));
    bool placed = false;
    for (int attempt = 0; attempt < 200 && !placed; ++attempt) {
      const double x = uni(0.12, s.table_length - 0.12), y = uni(0.12, s.table_width - 0.12);
      if (!free_at(x, y, 0.05)) continue;
      used.push_back({x, y, 0.05});
      const double heading = uni(0, 360);
      for (int level = 0; level < height; ++level) {
        SceneBlock b;
        b.id = id++;
        b.shape = (rng() % 3 == 0) ? BlockShape::kCylinder : BlockShape::kCube;
        if (level + 1 < height) b.shape = BlockShape::kCube;  // stacks stand on cubes
        b.x = x + uni(-0.002, 0.002);
        b.y = y + uni(-0.002, 0.002);
        b.level = level;
        b.heading_deg = std::fmod(heading + uni(-3, 3) + 360.0, 360.0);
        b.color = palette[rng() % 6];
        if (o.marker_scale != 1) {
          const double side = b.shape == BlockShape::kCube ? world::kCubeMarkerSide
                                                          : world::kCylinderMarkerSide;
          // A cylinder's square must fit inside its round cap (the default nearly fills it).
          const double most = b.shape == BlockShape::kCube ? 0.96 * b.size : 0.70 * b.size;
          b.marker_side = std::min(side * o.marker_scale, most);
        }
        s.blocks.push_back(b);
      }
      placed = true;
    }
    remaining -= height;
    if (!placed) break;
  }
  for (int k = 0; k < std::min(o.flat_markers, 4); ++k) {
    for (int attempt = 0; attempt < 200; ++attempt) {
      const double x = uni(0.10, s.table_length - 0.10), y = uni(0.10, s.table_width - 0.10);
      if (!free_at(x, y, 0.045)) continue;
      used.push_back({x, y, 0.045});
      s.reference_markers.push_back({6 + k, x, y, 0.05, uni(0, 360)});
      break;
    }
  }
  return s;
}

CameraPose RandomCameraPose(std::uint64_t seed, const RandomPoseOptions& o,
                            const CameraIntrinsics& k) {
  std::mt19937_64 rng(seed ^ 0x5bd1e995ULL);
  auto uni = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  CameraPose pose;
  for (int attempt = 0; attempt < 1000; ++attempt) {
    pose = DefaultCameraPose();
    pose.x += uni(-o.shift, o.shift);
    pose.y += uni(-o.shift, o.shift);
    pose.z += uni(-o.height, o.height);
    pose.yaw_deg = uni(-o.yaw_deg, o.yaw_deg) + (o.allow_reverse && (rng() & 1) ? 180.0 : 0.0);
    pose.pitch_deg = uni(-o.tilt_deg, o.tilt_deg);
    pose.roll_deg = uni(-o.tilt_deg, o.tilt_deg);
    bool inside = true;
    for (const world::ReferenceMarkerSpec& m : world::kReferenceMarkers) {
      const double side = o.reference_side > 0 ? o.reference_side : m.side;
      const double q = (side / 2 + side / 6) * (o.rotated_references ? M_SQRT2 : 1.0);  // quiet zone
      for (double dx : {-q, q}) {
        for (double dy : {-q, q}) {
          auto p = ProjectPoint(k, pose, m.x + dx, m.y + dy, 0);
          if (!p || p->x < 8 || p->y < 8 || p->x > k.width - 9 || p->y > k.height - 9) {
            inside = false;
          }
        }
      }
    }
    if (inside) return pose;
  }
  return pose;
}

}  // namespace robotteam::vision
