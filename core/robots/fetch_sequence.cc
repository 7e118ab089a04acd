#include "core/robots/fetch_sequence.h"

#include <algorithm>
#include <array>
#include <string>

#include "core/robots/team.h"

namespace robotteam::robots {

bool FetchSequence::Start(size_t task) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  if (run.fault_pending) {
    run.queue.push_front(task);  // not started: it goes to the other robot with the rest
    x.FailRobot(r_, run.fault_reason);
    return false;
  }
  const Task& t = x.tasks_[task];
  double heading = 0.0;
  const int block = x.traffic_.ChooseBlock(r_, t.action.block, t.block_id, &heading);
  if (block < 0) {
    TeamEvent e = x.TaskEvent(EventKind::kTaskFailed, t, r_);
    e.action = Action{};  // this event has never carried the step's action
    e.message = "no " + x.config_.spec->BlockName(t.action.block) + " left in the material area";
    x.Emit(e);
    x.task_state_[task] = TeamExecutor::kFailedTask;
    x.EndRun(RunState::kFailed, e.message + " for step " + std::to_string(t.step));
    return false;
  }
  run.task = static_cast<int>(task);
  run.block = block;
  run.slot = -1;
  run.yields = 0;
  run.slot_wait = 0.0;
  run.home_wait.reset();
  run.dock_wait = false;
  run.state = RobotState::kBusy;
  const BlockState* b = x.world().Find(block);
  run.heading = heading;
  x.traffic_.HoldLane(r_, b->pose.position(), heading);
  run.phase = FetchPhase::kToPreGrip;
  x.task_state_[task] = TeamExecutor::kRunning;
  x.Emit(x.TaskEvent(EventKind::kTaskStarted, t, r_, block));
  Status s = x.traffic_.Navigate(r_, PreGripPose(b->pose.position(), run.heading));
  if (!s.ok()) x.FailRobot(r_, s.message());
  return s.ok();
}

void FetchSequence::Tick() {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  if (run.state == RobotState::kFault || run.state == RobotState::kStopped) return;
  if (x.traffic_.ResumeAfterYield(r_)) return;
  if (run.task < 0) {
    BetweenTasks();
    return;
  }
  const MobileFeedback fb = x.cell_->mobile(r_).Feedback();
  if (fb.activity == DriverActivity::kRunning) {
    // Held up on the way to its slot by the other robot standing in that slot's approach.
    if (run.phase == FetchPhase::kToPreDrop && run.navigating && run.waited > 1.0) {
      (void)x.traffic_.SwitchSlot(r_);
    }
    return;
  }
  Task& t = x.tasks_[static_cast<size_t>(run.task)];
  if (fb.activity == DriverActivity::kFailed) {
    if (run.phase != FetchPhase::kChooseSlot || fb.error.code() != StatusCode::kNotFound) {
      FailTask(t, fb.error.message());
      return;
    }
    // Carrying, waiting for a slot, and the drive home (or aside) found no path: that is no
    // reason to fail the build. Wait near home instead (HomeFallback), or, when that fails too,
    // where it stands; the slot wait's 120 s limit still applies.
    const bool to_home = Distance(run.drive_goal.position(), RobotHome(r_).position()) < 1e-6;
    run.home_wait = to_home && !run.home_wait ? x.traffic_.HomeFallback(r_) : fb.pose;
  }
  Advance(t, fb);
}

void FetchSequence::BetweenTasks() {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  MobileRobotDriver& d = x.cell_->mobile(r_);
  // The queue's next task, and whether the material area has a block for it now.
  while (!run.queue.empty() && x.task_state_[run.queue.front()] != TeamExecutor::kQueued) {
    run.queue.pop_front();
  }
  const bool can_fetch =
      x.run_ == RunState::kRunning && !run.queue.empty() &&
      (run.fault_pending || x.traffic_.ChooseBlock(r_, x.tasks_[run.queue.front()].action.block,
                                                   x.tasks_[run.queue.front()].block_id) >= 0);
  if (run.phase == FetchPhase::kGoingHome) {
    const MobileFeedback fb = d.Feedback();
    // Material arrived (or the lane came free) while it drove home to wait: it goes at once.
    if (fb.activity == DriverActivity::kRunning &&
        !((run.material_wait >= 0 || run.lane_wait) && can_fetch)) {
      return;
    }
    // Home found unreachable: park near it instead (else it would retry, and fail, every tick).
    if (fb.activity == DriverActivity::kFailed && fb.error.code() == StatusCode::kNotFound) {
      run.home_wait = run.home_wait ? fb.pose : x.traffic_.HomeFallback(r_);
    }
    run.phase = FetchPhase::kToPreGrip;
  }
  if (can_fetch) {
    x.SetMaterialWait(r_, -1);
    run.lane_wait = false;
    const size_t next = run.queue.front();
    run.queue.pop_front();
    Start(next);
    return;
  }
  // Its blocks lie only in the lane the other robot holds: wait (at home) until it has left.
  // No block of the type in the material area: wait (at home) for the supply or a restock.
  if (x.run_ == RunState::kRunning && !run.queue.empty()) {
    const Task& next = x.tasks_[run.queue.front()];
    run.lane_wait = x.traffic_.ChooseBlock(r_, next.action.block, next.block_id, nullptr, false) >= 0;
    if (!run.lane_wait) x.SetMaterialWait(r_, next.action.block);
  }
  // Nothing to do: park at home so the unloading area stays clear; after a run, a few tries.
  const Pose2 home = x.traffic_.HomeFor(r_);
  const Pose2 at = d.Feedback().pose;
  const bool park = x.run_ == RunState::kRunning || (x.homing_ && run.home_trips < 3);
  if (park && Distance(at.position(), home.position()) > 0.02) {
    if (x.run_ != RunState::kRunning) ++run.home_trips;
    run.phase = FetchPhase::kGoingHome;
    run.state = RobotState::kIdle;
    (void)x.traffic_.Navigate(r_, home);
  }
}

