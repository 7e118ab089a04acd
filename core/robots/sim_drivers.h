// The simulated cell: the world the simulated drivers act on (blocks, robots' poses and
// reservations) and the drivers themselves, one implementation of drivers.h. TeamExecutor
// (team.h) runs on them.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/robots/arm.h"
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

// The physical truth the simulated drivers act on: blocks, robots' poses and reservations.
struct SimWorld {
  ObstacleMap map;
  std::vector<BlockState> blocks;
  std::array<Pose2, kRobotCount> robot_pose{};
  std::array<bool, kRobotCount> robot_carrying{};
  std::array<std::vector<Obb>, kRobotCount> reservation{};
  std::array<bool, kRobotCount> waiting{};  // held up by the other robot
  int64_t drops = 0;
  BlockState* Find(int id);
};

struct SimTiming {
  RobotLimits limits;
  NavParams nav;
  double grip_time = 1.0;
  double release_time = 0.5;
  double battery_per_metre = 0.0025;  // 1 % per 4 m: a charge lasts 400 m
};

// Simulated mobile robot `index` in `world` (not owned; must outlive it).
class SimMobileRobot : public MobileRobotDriver {
 public:
  SimMobileRobot(int index, SimWorld* world, SimTiming timing);
  Status NavigateTo(const Pose2& goal) override;
  Status DriveStraight(double metres, int touch_block) override;
  Status Grip(int block_id) override;
  Status Release() override;
  MobileFeedback Feedback() const override;
  void Stop() override;
  void Advance(double dt) override;
  const NavStats& nav_stats() const { return nav_.stats(); }
  // Lattice (A*) fallbacks over the robot's whole life.
  int astar_total() const { return astar_done_ + nav_.stats().astar_runs; }
  // Puts the robot at `p`, idle, battery full (Reset).
  void Teleport(const Pose2& p);

 private:
  enum class Action { kNone, kNavigate, kGrip, kRelease };
  NavContext Context() const;
  int index_;
  SimWorld* world_;
  SimTiming timing_;
  Navigator nav_;
  Action action_ = Action::kNone;
  double action_left_ = 0.0;
  int action_block_ = -1;
  int touch_block_ = -1;
  bool docking_in_ = false;  // a straight drive into a grip pose (touch_block_ is its block)
  int astar_done_ = 0;
  MobileFeedback fb_;
};

class SimArm : public ArmDriver {
 public:
  SimArm(const ArmKinematics* arm, SimWorld* world);
  Status MoveTo(const JointAngles& target, double seconds) override;
  Status SetMagnet(bool on, double seconds) override;
  ArmFeedback Feedback() const override { return fb_; }
  void Stop() override;
  void Advance(double dt) override;
  void Teleport(const JointAngles& q);

 private:
  const ArmKinematics* arm_;
  SimWorld* world_;
  JointAngles from_, to_;
  double move_total_ = 0.0, move_done_ = 0.0;
  double magnet_left_ = 0.0;
  bool magnet_target_ = false;
  ArmFeedback fb_;
};

}  // namespace robotteam::robots
