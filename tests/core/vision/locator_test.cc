// Localization on rendered images: accuracy over random layouts and camera poses, lens
// distortion with a calibration file, the flip guard, rejected frames.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/vision/default_workspace.h"
#include "core/vision/internal/planar_pose.h"
#include "core/vision/locator.h"
#include "core/vision/internal/locate_stages.h"
#include "core/vision/opencv_interop.h"
#include "core/vision/scene.h"
#include "tests/util/temp_dir.h"

namespace robotteam::vision {
namespace {

using ::testing::HasSubstr;

// A fixed layout with every kind of marker: both robots, cubes on levels 0..2, cylinders.
Scene FixedScene() {
  Scene s = Scene::DefaultWorkspace();
  s.areas.push_back({"material", 0.2, 0.2, 0.6, 1.0, {205, 225, 205}});
  s.robots.push_back({.id = 4, .x = 0.85, .y = 0.35, .heading_deg = 30});
  s.robots.push_back({.id = 5, .x = 1.20, .y = 0.85, .heading_deg = 250, .color = {200, 80, 70}});
  s.blocks.push_back({.id = 10, .x = 0.40, .y = 0.50, .level = 0, .heading_deg = 12});
  s.blocks.push_back({.id = 11, .shape = BlockShape::kCylinder, .x = 0.40, .y = 0.70,
                      .heading_deg = 200, .color = {120, 170, 235}});
  s.blocks.push_back({.id = 12, .x = 1.50, .y = 0.50, .level = 0, .heading_deg = 45});
  s.blocks.push_back({.id = 13, .x = 1.50, .y = 0.50, .level = 1, .heading_deg = 46});
  s.blocks.push_back({.id = 14, .x = 1.60, .y = 0.80, .level = 0, .heading_deg = 300});
  s.blocks.push_back({.id = 15, .x = 1.60, .y = 0.80, .level = 1, .heading_deg = 300});
  s.blocks.push_back({.id = 16, .shape = BlockShape::kCylinder, .x = 1.60, .y = 0.80, .level = 2,
                      .heading_deg = 95, .color = {240, 200, 90}});
  s.blocks.push_back({.id = 17, .x = 0.15, .y = 0.90, .level = 0, .heading_deg = 359});
  return s;
}

LocateOptions TrueHeights(const Scene& s) {
  LocateOptions o;
  for (const TruthMarker& t : SceneMarkers(s)) o.height_by_id[t.id] = t.z;
  return o;
}

struct Errors {
  double max_pos_mm = 0;
  double max_heading_deg = 0;
  int missing = 0;
};

Errors Compare(const Scene& scene, const Localization& loc, std::string* report) {
  Errors e;
  for (const TruthMarker& t : SceneMarkers(scene)) {
    const LocatedMarker* m = loc.Find(t.id);
    if (m == nullptr) {
      ++e.missing;
      *report += " missing " + std::to_string(t.id);
      continue;
    }
    const double pos = std::hypot(m->x - t.x, m->y - t.y) * 1000;
    const double head = internal::AngleDiffDeg(m->heading_deg, t.heading_deg);
    if (pos > e.max_pos_mm) e.max_pos_mm = pos;
    if (head > e.max_heading_deg) e.max_heading_deg = head;
    if (pos > 2 || head > 0.7) {
      *report += " id " + std::to_string(t.id) + ": " + std::to_string(pos) + " mm " +
                 std::to_string(head) + " deg;";
    }
  }
  return e;
}

TEST(VisionLocate, DefaultViewFindsEveryMarkerAccurately) {
  Renderer renderer;
  const Scene scene = FixedScene();
  RenderOptions opt;
  Image frame = renderer.Render(scene, opt);
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok()) << locator.status().ToString();
  auto loc = locator->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  EXPECT_EQ(loc->method, "pnp");
  EXPECT_EQ(loc->references_seen, 4);
  EXPECT_LT(loc->reference_rms_px, 0.3);
  ASSERT_TRUE(loc->camera_position.has_value());
  EXPECT_NEAR((*loc->camera_position)[0], 1.0, 0.005);
  EXPECT_NEAR((*loc->camera_position)[1], 0.6, 0.005);
  EXPECT_NEAR((*loc->camera_position)[2], 2.1, 0.01);
  std::string report;
  Errors e = Compare(scene, *loc, &report);
  EXPECT_EQ(e.missing, 0) << report;
  EXPECT_LT(e.max_pos_mm, 2.0) << report;
  EXPECT_LT(e.max_heading_deg, 1.0) << report;
  // Covered blocks (12 under 13, 14 and 15 under 16) are not seen, and nothing else is invented.
  EXPECT_EQ(loc->Find(12), nullptr);
  EXPECT_EQ(loc->Find(14), nullptr);
  EXPECT_EQ(loc->markers.size(), SceneMarkers(scene).size());
  const LocatedMarker* robot = loc->Find(4);
  ASSERT_NE(robot, nullptr);
  EXPECT_DOUBLE_EQ(robot->z, 0.09);
  EXPECT_NEAR(robot->side_m, 0.12, 0.001);
  EXPECT_FALSE(robot->reference);
  EXPECT_TRUE(loc->Find(0)->reference);
}

TEST(VisionLocate, RandomLayoutsAndCameraPoses) {
  Renderer renderer;
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok());
  double worst_pos = 0, worst_head = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Scene scene = RandomScene(seed);
    RenderOptions opt;
    opt.pose = RandomCameraPose(seed);
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.5;
    opt.contrast = 0.9 + 0.02 * seed;
    opt.brightness = -10 + 2.0 * seed;
    opt.gradient = 0.02 * seed;
    opt.gradient_angle_deg = 37.0 * seed;
    opt.seed = seed;
    Image frame = renderer.Render(scene, opt);
    auto loc = locator->Locate(frame, TrueHeights(scene));
    ASSERT_TRUE(loc.ok()) << loc.status().ToString();
    std::string report;
    Errors e = Compare(scene, *loc, &report);
    EXPECT_EQ(e.missing, 0) << report;
    EXPECT_LT(e.max_pos_mm, 3.0) << report;
    EXPECT_LT(e.max_heading_deg, 1.5) << report;
    worst_pos = std::max(worst_pos, e.max_pos_mm);
    worst_head = std::max(worst_head, e.max_heading_deg);
  }
  RecordProperty("worst_position_mm", std::to_string(worst_pos));
  RecordProperty("worst_heading_deg", std::to_string(worst_head));
}

