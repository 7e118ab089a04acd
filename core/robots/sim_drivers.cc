#include "core/robots/sim_drivers.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace robotteam::robots {

// ---------------------------------------------------------------------------------------------
SimMobileRobot::SimMobileRobot(int index, WorldModel* world, SimTiming timing)
    : index_(index), world_(world), timing_(timing), nav_(timing.limits, timing.nav) {
  Teleport(RobotHome(index));
}

void SimMobileRobot::Teleport(const Pose2& p) {
  fb_ = MobileFeedback{};
  fb_.pose = p;
  action_ = Action::kNone;
  nav_.Stop();
  world_->robot_pose[static_cast<size_t>(index_)] = p;
  world_->robot_carrying[static_cast<size_t>(index_)] = false;
  const RobotBody b = BodyAt(p, false);
  world_->reservation[static_cast<size_t>(index_)] = {b.parts[0]};
}

NavContext SimMobileRobot::Context() const {
  NavContext ctx;
  ctx.map = &world_->map;
  ctx.carrying = fb_.held_block >= 0;
  ctx.ignore_block = touch_block_;
  ctx.low_priority = index_ == kRobotCount - 1;  // mobile-2 backs off when both wait
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == index_) continue;
    ctx.other_waiting = ctx.other_waiting || world_->waiting[static_cast<size_t>(o)];
    const auto& res = world_->reservation[static_cast<size_t>(o)];
    ctx.others.insert(ctx.others.end(), res.begin(), res.end());
  }
  return ctx;
}

Status SimMobileRobot::NavigateTo(const Pose2& goal) {
  if (fb_.battery <= 0.0) return Status::FailedPrecondition(RobotName(index_) + ": battery empty");
  touch_block_ = -1;
  docking_in_ = false;
  astar_done_ += nav_.stats().astar_runs;
  nav_.Start(fb_.pose, goal);
  action_ = Action::kNavigate;
  fb_.activity = DriverActivity::kRunning;
  fb_.error = Status::Ok();
  return Status::Ok();
}

Status SimMobileRobot::DriveStraight(double metres, int touch_block) {
  touch_block_ = touch_block;
  docking_in_ = metres > 0 && touch_block >= 0 && fb_.held_block < 0;
  astar_done_ += nav_.stats().astar_runs;
  nav_.StartStraight(fb_.pose, metres);
  action_ = Action::kNavigate;
  fb_.activity = DriverActivity::kRunning;
  fb_.error = Status::Ok();
  return Status::Ok();
}

Status SimMobileRobot::Grip(int block_id) {
  if (fb_.held_block >= 0) {
    return Status::FailedPrecondition(RobotName(index_) + " already holds block " +
                                      std::to_string(fb_.held_block));
  }
  action_ = Action::kGrip;
  action_block_ = block_id;
  action_left_ = timing_.grip_time;
  fb_.activity = DriverActivity::kRunning;
  fb_.error = Status::Ok();
  return Status::Ok();
}

Status SimMobileRobot::Release() {
  if (fb_.held_block < 0) return Status::FailedPrecondition(RobotName(index_) + " holds no block");
  action_ = Action::kRelease;
  action_left_ = timing_.release_time;
  fb_.activity = DriverActivity::kRunning;
  fb_.error = Status::Ok();
  return Status::Ok();
}

MobileFeedback SimMobileRobot::Feedback() const {
  MobileFeedback f = fb_;
  f.waiting = action_ == Action::kNavigate && nav_.waiting();
  f.path_fallbacks = astar_done_ + nav_.stats().astar_runs;
  return f;
}

void SimMobileRobot::Stop() {
  nav_.Stop();
  action_ = Action::kNone;
  if (fb_.activity == DriverActivity::kRunning) fb_.activity = DriverActivity::kIdle;
  const RobotBody b = BodyAt(fb_.pose, fb_.held_block >= 0);
  world_->reservation[static_cast<size_t>(index_)].assign(b.parts, b.parts + b.count);
}

