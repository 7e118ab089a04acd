#include "core/robots/navigation.h"

#include <queue>
#include <random>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"

namespace robotteam::robots {
namespace {

using ::testing::HasSubstr;

ObstacleMap MapWith(const std::vector<BlockInfo>& blocks) {
  ObstacleMap map;
  for (const BlockInfo& b : blocks) map.SetBlock(b.id, BlockFootprint(b.pose));
  return map;
}

bool BodyFree(const ObstacleMap& map, const Pose2& p, double margin) {
  return map.Free(RobotFootprint(p).Inflated(margin));
}

// The reference grid search, written independently of Navigator: breadth-first over the same
// lattice (2 cm cells anchored at the start, 8 headings, one-cell moves along the heading, 45-degree
// turns), every move checked by sampling the footprint every 4 mm / 2.5 degrees; the goal is reached
// from a cell within 1.5 cells by turn-drive-turn.
bool ReferenceReachable(const ObstacleMap& map, const Pose2& from, const Pose2& goal) {
  const double res = 0.02, m = NavParams{}.safety_margin / 2;
  auto turn_free = [&](Vec2 c, double a0, double a1) {
    const double d = WrapAngle(a1 - a0);
    const int n = std::max(1, static_cast<int>(std::ceil(std::abs(d) / Rad(2.5))));
    for (int i = 0; i <= n; ++i) {
      if (!BodyFree(map, {c.x, c.y, a0 + d * i / n}, m)) return false;
    }
    return true;
  };
  auto drive_free = [&](Vec2 a, Vec2 b, double th) {
    const int n = std::max(1, static_cast<int>(std::ceil(Distance(a, b) / 0.004)));
    for (int i = 0; i <= n; ++i) {
      const Vec2 p = a + (static_cast<double>(i) / n) * (b - a);
      if (!BodyFree(map, {p.x, p.y, th}, m)) return false;
    }
    return true;
  };
  const int W = 220, H = 140, O = 110;  // offsets around the start, covering the table
  auto id = [&](int i, int j, int k) { return ((j + O) * W + (i + O)) * 8 + k; };
  std::vector<char> seen(static_cast<size_t>(W * H * 8 * 2), 0);
  std::queue<std::array<int, 3>> q;
  for (int k = 0; k < 8; ++k) {
    if (turn_free(from.position(), from.theta, k * kPi / 4)) {
      seen[static_cast<size_t>(id(0, 0, k))] = 1;
      q.push({0, 0, k});
    }
  }
  const int di[8] = {1, 1, 0, -1, -1, -1, 0, 1}, dj[8] = {0, 1, 1, 1, 0, -1, -1, -1};
  while (!q.empty()) {
    auto [i, j, k] = q.front();
    q.pop();
    const Vec2 c{from.x + i * res, from.y + j * res};
    const double th = k * kPi / 4;
    if (Distance(c, goal.position()) <= 1.5 * res) {
      const double dist = Distance(c, goal.position());
      if (dist < 1e-9) {
        if (turn_free(c, th, goal.theta)) return true;
      } else {
        const double dir = std::atan2(goal.y - c.y, goal.x - c.x);
        for (double f : {dir, dir + kPi}) {
          if (turn_free(c, th, f) && drive_free(c, goal.position(), f) &&
              turn_free(goal.position(), f, goal.theta)) {
            return true;
          }
        }
      }
    }
    auto push = [&](int i2, int j2, int k2) {
      if (i2 + O < 0 || i2 + O >= W || j2 + O < 0 || j2 + O >= H) return;
      char& s = seen[static_cast<size_t>(id(i2, j2, k2))];
      if (s) return;
      s = 1;
      q.push({i2, j2, k2});
    };
    for (int t : {1, 7}) {
      const int k2 = (k + t) % 8;
      if (turn_free(c, th, k2 * kPi / 4)) push(i, j, k2);
    }
    for (int d : {1, -1}) {
      const int i2 = i + d * di[k], j2 = j + d * dj[k];
      const Vec2 c2{from.x + i2 * res, from.y + j2 * res};
      if (drive_free(c, c2, th)) push(i2, j2, k);
    }
  }
  return false;
}

struct Trip {
  NavState state;
  Status error;
  NavStats stats;
  Pose2 end;
};

// Runs one robot to its goal, checking every step's exact footprint against the map.
Trip Drive(const ObstacleMap& map, Pose2 pose, const Pose2& goal, bool carrying = false) {
  Navigator nav;
  nav.Start(pose, goal);
  NavContext ctx{&map, carrying, {}};
  for (int i = 0; i < 40000 && nav.state() == NavState::kRunning; ++i) {
    nav.Step(0.05, pose, ctx);
    const RobotBody body = BodyAt(pose, carrying);
    EXPECT_TRUE(map.Free(body.parts[0])) << "collision at " << pose.x << ", " << pose.y << ": "
                                         << map.WhatHits(body.parts[0]);
    if (!map.Free(body.parts[0])) break;
  }
  return {nav.state(), nav.error(), nav.stats(), pose};
}

TEST(RobotsNavigationTest, ReachesPreGripPosesOfRandomLayouts) {
  int fallbacks = 0;
  for (uint64_t seed = 0; seed < 60; ++seed) {
    const std::vector<BlockInfo> blocks = *GenerateMaterialLayout(DefaultBlockCounts(), seed);
    const ObstacleMap map = MapWith(blocks);
    std::mt19937_64 rng(seed);
    const BlockInfo& b = blocks[static_cast<size_t>(UniformInt(rng, static_cast<int>(blocks.size())))];
    const double h = GripHeadingFor(b.pose.position(), RobotHome(0).position());
    const Pose2 goal = PreGripPose(b.pose.position(), h);
    const Trip t = Drive(map, RobotHome(static_cast<int>(seed % 2)), goal);
    ASSERT_EQ(t.state, NavState::kArrived) << "seed " << seed << ": " << t.error.ToString();
    EXPECT_LE(Distance(t.end.position(), goal.position()), NavParams{}.goal_tolerance + 1e-9);
    EXPECT_LE(std::abs(WrapAngle(t.end.theta - goal.theta)), NavParams{}.heading_tolerance + 1e-9);
    fallbacks += t.stats.astar_runs > 0;
  }
  EXPECT_GT(fallbacks, 0);  // the layouts do trap the greedy method now and then
}

TEST(RobotsNavigationTest, RandomGoalsAreReachedOrUnreachableExactlyAsTheGridSays) {
  int reached = 0, unreachable = 0;
  for (uint64_t seed = 0; seed < 16; ++seed) {
    std::mt19937_64 rng(1000 + seed);
    const std::vector<BlockInfo> blocks =
        *GenerateMaterialLayout({UniformInt(rng, 13), UniformInt(rng, 13)}, seed);
    ObstacleMap map = MapWith(blocks);
    // A few loose blocks elsewhere make dead ends and closed pockets.
    for (int k = 0; k < 6; ++k) {
      const Pose2 p{1.0 + 0.45 * UniformDouble(rng), 0.3 + 0.6 * UniformDouble(rng), 0.0};
      const Obb fp = BlockFootprint(p);
      if (Intersects(fp, RobotFootprint(RobotHome(0)).Inflated(0.02)) ||
          Intersects(fp, RobotFootprint(RobotHome(1)).Inflated(0.02))) {
        continue;
      }
      map.SetBlock(200 + k, fp);
    }
    Pose2 goal;
    do {
      goal = {0.1 + 1.8 * UniformDouble(rng), 0.1 + 1.0 * UniformDouble(rng),
              WrapAngle(2 * kPi * UniformDouble(rng))};
    } while (!BodyFree(map, goal, 0.0));
    const Pose2 start = RobotHome(static_cast<int>(seed % 2));
    const bool ref = ReferenceReachable(map, start, goal);
    const Trip t = Drive(map, start, goal);
    if (t.state == NavState::kArrived) {
      ++reached;
    } else {
      ASSERT_EQ(t.state, NavState::kUnreachable) << "seed " << seed;
      EXPECT_EQ(t.error.code(), StatusCode::kNotFound);
      EXPECT_THAT(t.error.message(), HasSubstr("unreachable"));
      ++unreachable;
    }
    // Every goal the grid search connects is reached; "unreachable" only when it connects none.
    if (ref) {
      EXPECT_EQ(t.state, NavState::kArrived) << "seed " << seed << ": " << t.error.ToString();
    }
    if (t.state == NavState::kUnreachable) {
      EXPECT_FALSE(ref) << "seed " << seed;
    }
  }
  EXPECT_GT(reached, 4);
  EXPECT_GT(unreachable, 0);
}

TEST(RobotsNavigationTest, EnclosedGoalIsReportedUnreachableQuickly) {
  ObstacleMap map;
  // A pen of blocks around (0.6, 0.6), too small to enter.
  int id = 10;
  for (int i = -4; i <= 4; ++i) {
    for (const Vec2 p : {Vec2{0.6 + i * 0.05, 0.4}, Vec2{0.6 + i * 0.05, 0.8}, Vec2{0.4, 0.6 + i * 0.05},
                         Vec2{0.8, 0.6 + i * 0.05}}) {
      map.SetBlock(id++, BlockFootprint({p.x, p.y, 0}));
    }
  }
  const Trip t = Drive(map, RobotHome(0), {0.6, 0.6, 0.0});
  EXPECT_EQ(t.state, NavState::kUnreachable);
  EXPECT_GE(t.stats.astar_runs, 1);
  EXPECT_THAT(t.error.message(), HasSubstr("goal (0.600, 0.600, 0.0 deg) unreachable from"));
  EXPECT_FALSE(ReferenceReachable(map, RobotHome(0), {0.6, 0.6, 0.0}));
  const Trip inside = Drive(map, RobotHome(0), {0.41, 0.6, 0.0});
  EXPECT_THAT(inside.error.message(), HasSubstr("overlap block"));
}

TEST(RobotsNavigationTest, UShapedTrapNeedsTheFallback) {
  ObstacleMap map = ObstacleMap::EmptyTable();
  // A cup open to the left, between the robot and the goal.
  map.AddStatic(Obb::FromRect({0.80, 0.35, 0.85, 0.85}));
  map.AddStatic(Obb::FromRect({0.45, 0.35, 0.85, 0.40}));
  map.AddStatic(Obb::FromRect({0.45, 0.80, 0.85, 0.85}));
  const Trip t = Drive(map, {0.60, 0.60, 0.0}, {1.40, 0.60, 0.0});
  EXPECT_EQ(t.state, NavState::kArrived) << t.error.ToString();
  EXPECT_GE(t.stats.astar_runs, 1);
}

TEST(RobotsNavigationTest, CarryingRobotKeepsTheBlockOffWallsAndKeepOut) {
  const std::vector<BlockInfo> blocks = *GenerateMaterialLayout(DefaultBlockCounts(), 3);
  const ObstacleMap map = MapWith(blocks);
  const DropSlot& s = UnloadingSlots()[2];
  Navigator nav;
  Pose2 pose = PreGripPose(blocks[3].pose.position(), GripHeadingFor(blocks[3].pose.position(), {1, 0.6}));
  const Pose2 goal = PreGripPose(s.position, s.approach_heading);
  nav.Start(pose, goal);
  NavContext ctx{&map, true, {}};
  while (nav.state() == NavState::kRunning) {
    nav.Step(0.05, pose, ctx);
    ASSERT_TRUE(map.Free(RobotFootprint(pose)));
    ASSERT_TRUE(map.Free(CarriedBlockFootprint(pose), -1, /*blocks=*/false));
  }
  EXPECT_EQ(nav.state(), NavState::kArrived) << nav.error().ToString();
  // Docking straight in leaves the block exactly on the slot.
  nav.StartStraight(pose, kDockDistance);
  while (nav.state() == NavState::kRunning) nav.Step(0.05, pose, ctx);
  EXPECT_LT(Distance(GrippedBlockPosition(pose), s.position), 0.004);
}

// Two robots driving at once, each planning against the other's reservation, as the simulated
// team does: they never touch, and each arrives (or its goal is unreachable).
TEST(RobotsNavigationTest, TwoRobotsNeverCollide) {
  int both_arrived = 0;
  int blocked = 0;
  for (uint64_t seed = 0; seed < 10; ++seed) {
    const std::vector<BlockInfo> blocks = *GenerateMaterialLayout(DefaultBlockCounts(), 500 + seed);
    const ObstacleMap map = MapWith(blocks);
    std::mt19937_64 rng(seed);
    std::array<Pose2, 2> pose{RobotHome(0), RobotHome(1)}, goal;
    std::array<bool, 2> carrying{seed % 3 == 0, seed % 4 == 0};
    for (int r = 0; r < 2; ++r) {
      if (seed % 2 == 0) {
        const BlockInfo& b = blocks[static_cast<size_t>(UniformInt(rng, 24))];
        goal[static_cast<size_t>(r)] =
            PreGripPose(b.pose.position(), GripHeadingFor(b.pose.position(), {1.2, 0.6}));
      } else {
        const BlockInfo& b = blocks[static_cast<size_t>(UniformInt(rng, 24))];
        goal[static_cast<size_t>(r)] =
            PreGripPose(b.pose.position(), GripHeadingFor(b.pose.position(), {1.2, 0.6}));
      }
    }
    if (seed % 2 == 1) {
      // The team's traffic: one robot on its way to drop at a slot, the other to a block.
      const DropSlot& s = UnloadingSlots()[seed % 3];
      goal[seed % 4 == 1 ? 0 : 1] = PreGripPose(s.position, s.approach_heading);
    }
    NavParams params;
    params.wait_retry = 1.0;
    params.blocked_timeout = 12.0;
    std::array<Navigator, 2> nav{Navigator({}, params), Navigator({}, params)};
    for (int r = 0; r < 2; ++r) nav[static_cast<size_t>(r)].Start(pose[static_cast<size_t>(r)], goal[static_cast<size_t>(r)]);
    std::array<std::vector<Obb>, 2> res;
    for (int r = 0; r < 2; ++r) {
      const RobotBody b = BodyAt(pose[static_cast<size_t>(r)], carrying[static_cast<size_t>(r)]);
      res[static_cast<size_t>(r)].assign(b.parts, b.parts + b.count);
    }
    for (int step = 0; step < 20000; ++step) {
      bool running = false;
      for (size_t r = 0; r < 2; ++r) {
        if (nav[r].state() != NavState::kRunning) {
          res[r].clear();  // done: it drives off the table, out of the other's way
          continue;
        }
        running = true;
        NavContext ctx{&map, carrying[r], res[1 - r]};
        ctx.other_waiting = nav[1 - r].waiting();
        ctx.low_priority = r == 1;
        nav[r].Step(0.05, pose[r], ctx);
        res[r] = nav[r].Reservation(pose[r], carrying[r]);
      }
      const RobotBody a = BodyAt(pose[0], carrying[0]), b = BodyAt(pose[1], carrying[1]);
      const bool both_on_table = nav[0].state() == NavState::kRunning && nav[1].state() == NavState::kRunning;
      for (int i = 0; i < a.count && both_on_table; ++i)
        for (int j = 0; j < b.count; ++j) {
          ASSERT_FALSE(Intersects(a.parts[i], b.parts[j])) << "seed " << seed << " step " << step;
        }
      ASSERT_TRUE(map.Free(a.parts[0]) && map.Free(b.parts[0])) << "seed " << seed;
      if (!running) break;
    }
    for (size_t r = 0; r < 2; ++r) {
      // Never a silent time-out: arrived, unreachable, or blocked by the other robot with a reason.
      const NavState s = nav[r].state();
      EXPECT_TRUE(s == NavState::kArrived || s == NavState::kUnreachable || s == NavState::kBlocked);
      if (s == NavState::kBlocked) {
        ++blocked;
        EXPECT_THAT(nav[r].error().message(), HasSubstr("blocked by the other robot"));
      }
    }
    both_arrived += nav[0].state() == NavState::kArrived && nav[1].state() == NavState::kArrived;
  }
  // Mutual blocking in a 44 cm lane is the known weak spot (docs/robots.md); it stays rare.
  EXPECT_GE(both_arrived, 7);
  EXPECT_LE(blocked, 2);
}

TEST(RobotsNavigationTest, StopHoldsThePose) {
  const ObstacleMap map;
  Navigator nav;
  Pose2 pose = RobotHome(0);
  nav.Start(pose, {0.6, 0.6, 0});
  NavContext ctx{&map, false, {}};
  for (int i = 0; i < 20; ++i) nav.Step(0.05, pose, ctx);
  nav.Stop();
  const Pose2 held = pose;
  nav.Step(0.05, pose, ctx);
  EXPECT_EQ(nav.state(), NavState::kStopped);
  EXPECT_EQ(pose, held);
}

}  // namespace
}  // namespace robotteam::robots