MarkersConfig WithoutHeadings() {
  MarkersConfig c = MarkersConfig::Default();
  for (ReferenceMarker& r : c.references) r.heading_deg.reset();
  return c;
}

// A real table's reference markers are taped down however they land, and a markers file gives
// only their ids, centres and sizes: each one's rotation is read from the image.
TEST(VisionLocate, ReferencesTapedAtAnyHeadingNeedNoHeadingInTheFile) {
  Renderer renderer;
  auto pnp = Locator::Create(WithoutHeadings(), DefaultIntrinsics());
  auto homography = Locator::Create(WithoutHeadings());
  ASSERT_TRUE(pnp.ok() && homography.ok());
  RandomSceneOptions so;
  so.random_reference_headings = true;
  for (std::uint64_t seed = 21; seed <= 28; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    so.reference_side = seed % 2 == 0 ? 0.10 : 0.0;
    so.marker_scale = seed % 3 == 0 ? 0.8 : 1.0;
    Scene scene = RandomScene(seed, so);
    RenderOptions opt;
    opt.pose = RandomCameraPose(seed, {.reference_side = so.reference_side,
                                       .rotated_references = true});
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.6;
    opt.seed = seed;
    // The four headings really differ.
    EXPECT_GT(internal::AngleDiffDeg(scene.reference_markers[0].heading_deg,
                        scene.reference_markers[1].heading_deg) +
                  internal::AngleDiffDeg(scene.reference_markers[2].heading_deg,
                            scene.reference_markers[3].heading_deg),
              5.0);
    MarkersConfig config = WithoutHeadings();
    for (ReferenceMarker& r : config.references) r.side = scene.reference_markers[r.id].side;
    auto calibrated = Locator::Create(config, DefaultIntrinsics());
    auto uncalibrated = Locator::Create(config);
    ASSERT_TRUE(calibrated.ok() && uncalibrated.ok());
    Image frame = renderer.Render(scene, opt);
    auto loc = calibrated->Locate(frame, TrueHeights(scene));
    ASSERT_TRUE(loc.ok()) << loc.status().ToString();
    EXPECT_EQ(loc->references_used.size(), 4u);
    EXPECT_TRUE(loc->warnings.empty());
    std::string report;
    Errors e = Compare(scene, *loc, &report);
    EXPECT_EQ(e.missing, 0) << report;
    EXPECT_LT(e.max_pos_mm, 3.0) << report;
    EXPECT_LT(e.max_heading_deg, 1.5) << report;
    EXPECT_EQ(loc->markers.size(), SceneMarkers(scene).size());  // nothing invented
    auto h = uncalibrated->Locate(frame);
    ASSERT_TRUE(h.ok()) << h.status().ToString();
    for (const SceneMarker& r : scene.reference_markers) {
      const LocatedMarker* m = h->Find(r.id);
      ASSERT_NE(m, nullptr) << r.id;
      EXPECT_LT(std::hypot(m->x - r.x, m->y - r.y), 0.001) << r.id;
      EXPECT_LT(internal::AngleDiffDeg(m->heading_deg, r.heading_deg), 0.5) << r.id;
    }
    // One reference hidden: three at their own headings still localise the frame.
    scene.reference_markers.erase(scene.reference_markers.begin() + static_cast<long>(seed % 4));
    auto three = calibrated->Locate(renderer.Render(scene, opt), TrueHeights(scene));
    ASSERT_TRUE(three.ok()) << three.status().ToString();
    EXPECT_EQ(three->references_used.size(), 3u);
    report.clear();
    e = Compare(scene, *three, &report);
    EXPECT_EQ(e.missing, 0) << report;
    EXPECT_LT(e.max_pos_mm, 3.0) << report;
  }
}

