// The fixed 5-DoF arm: kinematics, joint limits, actuator conversion and a motion-time model.
//
//   ArmKinematics arm;                                    // the documented default arm
//   StatusOr<JointAngles> q = arm.Inverse(*CellTop(Cell{2, 1, 4}), /*yaw=*/0.0, kPi / 2);
//   if (!q.ok()) return q.status();    // "... shoulder 0.391 m from the target; reach is ..."
//   ToolPose p = arm.Forward(*q);      // p.tip equals the target within rounding
//   StatusOr<ActuatorCommand> cmd = arm.ToActuators(*q);   // stepper steps + servo degrees
//   double t = arm.MoveTime(arm.Ready(), *q);              // seconds, joint-space move
//
// Joints, all angles in radians (degrees in messages):
//   yaw          base yaw, NEMA 17 stepper (1.8 deg/step) through a 1:4 gear, microstepping m:
//                800*m/360 steps per degree; 0 faces +x, counterclockwise positive.
//   shoulder     upper arm elevation above horizontal.             servo = shoulder
//   elbow        forearm relative to the upper arm; 0 is straight,
//                negative bends down (elbow-up solutions only).     servo = elbow + 170
//   wrist_pitch  tool relative to the forearm; IK sets it so that
//                shoulder + elbow + wrist_pitch = -90 deg: the tool points straight down.
//                                                                   servo = wrist_pitch + 135
//   wrist_roll   about the (vertical) tool axis; the tool's yaw on the table is yaw + wrist_roll.
//                                                                   servo = wrist_roll + 90
// Servos are 180-degree hobby servos (0..180 deg, 500..2500 us). Inverse never returns a pose
// outside the joint limits: an unreachable target, or one that needs a joint past its limit, is
// INVALID_ARGUMENT naming the joint and the limit. ArmKinematics is an immutable value: safe from
// any thread.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "core/robots/geometry.h"
#include "core/status.h"

namespace robotteam::robots {

inline constexpr int kArmJoints = 5;
enum class ArmJoint { kYaw = 0, kShoulder, kElbow, kWristPitch, kWristRoll };
// "base yaw", "shoulder", "elbow", "wrist pitch", "wrist roll".
std::string JointName(int joint);

struct JointAngles {
  std::array<double, kArmJoints> q{};  // radians, indexed by ArmJoint
  double& operator[](ArmJoint j) { return q[static_cast<size_t>(j)]; }
  double operator[](ArmJoint j) const { return q[static_cast<size_t>(j)]; }
};

struct JointLimit {
  double min = 0.0;  // radians
  double max = 0.0;
};

// A realistic hobby arm (MG996R-class servos, 20/18 cm aluminium links) that reaches every cell
// of the construction grid at every level and every drop slot from kArmBase.
struct ArmConfig {
  Vec2 base = kArmBase;
  double shoulder_height = 0.11;  // table top to the shoulder axis
  double upper_arm = 0.20;        // shoulder axis to elbow axis
  double forearm = 0.18;          // elbow axis to wrist pitch axis
  double tool = 0.06;             // wrist pitch axis to the magnet face
  int microsteps = 16;            // the stepper driver's setting: 1, 2, 4, ..., 256
  std::array<JointLimit, kArmJoints> limits{{
      {Rad(-180), Rad(180)},  // yaw: one turn of the cable loom
      {Rad(10), Rad(170)},    // shoulder: servo 10..170, the horn's mechanical stops
      {Rad(-160), Rad(0)},    // elbow
      {Rad(-125), Rad(35)},   // wrist pitch
      {Rad(-90), Rad(90)},    // wrist roll: the whole servo range
  }};
  // Joint speeds for smooth loaded moves (radians per second): well under the servos' no-load
  // 60 deg / 0.15 s, so a held block does not swing.
  std::array<double, kArmJoints> max_speed{{Rad(90), Rad(60), Rad(60), Rad(90), Rad(180)}};
  double settle_time = 0.15;  // after each move, before the magnet switches (seconds)
  double magnet_time = 0.30;  // for the electromagnet to grip or let go (seconds)
};

// The tool: magnet face centre in the table frame, its yaw, and the unit vector it points along.
struct ToolPose {
  Vec3 tip;
  double yaw = 0.0;
  Vec3 direction;
};

// What the hardware is sent: base stepper position in microsteps and four servo angles in
// degrees (shoulder, elbow, wrist pitch, wrist roll).
struct ActuatorCommand {
  int64_t base_steps = 0;
  std::array<double, 4> servo_deg{};
};

// Microseconds of a 500..2500 us servo pulse for `deg` in 0..180, and back.
double ServoPulseMicros(double deg);
double ServoDegreesFromPulse(double micros);

class ArmKinematics {
 public:
  explicit ArmKinematics(ArmConfig config = {});

