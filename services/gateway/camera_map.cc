#include "services/gateway/camera_map.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <opencv2/videoio.hpp>

#include "core/robots/geometry.h"
#include "core/vision/locate_tool.h"
#include "core/vision/locator.h"
#include "core/vision/markers_config.h"
#include "core/vision/opencv_interop.h"
#include "core/vision/scene.h"
#include "services/common/convert.h"

namespace robotteam::gateway {
namespace {

constexpr double kBlockHeight = 0.05;
constexpr double kRadToDeg = 180.0 / M_PI;

v1::MapBlock::Area AreaAt(double x, double y) {
  const robots::Vec2 p{x, y};
  if (robots::ConstructionArea().Contains(p)) return v1::MapBlock::CONSTRUCTION;
  if (robots::UnloadingArea().Contains(p)) return v1::MapBlock::UNLOADING;
  if (robots::MaterialArea().Contains(p)) return v1::MapBlock::MATERIAL;
  return v1::MapBlock::CARRIED;  // off every area: on a robot
}

// The construction cell under (x, y) on level 0, if any.
std::optional<Cell> CellUnder(const WorkspaceSpec& spec, double x, double y) {
  std::optional<Cell> best;
  double best_d = 0.015;  // within 1.5 cm of a cell centre (cells are 5 cm apart)
  for (int row = 0; row < spec.rows(); ++row) {
    for (int col = 0; col < spec.cols(); ++col) {
      StatusOr<robots::Vec3> c = robots::CellCentre(Cell{0, row, col});
      if (!c.ok()) continue;
      const double d = std::hypot(c->x - x, c->y - y);
      if (d < best_d) {
        best_d = d;
        best = Cell{0, row, col};
      }
    }
  }
  return best;
}

// The top filled level of a column of the construction, or -1.
int TopLevel(const Structure& built, int row, int col) {
  int top = -1;
  for (int level = 0; level < built.spec().levels(); ++level) {
    if (built.BlockAt(Cell{level, row, col})) top = level;
  }
  return top;
}

}  // namespace

struct CameraMap::Impl {
  const WorkspaceSpec& spec;
  CameraMapOptions options;
  vision::Locator locator;
  vision::Renderer renderer;
  vision::RenderOptions render;
  std::optional<cv::VideoCapture> device;
  vision::Image frame;
  std::optional<vision::Localization> last;
  uint64_t frames = 0;

  // The simulation drawn as the camera sees it (blocks on robots are hidden in their grippers).
  vision::Scene SceneOf(const robots::TeamStatus& truth) const {
    vision::Scene scene = vision::Scene::DefaultWorkspace();
    auto area = [&](const char* name, const robots::Rect& r, vision::Color c) {
      scene.areas.push_back({name, r.x_min, r.y_min, r.x_max, r.y_max, c});
    };
    area("material", robots::MaterialArea(), {215, 225, 205});
    area("unloading", robots::UnloadingArea(), {225, 215, 195});
    area("construction", robots::ConstructionArea(), {205, 215, 230});
    for (const robots::BlockState& b : truth.blocks) {
      if (b.area == robots::BlockArea::kCarried) continue;
      vision::SceneBlock block;
      block.id = b.id;
      block.shape = b.type == 0 ? vision::BlockShape::kCube : vision::BlockShape::kCylinder;
      block.x = b.pose.x;
      block.y = b.pose.y;
      block.level = b.cell ? b.cell->level : 0;
      block.heading_deg = b.pose.theta * kRadToDeg;
      block.color = b.type == 0 ? vision::Color{200, 60, 50} : vision::Color{60, 140, 210};
      scene.blocks.push_back(block);
    }
    for (int r = 0; r < robots::kRobotCount; ++r) {
      const robots::RobotStatus& rs = truth.robots[static_cast<size_t>(r)];
      scene.robots.push_back({.id = robots::kRobotMarkerIds[static_cast<size_t>(r)],
                              .x = rs.pose.x, .y = rs.pose.y,
                              .heading_deg = rs.pose.theta * kRadToDeg});
    }
    return scene;
  }