TEST(VisionLocate, AFileHeadingTheImageContradictsIsAWarning) {
  Renderer renderer;
  Scene scene = FixedScene();
  scene.reference_markers[2].heading_deg = 200;  // the file says 90
  scene.reference_markers[0].heading_deg = 96;   // within 10 degrees: no warning
  Image frame = renderer.Render(scene, RenderOptions{.noise_sigma = 2, .seed = 4});
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok());
  auto loc = locator->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  ASSERT_EQ(loc->warnings.size(), 1u);
  EXPECT_THAT(loc->warnings[0],
              ::testing::MatchesRegex("reference id 2: the markers file gives heading_deg 90\\.0 "
                                      "but the image shows (199\\.[89]|200\\.[012]); the "
                                      "image's is used"));
  // The image's heading is the one used: every marker is where it is.
  std::string report;
  Errors e = Compare(scene, *loc, &report);
  EXPECT_EQ(e.missing, 0) << report;
  EXPECT_LT(e.max_pos_mm, 2.0) << report;
  EXPECT_LT(internal::AngleDiffDeg(loc->Find(2)->heading_deg, 200), 0.3);
}

TEST(VisionLocate, DistortedLensWithCalibrationYamlWrittenHere) {
  robotteam::testing::TempDir dir;
  const std::string path = dir.File("camera.yaml");
  std::ofstream(path) << R"(%YAML:1.0
---
image_width: 1280
image_height: 720
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1010., 0., 645.2, 0., 1005., 352.7, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.28, 0.11, 0.0012, -0.0008, -0.02 ]
)";
  auto k = LoadCalibration(path);
  ASSERT_TRUE(k.ok()) << k.status().ToString();
  Renderer renderer;
  const Scene scene = FixedScene();
  RenderOptions opt;
  opt.intrinsics = *k;
  opt.pose.pitch_deg = 1.5;
  opt.pose.roll_deg = -1;
  opt.pose.yaw_deg = 1;
  opt.noise_sigma = 2;
  opt.blur_sigma = 0.5;
  Image frame = renderer.Render(scene, opt);

  auto calibrated = Locator::Create(MarkersConfig::Default(), *k);
  ASSERT_TRUE(calibrated.ok());
  auto loc = calibrated->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  std::string report;
  Errors e = Compare(scene, *loc, &report);
  EXPECT_EQ(e.missing, 0) << report;
  EXPECT_LT(e.max_pos_mm, 2.5) << report;
  EXPECT_LT(e.max_heading_deg, 1.0) << report;

  // Ignoring the distortion costs accuracy: the model matters.
  CameraIntrinsics pinhole = *k;
  pinhole.distortion.clear();
  auto naive = Locator::Create(MarkersConfig::Default(), pinhole,
                               LocatorOptions{.max_reference_rms_px = 1000});
  ASSERT_TRUE(naive.ok());
  auto bad = naive->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(bad.ok()) << bad.status().ToString();
  std::string ignored;
  EXPECT_GT(Compare(scene, *bad, &ignored).max_pos_mm, 10.0);
  EXPECT_GT(bad->reference_rms_px, 1.0);
  EXPECT_GT(bad->reference_rms_px, 10 * loc->reference_rms_px);
}

