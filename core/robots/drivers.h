// The driver seam: what the team executor (team.h) asks of a mobile robot and of the arm.
//
// For a ROS 2 / Nav2 or serial driver:
// MobileRobotDriver and ArmDriver are what the executor asks of hardware. Commands are
// asynchronous (they start an action and return at once; an error return means it could not
// start), and the executor polls Feedback() every step to learn when an action has succeeded or
// failed, like a Nav2 action client. Stop() must halt the hardware at once (an emergency stop)
// and leave it idle. Advance(dt) is for simulations only: a real driver ignores it, its hardware
// moves in real time. The drivers and a world model together make the robot cell (cell.h) the
// executor is given.
#pragma once

#include "core/robots/arm.h"
#include "core/robots/geometry.h"
#include "core/status.h"

namespace robotteam::robots {

// The state of a driver's current action.
enum class DriverActivity { kIdle, kRunning, kSucceeded, kFailed };

struct MobileFeedback {
  Pose2 pose;
  double battery = 1.0;            // 0..1
  DriverActivity activity = DriverActivity::kIdle;
  Status error;                    // why the last action failed
  int held_block = -1;             // block id in the gripper, -1 none
  double odometer = 0.0;           // metres driven in total
  bool waiting = false;            // held up by the other robot
  int path_fallbacks = 0;          // lattice (A*) fallbacks of its planner so far (diagnostics;
                                   // 0 where the driver does not count them)
};

class MobileRobotDriver {
 public:
  virtual ~MobileRobotDriver() = default;
  // Drive to `goal` (Nav2 NavigateToPose): position, then heading; avoiding obstacles and other
  // robots. Succeeds on arrival; fails when the goal is unreachable or the way stays blocked.
  virtual Status NavigateTo(const Pose2& goal) = 0;
  // Drive `metres` straight along the current heading (negative: backward): the docking run into
  // a grip or drop pose and back out. `touch_block` may be touched (the one being docked to).
  virtual Status DriveStraight(double metres, int touch_block) = 0;
  // Close the gripper on block `block_id`, which must be in front of it, and lift it.
  virtual Status Grip(int block_id) = 0;
  // Set the held block down in front of the robot and open the gripper.
  virtual Status Release() = 0;
  // Pose, battery, the current action's state, the held block.
  virtual MobileFeedback Feedback() const = 0;
  // Stop now (emergency stop, cancellation, fault): motion halts, a held block stays held.
  virtual void Stop() = 0;
  // Simulation only: advance the simulated hardware by dt seconds.
  virtual void Advance(double dt) { (void)dt; }
};

struct ArmFeedback {
  JointAngles joints;
  bool magnet_on = false;
  DriverActivity activity = DriverActivity::kIdle;
  Status error;
};

class ArmDriver {
 public:
  virtual ~ArmDriver() = default;
  // Joint-space move to `target` in `seconds` (all joints arrive together). Limits are the
  // driver's to enforce too: a target outside them is INVALID_ARGUMENT and nothing moves.
  virtual Status MoveTo(const JointAngles& target, double seconds) = 0;
  // Switch the electromagnet; completes after its switching time.
  virtual Status SetMagnet(bool on, double seconds) = 0;
  virtual ArmFeedback Feedback() const = 0;
  // Stop now: joints hold where they are, the magnet keeps its state (a held block stays held).
  virtual void Stop() = 0;
  virtual void Advance(double dt) { (void)dt; }
};

}  // namespace robotteam::robots