void SimMobileRobot::Advance(double dt) {
  const size_t me = static_cast<size_t>(index_);
  switch (action_) {
    case Action::kNone: break;
    case Action::kNavigate: {
      const Pose2 before = fb_.pose;
      nav_.Step(dt, fb_.pose, Context());
      const double moved = Distance(before.position(), fb_.pose.position());
      fb_.odometer += moved;
      fb_.battery = std::max(0.0, fb_.battery - moved * timing_.battery_per_metre);
      if (nav_.state() == NavState::kArrived) {
        action_ = Action::kNone;
        fb_.activity = DriverActivity::kSucceeded;
      } else if (nav_.state() != NavState::kRunning) {
        action_ = Action::kNone;
        fb_.activity = DriverActivity::kFailed;
        fb_.error = nav_.error().ok() ? Status::Aborted("navigation stopped") : nav_.error();
      }
      break;
    }
    case Action::kGrip: {
      action_left_ -= dt;
      if (action_left_ > 1e-9) break;
      action_ = Action::kNone;
      BlockState* b = world_->Find(action_block_);
      const Vec2 jaw = GrippedBlockPosition(fb_.pose);
      const double off = b ? Distance(b->pose.position(), jaw) : 1e9;
      if (b == nullptr || b->area == BlockArea::kCarried || b->area == BlockArea::kConstruction ||
          off > 0.015) {
        fb_.activity = DriverActivity::kFailed;
        fb_.error = Status::FailedPrecondition(
            RobotName(index_) + ": block " + std::to_string(action_block_) +
            (b ? " is " + Fixed(off * 100, 1) + " cm from the gripper" : " does not exist"));
        break;
      }
      b->area = BlockArea::kCarried;
      b->carrier = index_;
      b->slot = -1;
      b->z = 0.06;
      world_->map.RemoveBlock(b->id);
      fb_.held_block = b->id;
      world_->robot_carrying[me] = true;
      fb_.activity = DriverActivity::kSucceeded;
      break;
    }
    case Action::kRelease: {
      action_left_ -= dt;
      if (action_left_ > 1e-9) break;
      action_ = Action::kNone;
      BlockState* b = world_->Find(fb_.held_block);
      const Vec2 p = GrippedBlockPosition(fb_.pose);
      b->pose = {p.x, p.y, b->pose.theta};
      b->z = 0.0;
      b->carrier = -1;
      b->area = BlockArea::kMaterial;
      const std::span<const DropSlot> slots = UnloadingSlots();
      for (size_t s = 0; s < slots.size(); ++s) {
        if (Distance(slots[s].position, p) < 0.01) {
          b->area = BlockArea::kUnloading;
          b->slot = static_cast<int>(s);
          b->drop_seq = world_->drops++;
        }
      }
      world_->map.SetBlock(b->id, BlockFootprint(b->pose));
      fb_.held_block = -1;
      world_->robot_carrying[me] = false;
      fb_.activity = DriverActivity::kSucceeded;
      break;
    }
  }
  if (fb_.held_block >= 0) {
    BlockState* b = world_->Find(fb_.held_block);
    const Vec2 p = GrippedBlockPosition(fb_.pose);
    b->pose = {p.x, p.y, WrapAngle(b->pose.theta)};
  }
  world_->robot_pose[me] = fb_.pose;
  world_->waiting[me] = action_ == Action::kNavigate && nav_.waiting();
  world_->reservation[me] = action_ == Action::kNavigate
                                ? nav_.Reservation(fb_.pose, fb_.held_block >= 0)
                                : [&] {
                                    const RobotBody b = BodyAt(fb_.pose, fb_.held_block >= 0);
                                    return std::vector<Obb>(b.parts, b.parts + b.count);
                                  }();
  // Docking in to grip a block, and gripping it: the block is about to be lifted into this
  // robot's body, so its footprint is reserved too. (A lifted block clears lying blocks; the
  // other robot's lifted block hovering over this one would meet it as it rises.)
  const bool gripping = action_ == Action::kGrip || (action_ == Action::kNavigate && docking_in_);
  if (fb_.held_block < 0 && gripping) {
    const BlockState* b = world_->Find(action_ == Action::kGrip ? action_block_ : touch_block_);
    if (b != nullptr && b->area == BlockArea::kMaterial) {
      world_->reservation[me].push_back(BlockFootprint(b->pose));
    }
  }
}

// ---------------------------------------------------------------------------------------------
SimArm::SimArm(const ArmKinematics* arm, WorldModel* world) : arm_(arm), world_(world) {
  Teleport(arm->Ready());
}

void SimArm::Teleport(const JointAngles& q) {
  fb_ = ArmFeedback{};
  fb_.joints = from_ = to_ = q;
  move_total_ = move_done_ = magnet_left_ = 0.0;
}

Status SimArm::MoveTo(const JointAngles& target, double seconds) {
  RT_RETURN_IF_ERROR(arm_->CheckLimits(target));
  from_ = fb_.joints;
  to_ = target;
  move_total_ = std::max(seconds, 1e-9);
  move_done_ = 0.0;
  fb_.activity = DriverActivity::kRunning;
  return Status::Ok();
}

Status SimArm::SetMagnet(bool on, double seconds) {
  magnet_target_ = on;
  magnet_left_ = std::max(seconds, 1e-9);
  fb_.activity = DriverActivity::kRunning;
  return Status::Ok();
}

void SimArm::Stop() {
  move_total_ = move_done_ = 0.0;
  magnet_left_ = 0.0;
  if (fb_.activity == DriverActivity::kRunning) fb_.activity = DriverActivity::kIdle;
}

void SimArm::Advance(double dt) {
  (void)world_;
  if (fb_.activity != DriverActivity::kRunning) return;
  if (move_total_ > 0) {
    move_done_ = std::min(move_total_, move_done_ + dt);
    const double f = move_done_ / move_total_;
    for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) {
      fb_.joints.q[j] = from_.q[j] + f * (to_.q[j] - from_.q[j]);
    }
    if (move_done_ >= move_total_) {
      fb_.joints = to_;
      move_total_ = 0.0;
      fb_.activity = DriverActivity::kSucceeded;
    }
  } else if (magnet_left_ > 0) {
    magnet_left_ -= dt;
    if (magnet_left_ <= 1e-9) {
      magnet_left_ = 0.0;
      fb_.magnet_on = magnet_target_;
      fb_.activity = DriverActivity::kSucceeded;
    }
  }
}

// ---------------------------------------------------------------------------------------------
SimCell::SimCell(SimTiming timing, const ArmKinematics* arm)
    : timing_(timing), kinematics_(arm) {
  (void)Reset({}, arm->Ready());
}

void SimCell::Advance(double dt) {
  for (auto& r : robots_) r->Advance(dt);
  arm_->Advance(dt);
}

Status SimCell::Reset(const std::vector<BlockState>& blocks, const JointAngles& arm_ready) {
  world_ = std::make_unique<WorldModel>();
  for (const BlockState& b : blocks) world_->Put(b);
  for (int r = 0; r < kRobotCount; ++r) {
    robots_[static_cast<size_t>(r)] = std::make_unique<SimMobileRobot>(r, world_.get(), timing_);
  }
  arm_ = std::make_unique<SimArm>(kinematics_, world_.get());
  arm_->Teleport(arm_ready);
  return Status::Ok();
}

}  // namespace robotteam::robots