// Without a calibration file the lens's radial distortion is estimated from the markers' shapes:
// the references' corners and every other marker's squareness.
TEST(VisionLocate, AnUncalibratedLensIsEstimatedAndUndistorted) {
  Renderer renderer;
  RandomSceneOptions so;
  so.random_reference_headings = true;
  so.flat_markers = 4;
  auto estimating = Locator::Create(WithoutHeadings());
  auto plain =
      Locator::Create(WithoutHeadings(), std::nullopt,
                      LocatorOptions{.max_reference_rms_px = 100, .estimate_distortion = false});
  ASSERT_TRUE(estimating.ok() && plain.ok());
  for (std::uint64_t seed = 31; seed <= 33; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const Scene scene = RandomScene(seed, so);
    RenderOptions opt;
    opt.intrinsics.distortion = {-0.25, 0.08, 0.0008, -0.0005, 0.0};
    opt.pose = RandomCameraPose(seed, {.rotated_references = true}, opt.intrinsics);
    opt.noise_sigma = 2;
    opt.blur_sigma = 0.8;
    opt.seed = seed;
    Image frame = renderer.Render(scene, opt);
    auto loc = estimating->Locate(frame);
    ASSERT_TRUE(loc.ok()) << loc.status().ToString();
    ASSERT_TRUE(loc->distortion.has_value());
    EXPECT_TRUE(loc->distortion->applied);
    // Barrel distortion is undone by a positive k1 in this (undistorting) model.
    EXPECT_GT(loc->distortion->k1, 0.08);
    EXPECT_LT(loc->distortion->rms_after_px, 0.3);
    EXPECT_GT(loc->distortion->rms_before_px, 0.6);
    auto naive = plain->Locate(frame);
    ASSERT_TRUE(naive.ok()) << naive.status().ToString();
    EXPECT_FALSE(naive->distortion.has_value());
    double worst = 0, worst_naive = 0;
    for (const SceneMarker& m : scene.reference_markers) {  // the markers on the table
      const LocatedMarker* a = loc->Find(m.id);
      const LocatedMarker* b = naive->Find(m.id);
      ASSERT_TRUE(a != nullptr && b != nullptr) << m.id;
      worst = std::max(worst, std::hypot(a->x - m.x, a->y - m.y));
      worst_naive = std::max(worst_naive, std::hypot(b->x - m.x, b->y - m.y));
      // Projections land on the distorted image again.
      auto p = loc->ProjectToImage(m.x, m.y);
      auto truth = ProjectPoint(opt.intrinsics, opt.pose, m.x, m.y, 0);
      EXPECT_LT(std::hypot(p->x - truth->x, p->y - truth->y), 1.5) << m.id;
    }
    EXPECT_LT(worst * 1000, 4.0);
    EXPECT_GT(worst_naive * 1000, 15.0);
  }
  // A distortion-free lens: the fit explains nothing, nothing is applied.
  const Scene scene = RandomScene(34, so);
  auto loc = estimating->Locate(renderer.Render(
      scene, RenderOptions{.pose = RandomCameraPose(34, {.rotated_references = true}),
                           .noise_sigma = 2,
                           .seed = 34}));
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  ASSERT_TRUE(loc->distortion.has_value());
  EXPECT_FALSE(loc->distortion->applied);
  EXPECT_EQ(loc->distortion->k1, 0.0);
  EXPECT_EQ(loc->distortion->k2, 0.0);
}

