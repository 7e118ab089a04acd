// The workspace map from the overhead camera: each update takes a frame (rendered from the
// simulation by the synthetic camera, or read from a real one), localises the markers
// (core/vision) and turns them into map blocks. Ground truth never enters the map: the
// simulation's state is used only to render the frame (and, by tests, to measure the error).
//
//   auto map = CameraMap::Create(spec, {.device = ""});   // "" renders the simulation
//   TeamControl team(options, std::move(executor), &planner, &sink, map->get());
//
// What the map holds: every block marker seen, with its table position, heading, the area that
// contains it and, in the construction area, the cell it occupies (level from the gateway's own
// construction state, since stacked blocks differ only in height). A marker not seen in a frame
// keeps its last pose and is marked stale; a frame with fewer than 3 reference markers is
// rejected (counted, its reason kept and logged) and the map stays as it was.
//
// Not thread-safe; TeamControl calls it from one thread at a time.
#pragma once

#include <map>
#include <memory>
#include <string>

#include "core/status.h"
#include "core/workspace.h"
#include "services/gateway/team_control.h"

namespace robotteam::gateway {

struct CameraMapOptions {
  // "" renders the simulation; otherwise an OpenCV VideoCapture source (a device index such as
  // "0", a file or a URL).
  std::string device;
  // OpenCV YAML calibration of a real camera (the synthetic one's intrinsics are known).
  std::string calibration;
  // Synthetic camera: sensor noise (grey levels) and blur (px), seeded.
  double noise_sigma = 2;
  double blur_sigma = 0.5;
  uint64_t seed = 1;
};

class CameraMap final : public MapSource {
 public:
  // INVALID_ARGUMENT for a bad calibration; UNAVAILABLE when the device cannot be opened.
  static StatusOr<std::unique_ptr<CameraMap>> Create(const WorkspaceSpec& spec,
                                                     CameraMapOptions options);
  ~CameraMap() override;

  void Update(const robots::TeamStatus& truth, v1::WorkspaceMap* map) override;
  StatusOr<v1::CameraFrame> Frame(const robots::TeamStatus& truth, bool annotate) override;

 private:
  struct Impl;
  explicit CameraMap(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace robotteam::gateway
