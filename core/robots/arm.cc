#include "core/robots/arm.h"

#include <algorithm>
#include <cmath>

namespace robotteam::robots {

namespace {

constexpr std::array<double, 4> kServoOffsetDeg{0.0, 170.0, 135.0, 90.0};

std::string DescribeTarget(const Vec3& p) {
  return "target (" + Fixed(p.x, 3) + ", " + Fixed(p.y, 3) + ", " + Fixed(p.z, 3) + ")";
}

}  // namespace

std::string JointName(int joint) {
  static constexpr const char* kNames[kArmJoints] = {"base yaw", "shoulder", "elbow",
                                                     "wrist pitch", "wrist roll"};
  return joint >= 0 && joint < kArmJoints ? kNames[joint] : "joint " + std::to_string(joint);
}

double ServoPulseMicros(double deg) { return 500.0 + deg / 180.0 * 2000.0; }
double ServoDegreesFromPulse(double micros) { return (micros - 500.0) / 2000.0 * 180.0; }

ArmKinematics::ArmKinematics(ArmConfig config) : config_(config) {
  const DropSlot& mid = UnloadingSlots()[1];
  StatusOr<JointAngles> q = Inverse({mid.position.x, mid.position.y, kArmTravelHeight}, 0.0, 0.0);
  // The default arm reaches it; a custom arm that does not parks at all zeros (checked by Ready's
  // callers through CheckLimits).
  if (q.ok()) ready_ = *q;
}

ToolPose ArmKinematics::Forward(const JointAngles& q) const {
  const double a2 = q[ArmJoint::kShoulder];
  const double a3 = a2 + q[ArmJoint::kElbow];
  const double a4 = a3 + q[ArmJoint::kWristPitch];
  const double r = config_.upper_arm * std::cos(a2) + config_.forearm * std::cos(a3) +
                   config_.tool * std::cos(a4);
  const double z = config_.shoulder_height + config_.upper_arm * std::sin(a2) +
                   config_.forearm * std::sin(a3) + config_.tool * std::sin(a4);
  const double yaw = q[ArmJoint::kYaw];
  ToolPose p;
  p.tip = {config_.base.x + r * std::cos(yaw), config_.base.y + r * std::sin(yaw), z};
  p.direction = {std::cos(a4) * std::cos(yaw), std::cos(a4) * std::sin(yaw), std::sin(a4)};
  p.yaw = WrapAngle(yaw + q[ArmJoint::kWristRoll]);
  return p;
}

Status ArmKinematics::CheckLimits(const JointAngles& q) const {
  constexpr double kEps = 1e-9;
  for (int j = 0; j < kArmJoints; ++j) {
    const JointLimit& l = config_.limits[static_cast<size_t>(j)];
    const double v = q.q[static_cast<size_t>(j)];
    if (!(v >= l.min - kEps && v <= l.max + kEps)) {
      return Status::InvalidArgument(JointName(j) + " " + Fixed(Deg(v), 1) +
                                     " deg outside limits [" + Fixed(Deg(l.min), 1) + ", " +
                                     Fixed(Deg(l.max), 1) + "]");
    }
  }
  return Status::Ok();
}

StatusOr<JointAngles> ArmKinematics::Inverse(const Vec3& tip, double yaw,
                                             double yaw_period) const {
  const std::string where = DescribeTarget(tip);
  if (!(tip.z >= 0.0)) return Status::InvalidArgument(where + ": below the table top");
  const double dx = tip.x - config_.base.x;
  const double dy = tip.y - config_.base.y;
  const double r = std::hypot(dx, dy);
  JointAngles q;
  // Straight above the base the yaw is free; keep it at 0.
  q[ArmJoint::kYaw] = r < 1e-12 ? 0.0 : std::atan2(dy, dx);
  // The tool points down, so the wrist pitch axis is `tool` straight above the tip.
  const double wz = tip.z + config_.tool - config_.shoulder_height;
  const double d = std::hypot(r, wz);
  const double l2 = config_.upper_arm;
  const double l3 = config_.forearm;
  const double d_min = std::abs(l2 - l3);
  const double d_max = l2 + l3;
  if (d > d_max + 1e-12 || d < d_min - 1e-12) {
    return Status::InvalidArgument(where + ": wrist centre " + Fixed(d, 3) +
                                   " m from the shoulder, reach is " + Fixed(d_min, 3) + ".." +
                                   Fixed(d_max, 3) + " m");
  }
  const double c3 = std::clamp((d * d - l2 * l2 - l3 * l3) / (2 * l2 * l3), -1.0, 1.0);
  q[ArmJoint::kElbow] = -std::acos(c3);  // elbow up
  q[ArmJoint::kShoulder] =
      std::atan2(wz, r) + std::atan2(l3 * std::sin(-q[ArmJoint::kElbow]), l2 + l3 * c3);
  q[ArmJoint::kWristPitch] = -kPi / 2 - q[ArmJoint::kShoulder] - q[ArmJoint::kElbow];
  if (yaw_period > 0) {
    // Smallest roll that matches the yaw modulo the block's symmetry.
    double roll = WrapAngle(yaw - q[ArmJoint::kYaw]);
    roll = std::remainder(roll, yaw_period);
    q[ArmJoint::kWristRoll] = roll;
  }
  Status limits = CheckLimits(q);
  if (!limits.ok()) return limits.WithContext(where);
  return q;
}

double ArmKinematics::DegreesPerMicrostep() const {
  return 1.8 / 4.0 / static_cast<double>(std::max(config_.microsteps, 1));
}

StatusOr<ActuatorCommand> ArmKinematics::ToActuators(const JointAngles& q) const {
  RT_RETURN_IF_ERROR(CheckLimits(q));
  ActuatorCommand c;
  c.base_steps = std::llround(Deg(q[ArmJoint::kYaw]) / DegreesPerMicrostep());
  for (size_t i = 0; i < 4; ++i) c.servo_deg[i] = Deg(q.q[i + 1]) + kServoOffsetDeg[i];
  return c;
}

JointAngles ArmKinematics::FromActuators(const ActuatorCommand& c) const {
  JointAngles q;
  q[ArmJoint::kYaw] = Rad(static_cast<double>(c.base_steps) * DegreesPerMicrostep());
  for (size_t i = 0; i < 4; ++i) q.q[i + 1] = Rad(c.servo_deg[i] - kServoOffsetDeg[i]);
  return q;
}

double ArmKinematics::MoveTime(const JointAngles& a, const JointAngles& b) const {
  double t = 0.0;
  for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) {
    t = std::max(t, std::abs(b.q[j] - a.q[j]) / config_.max_speed[j]);
  }
  return t > 0 ? t + config_.settle_time : 0.0;
}