TEST(VisionLocate, HeightsMatterForRaisedMarkers) {
  Renderer renderer;
  const Scene scene = FixedScene();
  RenderOptions opt;
  opt.pose.x = 0.9;  // off-centre, so parallax is visible everywhere
  Image frame = renderer.Render(scene, opt);
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok());
  // The default configuration has blocks at level 0 (0.05 m): block 16 on level 2 (0.15 m) is
  // misplaced away from the camera's foot point and measures too big ...
  auto level0 = locator->Locate(frame);
  ASSERT_TRUE(level0.ok());
  const LocatedMarker* b = level0->Find(16);
  ASSERT_NE(b, nullptr);
  const double err0 = std::hypot(b->x - 1.60, b->y - 0.80);
  EXPECT_GT(err0, 0.02);
  EXPECT_GT(b->side_m, world::kCylinderMarkerSide * 1.04);
  // ... and with its height given per frame it is right.
  LocateOptions o;
  o.height_by_id[16] = world::BlockTopZ(2);
  auto right = locator->Locate(frame, o);
  ASSERT_TRUE(right.ok());
  b = right->Find(16);
  ASSERT_NE(b, nullptr);
  EXPECT_DOUBLE_EQ(b->z, 0.15);
  EXPECT_LT(std::hypot(b->x - 1.60, b->y - 0.80), 0.002);
  EXPECT_NEAR(b->side_m, world::kCylinderMarkerSide, 0.001);
  // The robots' 9 cm comes from the configuration.
  EXPECT_LT(std::hypot(right->Find(5)->x - 1.20, right->Find(5)->y - 0.85), 0.002);
}

TEST(VisionLocate, HomographyWithoutIntrinsicsIsExactOnTheTable) {
  Renderer renderer;
  Scene scene = FixedScene();
  // Loose markers lying on the table (z = 0) besides the references.
  scene.reference_markers.push_back({.id = 7, .x = 0.7, .y = 0.9, .side = 0.06, .heading_deg = 10});
  scene.reference_markers.push_back(
      {.id = 8, .x = 1.8, .y = 0.3, .side = 0.06, .heading_deg = 200});
  RenderOptions opt;
  opt.pose.pitch_deg = 2;
  opt.pose.yaw_deg = -1.5;
  opt.noise_sigma = 2;
  Image frame = renderer.Render(scene, opt);
  auto locator = Locator::Create(MarkersConfig::Default(), std::nullopt);
  ASSERT_TRUE(locator.ok());
  auto loc = locator->Locate(frame);
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  EXPECT_EQ(loc->method, "homography");
  EXPECT_FALSE(loc->camera_position.has_value());
  for (int id : {7, 8}) {
    const LocatedMarker* m = loc->Find(id);
    ASSERT_NE(m, nullptr) << id;
    const SceneMarker& t = scene.reference_markers[id == 7 ? 4 : 5];
    EXPECT_LT(std::hypot(m->x - t.x, m->y - t.y), 0.002) << id;
    EXPECT_LT(internal::AngleDiffDeg(m->heading_deg, t.heading_deg), 0.5) << id;
  }
  // A raised marker is pushed away from the camera's foot point by about z / height of its
  // distance to it (documented as approximate): robot 5 at 9 cm, 0.31 m from the foot point.
  const LocatedMarker* r = loc->Find(5);
  ASSERT_NE(r, nullptr);
  const double err = std::hypot(r->x - 1.20, r->y - 0.85);
  EXPECT_GT(err, 0.008);
  EXPECT_LT(err, 0.03);
  EXPECT_DOUBLE_EQ(r->z, 0.0);
}

TEST(VisionLocate, FewerThanThreeReferencesIsRejected) {
  Renderer renderer;
  Scene scene = FixedScene();
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok());

  // Occlude references in the image itself (a hand, a box): three still suffice ...
  Image frame = renderer.Render(scene, RenderOptions{});
  cv::Mat m = AsMat(frame);
  auto cover = [&](int id) {
    const SceneMarker& r = scene.reference_markers[id];
    auto c = ProjectPoint(DefaultIntrinsics(), DefaultCameraPose(), r.x, r.y, 0);
    cv::circle(m, cv::Point(static_cast<int>(c->x), static_cast<int>(c->y)), 30,
               cv::Scalar(90, 60, 40), -1);
  };
  cover(1);
  auto three = locator->Locate(frame);
  ASSERT_TRUE(three.ok()) << three.status().ToString();
  EXPECT_EQ(three->references_seen, 3);
  EXPECT_THAT(three->references_used, ::testing::ElementsAre(0, 2, 3));
  EXPECT_LT(std::hypot(three->Find(4)->x - 0.85, three->Find(4)->y - 0.35), 0.003);
  // ... two do not.
  cover(3);
  auto two = locator->Locate(frame);
  ASSERT_FALSE(two.ok());
  EXPECT_EQ(two.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(two.status().message(),
            "only 2 of 4 reference markers seen (ids 0, 2); need at least 3");

  // Removed from the scene, without intrinsics as well.
  scene.reference_markers.erase(scene.reference_markers.begin(),
                                scene.reference_markers.begin() + 3);
  Image one_ref = renderer.Render(scene, RenderOptions{});
  auto homography = Locator::Create(MarkersConfig::Default());
  ASSERT_TRUE(homography.ok());
  auto one = homography->Locate(one_ref);
  ASSERT_FALSE(one.ok());
  EXPECT_EQ(one.status().message(), "only 1 of 4 reference markers seen (ids 3); need at least 3");
  scene.reference_markers.clear();
  auto none = locator->Locate(renderer.Render(scene, RenderOptions{}));
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().message(), "only 0 of 4 reference markers seen; need at least 3");
}

