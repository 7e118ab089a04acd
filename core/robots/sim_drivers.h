// The simulated cell: the simulated drivers (one implementation of drivers.h) acting on a
// WorldModel that is the physical truth, and SimCell, which puts them together as the RobotCell
// (cell.h) a TeamExecutor (team.h) runs on by default.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "core/robots/arm.h"
#include "core/robots/cell.h"
#include "core/robots/drivers.h"
#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/status.h"

namespace robotteam::robots {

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
  SimMobileRobot(int index, WorldModel* world, SimTiming timing);
  Status NavigateTo(const Pose2& goal) override;
  Status DriveStraight(double metres, int touch_block) override;
  Status Grip(int block_id) override;
  Status Release() override;
  MobileFeedback Feedback() const override;
  void Stop() override;
  void Advance(double dt) override;
  const NavStats& nav_stats() const { return nav_.stats(); }
  // Puts the robot at `p`, idle, battery full (Reset).
  void Teleport(const Pose2& p);

 private:
  enum class Action { kNone, kNavigate, kGrip, kRelease };
  NavContext Context() const;
  int index_;
  WorldModel* world_;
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
  SimArm(const ArmKinematics* arm, WorldModel* world);
  Status MoveTo(const JointAngles& target, double seconds) override;
  Status SetMagnet(bool on, double seconds) override;
  ArmFeedback Feedback() const override { return fb_; }
  void Stop() override;
  void Advance(double dt) override;
  void Teleport(const JointAngles& q);

 private:
  const ArmKinematics* arm_;
  WorldModel* world_;
  JointAngles from_, to_;
  double move_total_ = 0.0, move_done_ = 0.0;
  double magnet_left_ = 0.0;
  bool magnet_target_ = false;
  ArmFeedback fb_;
};

// The simulated cell: a WorldModel and the drivers acting on it, all advanced together.
class SimCell : public RobotCell {
 public:
  // `arm` must outlive the cell. The world starts empty (Reset lays out its blocks).
  SimCell(SimTiming timing, const ArmKinematics* arm);
  MobileRobotDriver& mobile(int r) override { return *robots_[static_cast<size_t>(r)]; }
  ArmDriver& arm() override { return *arm_; }
  const WorldModel& world() const override { return *world_; }
  void UpdateBlock(const BlockState& b) override { world_->Put(b); }
  void AddBlock(const BlockState& b) override { world_->Put(b); }
  void RemoveBlock(int id) override { world_->Erase(id); }
  // The mobile robots in index order, then the arm (the order is part of the outcome).
  void Advance(double dt) override;
  Status Reset(const std::vector<BlockState>& blocks, const JointAngles& arm_ready) override;

 private:
  SimTiming timing_;
  const ArmKinematics* kinematics_;
  std::unique_ptr<WorldModel> world_;
  std::array<std::unique_ptr<SimMobileRobot>, kRobotCount> robots_;
  std::unique_ptr<SimArm> arm_;
};

}  // namespace robotteam::robots
