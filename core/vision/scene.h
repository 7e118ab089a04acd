// A synthetic overhead camera: a scene of the workspace (table, areas, blocks, robots, reference
// markers) rendered into an image from a configurable camera.
//
//   Scene scene = Scene::DefaultWorkspace();               // table + reference markers 0..3
//   scene.areas.push_back({"material", 0.10, 0.20, 0.50, 0.60, {200, 230, 200}});
//   scene.blocks.push_back({.id = 17, .shape = BlockShape::kCube, .x = 0.8, .y = 0.5,
//                           .level = 1, .heading_deg = 30});
//   scene.robots.push_back({.id = 4, .x = 1.3, .y = 0.4, .heading_deg = 120});
//   RenderOptions opt;                                      // 1280x720, 2.1 m above the centre
//   opt.pose.pitch_deg = 2;  opt.noise_sigma = 3;  opt.seed = 7;
//   Renderer renderer;                                      // caches marker bitmaps, lens maps
//   Image frame = renderer.Render(scene, opt);
//
// How it draws (docs/vision.md): every surface is a planar polygon in the table frame projected
// through the ideal pinhole camera and painted back to front (ground layer first, then object
// faces by decreasing distance from the camera; back faces culled); markers are drawn with
// cv::aruco::drawMarker, a white quiet zone, and warped in perspective with 4x supersampling
// (antialiased); lens distortion is applied afterwards by remapping the ideal image (rendered
// with a margin) through the distortion model; then blur, lighting (contrast, brightness, a
// linear gradient) and Gaussian noise, all seeded. A Renderer is not thread-safe (it caches);
// use one per thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/vision/camera.h"
#include "core/vision/image.h"

namespace robotteam::vision {

struct Color {
  std::uint8_t r = 0;
  std::uint8_t g = 0;
  std::uint8_t b = 0;
  friend bool operator==(const Color&, const Color&) = default;
};

// A coloured rectangle on the table top (axis-aligned, m).
struct SceneArea {
  std::string name;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  Color color{210, 210, 210};
};

enum class BlockShape { kCube, kCylinder };

struct SceneBlock {
  int id = 10;
  BlockShape shape = BlockShape::kCube;
  double x = 0;  // m, centre
  double y = 0;
  int level = 0;  // the block's top is at 0.05 * (level + 1)
  double heading_deg = 0;
  Color color{200, 60, 50};
  double size = 0.05;         // cube edge / cylinder diameter and height
  double marker_side = 0;     // 0 = the default for the shape (4 cm cube, 3.5 cm cylinder)
  bool draw_marker = true;
};

struct SceneRobot {
  int id = 4;  // its marker's id
  double x = 0;  // m, centre of the body
  double y = 0;
  double heading_deg = 0;
  double length = 0.30;  // along the heading
  double width = 0.20;
  double height = 0.09;
  double marker_side = 0.12;
  Color color{60, 90, 200};
  bool draw_marker = true;
};

// A marker lying flat on the table (z = 0): the reference markers, or loose markers in tests.
struct SceneMarker {
  int id = 0;
  double x = 0;
  double y = 0;
  double side = 0.08;
  double heading_deg = 90;
};

struct Scene {
  double table_length = 2.0;  // x
  double table_width = 1.2;   // y
  Color table_color{225, 205, 170};
  Color background_color{70, 70, 75};  // the floor around the table
  std::string dictionary = "DICT_4X4_100";
  std::vector<SceneMarker> reference_markers;
  std::vector<SceneArea> areas;
  std::vector<SceneBlock> blocks;
  std::vector<SceneRobot> robots;

  // The default workspace of default_workspace.h: table, dictionary and reference markers 0..3;
  // no areas, blocks or robots.
  static Scene DefaultWorkspace();
};

struct RenderOptions {
  CameraIntrinsics intrinsics;  // DefaultIntrinsics(); its distortion is applied
  CameraPose pose;              // DefaultCameraPose()
  double blur_sigma = 0;        // px, Gaussian
  double noise_sigma = 0;       // grey levels (0..255), Gaussian per channel
  double contrast = 1;          // out = contrast * in + brightness ...
  double brightness = 0;
  // ... times (1 + gradient * t), t running -0.5..0.5 across the image along gradient_angle_deg:
  // uneven lighting.
  double gradient = 0;
  double gradient_angle_deg = 0;
  std::uint64_t seed = 1;  // the noise's seed
};

// Where the scene's markers are, exactly (table frame), for tests and the benchmark: every marker
// the scene draws with its id, centre, plane height and heading.
struct TruthMarker {
  int id = 0;
  double x = 0, y = 0, z = 0;
  double heading_deg = 0;
  double side = 0;
};
std::vector<TruthMarker> SceneMarkers(const Scene& scene);

class Renderer {
 public:
  Renderer();
  Renderer(Renderer&&) noexcept;
  Renderer& operator=(Renderer&&) noexcept;
  ~Renderer();
  // Deterministic: the same scene and options give the same image. An unknown dictionary name
  // draws no markers (validate with DictionaryIdByName first).
  Image Render(const Scene& scene, const RenderOptions& options);
  // The same into an existing image, reusing its pixels when the size matches (no allocation per
  // frame: the gateway's loop).
  void RenderInto(const Scene& scene, const RenderOptions& options, Image* image);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Random layouts for tests and the benchmark: `blocks` blocks (ids from 10, cubes and cylinders,
// levels 0..2, random headings) and `robots` robots (ids 4, 5) placed without overlapping each
// other or the reference markers, plus three areas. Seeded; the same seed gives the same scene,
// and the options below left at their defaults give the scene they always gave.
struct RandomSceneOptions {
  int blocks = 12;
  int robots = 2;
  int max_level = 2;
  // Each reference marker taped down at its own uniformly random heading (0..360), as a real
  // table's are; false = all at the default workspace's 90.
  bool random_reference_headings = false;
  // The reference markers' side (m); 0 = the default workspace's 8 cm.
  double reference_side = 0;
  // Robot and block markers scaled by this (a cube's marker is clamped to its top face).
  double marker_scale = 1;
  // Another predefined dictionary ("" = the default workspace's); ids it lacks are not drawn.
  std::string dictionary;
  // Up to 4 loose 5 cm markers lying flat on the table (ids 6..9, appended to
  // reference_markers but not references of the default configuration): exact ground truth for
  // the homography method, which maps the plane z = 0.
  int flat_markers = 0;
};
Scene RandomScene(std::uint64_t seed, const RandomSceneOptions& options = {});
// A random camera pose near the default: position within +-`shift` m, yaw within +-`yaw_deg`
// (plus 180 degrees half of the time when `allow_reverse`), pitch and roll within +-`tilt_deg`,
// height 2.1 +- `height` m; redrawn (same seed stream) until every reference marker's quiet zone
// lies at least 8 px inside the image of `intrinsics`.
struct RandomPoseOptions {
  double shift = 0.03;
  double height = 0.05;
  double tilt_deg = 2;
  double yaw_deg = 2;
  bool allow_reverse = true;
  // The references' side for the check above (0 = the default workspace's), and whether they
  // may lie at any heading (the check then takes the whole circle around the quiet zone).
  double reference_side = 0;
  bool rotated_references = false;
};
CameraPose RandomCameraPose(std::uint64_t seed, const RandomPoseOptions& options = {},
                            const CameraIntrinsics& intrinsics = CameraIntrinsics{});

}  // namespace robotteam::vision
