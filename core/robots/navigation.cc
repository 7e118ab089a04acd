#include "core/robots/navigation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <queue>
#include <unordered_map>

namespace robotteam::robots {

namespace {

std::string Fmt(const Pose2& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.3f, %.3f, %.1f deg)", p.x, p.y, Deg(p.theta));
  return buf;
}

constexpr double kSweepAngle = 5.0 * kPi / 180.0;

}  // namespace

// ---------------------------------------------------------------------------------------------
ObstacleMap::ObstacleMap() { statics_.push_back(Obb::FromRect(ArmKeepOut())); }

ObstacleMap ObstacleMap::EmptyTable() {
  ObstacleMap m;
  m.statics_.clear();
  return m;
}

void ObstacleMap::SetBlock(int id, const Obb& footprint) {
  for (Block& b : blocks_) {
    if (b.id == id) {
      b.fp = footprint;
      return;
    }
  }
  blocks_.push_back({id, footprint});
}

void ObstacleMap::RemoveBlock(int id) {
  std::erase_if(blocks_, [id](const Block& b) { return b.id == id; });
}

std::vector<int> ObstacleMap::block_ids() const {
  std::vector<int> ids;
  ids.reserve(blocks_.size());
  for (const Block& b : blocks_) ids.push_back(b.id);
  return ids;
}

bool ObstacleMap::HasBlock(int id) const {
  return std::any_of(blocks_.begin(), blocks_.end(), [id](const Block& b) { return b.id == id; });
}

bool ObstacleMap::Free(const Obb& fp, int ignore_block, bool blocks) const {
  if (!Inside(fp, TableRect())) return false;
  for (const Obb& s : statics_) {
    if (Intersects(fp, s)) return false;
  }
  if (blocks) {
    for (const Block& b : blocks_) {
      if (b.id != ignore_block && Intersects(fp, b.fp)) return false;
    }
  }
  return true;
}

std::string ObstacleMap::WhatHits(const Obb& fp, int ignore_block) const {
  if (!Inside(fp, TableRect())) return "the table edge";
  for (size_t i = 0; i < statics_.size(); ++i) {
    if (Intersects(fp, statics_[i])) return "keep-out " + std::to_string(i);
  }
  for (const Block& b : blocks_) {
    if (b.id != ignore_block && Intersects(fp, b.fp)) return "block " + std::to_string(b.id);
  }
  return "";
}

RobotBody BodyAt(const Pose2& p, bool carrying, double margin) {
  RobotBody body;
  body.parts[0] = RobotFootprint(p).Inflated(margin);
  if (carrying) {
    body.parts[1] = CarriedBlockFootprint(p).Inflated(margin);
    body.count = 2;
  }
  return body;
}