TEST(VisionLocate, AReferenceThatFitsBadlyIsLeftOut) {
  // Reference 2 was bumped 3 cm from where the markers file says it is (or is half occluded):
  // the other three agree, so it is left out and the rest stays accurate.
  Renderer renderer;
  Scene scene = FixedScene();
  scene.reference_markers[2].x -= 0.03;
  Image frame = renderer.Render(scene, RenderOptions{.noise_sigma = 2});
  for (bool calibrated : {true, false}) {
    SCOPED_TRACE(calibrated ? "pnp" : "homography");
    auto locator = calibrated ? Locator::Create(MarkersConfig::Default(), DefaultIntrinsics())
                              : Locator::Create(MarkersConfig::Default());
    ASSERT_TRUE(locator.ok());
    auto loc = locator->Locate(frame, TrueHeights(scene));
    ASSERT_TRUE(loc.ok()) << loc.status().ToString();
    EXPECT_EQ(loc->references_seen, 4);
    EXPECT_THAT(loc->references_used, ::testing::ElementsAre(0, 1, 3));
    ASSERT_FALSE(loc->dropped.empty());
    EXPECT_THAT(loc->dropped[0], HasSubstr("reference id 2: fits the other references badly"));
    EXPECT_LT(loc->reference_rms_px, 0.3);
    // The bumped marker is reported where it really is.
    EXPECT_NEAR(loc->Find(2)->x, 1.91, 0.002);
    EXPECT_LT(std::hypot(loc->Find(13)->x - 1.50, loc->Find(13)->y - 0.50),
              calibrated ? 0.002 : 0.05);
  }
}

// A markers file whose reference positions are mirrored (ids 0 and 3, 1 and 2 swapped: the
// table frame would be left-handed as seen from the camera). The only camera that fits sits below
// the table looking up; both methods refuse the frame instead of returning mirrored positions.
TEST(VisionLocate, FlipGuardRejectsAMirroredReferenceLayout) {
  Renderer renderer;
  Image frame = renderer.Render(FixedScene(), RenderOptions{});
  MarkersConfig mirrored = MarkersConfig::Default();
  for (ReferenceMarker& r : mirrored.references) r.y = world::kTableWidth - r.y;
  auto pnp = Locator::Create(mirrored, DefaultIntrinsics());
  ASSERT_TRUE(pnp.ok());
  auto a = pnp->Locate(frame);
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(a.status().message(), HasSubstr("flip guard"));
  auto homography = Locator::Create(mirrored);
  ASSERT_TRUE(homography.ok());
  auto b = homography->Locate(frame);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.status().message(), HasSubstr("flip guard"));
}

