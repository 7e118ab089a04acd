#include "core/robots/traffic.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "core/robots/team.h"

namespace robotteam::robots {

namespace {

// The material area's driving lanes: 0 between rows 0 and 1, 1 between rows 1 and 2; the row
// between them lies on the area's middle line.
double MiddleRowY() { return MaterialArea().centre().y; }
// The lane a robot gripping the block at `p` facing `heading` stands in.
int LaneOf(Vec2 p, double heading) {
  return PreGripPose(p, heading).y < MiddleRowY() ? 0 : 1;
}
// The lane's extent: from the table's west edge to just past the area's east end (a robot whose
// body is clear of it is out of the lane's mouth), across the rows' centre lines.
Obb LaneBox(int lane) {
  const Rect area = MaterialArea();
  const double mid = MiddleRowY();
  return Obb::FromRect(Rect{0.0, lane == 0 ? area.y_min : mid, area.x_max + 0.02,
                            lane == 0 ? mid : area.y_max});
}

}  // namespace

std::array<Obb, 2> DropRun(const Pose2& at, Vec2 slot) {
  const Vec2 ahead = Heading(at.theta);
  return {Obb{at.position() + (kDockDistance / 2) * ahead, at.theta,
              kRobotLength / 2 + kDockDistance / 2 + 0.005, kRobotWidth / 2 + 0.005},
          Obb{slot - (kDockDistance / 2) * ahead, at.theta, kBlockSize / 2 + kDockDistance / 2 + 0.005,
              kBlockSize / 2 + 0.005}};
}

void Traffic::HoldLane(int robot, Vec2 block, double heading) {
  team_.rr_[static_cast<size_t>(robot)].lane = LaneOf(block, heading);
}

bool Traffic::FailedRobotIn(int robot, const Obb& box) const {
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == robot || team_.rr_[static_cast<size_t>(o)].state != RobotState::kFault) continue;
    const RobotBody body = BodyAt(team_.world().robot_pose[static_cast<size_t>(o)],
                                  team_.world().robot_carrying[static_cast<size_t>(o)]);
    for (int k = 0; k < body.count; ++k) {
      if (Intersects(box, body.parts[k])) return true;
    }
  }
  return false;
}

bool Traffic::ReservedByOther(int robot, std::span<const Obb> boxes) const {
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == robot) continue;
    for (const Obb& part : team_.world().reservation[static_cast<size_t>(o)]) {
      for (const Obb& box : boxes) {
        if (Intersects(box, part)) return true;
      }
    }
  }
  return false;
}

bool Traffic::Obstructed(int robot, const BlockState& b) const {
  const Vec2 p = b.pose.position();
  const double h = GripHeadingFor(p, team_.cell_->mobile(robot).Feedback().pose.position());
  const std::array<Obb, 2> lane = ApproachLane(p, h, 0.19);  // room to turn at the pre-grip pose
  return FailedRobotIn(robot, lane[0]);
}

void Traffic::ReleaseLanes() {
  for (int r = 0; r < kRobotCount; ++r) {
    TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
    if (run.lane < 0) continue;
    // Held from the fetch's start until it has gripped and left (a robot moved aside before it
    // gripped comes back, so it keeps the lane meanwhile).
    if (run.task >= 0 && run.phase <= FetchPhase::kGripping) continue;
    const RobotBody body = BodyAt(team_.world().robot_pose[static_cast<size_t>(r)],
                                  team_.world().robot_carrying[static_cast<size_t>(r)]);
    bool inside = false;
    for (int k = 0; k < body.count; ++k) inside = inside || Intersects(LaneBox(run.lane), body.parts[k]);
    if (!inside) run.lane = -1;
  }
}

int Traffic::ChooseBlock(int robot, int type, int preferred, double* heading,
                              bool lanes) const {
  auto targeted = [&](int id) {
    for (int o = 0; o < kRobotCount; ++o) {
      const TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(o)];
      if (o != robot && run.task >= 0 && run.block == id) return true;
    }
    return false;
  };
  // A block whose approach a failed robot blocks is skipped.
  auto obstructed = [&](const BlockState& b) { return Obstructed(robot, b); };
  const Vec2 at = team_.cell_->mobile(robot).Feedback().pose.position();
  const int other = 1 - robot;
  const int held = team_.rr_[static_cast<size_t>(other)].state == RobotState::kFault
                       ? -1 : team_.rr_[static_cast<size_t>(other)].lane;
  // The grip heading (nearest pre-grip pose), or the middle row's other side when that lane is
  // held; nullopt when the block is only gripped from the held lane.
  auto grip_heading = [&](const BlockState& b) -> std::optional<double> {
    const Vec2 p = b.pose.position();
    const double h = GripHeadingFor(p, at);
    if (!lanes || held < 0 || LaneOf(p, h) != held) return h;
    const bool middle = std::abs(p.y - MiddleRowY()) < 0.1;
    if (middle) return WrapAngle(h + kPi);
    return std::nullopt;
  };
  auto choose = [&](const BlockState& b) {
    const std::optional<double> h = grip_heading(b);
    if (!h) return false;
    if (heading) *heading = *h;
    return true;
  };
  for (const BlockState& b : team_.world().blocks) {
    if (b.id == preferred && b.area == BlockArea::kMaterial && !targeted(b.id) && !obstructed(b) &&
        choose(b)) {
      return b.id;
    }
  }
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (const BlockState& b : team_.world().blocks) {
    if (b.type != type || b.area != BlockArea::kMaterial || targeted(b.id) || obstructed(b)) continue;
    if (!grip_heading(b)) continue;
    const double d = Distance(b.pose.position(), at);
    if (d < best_d) best_d = d, best = b.id;
  }
  if (best >= 0) {
    for (const BlockState& b : team_.world().blocks) {
      if (b.id == best) choose(b);
    }
  }
  return best;
}