JointAngles ArmKinematics::Ready() const { return ready_; }

StatusOr<std::vector<ArmWaypoint>> PlanPlacement(const ArmKinematics& arm, const JointAngles& from,
                                                 const DropSlot& slot, double slot_yaw, bool cube,
                                                 const Cell& cell) {
  StatusOr<Vec3> top = CellTop(cell);
  if (!top.ok()) return top.status();
  const double period = cube ? kPi / 2 : 0.0;
  struct Leg {
    Vec3 tip;
    double yaw;
    bool magnet;
    const char* label;
  };
  const Vec3 s{slot.position.x, slot.position.y, kBlockSize};
  // A cube is turned square to the grid on its way over: the wrist roll changes between lift and
  // above-cell, which the joint-space move does.
  const Leg legs[] = {
      {{s.x, s.y, s.z + kArmApproach}, slot_yaw, false, "above slot"},
      {s, slot_yaw, true, "grip"},
      {{s.x, s.y, kArmTravelHeight}, slot_yaw, true, "lift"},
      {{top->x, top->y, kArmTravelHeight}, 0.0, true, "above cell"},
      {*top, 0.0, false, "place"},
      {{top->x, top->y, top->z + kArmApproach}, 0.0, false, "retreat"},
  };
  std::vector<ArmWaypoint> out;
  JointAngles at = from;
  bool magnet = false;
  for (const Leg& leg : legs) {
    StatusOr<JointAngles> q = arm.Inverse(leg.tip, leg.yaw, period);
    if (!q.ok()) {
      return q.status().WithContext(std::string("placement into ") + DescribeCell(cell) + ", " +
                                    leg.label);
    }
    // A cylinder keeps whatever roll it was gripped with.
    if (!cube) (*q)[ArmJoint::kWristRoll] = at[ArmJoint::kWristRoll];
    double t = arm.MoveTime(at, *q);
    if (leg.magnet != magnet) t += arm.config().magnet_time;
    magnet = leg.magnet;
    out.push_back({*q, t, leg.magnet, leg.label});
    at = *q;
  }
  return out;
}

double MotionTime(const ArmKinematics&, const std::vector<ArmWaypoint>& w) {
  double t = 0.0;
  for (const ArmWaypoint& p : w) t += p.duration;
  return t;
}

}  // namespace robotteam::robots
