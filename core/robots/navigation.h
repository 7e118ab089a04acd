// Navigation of a differential-drive mobile robot among blocks, areas, walls and another robot.
//
//   ObstacleMap map;                                  // table walls + the arm's keep-out
//   for (const BlockInfo& b : blocks) map.SetBlock(b.id, BlockFootprint(b.pose));
//   Navigator nav;                                    // default limits and parameters
//   Pose2 pose = RobotHome(0);
//   nav.Start(pose, goal);
//   NavContext ctx{&map, /*carrying=*/false, /*others=*/{}};
//   while (nav.state() == NavState::kRunning) nav.Step(0.05, pose, ctx);
//   if (nav.state() != NavState::kArrived) return nav.error();  // "goal ... unreachable: ..."
//
// The method (the paper's sub-goal navigation, made complete):
//   1. Sub-goals: from the current pose, simulate candidate points `step` ahead along
//      `headings` directions (driving forward or backward, after turning in place), plus the goal
//      itself when it is that close. Take the candidate closest to the goal whose swept footprint
//      (turn, then straight drive; sampled every 1 cm and 5 degrees, padded by `safety_margin`)
//      hits no block, no wall, no keep-out and no other robot. Repeat until within
//      `goal_tolerance`, then turn to the goal heading.
//   2. No progress: when no free candidate is at least `min_progress` closer to the goal than the
//      robot, or `stall_subgoals` sub-goals pass without a new best distance, fall back to A* on a
//      lattice: 2 cm cells x 8 headings, moves of one cell forward/backward along the heading and
//      45-degree turns in place, each move checked with the robot's real footprint (sampled as
//      above). The lattice is anchored at the robot's position; a robot wedged where it cannot
//      turn may first drive up to 20 cm straight ahead or back. Its path is followed segment by segment. So every goal the lattice connects is
//      reached; when the lattice has no path either, the goal is reported unreachable (state
//      kUnreachable, NOT_FOUND with the reason), never by timing out.
//   3. Two robots: reservations. Before a robot starts a motion segment it reserves the segment's
//      whole swept area; the other robot treats that reservation (and its footprint) as an
//      obstacle. Segments are only started when they are clear of the other's reservation, and a
//      robot only moves inside its own, so the two can never collide. A robot whose way is
//      blocked by the other robot waits (state kRunning, waiting() true) and re-plans every
//      `wait_retry` seconds; a lattice path that avoids the other robot is taken when there is one.
//      When both wait for `yield_after` seconds, the low-priority one (NavContext::low_priority)
//      backs off along its own trail by up to `yield_distance` (always collision-free: it came
//      that way), pauses, then carries on. After `blocked_timeout` seconds of waiting it fails
//      (kBlocked).
//   4. Wedged: when the lattice finds no path from where the greedy sub-goals led, the robot
//      retraces its trail to the trip's start and plans the lattice from there, so a goal the
//      lattice connects to the start is never reported unreachable.
//
// A Navigator is a plain object driven from one thread (not thread-safe); an ObstacleMap may be
// read from many threads while nobody modifies it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/robots/geometry.h"
#include "core/status.h"

namespace robotteam::robots {

// Static obstacles (the table edge, keep-out rectangles) and blocks by id.
class ObstacleMap {
 public:
  // The table edge plus ArmKeepOut().
  ObstacleMap();
  // An empty table: only its edge (for tests with hand-made obstacles).
  static ObstacleMap EmptyTable();

  void AddStatic(const Obb& o) { statics_.push_back(o); }
  // Adds or moves block `id`.
  void SetBlock(int id, const Obb& footprint);
  void RemoveBlock(int id);
  bool HasBlock(int id) const;
  int block_count() const { return static_cast<int>(blocks_.size()); }
  // The blocks' ids in the order the map holds them.
  std::vector<int> block_ids() const;

  // Whether `fp` lies inside the table and overlaps no static obstacle and (when `blocks`) no
  // block other than `ignore_block` (-1: none).
  bool Free(const Obb& fp, int ignore_block = -1, bool blocks = true) const;
  // A short description of what `fp` hits ("block 23", "keep-out 0", "the table edge"), or "".
  std::string WhatHits(const Obb& fp, int ignore_block = -1) const;

  const std::vector<Obb>& statics() const { return statics_; }