void FetchSequence::FailTask(const Task& t, const std::string& why) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  TeamEvent e = x.TaskEvent(EventKind::kTaskFailed, t, r_, run.block);
  e.message = why;
  x.Emit(e);
  TeamEvent err = e;
  err.kind = EventKind::kError;
  x.Emit(err);
  x.task_state_[static_cast<size_t>(t.index)] = TeamExecutor::kFailedTask;
  run.task = -1;
  run.slot = -1;
  run.state = RobotState::kIdle;
  if (x.manual_) {
    x.manual_ = false;
    x.report_.message = why;
    return;
  }
  x.EndRun(RunState::kFailed, "FETCH step " + std::to_string(t.step) + " (" + RobotName(r_) +
                                  "): " + why);
}

void FetchSequence::Check(const Task& t, const Status& s) {
  if (!s.ok()) FailTask(t, s.message());
}

void FetchSequence::Advance(Task& t, const MobileFeedback& fb) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  MobileRobotDriver& d = x.cell_->mobile(r_);
  const BlockState* b = x.world().Find(run.block);
  switch (run.phase) {
    case FetchPhase::kToPreGrip:
      if (AtPreGrip(*b)) break;
      run.phase = FetchPhase::kDockIn;
      run.navigating = false;
      Check(t, d.DriveStraight(kDockDistance, run.block));
      break;
    case FetchPhase::kDockIn:
      run.phase = FetchPhase::kGripping;
      Check(t, d.Grip(run.block));
      break;
    case FetchPhase::kGripping:
      x.OnGripped(run.block);
      x.Emit(x.TaskEvent(EventKind::kBlockPicked, t, r_, run.block));
      run.phase = FetchPhase::kDockOut;
      Check(t, d.DriveStraight(-kDockDistance, run.block));
      break;
    case FetchPhase::kDockOut:
      run.phase = FetchPhase::kChooseSlot;
      [[fallthrough]];
    case FetchPhase::kChooseSlot:
      ChooseSlot(t, fb);
      break;
    case FetchPhase::kPuttingDown:
      PutDown(t);
      break;
    case FetchPhase::kToPreDrop:
      if (AtPreDrop(fb)) break;
      run.phase = FetchPhase::kDockInDrop;
      run.navigating = false;
      Check(t, d.DriveStraight(kDockDistance, -1));
      break;
    case FetchPhase::kDockInDrop:
      run.phase = FetchPhase::kReleasing;
      Check(t, d.Release());
      break;
    case FetchPhase::kReleasing: {
      TeamEvent e = x.TaskEvent(EventKind::kBlockDelivered, t, r_, run.block);
      e.message = "slot " + std::to_string(run.slot);
      x.Emit(e);
      run.phase = FetchPhase::kDockOutDrop;
      Check(t, d.DriveStraight(-kDockDistance, run.block));
      break;
    }
    case FetchPhase::kDockOutDrop:
      Finish(t, b);
      break;
    case FetchPhase::kGoingHome: break;  // between tasks, not a fetch's phase
  }
}

bool FetchSequence::AtPreGrip(const BlockState& b) {
  // The other robot (its lifted block, typically) over the block: wait until it has gone.
  // ResolveDeadlock may move this robot aside meanwhile (dock_wait), as while it drives.
  const std::array<Obb, 1> lift{BlockFootprint(b.pose).Inflated(0.005)};
  const bool covered = team_.traffic_.ReservedByOther(r_, lift);
  team_.rr_[static_cast<size_t>(r_)].dock_wait = covered;
  return covered;
}