// The pose choice among planar-pose candidates: only a camera above the table, looking down, with
// the table in front of it; near-ties go to the more downward-looking camera.
TEST(VisionLocate, FlipGuardChoosesTheCameraAboveTheTable) {
  // Truth: the default overhead camera.
  const CameraPose pose = DefaultCameraPose();
  const std::array<double, 9> r = RotationTableFromCamera(pose);
  cv::Matx33d r_ct = cv::Matx33d(r.data()).t();
  cv::Vec3d t = -(r_ct * cv::Vec3d(pose.x, pose.y, pose.z));
  cv::Vec3d rvec;
  cv::Rodrigues(r_ct, rvec);
  std::vector<cv::Point3d> obj;
  for (const auto& m : world::kReferenceMarkers) {
    for (const cv::Point3d& p : internal::MarkerTableCorners(m.x, m.y, m.side, 90, 0))
      obj.push_back(p);
  }
  // A camera at the mirror position below the table looking up sees the same image. Listed first
  // and with the lower error it still loses.
  cv::Vec3d c_below(pose.x, pose.y, -pose.z);
  cv::Matx33d r_up(1, 0, 0, 0, 1, 0, 0, 0, 1);  // camera looking up (+z) from below
  cv::Vec3d rvec_below;
  cv::Rodrigues(r_up, rvec_below);
  cv::Vec3d t_below = -(r_up * c_below);
  std::vector<cv::Mat> rvecs = {cv::Mat(rvec_below).clone(), cv::Mat(rvec).clone()};
  std::vector<cv::Mat> tvecs = {cv::Mat(t_below).clone(), cv::Mat(t).clone()};
  internal::PoseChoice c = internal::ChoosePlanarPose(rvecs, tvecs, {0.1, 0.2}, obj, 0.0);
  EXPECT_EQ(c.index, 1);
  EXPECT_THAT(c.rejected_reasons, HasSubstr("candidate 0 puts the camera at z = -2.1"));
  EXPECT_FALSE(c.ambiguous);
  // Both below: nothing acceptable.
  std::vector<cv::Mat> only_below_r = {rvecs[0]}, only_below_t = {tvecs[0]};
  EXPECT_EQ(internal::ChoosePlanarPose(only_below_r, only_below_t, {0.1}, obj, 0.0).index, -1);

  // Two acceptable candidates that fit about as well: the more downward-looking camera wins.
  CameraPose tilted = pose;
  tilted.pitch_deg = 25;
  const std::array<double, 9> r2 = RotationTableFromCamera(tilted);
  cv::Matx33d r2_ct = cv::Matx33d(r2.data()).t();
  cv::Vec3d rvec2;
  cv::Rodrigues(r2_ct, rvec2);
  cv::Vec3d t2 = -(r2_ct * cv::Vec3d(tilted.x, tilted.y, tilted.z));
  std::vector<cv::Mat> rv2 = {cv::Mat(rvec2).clone(), cv::Mat(rvec).clone()};
  std::vector<cv::Mat> tv2 = {cv::Mat(t2).clone(), cv::Mat(t).clone()};
  internal::PoseChoice amb = internal::ChoosePlanarPose(rv2, tv2, {0.20, 0.25}, obj, 0.0);
  EXPECT_TRUE(amb.ambiguous);
  EXPECT_EQ(amb.index, 1);
  // A clear winner by error is kept even if tilted.
  internal::PoseChoice clear = internal::ChoosePlanarPose(rv2, tv2, {0.20, 2.0}, obj, 0.0);
  EXPECT_FALSE(clear.ambiguous);
  EXPECT_EQ(clear.index, 0);
}