bool Traffic::SlotUsable(int slot, int robot) const {
  for (const BlockState& b : team_.world().blocks) {
    if (b.area == BlockArea::kUnloading && b.slot == slot) return false;
  }
  // A failed robot parked near the slot's approach makes it unusable.
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
  const Pose2 pre = PreGripPose(ds.position, ds.approach_heading);
  // The chassis at the pre-drop pose and along the docking run.
  if (FailedRobotIn(robot, Obb{pre.position() + 0.05 * Heading(pre.theta), pre.theta, 0.20, 0.11})) {
    return false;
  }
  // Slots are 20 cm apart, exactly a robot's width: two robots never dock at neighbouring slots
  // at once (they would touch), so a slot next to the other robot's is not usable either.
  for (int o = 0; o < kRobotCount; ++o) {
    const int other = team_.rr_[static_cast<size_t>(o)].slot;
    if (o != robot && other >= 0 && std::abs(other - slot) <= 1) return false;
  }
  return true;
}

bool Traffic::ApproachClear(int slot, int robot) const {
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
  return !ReservedByOther(robot, DropRun(PreGripPose(ds.position, ds.approach_heading), ds.position));
}

bool Traffic::SwitchSlot(int r) {
  TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
  const int n = static_cast<int>(UnloadingSlots().size());
  if (run.task < 0 || run.slot < 0 || ApproachClear(run.slot, r)) return false;
  for (int k = 1; k < n; ++k) {
    const int s = (run.slot + k) % n;
    if (!SlotUsable(s, r) || !ApproachClear(s, r)) continue;
    run.slot = s;
    team_.tasks_[static_cast<size_t>(run.task)].slot = s;
    run.dock_wait = false;
    team_.cell_->mobile(r).Stop();
    const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(s)];
    (void)Navigate(r, PreGripPose(ds.position, ds.approach_heading));
    return true;
  }
  return false;
}

Pose2 Traffic::HomeFor(int r) const {
  const TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
  return run.home_wait ? *run.home_wait : RobotHome(r);
}

Pose2 Traffic::HomeFallback(int r) const {
  const Pose2 at = team_.world().robot_pose[static_cast<size_t>(r)];
  const NavContext ctx = ContextFor(team_.world().robot_carrying[static_cast<size_t>(r)], nullptr, false);
  const Navigator planner(team_.config_.timing.limits, team_.config_.timing.nav);
  const Pose2 home = RobotHome(r);
  for (double d : {0.02, 0.04, 0.06, 0.08, 0.10, 0.15, 0.20}) {
    const Vec2 p = home.position() - d * Heading(home.theta);
    const Pose2 spot{p.x, p.y, home.theta};
    if (Fits(spot, ctx) && planner.LatticeReachable(at, spot, ctx)) return spot;
  }
  return at;
}

NavContext Traffic::ContextFor(bool carrying, const Pose2* other, bool other_carrying) const {
  NavContext ctx;
  ctx.map = &team_.world().map;
  ctx.carrying = carrying;
  if (other) {
    const RobotBody b = BodyAt(*other, other_carrying);
    ctx.others.assign(b.parts, b.parts + b.count);
  }
  return ctx;
}

bool Traffic::Fits(const Pose2& pose, const NavContext& ctx) const {
  const RobotBody b = BodyAt(pose, ctx.carrying);
  for (int k = 0; k < b.count; ++k) {
    if (!team_.world().map.Free(b.parts[k], -1, /*blocks=*/k == 0)) return false;  // lifted block
    for (const Obb& other : ctx.others) {
      if (Intersects(b.parts[k], other)) return false;
    }
  }
  return true;
}

