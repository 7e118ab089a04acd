#include "core/robots/place_sequence.h"

#include <algorithm>
#include <string>

#include "core/robots/team.h"

namespace robotteam::robots {

void PlaceSequence::Reset() {
  phase_ = PlacePhase::kIdle;
  plan_.clear();
  block_ = -1;
  manual_cell_.reset();
}

void PlaceSequence::StartManual(int block, const Cell& cell, std::vector<ArmWaypoint> plan) {
  plan_ = std::move(plan);
  leg_ = 0;
  block_ = block;
  task_ = -1;
  phase_ = PlacePhase::kMoving;
  manual_cell_ = cell;
  (void)team_.cell_->arm().MoveTo(plan_[0].target, plan_[0].duration);
}

TeamEvent PlaceSequence::Event(EventKind k, const BlockState* b, const Task* t) const {
  TeamEvent e;
  e.kind = k;
  e.robot = kArmRobot;
  e.block_id = block_;
  if (t != nullptr) {
    e.task = t->index;
    e.task_kind = TaskKind::kPlace;
    e.step = t->step;
    e.action = t->action;
  } else if (manual_cell_) {
    e.action = Action{*manual_cell_, b->type};
  }
  return e;
}

void PlaceSequence::StartNext(const JointAngles& joints) {
  TeamExecutor& x = team_;
  if (x.manual_ || x.run_ != RunState::kRunning || x.next_place_ >= x.steps_) return;
  const int block = x.delivered_block_[static_cast<size_t>(x.next_place_)];
  if (block < 0) return;
  // PLACE task of this step: 2*step+1 in the allocation's numbering.
  const size_t ti = static_cast<size_t>(2 * x.next_place_ + 1);
  Task& t = x.tasks_[ti];
  const BlockState* b = x.world().Find(block);
  const bool cube = x.config_.spec->BlockName(t.action.block) == "CUBE";
  StatusOr<std::vector<ArmWaypoint>> plan =
      PlanPlacement(x.arm_, joints, UnloadingSlots()[static_cast<size_t>(b->slot)], b->pose.theta,
                    cube, t.action.cell);
  TeamEvent e = x.TaskEvent(EventKind::kTaskStarted, t, kArmRobot, block);
  if (!plan.ok()) {
    e.kind = EventKind::kTaskFailed;
    e.message = plan.status().message();
    x.Emit(e);
    x.task_state_[ti] = TeamExecutor::kFailedTask;
    x.EndRun(RunState::kFailed, "PLACE step " + std::to_string(t.step) + ": " + e.message);
    return;
  }
  t.block_id = block;
  t.slot = b->slot;
  plan_ = std::move(*plan);
  leg_ = 0;
  block_ = block;
  task_ = static_cast<int>(ti);
  phase_ = PlacePhase::kMoving;
  x.task_state_[ti] = TeamExecutor::kRunning;
  x.Emit(e);
  const ArmWaypoint& w = plan_[0];
  (void)x.cell_->arm().MoveTo(w.target, w.duration);
  busy_ += w.duration;
}

void PlaceSequence::Tick() {
  const ArmFeedback fb = team_.cell_->arm().Feedback();
  if (phase_ == PlacePhase::kIdle) {
    StartNext(fb.joints);
    return;
  }
  if (fb.activity == DriverActivity::kRunning) return;
  if (phase_ == PlacePhase::kMoving && plan_[leg_].magnet_on != fb.magnet_on) {
    // The move took duration - magnet_time; now switch the magnet.
    phase_ = PlacePhase::kSwitchingMagnet;
    (void)team_.cell_->arm().SetMagnet(plan_[leg_].magnet_on, team_.arm_.config().magnet_time);
    return;
  }
  // A copy the steps below change and report to the cell (RobotCell::UpdateBlock).
  std::optional<BlockState> moved;
  if (const BlockState* found = team_.world().Find(block_)) moved = *found;
  BlockState* b = moved ? &*moved : nullptr;
  const Task* t = task_ >= 0 ? &team_.tasks_[static_cast<size_t>(task_)] : nullptr;
  if (phase_ == PlacePhase::kSwitchingMagnet) {
    phase_ = PlacePhase::kMoving;
    if (fb.magnet_on) {
      Picked(b, t);
    } else {
      Placed(b, t);
    }
  }
  NextLeg(b, t, fb.joints);
}

void PlaceSequence::Picked(BlockState* b, const Task* t) {
  // Gripped from the slot: the block rides on the arm; the slot is free.
  b->area = BlockArea::kCarried;
  b->carrier = kArmRobot;
  b->slot = -1;
  team_.cell_->UpdateBlock(*b);
  team_.Emit(Event(EventKind::kBlockPicked, b, t));
}

void PlaceSequence::Placed(BlockState* b, const Task* t) {
  TeamExecutor& x = team_;
  const Cell cell = t != nullptr ? t->action.cell : *manual_cell_;
  const Vec3 c = *CellCentre(cell);
  b->area = BlockArea::kConstruction;
  b->carrier = -1;
  b->cell = cell;
  b->pose = {c.x, c.y, 0.0};
  b->z = kBlockSize * cell.level;
  x.cell_->UpdateBlock(*b);
  x.built_.Set(cell, b->type);
  if (x.state_ && t != nullptr) {
    Status s = x.state_->Apply(t->action);
    if (!s.ok()) {
      TeamEvent e = Event(EventKind::kError, b, t);
      e.message = s.message();
      x.Emit(e);
    }
  }
  last_place_end_ = x.time_;
  x.Emit(Event(EventKind::kBlockPlaced, b, t));
}

void PlaceSequence::NextLeg(BlockState* b, const Task* t, const JointAngles& joints) {
  TeamExecutor& x = team_;
  if (b != nullptr && b->area == BlockArea::kCarried && b->carrier == kArmRobot) {
    const ToolPose tp = x.arm_.Forward(joints);
    b->pose = {tp.tip.x, tp.tip.y, tp.yaw};
    b->z = tp.tip.z - kBlockSize;
    x.cell_->UpdateBlock(*b);
  }
  ++leg_;
  if (leg_ < plan_.size()) {
    const ArmWaypoint& nw = plan_[leg_];
    const bool switches = nw.magnet_on != plan_[leg_ - 1].magnet_on;
    const double move = nw.duration - (switches ? x.arm_.config().magnet_time : 0.0);
    (void)x.cell_->arm().MoveTo(nw.target, std::max(move, 1e-6));
    busy_ += nw.duration;
    return;
  }
  // Placement done.
  phase_ = PlacePhase::kIdle;
  if (t != nullptr) {
    x.task_state_[static_cast<size_t>(task_)] = TeamExecutor::kDone;
    x.Emit(Event(EventKind::kTaskFinished, b, t));
    ++x.next_place_;
    block_ = -1;
    if (x.next_place_ >= x.steps_) {
      x.EndRun(RunState::kSucceeded, std::to_string(x.steps_) +
                                         " blocks placed; the construction equals the structure");
    }
  } else {
    block_ = -1;
    manual_cell_.reset();
    x.manual_ = false;
  }
}

}  // namespace robotteam::robots