  Status Capture(const robots::TeamStatus& truth) {
    if (!device) {
      render.seed = options.seed + frames;
      renderer.RenderInto(SceneOf(truth), render, &frame);
      return Status::Ok();
    }
    cv::Mat mat;
    if (!device->read(mat) || mat.empty()) return Status::Unavailable("the camera gave no frame");
    frame = vision::FromMat(mat);
    return Status::Ok();
  }
};

CameraMap::CameraMap(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CameraMap::~CameraMap() = default;

StatusOr<std::unique_ptr<CameraMap>> CameraMap::Create(const WorkspaceSpec& spec,
                                                       CameraMapOptions options) {
  vision::RenderOptions render;
  render.noise_sigma = options.noise_sigma;
  render.blur_sigma = options.blur_sigma;
  std::optional<vision::CameraIntrinsics> intrinsics = render.intrinsics;
  if (!options.calibration.empty()) {
    StatusOr<vision::CameraIntrinsics> loaded = vision::LoadCalibration(options.calibration);
    if (!loaded.ok()) return loaded.status();
    intrinsics = *loaded;
  }
  StatusOr<vision::Locator> locator = vision::Locator::Create(vision::MarkersConfig::Default(),
                                                              intrinsics);
  if (!locator.ok()) return locator.status();
  auto impl = std::unique_ptr<Impl>(new Impl{.spec = spec, .options = options,
                                             .locator = std::move(*locator), .render = render});
  if (!options.device.empty()) {
    impl->device.emplace();
    const bool is_index = options.device.find_first_not_of("0123456789") == std::string::npos;
    const bool opened = is_index ? impl->device->open(std::stoi(options.device))
                                 : impl->device->open(options.device);
    if (!opened) return Status::Unavailable("cannot open the camera \"" + options.device + "\"");
  }
  return std::unique_ptr<CameraMap>(new CameraMap(std::move(impl)));
}

void CameraMap::Update(const robots::TeamStatus& truth, v1::WorkspaceMap* map) {
  Impl& m = *impl_;
  if (Status s = m.Capture(truth); !s.ok()) {
    map->set_frames_rejected(map->frames_rejected() + 1);
    map->set_last_rejection(s.ToString());
    spdlog::warn("camera frame rejected: {}", s.ToString());
    return;
  }
  ++m.frames;
  map->set_frames(map->frames() + 1);
  // Stacked blocks differ only in height, and a marker's table position depends on the height
  // assumed for it (parallax). So the frame is localised once per construction level; a block
  // marker is taken at the level whose position falls on a cell whose column's top block (the
  // gateway's own construction state) is on that level, and at table height otherwise.
  std::vector<StatusOr<vision::Localization>> passes;
  for (int level = 0; level < m.spec.levels(); ++level) {
    vision::LocateOptions heights;
    for (const robots::BlockState& b : truth.blocks) {
      heights.height_by_id[b.id] = kBlockHeight * (level + 1);
    }
    passes.push_back(m.locator.Locate(m.frame, heights));
    if (!passes.back().ok()) break;  // the frame itself is rejected
  }
  StatusOr<vision::Localization> located = passes.front();
  if (located.ok()) {
    for (vision::LocatedMarker& marker : located->markers) {
      if (marker.reference || marker.id < robots::kFirstBlockMarkerId) continue;
      for (int level = m.spec.levels() - 1; level > 0; --level) {
        const auto& pass = passes[static_cast<size_t>(level)]->markers;
        auto it = std::find_if(pass.begin(), pass.end(),
                               [&](const vision::LocatedMarker& x) { return x.id == marker.id; });
        if (it == pass.end()) continue;
        std::optional<Cell> under = CellUnder(m.spec, it->x, it->y);
        if (under && TopLevel(truth.construction, under->row, under->col) == level) {
          marker = *it;
          break;
        }
      }
    }
  }
  if (!located.ok()) {
    map->set_frames_rejected(map->frames_rejected() + 1);
    map->set_last_rejection(located.status().ToString());
    spdlog::warn("camera frame rejected: {}", located.status().ToString());
    return;
  }
  m.last = *located;
  std::map<int, v1::MapBlock> blocks;
  for (const v1::MapBlock& b : map->blocks()) {
    blocks[b.id()] = b;
    blocks[b.id()].set_stale(true);  // until seen in this frame
  }
  std::map<int, int> types;  // the block registry: which marker is on which kind of block
  for (const robots::BlockState& b : truth.blocks) types[b.id] = b.type;
  for (const vision::LocatedMarker& marker : located->markers) {
    if (marker.reference || !types.count(marker.id)) continue;
    v1::MapBlock& b = blocks[marker.id];
    b.set_id(marker.id);
    b.set_block(m.spec.block_types()[static_cast<size_t>(types[marker.id])].name);
    b.mutable_pose()->set_x(marker.x);
    b.mutable_pose()->set_y(marker.y);
    b.mutable_pose()->set_heading_deg(marker.heading_deg);
    b.set_area(AreaAt(marker.x, marker.y));
    b.set_stale(false);
    b.clear_placed_at();
    if (b.area() == v1::MapBlock::CONSTRUCTION) {
      if (std::optional<Cell> under = CellUnder(m.spec, marker.x, marker.y)) {
        const int level = static_cast<int>(std::lround(marker.z / kBlockHeight)) - 1;
        convert::ActionToProto(m.spec, Action{Cell{level, under->row, under->col}, types[marker.id]},
                               b.mutable_placed_at());
      }
    }
  }
  map->clear_blocks();
  for (auto& [id, b] : blocks) *map->add_blocks() = std::move(b);
  convert::MillisToTimestamp(std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::system_clock::now().time_since_epoch())
                                 .count(),
                             map->mutable_update_time());
}

StatusOr<v1::CameraFrame> CameraMap::Frame(const robots::TeamStatus& truth, bool annotate) {
  Impl& m = *impl_;
  RT_RETURN_IF_ERROR(m.Capture(truth));
  vision::Image image = m.frame;
  if (annotate) {
    StatusOr<vision::Localization> located = m.locator.Locate(image);
    if (located.ok()) image = vision::AnnotateImage(image, *located);
  }
  StatusOr<std::string> png = vision::EncodePng(image);
  if (!png.ok()) return png.status();
  v1::CameraFrame out;
  out.set_png(std::move(*png));
  out.set_width(image.width());
  out.set_height(image.height());
  convert::MillisToTimestamp(std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::system_clock::now().time_since_epoch())
                                 .count(),
                             out.mutable_time());
  return out;
}

}  // namespace robotteam::gateway