bool Traffic::ResumeAfterYield(int r) {
  TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
  if (!run.yielding) return false;
  const MobileFeedback fb = team_.cell_->mobile(r).Feedback();
  if (fb.activity == DriverActivity::kRunning) return true;
  run.yielding = false;
  // Parked out of the way for a moment; now carry on where it left off. A parking pose found
  // unreachable (NOT_FOUND: typically its home, which the lattice connects only from some
  // anchors) moved it nowhere useful but lost nothing: it carries on too, and ResolveDeadlock
  // may send it elsewhere (within kMaxYields). A robot that could not even get out of the way
  // for another reason (blocked 60 s) fails its task, with the navigator's reason.
  if (fb.activity != DriverActivity::kFailed || fb.error.code() == StatusCode::kNotFound) {
    (void)Navigate(r, run.nav_goal);
    return true;
  }
  return false;
}

Status Traffic::Navigate(int r, const Pose2& goal) {
  TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
  run.nav_goal = goal;
  run.drive_goal = goal;
  run.navigating = true;
  return team_.cell_->mobile(r).NavigateTo(goal);
}

// The traffic rule on top of navigation's reservations: when the robots hold each other up, one
// of them drives out of the other's way and resumes afterwards. Both waiting (one for 3 s): first
// the plain rule, mobile-2 (or mobile-1 when mobile-2 cannot: docking, already home, already
// making way) parks at its home, clear of the lanes and slots. That resolves most encounters but
// not all: the home may lie past the other robot, so after both have "yielded" both wait for each
// other again and nobody moves until the 60 s time-out. Then (and only then, so the common case
// keeps its behaviour) a parking pose is searched that the lattice shows helps: the yielder can
// drive there around the other robot and get on from there to its own goal, and the other robot
// can reach its goal past the parked one. Candidates: home, the yielder's own recent poses (free
// of blocks, it was there), poses 25 and 40 cm away in 8 directions with its heading, then the
// same along the lattice's 8 headings facing along the way; mobile-2 is asked first.
// One waiting 3 s for a healthy robot that stands still: that one moves out of the way the same
// way. A failed robot never moves; the waiting one then finds a way around or fails with the
// navigator's reason. Each robot makes way at most kMaxYields times per task, so this cannot
// cycle for ever. A search that finds no parking pose is not repeated for kParkingSearchPeriod:
// done every tick of a 60 s standoff it made a build take minutes of CPU (the soak found it).
void Traffic::ResolveDeadlock() {
  for (int r = 0; r < kRobotCount; ++r) {
    TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
    const MobileFeedback fb = team_.cell_->mobile(r).Feedback();
    run.waited = fb.waiting ? run.waited + team_.config_.step : 0.0;
    // Where it has been: poses it occupied are free of walls and blocks (it was there), so they
    // are the likeliest parking poses when the way forward is blocked.
    if (run.trail.empty() || Distance(run.trail.back().position(), fb.pose.position()) > 0.05) {
      run.trail.push_back(fb.pose);
      if (run.trail.size() > 16) run.trail.pop_front();
    }
  }
  // Whether robot r is on a NavigateTo drive now (which it resumes after making way).
  auto driving = [&](int r) {
    return team_.rr_[static_cast<size_t>(r)].navigating &&
           team_.cell_->mobile(r).Feedback().activity == DriverActivity::kRunning;
  };
  // Whether robot r may be moved aside now. A robot already making way may move again (its
  // first parking pose did not help); the budget bounds how often.
  auto can_move = [&](int r) {
    const TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
    if (run.state == RobotState::kFault || run.yields >= kMaxYields) return false;
    // Only while driving somewhere (resumed afterwards), idle, or waiting for a slot: a robot
    // between the steps of a grip or a drop stays put.
    return driving(r) || run.task < 0 || run.phase == FetchPhase::kChooseSlot || run.dock_wait;
  };
  auto can_go_home = [&](int r) {
    const TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r)];
    if (!can_move(r) || run.yielding) return false;
    // Already driving home (to wait for a slot, or parked there by this rule before): sending it
    // home again changes nothing, and would keep the parking search below from ever running.
    if (driving(r) && Distance(run.nav_goal.position(), RobotHome(r).position()) < 1e-6) return false;
    const Pose2 at = team_.cell_->mobile(r).Feedback().pose;
    return Distance(at.position(), RobotHome(r).position()) > 0.05;
  };
  const bool w0 = team_.rr_[0].waited > 0.5, w1 = team_.rr_[1].waited > 0.5;
  const bool long_wait = team_.rr_[0].waited > 3.0 || team_.rr_[1].waited > 3.0;
  if (!long_wait) return;
  std::vector<int> candidates;  // robots that might make way, in order of preference
  if (w0 && w1) {
    candidates = {1, 0};
  } else {
    const int other = team_.rr_[0].waited > 3.0 ? 1 : 0;
    const MobileFeedback fb = team_.cell_->mobile(other).Feedback();
    if (fb.activity != DriverActivity::kRunning) candidates = {other};
  }
  int yielder = -1;
  Pose2 park;
  // The plain rule first, home, by the first robot that can go there: it resolves most encounters.
  for (int y : candidates) {
    if (yielder < 0 && can_go_home(y)) yielder = y, park = RobotHome(y);
  }
  if (yielder < 0 && team_.time_ < next_parking_search_) return;
  const Navigator planner(team_.config_.timing.limits, team_.config_.timing.nav);
  for (int y : candidates) {
    if (!can_move(y) || yielder >= 0) continue;
    const int o = 1 - y;
    const Pose2 ypose = team_.world().robot_pose[static_cast<size_t>(y)];
    const Pose2 opose = team_.world().robot_pose[static_cast<size_t>(o)];
    const bool ycarry = team_.world().robot_carrying[static_cast<size_t>(y)];
    const bool ocarry = team_.world().robot_carrying[static_cast<size_t>(o)];
    // Where the other robot is heading: its current drive (home, when it is making way itself).
    // A robot standing still is not going anywhere: any pose the yielder can reach helps.
    const TeamExecutor::RobotRun& orun = team_.rr_[static_cast<size_t>(o)];
    const bool o_driving = driving(o);
    std::vector<Pose2> spots;
    if (Distance(ypose.position(), RobotHome(y).position()) > 0.05) spots.push_back(RobotHome(y));
    const std::deque<Pose2>& trail = team_.rr_[static_cast<size_t>(y)].trail;
    for (auto it = trail.rbegin(); it != trail.rend(); ++it) {
      if (Distance(it->position(), ypose.position()) > 0.10) spots.push_back(*it);
    }
    for (double dist : {0.25, 0.40}) {
      for (int k = 0; k < 8; ++k) {
        const double dir = ypose.theta + kPi * k / 4;
        const Vec2 p = ypose.position() + dist * Heading(dir);
        spots.push_back({p.x, p.y, ypose.theta});
      }
    }
    // Last, poses 25 and 40 cm away along the lattice's 8 headings, facing along the way there
    // (as after driving straight, forward or backward). The poses above keep the yielder's
    // heading, and a robot that arrived at an angle in a tight corner may not keep it anywhere
    // else: a carrying mobile-2 stopped near its home facing -150 deg, in the slot-2 docking run,
    // can only back out into the strip between the keep-out and the table edge, facing 180 deg.
    // (When it already faces a lattice heading, the ones facing that way are listed above.)
    const double q = kPi / 4;
    const bool on_lattice = std::abs(ypose.theta - std::round(ypose.theta / q) * q) < 1e-6;
    for (double dist : {0.25, 0.40}) {
      for (int k = 0; k < 8; ++k) {
        const double dir = q * k;
        const Vec2 p = ypose.position() + dist * Heading(dir);
        for (double facing : {dir, dir + kPi}) {
          if (on_lattice && std::abs(WrapAngle(facing - ypose.theta)) < 1e-6) continue;
          spots.push_back({p.x, p.y, WrapAngle(facing)});
        }
      }
    }
    const NavContext yctx = ContextFor(ycarry, &opose, ocarry);
    // It must also get on from there: where it resumes (its goal), or home.
    const Pose2 onward = driving(y) ? team_.rr_[static_cast<size_t>(y)].nav_goal : RobotHome(y);
    const NavContext static_ctx = ContextFor(ycarry, nullptr, false);
    // A spot where the robot itself would overlap the table edge, the keep-out, a block or the
    // other robot is unreachable: skip it (Fits) before a lattice search floods the whole
    // reachable region to find that out (the answer is the same, only cheaper).
    for (const Pose2& s : spots) {
      if (!Fits(s, yctx) || !planner.LatticeReachable(ypose, s, yctx)) continue;
      if (!planner.LatticeReachable(s, onward, static_ctx)) continue;
      if (o_driving &&
          !planner.LatticeReachable(opose, orun.drive_goal, ContextFor(ocarry, &s, ycarry))) {
        continue;
      }
      yielder = y;
      park = s;
      break;
    }
  }
  if (yielder < 0) {
    next_parking_search_ = team_.time_ + kParkingSearchPeriod;
    return;
  }
  TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(yielder)];
  MobileRobotDriver& d = team_.cell_->mobile(yielder);
  const Pose2 resume = run.nav_goal;
  // Waiting to dock counts as driving: it drives back to its pre-grip pose afterwards.
  const bool was_navigating = driving(yielder) || run.dock_wait;
  run.dock_wait = false;
  d.Stop();
  ++run.yields;
  run.yielding = was_navigating;
  (void)Navigate(yielder, park);
  if (was_navigating) run.nav_goal = resume;
  team_.rr_[0].waited = team_.rr_[1].waited = 0.0;
}

}  // namespace robotteam::robots
