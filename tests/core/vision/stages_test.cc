// The stages of Locator::Locate on their own (internal/locate_stages.h): detection on a rendered
// frame, reference selection, reference orientation and the outlier check on exactly projected
// corners, the plane mapping.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "core/vision/default_workspace.h"
#include "core/vision/internal/locate_stages.h"
#include "core/vision/internal/planar_pose.h"
#include "core/vision/markers_config.h"
#include "core/vision/opencv_interop.h"
#include "core/vision/scene.h"

namespace robotteam::vision {
namespace {

using ::testing::HasSubstr;

// References of `config` as a camera at `pose` sees them, printed at `headings`, exactly
// (pixels = points, no noise).
std::vector<internal::ReferenceObservation> Observe(const MarkersConfig& config,
                                                    const std::vector<double>& headings,
                                                    const CameraPose& pose) {
  std::vector<internal::ReferenceObservation> out;
  for (std::size_t i = 0; i < config.references.size(); ++i) {
    const ReferenceMarker& r = config.references[i];
    internal::ReferenceObservation o;
    o.id = r.id;
    o.detection = i;
    o.config = &r;
    const auto corners = internal::MarkerTableCorners(r.x, r.y, r.side, headings[i], 0);
    for (int j = 0; j < 4; ++j) {
      auto p = ProjectPoint(DefaultIntrinsics(), pose, corners[j].x, corners[j].y, 0);
      o.pixels[j] = cv::Point2d(p->x, p->y);
    }
    o.points = o.pixels;
    out.push_back(o);
  }
  return out;
}

MarkersConfig WithoutHeadings() {
  MarkersConfig c = MarkersConfig::Default();
  for (ReferenceMarker& r : c.references) r.heading_deg.reset();
  return c;
}

TEST(VisionStages, OrientReferencesReadsEachPrintedRotation) {
  const MarkersConfig config = WithoutHeadings();
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> any(0, 360);
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    const std::vector<double> truth = {any(rng), any(rng), any(rng), any(rng)};
    CameraPose pose = DefaultCameraPose();
    pose.yaw_deg = any(rng);
    pose.pitch_deg = std::uniform_real_distribution<double>(-8, 8)(rng);
    pose.roll_deg = std::uniform_real_distribution<double>(-8, 8)(rng);
    pose.z = 2.6;
    std::vector<internal::ReferenceObservation> refs = Observe(config, truth, pose);
    auto o = internal::OrientReferences(refs);
    ASSERT_TRUE(o.ok()) << o.status().ToString();
    for (int i = 0; i < 4; ++i) EXPECT_LT(internal::AngleDiffDeg(o->heading_deg[i], truth[i]), 1e-3) << i;
    EXPECT_TRUE(o->warnings.empty());
    // Three references (the first map is then affine) are enough.
    refs.erase(refs.begin() + trial % 4);
    auto three = internal::OrientReferences(refs);
    ASSERT_TRUE(three.ok()) << three.status().ToString();
    for (std::size_t i = 0; i < 3; ++i) {
      const double want = truth[i < static_cast<std::size_t>(trial % 4) ? i : i + 1];
      EXPECT_LT(internal::AngleDiffDeg(three->heading_deg[i], want), 1e-3) << i;
    }
  }
}

TEST(VisionStages, OrientReferencesChecksTheFileHeadings) {
  MarkersConfig config = MarkersConfig::Default();  // every heading_deg 90
  config.references[3].heading_deg = 95;            // 5 degrees off: no warning
  const std::vector<double> truth = {90, 180, 90, 100};
  auto o = internal::OrientReferences(Observe(config, truth, DefaultCameraPose()));
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_THAT(o->warnings, ::testing::ElementsAre(
                               "reference id 1: the markers file gives heading_deg 90.0 but the "
                               "image shows 180.0; the image's is used"));
  EXPECT_NEAR(o->heading_deg[1], 180, 1e-3);
  auto strict = internal::OrientReferences(Observe(config, truth, DefaultCameraPose()), 4.0);
  ASSERT_TRUE(strict.ok());
  EXPECT_EQ(strict->warnings.size(), 2u);
}

TEST(VisionStages, OrientReferencesRefusesAMirroredLayout) {
  // The file's reference positions mirrored (y -> 1.2 - y): whatever the headings, the image
  // maps onto the table mirrored.
  MarkersConfig mirrored = WithoutHeadings();
  const std::vector<double> truth = {90, 90, 90, 90};
  std::vector<internal::ReferenceObservation> refs =
      Observe(MarkersConfig::Default(), truth, DefaultCameraPose());
  for (ReferenceMarker& r : mirrored.references) r.y = world::kTableWidth - r.y;
  for (std::size_t i = 0; i < refs.size(); ++i) refs[i].config = &mirrored.references[i];
  auto o = internal::OrientReferences(refs);
  ASSERT_FALSE(o.ok());
  EXPECT_EQ(o.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(o.status().message(),
            "flip guard: the reference markers map the image onto the table mirrored; the "
            "configured reference positions may be mirrored relative to the image");
  refs.pop_back();
  auto three = internal::OrientReferences(refs);
  ASSERT_FALSE(three.ok());
  EXPECT_THAT(three.status().message(), HasSubstr("flip guard"));
  refs.pop_back();
  auto two = internal::OrientReferences(refs);
  ASSERT_FALSE(two.ok());
  EXPECT_EQ(two.status().message(), "need at least 3 references to orient them, got 2");
}

TEST(VisionStages, TheOutlierCheckFindsTheBumpedReference) {
  const MarkersConfig config = WithoutHeadings();
  const std::vector<double> truth = {10, 200, 300, 45};
  std::vector<internal::ReferenceObservation> refs = Observe(config, truth, DefaultCameraPose());
  EXPECT_FALSE(internal::FindInconsistentReference(refs, truth, false, 1.0).has_value());
  for (cv::Point2d& p : refs[2].points) p.x -= 6;  // moved ~13 mm in the image
  auto bad = internal::FindInconsistentReference(refs, truth, false, 1.0);
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->index, 2u);
  EXPECT_NEAR(bad->error_px, 6, 0.5);
  EXPECT_LT(bad->rest_rms_px, 0.01);
  refs.erase(refs.begin());  // three: nothing to hold out against
  EXPECT_FALSE(internal::FindInconsistentReference(refs, {200, 300, 45}, false, 1.0).has_value());
}

TEST(VisionStages, SelectReferencesNamesTheIdsFound) {
  const MarkersConfig& config = MarkersConfig::Default();
  internal::Detections d;
  auto square = [](float x) {
    return std::vector<cv::Point2f>{{x, 10}, {x + 20, 10}, {x + 20, 30}, {x, 30}};
  };
  for (int id : {3, 12, 0, 0, 2}) {
    d.ids.push_back(id);
    d.corners.push_back(square(40.0f * static_cast<float>(d.ids.size())));
  }
  std::vector<std::string> dropped;
  auto r = internal::SelectReferences(d, config, &dropped);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(r.status().message(), "only 2 of 4 reference markers seen (ids 2, 3); need at least 3");
  EXPECT_THAT(dropped, ::testing::ElementsAre("reference id 0: seen 2 times, not used"));
  d.ids.push_back(1);
  d.corners.push_back(square(400));
  dropped.clear();
  auto ok = internal::SelectReferences(d, config, &dropped);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  ASSERT_EQ(ok->size(), 3u);
  EXPECT_EQ((*ok)[0].id, 3);
  EXPECT_EQ((*ok)[0].detection, 0u);
  EXPECT_EQ((*ok)[2].id, 1);
  EXPECT_EQ((*ok)[2].pixels[1], cv::Point2d(420, 10));
}

TEST(VisionStages, DetectionFindsTheSceneAndInventsNothing) {
  Renderer renderer;
  RandomSceneOptions so;
  so.random_reference_headings = true;
  for (std::uint64_t seed : {3u, 4u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Scene scene = RandomScene(seed, so);
    RenderOptions opt;
    opt.pose = RandomCameraPose(seed, {.rotated_references = true});
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.6;
    opt.seed = seed;
    Image frame = renderer.Render(scene, opt);
    cv::Mat gray;
    cv::cvtColor(AsMat(frame), gray, cv::COLOR_BGR2GRAY);
    const internal::Detector detector =
        internal::MakeDetector(*DictionaryIdByName(scene.dictionary));
    internal::Detections d = internal::DetectMarkers(gray, detector);
    std::multiset<int> got(d.ids.begin(), d.ids.end()), want;
    for (const TruthMarker& t : SceneMarkers(scene)) want.insert(t.id);
    EXPECT_EQ(got, want);
    // Refinement moves every corner to within a fraction of a pixel of the projection.
    internal::RefineCorners(gray, detector.bits, &d);
    for (std::size_t i = 0; i < d.ids.size(); ++i) {
      if (d.ids[i] > 3) continue;
      const SceneMarker& m = scene.reference_markers[d.ids[i]];
      const auto tc = internal::MarkerTableCorners(m.x, m.y, m.side, m.heading_deg, 0);
      for (int j = 0; j < 4; ++j) {
        auto p = ProjectPoint(opt.intrinsics, opt.pose, tc[j].x, tc[j].y, 0);
        EXPECT_LT(std::hypot(p->x - d.corners[i][j].x, p->y - d.corners[i][j].y), 0.3)
            << "reference " << d.ids[i] << " corner " << j;
      }
    }
  }
}

// The frames of vision_benchmark's harder levels.
RenderOptions LevelFrame(std::uint64_t s, double blur) {
  RenderOptions opt;
  opt.pose = RandomCameraPose(s, {.rotated_references = true});
  opt.noise_sigma = 2;
  opt.blur_sigma = blur;
  opt.contrast = 0.85 + 0.3 * ((s * 7919) % 100) / 100.0;
  opt.brightness = -15 + 30 * ((s * 104729) % 100) / 100.0;
  opt.gradient = 0.3 * ((s * 31) % 100) / 100.0;
  opt.gradient_angle_deg = static_cast<double>((s * 37) % 360);
  opt.seed = s;
  return opt;
}

TEST(VisionStages, BlurIsEstimatedFromTheMarkersEdges) {
  Renderer renderer;
  const Scene scene = RandomScene(7, {.random_reference_headings = true});
  internal::Detector detector = internal::MakeDetector(*DictionaryIdByName(scene.dictionary));
  double previous = 0;
  for (double blur : {0.0, 0.6, 1.0, 1.5, 2.0}) {
    SCOPED_TRACE("blur " + std::to_string(blur));
    Image frame = renderer.Render(scene, LevelFrame(7, blur));
    cv::Mat gray;
    cv::cvtColor(AsMat(frame), gray, cv::COLOR_BGR2GRAY);
    const double sigma = internal::EstimateBlurSigma(gray, internal::DetectMarkers(gray, detector));
    EXPECT_GT(sigma, previous);
    EXPECT_LT(std::abs(sigma - blur), blur < 1.6 ? 0.45 : 0.5);
    // The sharpened passes are for blurred frames only.
    EXPECT_EQ(sigma >= internal::kSharpenAboveBlurSigma, blur >= 1.0);
    previous = sigma;
  }
  EXPECT_EQ(internal::EstimateBlurSigma(cv::Mat(720, 1280, CV_8U, cv::Scalar(128)), {}), -1);
}

TEST(VisionStages, SharpenedPassesFindBlurredMarkersAndNothingElse) {
  Renderer renderer;
  RandomSceneOptions so;
  so.random_reference_headings = true;
  internal::Detector detector = internal::MakeDetector(*DictionaryIdByName("DICT_4X4_100"));
  internal::Detector plain = detector;
  plain.sharpened_passes.clear();
  int shown = 0, found = 0, found_plain = 0;
  for (std::uint64_t seed = 424243; seed < 424249; ++seed) {
    const Scene scene = RandomScene(seed, so);
    Image frame = renderer.Render(scene, LevelFrame(seed, 2.0));
    cv::Mat gray;
    cv::cvtColor(AsMat(frame), gray, cv::COLOR_BGR2GRAY);
    std::set<int> truth;
    for (const TruthMarker& t : SceneMarkers(scene)) truth.insert(t.id);
    shown += static_cast<int>(truth.size());
    for (int id : internal::DetectMarkers(gray, detector).ids) {
      EXPECT_TRUE(truth.count(id)) << "false marker " << id << " seed " << seed;
      ++found;
    }
    found_plain += static_cast<int>(internal::DetectMarkers(gray, plain).ids.size());
  }
  RecordProperty("found_percent", std::to_string(100.0 * found / shown));
  EXPECT_GT(found, 0.88 * shown);
  EXPECT_LT(found_plain, 0.7 * shown);
}

TEST(VisionStages, AQuadAroundAnotherMarkerIsNotAMarker) {
  // In this frame aruco reads robot 4's top with its marker inside as a 27 cm "id 40".
  Renderer renderer;
  const std::uint64_t seed = 424264;
  const Scene scene = RandomScene(seed, {.random_reference_headings = true, .flat_markers = 4});
  Image frame = renderer.Render(scene, LevelFrame(seed, 0.6));
  cv::Mat gray;
  cv::cvtColor(AsMat(frame), gray, cv::COLOR_BGR2GRAY);
  const internal::Detector detector = internal::MakeDetector(*DictionaryIdByName(scene.dictionary));
  bool aruco_reads_40 = false;  // aruco alone, in either pass
  for (const auto& params : detector.passes) {
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    cv::aruco::detectMarkers(gray, detector.dictionary, corners, ids, params);
    aruco_reads_40 = aruco_reads_40 || std::find(ids.begin(), ids.end(), 40) != ids.end();
  }
  EXPECT_TRUE(aruco_reads_40);
  internal::Detections d = internal::DetectMarkers(gray, detector);
  EXPECT_EQ(std::find(d.ids.begin(), d.ids.end(), 40), d.ids.end());
  EXPECT_NE(std::find(d.ids.begin(), d.ids.end(), 4), d.ids.end());
}

TEST(VisionStages, RadialUndistortionInvertsItself) {
  internal::RadialUndistortion lens{
      .k1 = 0.13, .k2 = 0.04, .centre = {639.5, 359.5}, .scale = 734.3};
  for (const cv::Point2d p : {cv::Point2d(0, 0), cv::Point2d(1279, 719), cv::Point2d(640, 10),
                              cv::Point2d(639.5, 359.5), cv::Point2d(100, 600)}) {
    const cv::Point2d u = lens.Undistort(p);
    EXPECT_LT(cv::norm(lens.Distort(u) - p), 1e-6) << p;
  }
  // Outward: the corner moves 17 % of its radius.
  EXPECT_NEAR(cv::norm(lens.Undistort({1279, 719}) - lens.centre) / 734.3, 1.17, 0.01);
}

TEST(VisionStages, PlaneMappingRecoversTheCamera) {
  const MarkersConfig config = WithoutHeadings();
  const std::vector<double> headings = {0, 90, 180, 270};
  CameraPose pose = DefaultCameraPose();
  pose.pitch_deg = 3;
  pose.yaw_deg = 40;
  std::vector<internal::ReferenceObservation> refs = Observe(config, headings, pose);
  const CameraIntrinsics k = DefaultIntrinsics();
  const cv::Mat km = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  for (internal::ReferenceObservation& r : refs) {
    for (cv::Point2d& p : r.points) p = cv::Point2d((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy);
  }
  const std::vector<cv::Point3d> obj = internal::ReferenceTableCorners(refs, headings);
  auto pnp = internal::FitPlaneMapping(refs, obj, km, cv::Mat(), {640, 360}, 0.15);
  ASSERT_TRUE(pnp.ok()) << pnp.status().ToString();
  EXPECT_NEAR(pnp->camera[0], pose.x, 1e-6);
  EXPECT_NEAR(pnp->camera[2], pose.z, 1e-6);
  EXPECT_LT(pnp->reference_rms_px, 1e-3);
  // A point at z = 0.09 maps back onto its plane.
  auto robot = ProjectPoint(k, pose, 1.3, 0.4, 0.09);
  const cv::Point2d n((robot->x - k.cx) / k.fx, (robot->y - k.cy) / k.fy);
  auto on_plane = internal::MapToPlane(*pnp, {n, n, n, n}, 0.09);
  ASSERT_TRUE(on_plane.has_value());
  EXPECT_NEAR((*on_plane)[0].x, 1.3, 1e-6);
  EXPECT_NEAR((*on_plane)[0].y, 0.4, 1e-6);
  // A plane above the camera is refused.
  auto too_high = internal::FitPlaneMapping(refs, obj, km, cv::Mat(), {640, 360}, 3.0);
  ASSERT_FALSE(too_high.ok());
  EXPECT_THAT(too_high.status().message(), HasSubstr("is not above the highest marker plane"));
  // Without intrinsics: the homography in pixels.
  for (internal::ReferenceObservation& r : refs) r.points = r.pixels;
  auto h = internal::FitPlaneMapping(refs, obj, cv::Mat(), cv::Mat(), {640, 360}, 0);
  ASSERT_TRUE(h.ok()) << h.status().ToString();
  EXPECT_LT(h->reference_rms_px, 1e-3);
  auto table = ProjectPoint(k, pose, 0.7, 0.9, 0);
  const cv::Point2d t(table->x, table->y);
  EXPECT_NEAR((*internal::MapToPlane(*h, {t, t, t, t}, 0))[0].x, 0.7, 1e-6);
}

}  // namespace
}  // namespace robotteam::vision