bool FetchSequence::AtPreDrop(const MobileFeedback& fb) {
  // The other robot (its body, its carried block, its reservation) in the docking run: wait at
  // the pre-drop pose until it has gone. Meanwhile ResolveDeadlock may move this robot aside
  // (dock_wait), as while it drives: a robot stuck near its home may only get out past here
  // (mobile-2 at its home, carrying, turned into slot 2's docking run).
  TeamExecutor::RobotRun& run = team_.rr_[static_cast<size_t>(r_)];
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(run.slot)];
  const bool covered = team_.traffic_.ReservedByOther(r_, DropRun(fb.pose, ds.position));
  run.dock_wait = covered;
  if (covered) (void)team_.traffic_.SwitchSlot(r_);  // clears dock_wait when it switches
  return covered;
}

void FetchSequence::ChooseSlot(Task& t, const MobileFeedback& fb) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  // Slot window: a block may only take a slot when it will be placed within the next three
  // placements, so the slots never fill up with blocks that must wait for a missing one.
  int slot = -1;
  const int n = static_cast<int>(UnloadingSlots().size());
  // A block placed within the next n placements may take any usable slot; a later one only
  // when another slot stays free, so the block the arm needs next always finds one (a single
  // robot holding a later step must not wait for steps it has yet to fetch itself).
  int empty = 0;
  for (int s = 0; s < n; ++s) {
    bool used = false;
    for (const BlockState& blk : x.world().blocks) {
      used = used || (blk.area == BlockArea::kUnloading && blk.slot == s);
    }
    for (int o = 0; o < kRobotCount; ++o) {
      used = used || (o != r_ && x.rr_[static_cast<size_t>(o)].slot == s);
    }
    empty += used ? 0 : 1;
  }
  const bool in_window = x.manual_ || t.step <= x.next_place_ + n - 1 || empty >= 2;
  // A slot whose approach the other robot stands in comes last.
  for (bool clear : {true, false}) {
    for (int k = 0; k < n && slot < 0 && in_window; ++k) {
      const int s = x.manual_ ? k : (t.slot + k) % n;
      if (x.traffic_.SlotUsable(s, r_) && (!clear || x.traffic_.ApproachClear(s, r_))) slot = s;
    }
  }
  const bool own_earlier = std::any_of(run.queue.begin(), run.queue.end(), [&](size_t q) {
    return x.task_state_[q] == TeamExecutor::kQueued && x.tasks_[q].step < t.step;
  });
  MobileRobotDriver& d = x.cell_->mobile(r_);
  if (slot < 0 && !in_window && own_earlier) {
    // It holds a later block while an earlier step is its own to fetch (after a fault moved
    // it here): set this block down where it stands and fetch the earlier one first.
    run.phase = FetchPhase::kPuttingDown;
    Check(t, d.Release());
    return;
  }
  if (slot < 0) {
    run.slot_wait += x.config_.step;
    if (run.slot_wait > 120.0) {
      std::string why = "no unloading slot usable for 120 s:";
      for (int s = 0; s < n; ++s) {
        why += " slot " + std::to_string(s) + (x.traffic_.SlotUsable(s, r_) ? " free" : " unusable") +
               (s + 1 < n ? "," : "");
      }
      why += " (a failed robot near a slot makes it unusable)";
      FailTask(t, why);
      return;
    }
    // Wait for the arm to clear one, parked at home where nobody needs to pass.
    const Pose2 home = x.traffic_.HomeFor(r_);
    if (Distance(fb.pose.position(), home.position()) > 0.02) Check(t, x.traffic_.Navigate(r_, home));
    return;
  }
  run.slot = slot;
  run.slot_wait = 0.0;
  run.home_wait.reset();
  t.slot = slot;
  run.phase = FetchPhase::kToPreDrop;
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
  Check(t, x.traffic_.Navigate(r_, PreGripPose(ds.position, ds.approach_heading)));
}

void FetchSequence::PutDown(const Task& t) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  // The block lies on the table again (area material): the step is fetched anew later.
  x.task_state_[static_cast<size_t>(t.index)] = TeamExecutor::kCancelledTask;
  TeamEvent e = x.TaskEvent(EventKind::kTaskCancelled, t, r_, run.block);
  e.message = "set down to fetch an earlier step first";
  x.Emit(e);
  Task copy = t;
  copy.block_id = run.block;
  x.QueueCopy(r_, copy);
  run.task = -1;
  run.slot = -1;
  run.state = RobotState::kIdle;
}

void FetchSequence::Finish(const Task& t, const BlockState* b) {
  TeamExecutor& x = team_;
  TeamExecutor::RobotRun& run = x.rr_[static_cast<size_t>(r_)];
  if (b != nullptr && b->area == BlockArea::kUnloading && t.step >= 0 &&
      static_cast<size_t>(t.step) < x.delivered_block_.size()) {
    x.delivered_block_[static_cast<size_t>(t.step)] = run.block;
  }
  x.task_state_[static_cast<size_t>(t.index)] = TeamExecutor::kDone;
  x.Emit(x.TaskEvent(EventKind::kTaskFinished, t, r_, run.block));
  run.task = -1;
  run.slot = -1;
  run.state = RobotState::kIdle;
  if (x.manual_) x.manual_ = false;
}

}  // namespace robotteam::robots