 private:
  struct Block {
    int id;
    Obb fp;
  };
  std::vector<Obb> statics_;
  std::vector<Block> blocks_;
};

// The robot's body: its chassis and, when it carries one, the (lifted) block in its gripper, which
// clears blocks lying on the table but not the table edge, the keep-out or the other robot.
struct RobotBody {
  Obb parts[2];
  int count = 1;
};
RobotBody BodyAt(const Pose2& p, bool carrying, double margin = 0.0);

struct RobotLimits {
  double max_linear = 0.20;       // m/s: a small differential-drive base with a load
  double max_angular = Rad(90);   // rad/s turning in place
};

struct NavParams {
  double step = 0.08;               // sub-goal look-ahead (m)
  int headings = 16;                // candidate directions
  double goal_tolerance = 0.003;    // position (m)
  double heading_tolerance = Rad(0.5);
  double safety_margin = 0.01;      // footprint padding while planning (m)
  double min_progress = 0.001;      // a sub-goal must get this much closer (m)
  int stall_subgoals = 25;          // sub-goals without a new best distance before A*
  double grid_resolution = 0.02;    // A* lattice cell (m)
  double wait_retry = 0.5;          // s between re-plans while another robot blocks the way
  double blocked_timeout = 60.0;    // s of waiting before giving up
  double yield_after = 2.0;         // s both robots wait before the low-priority one backs off
  double yield_distance = 0.40;     // m of trail it backs off along
};

// What the other robots look like to this one: footprints and reserved sweeps.
struct NavContext {
  const ObstacleMap* map = nullptr;
  bool carrying = false;
  std::vector<Obb> others;
  int ignore_block = -1;  // a block this robot may touch (the one it is docking to grip)
  bool other_waiting = false;  // the other robot is waiting too (for us, presumably)
  bool low_priority = false;   // this robot yields when both wait (team.h: mobile-2)
};

enum class NavState { kIdle, kRunning, kArrived, kUnreachable, kBlocked, kStopped };
const char* NavStateName(NavState s);

struct NavStats {
  double path_length = 0.0;  // metres driven
  double turned = 0.0;       // radians turned
  int subgoals = 0;
  int astar_runs = 0;        // fallbacks to the lattice planner
  double waited = 0.0;       // seconds spent waiting for the other robot
};

class Navigator {
 public:
  explicit Navigator(RobotLimits limits = {}, NavParams params = {});

  // Begins a trip from `from` to `goal` (position, then heading). Resets stats.
  void Start(const Pose2& from, const Pose2& goal);
  // Begins a straight drive of `distance` metres along the current heading (negative: backward),
  // checked with no padding: the docking run into a grip or drop pose and back out.
  void StartStraight(const Pose2& from, double distance);
  // Stops at once (the current pose is kept; state kStopped).
  void Stop();

  // Advances by dt seconds: moves `pose` within the speed limits, planning as needed.
  void Step(double dt, Pose2& pose, const NavContext& ctx);

  NavState state() const { return state_; }
  bool waiting() const { return waiting_; }
  const Status& error() const { return error_; }
  const NavStats& stats() const { return stats_; }
  const Pose2& goal() const { return goal_; }
  // Where this robot may be until its current segment ends: the other robot's obstacles.
  std::vector<Obb> Reservation(const Pose2& pose, bool carrying) const;

  // Whether the lattice connects `from` to `goal` for this robot (with `ctx`'s obstacles and
  // other robots): the grid search that decides "unreachable".
  bool LatticeReachable(const Pose2& from, const Pose2& goal, const NavContext& ctx) const;

 private:
  struct Segment {
    bool rotate = false;
    Pose2 start;
    Pose2 end;
  };
  enum class Mode { kSubgoal, kPath, kStraight };

  bool PlanNext(const Pose2& pose, const NavContext& ctx);
  bool PlanSubgoal(const Pose2& pose, const NavContext& ctx);
  bool PlanPath(const Pose2& pose, const NavContext& ctx, bool with_others);
  bool SegmentFree(const Segment& s, const NavContext& ctx, bool with_others, double margin) const;
  bool SegmentFreeOfOthers(const Segment& s, const NavContext& ctx, double margin) const;
  bool SegmentFreeStatic(const Segment& s, const NavContext& ctx, double margin) const;
  std::vector<Obb> SweptBody(const Segment& s, bool carrying, double margin) const;
  bool Lattice(const Pose2& from, const Pose2& goal, const NavContext& ctx, bool with_others,
               std::vector<Segment>* out, int* free_turns) const;
  bool LatticeFrom(const Pose2& from, const Pose2& goal, const NavContext& ctx, bool with_others,
                   std::vector<Segment>* out) const;
  void Wait(const NavContext& ctx, const char* why);
  // The trail reversed, newest first, up to `max_distance` metres of driving.
  std::vector<Segment> Trail(double max_distance) const;
  void Fail(NavState s, Status st);

  RobotLimits limits_;
  NavParams params_;
  NavState state_ = NavState::kIdle;
  Mode mode_ = Mode::kSubgoal;
  Pose2 goal_;
  double straight_left_ = 0.0;
  bool has_segment_ = false;
  Segment segment_;
  std::vector<Segment> path_;  // remaining lattice path
  size_t path_next_ = 0;
  bool fresh_path_ = false;    // path_ was just planned: a failing first check is a bug, not news
  bool waiting_ = false;
  double wait_clock_ = 0.0;    // seconds since the last re-plan attempt while waiting
  double wait_total_ = 0.0;    // seconds waited in a row
  double last_replan_ = 0.0;   // wait_total_ at the last lattice search while waiting
  double best_distance_ = 0.0;
  int stall_ = 0;
  Status error_;
  NavStats stats_;
  Pose2 trip_start_;
  std::vector<Segment> history_;  // segments driven since Start (not while retracing)
  bool retracing_ = false;        // following the trail back; then plan the lattice
  bool yielding_ = false;         // backing off for the other robot
  double yield_pause_ = 0.0;      // s left to stand aside after backing off
};

}  // namespace robotteam::robots