TEST(VisionLocate, SingleMarkerPoseIsAmbiguousButTheHeadingIsNot) {
  // Why the per-marker pose is not used: for a small block marker, solvePnP's two planar
  // solutions fit its four corners almost equally (the flip), so its normal is unreliable.
  Renderer renderer;
  const Scene scene = FixedScene();
  Image frame = renderer.Render(scene, RenderOptions{.noise_sigma = 2, .seed = 3});
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  auto loc = locator->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(loc.ok());
  const LocatedMarker* m = loc->Find(10);
  ASSERT_NE(m, nullptr);
  const double s = world::kCubeMarkerSide / 2;
  std::vector<cv::Point3d> obj = {{-s, s, 0}, {s, s, 0}, {s, -s, 0}, {-s, -s, 0}};
  std::vector<cv::Point2d> img;
  for (const Point2& p : m->image_corners) img.push_back(cv::Point2d(p.x, p.y));
  const CameraIntrinsics k = DefaultIntrinsics();
  cv::Mat km = (cv::Mat_<double>(3, 3) << k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat errs;
  cv::solvePnPGeneric(obj, img, km, cv::Mat(), rvecs, tvecs, false, cv::SOLVEPNP_IPPE_SQUARE,
                      cv::noArray(), cv::noArray(), errs);
  ASSERT_EQ(rvecs.size(), 2u);
  errs.convertTo(errs, CV_64F);
  // Both fit to a fraction of a pixel ...
  EXPECT_LT(errs.at<double>(0), 0.5);
  EXPECT_LT(errs.at<double>(1), 0.5);
  // ... yet their normals differ by degrees.
  cv::Matx33d r0, r1;
  cv::Rodrigues(rvecs[0], r0);
  cv::Rodrigues(rvecs[1], r1);
  const cv::Vec3d n0(r0(0, 2), r0(1, 2), r0(2, 2)), n1(r1(0, 2), r1(1, 2), r1(2, 2));
  EXPECT_GT(std::acos(std::clamp(n0.dot(n1), -1.0, 1.0)) * 180 / M_PI, 2.0);
  // Our heading (from the reference camera and the plane) is right.
  EXPECT_LT(internal::AngleDiffDeg(m->heading_deg, 12), 1.0);
}

TEST(VisionLocate, MirroredImageIsRejected) {
  // A mirrored image: markers read mirrored are not in the dictionary (not detected) or come out
  // with corners counterclockwise; either way no mirrored position is returned.
  Renderer renderer;
  Image frame = renderer.Render(FixedScene(), RenderOptions{});
  cv::Mat m = AsMat(frame);
  cv::flip(m, m, 1);
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  auto loc = locator->Locate(frame);
  EXPECT_FALSE(loc.ok());
}

TEST(VisionLocate, RejectsImagesThatDoNotMatchTheCalibration) {
  auto locator = Locator::Create(MarkersConfig::Default(), DefaultIntrinsics());
  ASSERT_TRUE(locator.ok());
  auto empty = locator->Locate(Image());
  EXPECT_EQ(empty.status().message(), "the image is empty");
  auto small = locator->Locate(Image(640, 480));
  EXPECT_EQ(small.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(small.status().message(), "the image is 640x480 but the calibration is for 1280x720");
  MarkersConfig c = MarkersConfig::Default();
  c.dictionary = "DICT_NOPE";
  auto bad = Locator::Create(c);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(),
              HasSubstr("unknown dictionary \"DICT_NOPE\"; valid: DICT_4X4_50"));
}

TEST(VisionRender, IsDeterministicAndSeeded) {
  Renderer renderer;
  const Scene scene = RandomScene(5);
  RenderOptions opt{.noise_sigma = 5, .seed = 9};
  Image a = renderer.Render(scene, opt);
  Image b = Renderer().Render(scene, opt);
  ASSERT_EQ(a.size_bytes(), 1280u * 720u * 3u);
  EXPECT_TRUE(std::equal(a.data(), a.data() + a.size_bytes(), b.data()));
  opt.seed = 10;
  Image c = renderer.Render(scene, opt);
  EXPECT_FALSE(std::equal(a.data(), a.data() + a.size_bytes(), c.data()));
  EXPECT_EQ(RandomScene(5).blocks.size(), scene.blocks.size());
  EXPECT_GE(scene.blocks.size(), 10u);
  EXPECT_EQ(scene.robots.size(), 2u);
}

TEST(VisionRender, DrawsWhereTheCameraModelProjects) {
  // The detected centre of a marker is where ProjectPoint puts it, with distortion and tilt.
  Renderer renderer;
  Scene scene = FixedScene();
  RenderOptions opt;
  opt.intrinsics.distortion = {-0.2, 0.05, 0.001, 0.0005, 0.0};
  opt.pose.pitch_deg = 2;
  opt.pose.yaw_deg = 180;
  Image frame = renderer.Render(scene, opt);
  auto locator = Locator::Create(MarkersConfig::Default(), opt.intrinsics);
  auto loc = locator->Locate(frame, TrueHeights(scene));
  ASSERT_TRUE(loc.ok()) << loc.status().ToString();
  for (const TruthMarker& t : SceneMarkers(scene)) {
    const LocatedMarker* m = loc->Find(t.id);
    ASSERT_NE(m, nullptr) << t.id;
    auto p = ProjectPoint(opt.intrinsics, opt.pose, t.x, t.y, t.z);
    EXPECT_LT(std::hypot(p->x - m->image_centre.x, p->y - m->image_centre.y), 0.5) << t.id;
  }
  // The camera recovered from the references is the one rendered.
  EXPECT_NEAR((*loc->camera_position)[2], 2.1, 0.01);
}

}  // namespace
}  // namespace robotteam::vision
