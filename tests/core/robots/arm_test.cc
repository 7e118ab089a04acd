#include "core/robots/arm.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

// Every target the arm must reach: each cell's place pose, hover pose and travel pose, and each
// slot's grip, hover and travel pose.
std::vector<Vec3> AllTargets() {
  std::vector<Vec3> out;
  for (int l = 0; l < kGridLevels; ++l)
    for (int r = 0; r < kGridRows; ++r)
      for (int c = 0; c < kGridCols; ++c) {
        const Vec3 t = *CellTop(Cell{l, r, c});
        out.push_back(t);
        out.push_back({t.x, t.y, t.z + kArmApproach});
        out.push_back({t.x, t.y, kArmTravelHeight});
      }
  for (const DropSlot& s : UnloadingSlots()) {
    out.push_back({s.position.x, s.position.y, kBlockSize});
    out.push_back({s.position.x, s.position.y, kBlockSize + kArmApproach});
    out.push_back({s.position.x, s.position.y, kArmTravelHeight});
  }
  return out;
}

TEST(RobotsArmTest, ForwardOfInverseIsWithinAMillimetreEverywhere) {
  const ArmKinematics arm;
  double worst = 0;
  for (const Vec3& p : AllTargets()) {
    for (double yaw : {0.0, 0.3, -1.2}) {
      StatusOr<JointAngles> q = arm.Inverse(p, yaw, kPi / 2);
      ASSERT_TRUE(q.ok()) << q.status().ToString();
      ASSERT_TRUE(arm.CheckLimits(*q).ok());
      const ToolPose tp = arm.Forward(*q);
      worst = std::max(worst, Distance(tp.tip, p));
      EXPECT_NEAR(tp.direction.z, -1.0, 1e-9);  // pointing straight down
      EXPECT_NEAR(std::remainder(tp.yaw - yaw, kPi / 2), 0.0, 1e-9);
    }
  }
  EXPECT_LT(worst, 1e-3);
  EXPECT_LT(worst, 1e-9);  // closed form: exact up to rounding
}

TEST(RobotsArmTest, ActuatorRoundTrips) {
  for (int micro : {1, 4, 16, 32}) {
    ArmConfig cfg;
    cfg.microsteps = micro;
    const ArmKinematics arm(cfg);
    EXPECT_DOUBLE_EQ(arm.DegreesPerMicrostep(), 0.45 / micro);
    for (const Vec3& p : AllTargets()) {
      const JointAngles q = *arm.Inverse(p, 0.2, kPi / 2);
      const ActuatorCommand c = *arm.ToActuators(q);
      for (double s : c.servo_deg) {
        EXPECT_GE(s, 0.0);
        EXPECT_LE(s, 180.0);
      }
      const JointAngles back = arm.FromActuators(c);
      EXPECT_LE(std::abs(Deg(back[ArmJoint::kYaw] - q[ArmJoint::kYaw])),
                arm.DegreesPerMicrostep() / 2 + 1e-9);
      for (size_t j = 1; j < 5; ++j) EXPECT_NEAR(back.q[j], q.q[j], 1e-12);
      // Steps -> angle -> steps is exact.
      const ActuatorCommand again = *arm.ToActuators(back);
      EXPECT_EQ(again.base_steps, c.base_steps);
      // The yaw quantisation moves the tool by well under a millimetre at 16 microsteps.
      if (micro >= 16) {
        EXPECT_LT(Distance(arm.Forward(back).tip, p), 1e-3);
      }
    }
  }
  EXPECT_DOUBLE_EQ(ServoPulseMicros(90), 1500);
  EXPECT_DOUBLE_EQ(ServoDegreesFromPulse(ServoPulseMicros(37.5)), 37.5);
}

TEST(RobotsArmTest, UnreachableTargetsAreErrorsNamingTheReason) {
  const ArmKinematics arm;
  StatusOr<JointAngles> far = arm.Inverse({1.0, 0.6, 0.05}, 0, kPi / 2);
  ASSERT_FALSE(far.ok());
  EXPECT_EQ(far.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(far.status().message(), HasSubstr("target (1.000, 0.600, 0.050)"));
  EXPECT_THAT(far.status().message(), HasSubstr("reach is 0.020..0.380 m"));
  EXPECT_THAT(arm.Inverse({1.7, 0.6, -0.01}, 0, 0).status().message(), HasSubstr("below the table"));
  // Close to the base: the elbow would have to fold past its limit.
  StatusOr<JointAngles> near = arm.Inverse({1.64, 0.60, 0.0}, 0, 0);
  ASSERT_FALSE(near.ok());
  EXPECT_THAT(near.status().message(), HasSubstr("outside limits"));
  // A block with no symmetry at a yaw the roll servo cannot reach.
  StatusOr<JointAngles> roll = arm.Inverse(*CellTop(Cell{0, 1, 2}), kPi * 0.8, 2 * kPi);
  ASSERT_FALSE(roll.ok());
  EXPECT_THAT(roll.status().message(), HasSubstr("wrist roll 144.0 deg outside limits [-90.0, 90.0]"));
  JointAngles q;
  q[ArmJoint::kShoulder] = Rad(5);
  EXPECT_EQ(arm.CheckLimits(q).message(), "shoulder 5.0 deg outside limits [10.0, 170.0]");
  EXPECT_FALSE(arm.ToActuators(q).ok());
}

TEST(RobotsArmTest, PlacementMotionAndTimes) {
  const ArmKinematics arm;
  for (const DropSlot& s : UnloadingSlots()) {
    for (int l = 0; l < 3; ++l)
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 5; ++c) {
          StatusOr<std::vector<ArmWaypoint>> w =
              PlanPlacement(arm, arm.Ready(), s, 0.4, (r + c) % 2 == 0, Cell{l, r, c});
          ASSERT_TRUE(w.ok()) << w.status().ToString();
          ASSERT_EQ(w->size(), 6u);
          EXPECT_TRUE((*w)[1].magnet_on);
          EXPECT_FALSE((*w)[4].magnet_on);
          for (const ArmWaypoint& p : *w) EXPECT_TRUE(arm.CheckLimits(p.target).ok());
          const double t = MotionTime(arm, *w);
          EXPECT_GT(t, 3.0);
          EXPECT_LT(t, 15.0);
          EXPECT_NEAR(Distance(arm.Forward((*w)[4].target).tip, *CellTop(Cell{l, r, c})), 0, 1e-9);
        }
  }
  JointAngles a, b;
  b[ArmJoint::kShoulder] = Rad(60);  // 60 deg at 60 deg/s
  EXPECT_NEAR(arm.MoveTime(a, b), 1.0 + arm.config().settle_time, 1e-9);
  EXPECT_EQ(arm.MoveTime(a, a), 0.0);
  EXPECT_THAT(PlanPlacement(arm, arm.Ready(), UnloadingSlots()[0], 0, true, Cell{3, 0, 0})
                  .status()
                  .message(),
              HasSubstr("outside the 3x3x5 construction grid"));
}

}  // namespace
}  // namespace robotteam::robots