const char* NavStateName(NavState s) {
  switch (s) {
    case NavState::kIdle: return "idle";
    case NavState::kRunning: return "running";
    case NavState::kArrived: return "arrived";
    case NavState::kUnreachable: return "unreachable";
    case NavState::kBlocked: return "blocked";
    case NavState::kStopped: return "stopped";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------
Navigator::Navigator(RobotLimits limits, NavParams params) : limits_(limits), params_(params) {}

void Navigator::Start(const Pose2& from, const Pose2& goal) {
  state_ = NavState::kRunning;
  mode_ = Mode::kSubgoal;
  goal_ = goal;
  has_segment_ = false;
  path_.clear();
  path_next_ = 0;
  waiting_ = false;
  wait_total_ = wait_clock_ = 0.0;
  // The re-plan clock runs on wait_total_, which restarts here: a value left over from the last
  // trip (up to 60 s) would hold off every look for a way around the other robot on this one.
  last_replan_ = 0.0;
  best_distance_ = Distance(from.position(), goal.position());
  stall_ = 0;
  error_ = Status::Ok();
  stats_ = {};
  trip_start_ = from;
  history_.clear();
  retracing_ = yielding_ = false;
  yield_pause_ = 0.0;
}

void Navigator::StartStraight(const Pose2& from, double distance) {
  Start(from, from);
  mode_ = Mode::kStraight;
  straight_left_ = distance;
  const Vec2 end = from.position() + distance * Heading(from.theta);
  goal_ = {end.x, end.y, from.theta};
}

void Navigator::Stop() {
  if (state_ == NavState::kRunning) state_ = NavState::kStopped;
  has_segment_ = false;
  waiting_ = false;
}

void Navigator::Fail(NavState s, Status st) {
  state_ = s;
  error_ = std::move(st);
  has_segment_ = false;
  waiting_ = false;
}

std::vector<Obb> Navigator::SweptBody(const Segment& s, bool carrying, double margin) const {
  std::vector<Obb> out;
  if (s.rotate) {
    const double delta = WrapAngle(s.end.theta - s.start.theta);
    const int n = std::max(1, static_cast<int>(std::ceil(std::abs(delta) / kSweepAngle)));
    for (int i = 0; i <= n; ++i) {
      const Pose2 p{s.start.x, s.start.y, s.start.theta + delta * i / n};
      const RobotBody b = BodyAt(p, carrying, margin);
      for (int k = 0; k < b.count; ++k) out.push_back(b.parts[k]);
    }
  } else {
    // A rectangle translated along its own axis sweeps a longer rectangle: exact, no sampling.
    const Vec2 mid = 0.5 * (s.start.position() + s.end.position());
    const double half = Distance(s.start.position(), s.end.position()) / 2;
    const Pose2 pm{mid.x, mid.y, s.start.theta};
    const RobotBody b = BodyAt(pm, carrying, margin);
    for (int k = 0; k < b.count; ++k) {
      Obb o = b.parts[k];
      o.half_length += half;
      out.push_back(o);
    }
  }
  return out;
}

bool Navigator::SegmentFreeStatic(const Segment& s, const NavContext& ctx, double margin) const {
  const std::vector<Obb> swept = SweptBody(s, ctx.carrying, margin);
  // Parts alternate chassis, block when carrying; the lifted block clears lying blocks.
  const size_t stride = ctx.carrying ? 2 : 1;
  for (size_t i = 0; i < swept.size(); ++i) {
    const bool chassis = i % stride == 0;
    if (!ctx.map->Free(swept[i], ctx.ignore_block, chassis)) return false;
  }
  return true;
}

bool Navigator::SegmentFreeOfOthers(const Segment& s, const NavContext& ctx,
                                    double margin) const {
  if (ctx.others.empty()) return true;
  // Docking runs are checked without padding, so a robot can end up closer to the other than the
  // padding (a few mm). Padded, every move from there, away included, would hit the other and
  // both robots would wait for each other until the time-out. Where the padded body already
  // touches the other, check the exact swept body instead: still no contact, but it can leave.
  if (margin > 0.0) {
    const RobotBody at = BodyAt(s.start, ctx.carrying, margin);
    for (int k = 0; k < at.count && margin > 0.0; ++k) {
      for (const Obb& other : ctx.others) {
        if (Intersects(at.parts[k], other)) {
          margin = 0.0;
          break;
        }
      }
    }
  }
  for (const Obb& o : SweptBody(s, ctx.carrying, margin)) {
    for (const Obb& other : ctx.others) {
      if (Intersects(o, other)) return false;
    }
  }
  return true;
}

bool Navigator::SegmentFree(const Segment& s, const NavContext& ctx, bool with_others,
                            double margin) const {
  return SegmentFreeStatic(s, ctx, margin) && (!with_others || SegmentFreeOfOthers(s, ctx, margin));
}

std::vector<Obb> Navigator::Reservation(const Pose2& pose, bool carrying) const {
  if (has_segment_ && state_ == NavState::kRunning) {
    Segment rest = segment_;
    rest.start = pose;
    return SweptBody(rest, carrying, 0.0);
  }
  const RobotBody b = BodyAt(pose, carrying, 0.0);
  return std::vector<Obb>(b.parts, b.parts + b.count);
}

std::vector<Navigator::Segment> Navigator::Trail(double max_distance) const {
  std::vector<Segment> out;
  double d = 0.0;
  for (size_t i = history_.size(); i-- > 0 && d < max_distance;) {
    const Segment& s = history_[i];
    out.push_back({s.rotate, s.end, s.start});
    if (!s.rotate) d += Distance(s.start.position(), s.end.position());
  }
  return out;
}

void Navigator::Wait(const NavContext&, const char*) {
  waiting_ = true;
  wait_clock_ = 0.0;
}

void Navigator::Step(double dt, Pose2& pose, const NavContext& ctx) {
  if (state_ != NavState::kRunning) return;
  if (waiting_) {
    wait_clock_ += dt;
    wait_total_ += dt;
    stats_.waited += dt;
    if (wait_total_ > params_.blocked_timeout) {
      Fail(NavState::kBlocked,
           Status::Aborted("blocked by the other robot for " +
                           std::to_string(static_cast<int>(params_.blocked_timeout)) +
                           " s on the way to " + Fmt(goal_)));
      return;
    }
    if (!yielding_ && ctx.low_priority && ctx.other_waiting && wait_total_ > params_.yield_after &&
        mode_ != Mode::kStraight && !history_.empty()) {
      // Both wait: back off along the trail to make room, then try again.
      path_ = Trail(params_.yield_distance);
      path_next_ = 0;
      mode_ = Mode::kPath;
      fresh_path_ = false;
      yielding_ = true;
      waiting_ = false;
    } else if (wait_clock_ < params_.wait_retry) {
      return;
    }
    waiting_ = false;
  }
  if (yield_pause_ > 0) {
    yield_pause_ -= dt;
    stats_.waited += dt;
    return;
  }
  if (!has_segment_) {
    if (!PlanNext(pose, ctx)) return;
    wait_total_ = 0.0;
    last_replan_ = 0.0;
  }
  // Execute the current segment within the speed limits.
  bool done = false;
  if (segment_.rotate) {
    const double delta = WrapAngle(segment_.end.theta - pose.theta);
    const double max_turn = limits_.max_angular * dt;
    if (std::abs(delta) <= max_turn) {
      pose.theta = segment_.end.theta;
      stats_.turned += std::abs(delta);
      done = true;
    } else {
      pose.theta = WrapAngle(pose.theta + std::copysign(max_turn, delta));
      stats_.turned += max_turn;
    }
  } else {
    const Vec2 to = segment_.end.position() - pose.position();
    const double left = to.Norm();
    const double max_move = limits_.max_linear * dt;
    if (left <= max_move) {
      pose.x = segment_.end.x;
      pose.y = segment_.end.y;
      stats_.path_length += left;
      done = true;
    } else {
      const Vec2 p = pose.position() + (max_move / left) * to;
      pose.x = p.x;
      pose.y = p.y;
      stats_.path_length += max_move;
    }
  }
  if (done) {
    has_segment_ = false;
    if (!retracing_ && !yielding_) {
      history_.push_back(segment_);
    } else if (!history_.empty()) {
      history_.pop_back();  // walked back over it
    }
    if (mode_ == Mode::kStraight && straight_left_ == 0.0) state_ = NavState::kArrived;
  }
}

bool Navigator::PlanNext(const Pose2& pose, const NavContext& ctx) {
  const double margin = params_.safety_margin;
  if (mode_ == Mode::kStraight) {
    if (straight_left_ == 0.0) {
      state_ = NavState::kArrived;
      return false;
    }
    const Vec2 end = pose.position() + straight_left_ * Heading(pose.theta);
    Segment s{false, pose, {end.x, end.y, pose.theta}};
    if (!SegmentFreeStatic(s, ctx, 0.0)) {
      const std::vector<Obb> swept = SweptBody(s, false, 0.0);
      Fail(NavState::kUnreachable,
           Status::NotFound("straight drive of " + std::to_string(straight_left_) + " m from " +
                            Fmt(pose) + " blocked by " + ctx.map->WhatHits(swept[0], ctx.ignore_block)));
      return false;
    }
    if (!SegmentFreeOfOthers(s, ctx, 0.0)) {
      Wait(ctx, "straight");
      return false;
    }
    segment_ = s;
    has_segment_ = true;
    straight_left_ = 0.0;
    return true;
  }
  if (mode_ == Mode::kPath) {
    if (path_next_ >= path_.size()) {
      mode_ = Mode::kSubgoal;  // the subgoal planner finishes (or notices arrival)
      if (yielding_) {
        yielding_ = false;
        yield_pause_ = 2 * params_.wait_retry;  // let the other robot through
        best_distance_ = Distance(pose.position(), goal_.position());
        stall_ = 0;
        return false;
      }
      if (retracing_) {
        // Back at the trip's start: the lattice from here decides.
        retracing_ = false;
        history_.clear();
        return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
      }
      return PlanNext(pose, ctx);
    }
    Segment s = path_[path_next_];
    s.start = pose;
    if (!SegmentFreeStatic(s, ctx, margin / 2)) {
      // The world changed under the path (a block was put down): plan again, once.
      if (fresh_path_) {
        Fail(NavState::kUnreachable, Status::Internal("lattice path from " + Fmt(pose) +
                                                      " is not collision-free when followed"));
        return false;
      }
      return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
    }
    fresh_path_ = false;
    if (!SegmentFreeOfOthers(s, ctx, margin / 2)) {
      // Try a path around the other robot; if there is none, wait for it. Walking a trail back
      // always waits: the trail is the way out.
      if (retracing_ || yielding_) {
        Wait(ctx, "trail");
        return false;
      }
      // A lattice search costs milliseconds: look for a way around only every 2 s of waiting.
      if (wait_total_ == 0.0 || wait_total_ - last_replan_ >= 2.0) {
        last_replan_ = wait_total_;
        if (PlanPath(pose, ctx, true)) return PlanNext(pose, ctx);
        return false;
      }
      Wait(ctx, "path");
      return false;
    }
    segment_ = s;
    has_segment_ = true;
    ++path_next_;
    return true;
  }
  return PlanSubgoal(pose, ctx);
}

bool Navigator::PlanSubgoal(const Pose2& pose, const NavContext& ctx) {
  const double margin = params_.safety_margin;
  const Vec2 pos = pose.position();
  const Vec2 goal = goal_.position();
  const double d0 = Distance(pos, goal);
  if (d0 <= params_.goal_tolerance) {
    const double dh = WrapAngle(goal_.theta - pose.theta);
    if (std::abs(dh) <= params_.heading_tolerance) {
      state_ = NavState::kArrived;
      return false;
    }
    Segment turn{true, pose, {pose.x, pose.y, goal_.theta}};
    if (SegmentFree(turn, ctx, true, margin / 2)) {
      segment_ = turn;
      has_segment_ = true;
      return true;
    }
    if (SegmentFreeStatic(turn, ctx, margin / 2)) {
      // The other robot is in the way of the turn: wait, and now and then look for an approach
      // that arrives already facing the right way.
      if (wait_total_ - last_replan_ >= 2.0) {
        last_replan_ = wait_total_;
        return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
      }
      Wait(ctx, "final turn");
      return false;
    }
    // No room to turn here: the lattice knows how to arrive with the right heading, if anyone does.
    return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
  }
  struct Candidate {
    double score;
    double dir;
    Vec2 p;
  };
  std::vector<Candidate> cands;
  const double step = std::min(params_.step, d0);
  for (int k = -1; k < params_.headings; ++k) {
    const double dir = k < 0 ? std::atan2(goal.y - pos.y, goal.x - pos.x)
                             : pose.theta + 2 * kPi * k / params_.headings;
    const Vec2 p = pos + step * Heading(dir);
    cands.push_back({Distance(p, goal), dir, p});
  }
  std::sort(cands.begin(), cands.end(),
            [](const Candidate& a, const Candidate& b) { return a.score < b.score; });
  bool blocked_by_robot = false;
  for (const Candidate& c : cands) {
    if (c.score > d0 - params_.min_progress) break;  // no candidate left that makes progress
    // Face the direction (drive forward) or its opposite (drive backward), smaller turn first.
    double facings[2] = {WrapAngle(c.dir), WrapAngle(c.dir + kPi)};
    if (std::abs(WrapAngle(facings[1] - pose.theta)) < std::abs(WrapAngle(facings[0] - pose.theta))) {
      std::swap(facings[0], facings[1]);
    }
    for (double facing : facings) {
      Segment turn{true, pose, {pose.x, pose.y, facing}};
      Segment drive{false, turn.end, {c.p.x, c.p.y, facing}};
      const bool need_turn = std::abs(WrapAngle(facing - pose.theta)) > 1e-9;
      if (need_turn && !SegmentFreeStatic(turn, ctx, margin)) continue;
      if (!SegmentFreeStatic(drive, ctx, margin)) continue;
      if ((need_turn && !SegmentFreeOfOthers(turn, ctx, margin)) ||
          !SegmentFreeOfOthers(drive, ctx, margin)) {
        blocked_by_robot = true;
        continue;
      }
      ++stats_.subgoals;
      if (c.score < best_distance_ - 0.005) {
        best_distance_ = c.score;
        stall_ = 0;
      } else if (++stall_ >= params_.stall_subgoals) {
        return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
      }
      path_.clear();
      if (need_turn) path_.push_back(turn);
      path_.push_back(drive);
      path_next_ = 0;
      mode_ = Mode::kPath;
      fresh_path_ = true;
      // Sub-goal segments run through the path follower, which re-checks each at its start.
      return PlanNext(pose, ctx);
    }
  }
  if (blocked_by_robot) {
    if (wait_total_ - last_replan_ >= 2.0) {
      last_replan_ = wait_total_;
      return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);  // a way around it, if any
    }
    Wait(ctx, "subgoal");
    return false;
  }
  // No progress possible greedily: fall back to the lattice.
  return PlanPath(pose, ctx, true) && PlanNext(pose, ctx);
}

bool Navigator::LatticeFrom(const Pose2& from, const Pose2& goal, const NavContext& ctx,
                            bool with_others, std::vector<Segment>* out) const {
  int free_turns = 0;
  if (Lattice(from, goal, ctx, with_others, out, &free_turns)) return true;
  if (free_turns == 8) return false;
  // Wedged where it cannot turn to every lattice heading: try first driving a little straight
  // ahead or back, to where it can, and anchor the lattice there.
  for (double d : {0.05, -0.05, 0.10, -0.10, 0.20, -0.20}) {
    const Vec2 p = from.position() + d * Heading(from.theta);
    Segment pre{false, from, {p.x, p.y, from.theta}};
    if (!SegmentFree(pre, ctx, with_others, params_.safety_margin / 2)) continue;
    std::vector<Segment> rest;
    if (Lattice(pre.end, goal, ctx, with_others, out ? &rest : nullptr, &free_turns)) {
      if (out) {
        out->clear();
        out->push_back(pre);
        out->insert(out->end(), rest.begin(), rest.end());
      }
      return true;
    }
  }
  return false;
}

bool Navigator::PlanPath(const Pose2& pose, const NavContext& ctx, bool with_others) {
  ++stats_.astar_runs;
  std::vector<Segment> segs;
  if (LatticeFrom(pose, goal_, ctx, with_others, &segs)) {
    path_ = std::move(segs);
    path_next_ = 0;
    mode_ = Mode::kPath;
    fresh_path_ = true;
    // Following a lattice path to its end; sub-goals resume only for the last millimetres.
    best_distance_ = 0.0;
    stall_ = -1000000;
    return true;
  }
  if (with_others && LatticeFrom(pose, goal_, ctx, false, &segs)) {
    Wait(ctx, "path");  // only the other robot is in the way
    return false;
  }
  if (!history_.empty() && !retracing_) {
    // Wedged where the greedy sub-goals led: walk the trail back to the start and plan there.
    path_ = Trail(std::numeric_limits<double>::infinity());
    path_next_ = 0;
    mode_ = Mode::kPath;
    fresh_path_ = false;
    retracing_ = true;
    yielding_ = false;
    return true;
  }
  const RobotBody at_goal = BodyAt(goal_, ctx.carrying, 0.0);
  std::string why = ctx.map->WhatHits(at_goal.parts[0], ctx.ignore_block);
  Fail(NavState::kUnreachable,
       Status::NotFound("goal " + Fmt(goal_) + " unreachable from " + Fmt(pose) +
                        (why.empty() ? ": no collision-free path on the 2 cm x 45 degree lattice"
                                     : ": the robot would overlap " + why + " there")));
  return false;
}

// ---------------------------------------------------------------------------------------------
// The lattice: cells of `res` anchored at the start position, 8 headings.
bool Navigator::Lattice(const Pose2& from, const Pose2& goal, const NavContext& ctx,
                        bool with_others, std::vector<Segment>* out, int* free_turns) const {
  *free_turns = 0;
  const double res = params_.grid_resolution;
  const double margin = params_.safety_margin / 2;
  const double table_x = kTableLength, table_y = kTableWidth;
  const int i0 = static_cast<int>(std::floor(from.x / res));
  const int j0 = static_cast<int>(std::floor(from.y / res));
  const int nx = static_cast<int>(std::ceil(table_x / res)) + 2;
  const int ny = static_cast<int>(std::ceil(table_y / res)) + 2;
  // Cell (i, j) has its centre at from + ((i - i0) res, (j - j0) res); i in [0, nx).
  auto centre = [&](int i, int j) {
    return Vec2{from.x + (i - i0) * res, from.y + (j - j0) * res};
  };
  const int di[8] = {1, 1, 0, -1, -1, -1, 0, 1};
  const int dj[8] = {0, 1, 1, 1, 0, -1, -1, -1};
  auto heading = [](int k) { return WrapAngle(k * kPi / 4); };
  const auto node = [&](int i, int j, int k) { return (j * nx + i) * 8 + k; };
  const int n_nodes = nx * ny * 8;
  auto free_seg = [&](const Segment& s) { return SegmentFree(s, ctx, with_others, margin); };

  // Goal connection: from a node near the goal, turn to face it, drive there, turn to its heading.
  // Computed lazily per node; 0 unknown, 1 connects, 2 does not.
  std::unordered_map<int, std::vector<Segment>> goal_links;
  auto goal_link = [&](int i, int j, int k, std::vector<Segment>* link) {
    const Vec2 c = centre(i, j);
    const Pose2 at{c.x, c.y, heading(k)};
    const double dist = Distance(c, goal.position());
    std::vector<std::vector<Segment>> options;
    if (dist < 1e-9) {
      options.push_back({Segment{true, at, {c.x, c.y, goal.theta}}});
    } else {
      const double dir = std::atan2(goal.y - c.y, goal.x - c.x);
      for (double facing : {dir, WrapAngle(dir + kPi)}) {
        Segment a{true, at, {c.x, c.y, facing}};
        Segment b{false, a.end, {goal.x, goal.y, facing}};
        Segment d{true, b.end, goal};
        options.push_back({a, b, d});
      }
    }
    for (const auto& opt : options) {
      bool ok = true;
      for (const Segment& s : opt) ok = ok && free_seg(s);
      if (ok) {
        *link = opt;
        return true;
      }
    }
    return false;
  };
  const Vec2 g = goal.position();
  auto near_goal = [&](int i, int j) {
    return Distance(centre(i, j), g) <= 1.5 * res;
  };

  // Start: turn in place at the start position to one of the 8 headings.
  struct Item {
    double f;
    int n;
    bool operator>(const Item& o) const { return f > o.f; }
  };
  std::vector<float> cost(static_cast<size_t>(n_nodes), std::numeric_limits<float>::infinity());
  std::vector<int> parent(static_cast<size_t>(n_nodes), -1);
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  const double v = limits_.max_linear, w = limits_.max_angular;
  auto h = [&](int i, int j) { return Distance(centre(i, j), g) / v; };
  std::vector<Segment> start_turn(8);
  for (int k = 0; k < 8; ++k) {
    Segment s{true, from, {from.x, from.y, heading(k)}};
    if (!free_seg(s)) continue;
    ++*free_turns;
    start_turn[static_cast<size_t>(k)] = s;
    const float c = static_cast<float>(std::abs(WrapAngle(heading(k) - from.theta)) / w);
    const int n = node(i0, j0, k);
    cost[static_cast<size_t>(n)] = c;
    parent[static_cast<size_t>(n)] = -2 - k;  // a start node
    open.push({c + h(i0, j0), n});
  }
  std::vector<uint8_t> sample_free(static_cast<size_t>(nx * ny * 72), 0);  // 0 unknown, 1 free
  int found = -1;
  std::vector<Segment> found_link;
  while (!open.empty()) {
    const Item it = open.top();
    open.pop();
    const int k = it.n % 8;
    const int cell = it.n / 8;
    const int i = cell % nx, j = cell / nx;
    const double gcost = cost[static_cast<size_t>(it.n)];
    if (it.f > gcost + h(i, j) + 1e-6) continue;  // stale
    if (near_goal(i, j)) {
      std::vector<Segment> link;
      if (goal_link(i, j, k, &link)) {
        found = it.n;
        found_link = std::move(link);
        break;
      }
    }
    const Vec2 c = centre(i, j);
    const Pose2 at{c.x, c.y, heading(k)};
    auto relax = [&](int n2, double step_cost) {
      const float nc = static_cast<float>(gcost + step_cost);
      if (nc < cost[static_cast<size_t>(n2)]) {
        cost[static_cast<size_t>(n2)] = nc;
        parent[static_cast<size_t>(n2)] = it.n;
        const int c2 = n2 / 8;
        open.push({nc + h(c2 % nx, c2 / nx), n2});
      }
    };
    for (int turn : {1, -1}) {
      const int k2 = (k + turn + 8) % 8;
      // The 45-degree sweep, sampled every 5 degrees; samples are shared between the turns of
      // neighbouring headings, so each is checked once per search.
      bool ok = true;
      for (int q = 0; q <= 9 && ok; ++q) {
        const int a = ((k * 9 + turn * q) % 72 + 72) % 72;
        uint8_t& memo = sample_free[static_cast<size_t>(cell * 72 + a)];
        if (memo == 0) {
          const Pose2 p{c.x, c.y, a * kPi / 36};
          const RobotBody body = BodyAt(p, ctx.carrying, margin);
          bool f = ctx.map->Free(body.parts[0], ctx.ignore_block, true) &&
                   (body.count < 2 || ctx.map->Free(body.parts[1], ctx.ignore_block, false));
          if (f && with_others) {
            for (int part = 0; part < body.count && f; ++part) {
              for (const Obb& o : ctx.others) f = f && !Intersects(body.parts[part], o);
            }
          }
          memo = f ? 1 : 2;
        }
        ok = memo == 1;
      }
      if (ok) relax(node(i, j, k2), (kPi / 4) / w);
    }
    for (int dir : {1, -1}) {
      const int i2 = i + dir * di[k], j2 = j + dir * dj[k];
      if (i2 < 0 || j2 < 0 || i2 >= nx || j2 >= ny) continue;
      const Vec2 c2 = centre(i2, j2);
      if (c2.x < 0 || c2.y < 0 || c2.x > table_x || c2.y > table_y) continue;
      Segment s{false, at, {c2.x, c2.y, heading(k)}};
      if (free_seg(s)) relax(node(i2, j2, k), Distance(c, c2) / v);
    }
  }
  if (found < 0) return false;
  if (out == nullptr) return true;
  // Rebuild: nodes back to a start node, then merge runs of equal moves.
  std::vector<int> chain;
  for (int n = found; n >= 0; n = parent[static_cast<size_t>(n)]) chain.push_back(n);
  std::reverse(chain.begin(), chain.end());
  const int first_k = -2 - parent[static_cast<size_t>(chain.front())];
  std::vector<Segment> segs;
  if (std::abs(WrapAngle(heading(first_k) - from.theta)) > 1e-9) {
    segs.push_back(start_turn[static_cast<size_t>(first_k)]);
  }
  auto pose_of = [&](int n) {
    const int cell = n / 8;
    const Vec2 c = centre(cell % nx, cell / nx);
    return Pose2{c.x, c.y, heading(n % 8)};
  };
  for (size_t a = 1; a < chain.size(); ++a) {
    const Pose2 p0 = pose_of(chain[a - 1]), p1 = pose_of(chain[a]);
    const bool rotate = chain[a] / 8 == chain[a - 1] / 8;
    if (!segs.empty() && segs.back().rotate == rotate && !rotate &&
        std::abs(WrapAngle(segs.back().end.theta - p1.theta)) < 1e-9) {
      // Same straight line: extend, unless the direction of travel reverses.
      const Vec2 d0 = segs.back().end.position() - segs.back().start.position();
      const Vec2 d1 = p1.position() - p0.position();
      if (d0.x * d1.x + d0.y * d1.y > 0) {
        segs.back().end = p1;
        continue;
      }
    }
    segs.push_back({rotate, p0, p1});
  }
  for (const Segment& s : found_link) {
    if (s.rotate && std::abs(WrapAngle(s.end.theta - s.start.theta)) < 1e-9) continue;
    if (!s.rotate && Distance(s.start.position(), s.end.position()) < 1e-9) continue;
    segs.push_back(s);
  }
  *out = std::move(segs);
  return true;
}

bool Navigator::LatticeReachable(const Pose2& from, const Pose2& goal,
                                 const NavContext& ctx) const {
  return LatticeFrom(from, goal, ctx, true, nullptr);
}

}  // namespace robotteam::robots
