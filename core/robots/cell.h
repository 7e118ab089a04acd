// The robot cell: what a TeamExecutor (team.h) is given to run on, its drivers (drivers.h) and
// its world model.
//
//   std::unique_ptr<RobotCell> cell = std::make_unique<SimCell>(config.timing, &arm);  // or a
//   StatusOr<std::unique_ptr<TeamExecutor>> team =                  // driver of real hardware
//       TeamExecutor::Create(config, std::move(cell));
//
// The executor reads the world model every step (where the blocks lie, what the robots' bodies
// cover and have reserved, the obstacles) and commands the drivers. What the executor itself
// changes in the world, the arm taking a block from its slot and putting it into its cell, the
// supply adding a block to the material area or taking one away, it reports through
// UpdateBlock, AddBlock and RemoveBlock, so that a cell whose truth lives elsewhere (another
// process, the overhead camera) hears of it. What the mobile robots do to blocks (grip,
// release) their cell puts into its world model itself.
//
// Implementations: SimCell (sim_drivers.h), the simulation in process; RemoteCell
// (services/robotsim/remote_cell.h), a cell in another process over gRPC. A real cell's model
// comes from the overhead camera's block poses and the robots' own odometry.
//
// Threads: a cell is used from the executor's thread only.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/robots/drivers.h"
#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/status.h"

namespace robotteam::robots {

enum class BlockArea { kMaterial, kUnloading, kCarried, kConstruction };
const char* BlockAreaName(BlockArea a);  // "material", "unloading", "carried", "construction"

struct BlockState {
  int id = 0;
  int type = 0;
  Pose2 pose;                 // on the table (the carrier's gripper position while carried)
  double z = 0.0;             // bottom face height
  BlockArea area = BlockArea::kMaterial;
  int carrier = -1;           // robot index, kArmRobot for the arm, -1 none
  int slot = -1;              // unloading slot
  std::optional<Cell> cell;   // construction cell
  int64_t drop_seq = -1;      // order of arrival in the unloading area (oldest: smallest)
};

// Whether a block in `area` stands on the table in the robots' way (the material and the
// unloading areas); the obstacle map holds exactly those blocks.
inline bool BlocksTheWay(BlockArea area) {
  return area == BlockArea::kMaterial || area == BlockArea::kUnloading;
}

// What is known of the cell: blocks, obstacles, the robots' bodies and reservations. In the
// simulation it is the physical truth the simulated drivers act on.
struct WorldModel {
  ObstacleMap map;
  std::vector<BlockState> blocks;
  std::array<Pose2, kRobotCount> robot_pose{};
  std::array<bool, kRobotCount> robot_carrying{};
  std::array<std::vector<Obb>, kRobotCount> reservation{};
  std::array<bool, kRobotCount> waiting{};  // held up by the other robot
  int64_t drops = 0;
  BlockState* Find(int id);
  const BlockState* Find(int id) const;
  // Records `b` (by id; added when new) and keeps the obstacle map in step (BlocksTheWay).
  void Put(const BlockState& b);
  // Forgets block `id`, in the map too. No-op for an unknown id.
  void Erase(int id);
};

class RobotCell {
 public:
  virtual ~RobotCell() = default;
  virtual MobileRobotDriver& mobile(int r) = 0;
  virtual ArmDriver& arm() = 0;
  virtual const WorldModel& world() const = 0;

  // The executor moved block `b` (by id): the arm took it from its slot, or put it into its
  // construction cell.
  virtual void UpdateBlock(const BlockState& b) = 0;
  // The supply put block `b` into the material area, or took block `id` away.
  virtual void AddBlock(const BlockState& b) = 0;
  virtual void RemoveBlock(int id) = 0;

  // Advances the cell by dt seconds: a simulation moves its hardware, a real cell refreshes its
  // drivers' feedback and its world model (its hardware moves in real time).
  virtual void Advance(double dt) = 0;
  // Back to the start: exactly `blocks` lying in the material area, the mobile robots idle at
  // home with full batteries, the arm idle at `arm_ready`. A simulation does so itself; a real
  // cell would have an operator do it and confirm.
  virtual Status Reset(const std::vector<BlockState>& blocks, const JointAngles& arm_ready) = 0;
  // OK while the cell answers; otherwise which robots are lost and why (a driver process that
  // died). The executor checks it every step and stops the team when it fails.
  virtual Status Health() const { return Status::Ok(); }
};

}  // namespace robotteam::robots