  const ArmConfig& config() const { return config_; }

  [[nodiscard]] ToolPose Forward(const JointAngles& q) const;

  // Joint angles that put the magnet face at `tip` pointing straight down, its yaw matching
  // `yaw` up to the block's symmetry `yaw_period` (pi/2 for a cube; 0 means any yaw will do, as
  // for a cylinder, and leaves the wrist roll at 0). INVALID_ARGUMENT when the target is below
  // the table, out of reach, or needs a joint outside its limit, e.g.
  //   "target (1.900, 0.600, 0.050): wrist centre 0.412 m from the shoulder, reach is 0.020..0.380 m"
  //   "target (...): base yaw -175.0 deg outside limits [-170.0, 170.0]"
  [[nodiscard]] StatusOr<JointAngles> Inverse(const Vec3& tip, double yaw, double yaw_period) const;

  // OK when every joint is within its limit; otherwise INVALID_ARGUMENT for the first one that
  // is not: "elbow -170.0 deg outside limits [-160.0, 0.0]".
  [[nodiscard]] Status CheckLimits(const JointAngles& q) const;

  // Stepper microsteps (rounded to the nearest) and servo degrees; the limits are checked first.
  [[nodiscard]] StatusOr<ActuatorCommand> ToActuators(const JointAngles& q) const;
  // The joint angles an actuator command produces (exact inverse of ToActuators up to the
  // stepper's resolution).
  [[nodiscard]] JointAngles FromActuators(const ActuatorCommand& c) const;
  // Output-shaft degrees per microstep: 1.8 / 4 / microsteps.
  double DegreesPerMicrostep() const;

  // Seconds for a synchronised joint-space move from a to b (the slowest joint sets the pace),
  // plus the settle time when anything moves.
  [[nodiscard]] double MoveTime(const JointAngles& a, const JointAngles& b) const;

  // The parking pose: tool above the middle drop slot at travel height.
  [[nodiscard]] JointAngles Ready() const;

 private:
  ArmConfig config_;
  JointAngles ready_;
};

// One leg of an arm motion: move to `target`, then set the magnet (on = holding a block).
// `duration` covers the move, the settle and, when the magnet changes, its switching time.
struct ArmWaypoint {
  JointAngles target;
  double duration = 0.0;
  bool magnet_on = false;
  std::string label;  // "above slot", "grip", "lift", "above cell", "place", "release", "retreat"
};

// Heights (tool tip, metres above the table) for a placement.
inline constexpr double kArmTravelHeight = 0.22;  // a held block clears a level-2 block by 2 cm
inline constexpr double kArmApproach = 0.04;      // hover above a grip or place pose

// The whole placement of a block lying at `slot` (yaw `slot_yaw`) into `cell`: above the slot,
// down, magnet on, up, over to above the cell at travel height, down, magnet off, up. A cube is
// placed square to the grid (yaw 0); a cylinder's roll is left alone. Starts from `from`.
// INVALID_ARGUMENT when any waypoint is unreachable, naming the waypoint and the joint.
[[nodiscard]] StatusOr<std::vector<ArmWaypoint>> PlanPlacement(const ArmKinematics& arm,
                                                               const JointAngles& from,
                                                               const DropSlot& slot,
                                                               double slot_yaw, bool cube,
                                                               const Cell& cell);
// Sum of the waypoints' durations.
[[nodiscard]] double MotionTime(const ArmKinematics& arm, const std::vector<ArmWaypoint>& w);

}  // namespace robotteam::robots
