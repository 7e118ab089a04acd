#include "core/robots/team.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace robotteam::robots {

namespace {

std::string F(double v, int digits = 2) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

}  // namespace

const char* EventKindName(EventKind k) {
  switch (k) {
    case EventKind::kRunStarted: return "RUN_STARTED";
    case EventKind::kTaskStarted: return "TASK_STARTED";
    case EventKind::kTaskFinished: return "TASK_FINISHED";
    case EventKind::kTaskFailed: return "TASK_FAILED";
    case EventKind::kTaskCancelled: return "TASK_CANCELLED";
    case EventKind::kTaskReassigned: return "TASK_REASSIGNED";
    case EventKind::kRobotPose: return "ROBOT_POSE";
    case EventKind::kBlockPicked: return "BLOCK_PICKED";
    case EventKind::kBlockDelivered: return "BLOCK_DELIVERED";
    case EventKind::kBlockPlaced: return "BLOCK_PLACED";
    case EventKind::kRobotFault: return "ROBOT_FAULT";
    case EventKind::kError: return "ERROR";
    case EventKind::kPaused: return "PAUSED";
    case EventKind::kResumed: return "RESUMED";
    case EventKind::kEmergencyStop: return "EMERGENCY_STOP";
    case EventKind::kRunFinished: return "RUN_FINISHED";
    case EventKind::kMaterialWait: return "MATERIAL_WAIT";
    case EventKind::kMaterialWaitOver: return "MATERIAL_WAIT_OVER";
    case EventKind::kRestocked: return "RESTOCKED";
  }
  return "?";
}

const char* SupplyModeName(SupplyMode m) {
  return m == SupplyMode::kAutomatic ? "automatic" : "operator";
}

const char* RunStateName(RunState s) {
  switch (s) {
    case RunState::kIdle: return "IDLE";
    case RunState::kRunning: return "RUNNING";
    case RunState::kSucceeded: return "SUCCEEDED";
    case RunState::kFailed: return "FAILED";
    case RunState::kCancelled: return "CANCELLED";
    case RunState::kAborted: return "ABORTED";
  }
  return "?";
}

const char* RobotStateName(RobotState s) {
  switch (s) {
    case RobotState::kIdle: return "idle";
    case RobotState::kBusy: return "busy";
    case RobotState::kStopped: return "stopped";
    case RobotState::kFault: return "fault";
  }
  return "?";
}

static std::string RobotLabel(int r) { return r == kArmRobot ? "arm" : RobotName(r); }

std::string Describe(const TeamEvent& e) {
  std::string s = "t=" + F(e.time) + " " + EventKindName(e.kind);
  if (e.task >= 0) s += std::string(" task ") + std::to_string(e.task) + " " + TaskKindName(e.task_kind);
  if (e.step >= 0) s += " step " + std::to_string(e.step);
  if (e.robot >= 0) s += " " + RobotLabel(e.robot);
  if (e.block_id >= 0) s += " block " + std::to_string(e.block_id);
  if (e.kind == EventKind::kRobotPose && e.robot != kArmRobot) {
    s += " (" + F(e.pose.x, 3) + ", " + F(e.pose.y, 3) + ", " + F(Deg(e.pose.theta), 1) + " deg)";
  }
  if (!e.message.empty()) s += ": " + e.message;
  return s;
}

// ---------------------------------------------------------------------------------------------
TeamExecutor::TeamExecutor(TeamConfig config)
    : config_(std::move(config)), arm_(config_.arm), built_(*config_.spec) {}

TeamExecutor::~TeamExecutor() = default;

StatusOr<std::unique_ptr<TeamExecutor>> TeamExecutor::Create(TeamConfig config) {
  if (!(config.step > 0) || !(config.pose_period > 0)) {
    return Status::InvalidArgument("step and pose_period must be positive");
  }
  std::unique_ptr<TeamExecutor> t(new TeamExecutor(std::move(config)));
  RT_RETURN_IF_ERROR(t->Init(t->config_.seed));
  return t;
}

Status TeamExecutor::Init(uint64_t seed) {
  // The area always has kMaterialCapacity places: fewer blocks are laid out as a full area with
  // stand-ins (an extra type) whose places start free. The default 24 blocks need none, so their
  // layout is exactly GenerateMaterialLayout's.
  std::vector<int> counts = config_.block_counts;
  int total = 0;
  for (int c : counts) total += std::max(c, 0);
  const int stand_in = static_cast<int>(counts.size());
  if (total < kMaterialCapacity) counts.push_back(kMaterialCapacity - total);
  StatusOr<std::vector<BlockInfo>> layout = GenerateMaterialLayout(counts, seed);
  if (!layout.ok()) return layout.status();
  config_.seed = seed;
  world_ = std::make_unique<SimWorld>();
  places_.clear();
  int next_id = kFirstBlockMarkerId;
  for (const BlockInfo& b : *layout) {
    Place place;
    place.pose = b.pose;
    if (b.type != stand_in) {
      BlockState s;
      s.id = next_id++;  // ids without gaps where stand-ins were
      s.type = b.type;
      s.pose = b.pose;
      world_->blocks.push_back(s);
      world_->map.SetBlock(s.id, BlockFootprint(b.pose));
      place.block = s.id;
    }
    places_.push_back(place);
  }
  supply_busy_until_ = 0.0;
  homing_ = false;
  for (int r = 0; r < kRobotCount; ++r) {
    robots_[static_cast<size_t>(r)] = std::make_unique<SimMobileRobot>(r, world_.get(), config_.timing);
    rr_[static_cast<size_t>(r)] = RobotRun{};
  }
  sim_arm_ = std::make_unique<SimArm>(&arm_, world_.get());
  time_ = carry_ = 0.0;
  traffic_.Reset();
  ticks_ = 0;
  pose_every_ = std::max<int64_t>(1, std::llround(config_.pose_period / config_.step));
  paused_ = false;
  run_ = RunState::kIdle;
  report_ = RunReport{};
  tasks_.clear();
  task_state_.clear();
  state_.reset();
  built_ = Structure(*config_.spec);
  next_place_ = steps_ = 0;
  delivered_block_.clear();
  arm_task_ = -1;
  arm_plan_.clear();
  arm_block_ = -1;
  manual_cell_.reset();
  manual_ = false;
  return Status::Ok();
}

Status TeamExecutor::Reset(uint64_t seed) {
  if (run_ == RunState::kRunning) {
    return Status::FailedPrecondition("a run is in progress; cancel it before a reset");
  }
  if (estop_) {
    return Status::FailedPrecondition(
        "the emergency stop is latched; clear it first (nothing was reset)");
  }
  return Init(seed);
}

void TeamExecutor::Emit(TeamEvent e) {
  e.time = time_;
  if (sink_) sink_(e);
}

void TeamExecutor::EmitPoses() {
  for (int r = 0; r < kRobotCount; ++r) {
    TeamEvent e;
    e.kind = EventKind::kRobotPose;
    e.robot = r;
    e.pose = robots_[static_cast<size_t>(r)]->Feedback().pose;
    e.task = rr_[static_cast<size_t>(r)].task;
    if (e.task >= 0) e.step = tasks_[static_cast<size_t>(e.task)].step;
    Emit(e);
  }
  TeamEvent a;
  a.kind = EventKind::kRobotPose;
  a.robot = kArmRobot;
  const JointAngles q = sim_arm_->Feedback().joints;
  for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) a.joints_deg[j] = Deg(q.q[j]);
  Emit(a);
}

Status TeamExecutor::CheckMaterial(const Structure& s) const {
  if (config_.supply.mode != SupplyMode::kOperator) return Status::Ok();  // the supply copes
  std::vector<BlockInfo> material;
  for (const BlockState& b : world_->blocks) {
    if (b.area == BlockArea::kMaterial) material.push_back({b.id, b.type, b.pose});
  }
  const std::vector<int> needed = CountByType(s);
  const std::vector<int> have = CountAvailable(material, config_.spec->type_count());
  if (FindShortages(needed, have).empty()) return Status::Ok();
  // An operator restocks into free places, and taking a block the plan uses frees one.
  bool room = false;
  for (const Place& p : places_) room = room || p.block < 0;
  for (size_t t = 0; t < needed.size(); ++t) room = room || (needed[t] > 0 && have[t] > 0);
  if (room) return Status::Ok();
  return Status::FailedPrecondition(
      CheckInventory(s, have).message() +
      "; the material area has no free place to restock and no block the plan uses");
}

Status TeamExecutor::StartPlan(const std::vector<Action>& plan) {
  if (estop_) return Status::FailedPrecondition("the emergency stop is latched; clear it first");
  if (run_ == RunState::kRunning) return Status::FailedPrecondition("a run is already in progress");
  if (!built_.empty()) {
    return Status::FailedPrecondition("the construction area is not empty (" +
                                      std::to_string(built_.block_count()) +
                                      " blocks); reset the team first");
  }
  std::vector<BlockInfo> material;
  for (const BlockState& b : world_->blocks) {
    if (b.area == BlockArea::kMaterial) material.push_back({b.id, b.type, b.pose});
  }
  StatusOr<Structure> wanted = PlanTarget(*config_.spec, plan);
  if (!wanted.ok()) return wanted.status();
  RT_RETURN_IF_ERROR(CheckMaterial(*wanted));
  const std::vector<int> needed = CountByType(*wanted);
  const std::vector<int> have = CountAvailable(material, config_.spec->type_count());
  const std::vector<Shortage> shortages = FindShortages(needed, have);
  if (!shortages.empty()) {
    // The blocks still to come, for the allocation's estimate: where the supply puts them.
    size_t k = 0;
    for (const Shortage& sh : shortages) {
      for (int i = 0; i < sh.missing() && !places_.empty(); ++i, ++k) {
        material.push_back({-1, sh.type, places_[k % places_.size()].pose});
      }
    }
  }
  std::array<Pose2, kRobotCount> poses;
  for (int r = 0; r < kRobotCount; ++r) poses[static_cast<size_t>(r)] = robots_[static_cast<size_t>(r)]->Feedback().pose;
  AllocationTimes times;
  times.limits = config_.timing.limits;
  times.grip_time = config_.timing.grip_time;
  times.release_time = config_.timing.release_time;
  StatusOr<TaskPlan> tp = AllocateTasks(*config_.spec, plan, material, poses, arm_, times);
  if (!tp.ok()) return tp.status();
  StatusOr<Structure> target = PlanTarget(*config_.spec, plan);
  if (!target.ok()) return target.status();
  // A failed robot cannot take tasks: hand them to the healthy one before anything moves.
  tasks_ = tp->tasks;
  task_state_.assign(tasks_.size(), kQueued);
  state_.emplace(*target);
  steps_ = static_cast<int>(plan.size());
  next_place_ = 0;
  delivered_block_.assign(plan.size(), -1);
  report_ = RunReport{};
  report_.estimate = tp->estimate;
  {
    // The proven bound (allocation.h): a block of a type is gripped where one lies now, or, for
    // a type the supply refills (short at the start, or any type an operator may restock), at
    // any place.
    std::vector<std::vector<Vec2>> sources(static_cast<size_t>(config_.spec->type_count()));
    for (const BlockState& b : world_->blocks) {
      if (b.area == BlockArea::kMaterial) sources[static_cast<size_t>(b.type)].push_back(b.pose.position());
    }
    for (size_t t = 0; t < sources.size(); ++t) {
      const bool refilled = config_.supply.mode == SupplyMode::kOperator ||
                            std::any_of(shortages.begin(), shortages.end(),
                                        [&](const Shortage& sh) { return sh.type == static_cast<int>(t); });
      if (!refilled) continue;
      for (const Place& p : places_) sources[t].push_back(p.pose.position());
    }
    StatusOr<double> bound = MakespanLowerBound(plan, sources, poses, arm_, sim_arm_->Feedback().joints, times);
    if (!bound.ok()) return bound.status();
    report_.estimate.lower_bound = *bound;
  }
  for (int r = 0; r < kRobotCount; ++r) {
    RobotRun& run = rr_[static_cast<size_t>(r)];
    run.queue.clear();
    run.task = -1;
    run.material_wait = -1;
    run.wait_message.clear();
    run.home_trips = 0;
    if (run.state != RobotState::kFault) run.state = RobotState::kIdle;
  }
  homing_ = false;
  const bool both_failed = rr_[0].state == RobotState::kFault && rr_[1].state == RobotState::kFault;
  if (both_failed) return Status::FailedPrecondition("both mobile robots have failed");
  for (const Task& t : tasks_) {
    if (t.kind != TaskKind::kFetch) continue;
    int r = t.robot;
    if (rr_[static_cast<size_t>(r)].state == RobotState::kFault) {
      r = 1 - r;
      tasks_[static_cast<size_t>(t.index)].robot = r;
    }
    rr_[static_cast<size_t>(r)].queue.push_back(static_cast<size_t>(t.index));
  }
  run_ = RunState::kRunning;
  run_start_ = time_;
  arm_busy_ = 0.0;
  manual_ = false;
  TeamEvent e;
  e.kind = EventKind::kRunStarted;
  e.message = std::to_string(plan.size()) + " steps, " + std::to_string(tasks_.size()) + " tasks";
  Emit(e);
  return Status::Ok();
}

void TeamExecutor::Step(double dt) {
  if (estop_ || paused_ || !(dt > 0)) return;
  carry_ += dt;
  const double h = config_.step;
  while (carry_ >= h - 1e-12) {
    carry_ -= h;
    Tick();
  }
}

void TeamExecutor::RunUntil(double t) {
  while (time_ < t - 1e-12 && !estop_ && !paused_) {
    Tick();
    if (run_ != RunState::kRunning && !manual_ && !homing_) break;
  }
}

Status TeamExecutor::RunToEnd(double max_seconds) {
  const double until = time_ + max_seconds;
  while (run_ == RunState::kRunning && time_ < until && !estop_ && !paused_) Tick();
  switch (run_) {
    case RunState::kSucceeded: return Status::Ok();
    case RunState::kRunning:
      return Status::DeadlineExceeded("run not finished after " + F(max_seconds, 0) + " s");
    case RunState::kCancelled: return Status::Cancelled(report_.message);
    case RunState::kAborted: return Status::Aborted(report_.message);
    default: return Status::FailedPrecondition(report_.message);
  }
}

void TeamExecutor::Tick() {
  ++ticks_;
  time_ = static_cast<double>(ticks_) * config_.step;
  for (auto& r : robots_) r->Advance(config_.step);
  sim_arm_->Advance(config_.step);
  traffic_.ReleaseLanes();
  if (run_ == RunState::kRunning || manual_) {
    traffic_.ResolveDeadlock();
    for (int r = 0; r < kRobotCount; ++r) TickRobot(r);
    TickArm();
    TickSupply();
  } else if (homing_) {
    // The run is over: robots without a task park at home (a robot a failed run left mid-task
    // stays where it is, as before).
    traffic_.ResolveDeadlock();
    homing_ = false;
    for (int r = 0; r < kRobotCount; ++r) {
      RobotRun& run = rr_[static_cast<size_t>(r)];
      if (run.task >= 0 || run.state == RobotState::kFault || run.state == RobotState::kStopped) continue;
      TickRobot(r);
      const bool driving = robots_[static_cast<size_t>(r)]->Feedback().activity == DriverActivity::kRunning;
      homing_ = homing_ || driving || run.phase == Phase::kGoingHome || run.yielding;
    }
  }
  if (ticks_ % pose_every_ == 0) EmitPoses();
}

void TeamExecutor::EndRun(RunState s, std::string message) {
  if (run_ != RunState::kRunning) return;
  for (int r = 0; r < kRobotCount; ++r) SetMaterialWait(r, -1);
  run_ = s;
  report_.state = s;
  report_.message = message;
  // Blocks in their cells (a run starts on an empty construction area); next_place_ counts a
  // placement only once the arm has retreated from it.
  report_.placed = built_.block_count();
  report_.total = steps_;
  homing_ = s == RunState::kSucceeded || s == RunState::kFailed;
  for (RobotRun& run : rr_) run.home_trips = 0;
  report_.makespan = (s == RunState::kSucceeded ? last_place_end_ : time_) - run_start_;
  report_.arm_busy = arm_busy_;
  report_.arm_idle = report_.makespan - arm_busy_;
  report_.distance_driven = 0.0;
  report_.astar_fallbacks = 0;
  for (const auto& r : robots_) {
    report_.distance_driven += r->Feedback().odometer;
    report_.astar_fallbacks += r->astar_total();
  }
  TeamEvent e;
  e.kind = EventKind::kRunFinished;
  e.message = std::string(RunStateName(s)) + ": " + message;
  Emit(e);
}

bool TeamExecutor::StartFetch(int r, size_t task) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  if (run.fault_pending) {
    run.queue.push_front(task);  // not started: it goes to the other robot with the rest
    FailRobot(r, run.fault_reason);
    return false;
  }
  const Task& t = tasks_[task];
  double heading = 0.0;
  const int block = traffic_.ChooseBlock(r, t.action.block, t.block_id, &heading);
  if (block < 0) {
    TeamEvent e;
    e.kind = EventKind::kTaskFailed;
    e.task = t.index;
    e.step = t.step;
    e.robot = r;
    e.message = "no " + config_.spec->BlockName(t.action.block) + " left in the material area";
    Emit(e);
    task_state_[task] = kFailedTask;
    EndRun(RunState::kFailed, e.message + " for step " + std::to_string(t.step));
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
  BlockState* b = world_->Find(block);
  run.heading = heading;
  traffic_.HoldLane(r, b->pose.position(), heading);
  run.phase = Phase::kToPreGrip;
  task_state_[task] = kRunning;
  TeamEvent e;
  e.kind = EventKind::kTaskStarted;
  e.task = t.index;
  e.task_kind = TaskKind::kFetch;
  e.step = t.step;
  e.action = t.action;
  e.robot = r;
  e.block_id = block;
  Emit(e);
  Status s = traffic_.Navigate(r, PreGripPose(b->pose.position(), run.heading));
  if (!s.ok()) FailRobot(r, s.message());
  return s.ok();
}

void TeamExecutor::TickRobot(int r) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  if (run.state == RobotState::kFault || run.state == RobotState::kStopped) return;
  MobileRobotDriver& d = *robots_[static_cast<size_t>(r)];
  if (run.yielding) {
    const DriverActivity a = d.Feedback().activity;
    if (a == DriverActivity::kRunning) return;
    run.yielding = false;
    // Parked out of the way for a moment; now carry on where it left off. A parking pose found
    // unreachable (NOT_FOUND: typically its home, which the lattice connects only from some
    // anchors) moved it nowhere useful but lost nothing: it carries on too, and ResolveDeadlock
    // may send it elsewhere (within kMaxYields). A robot that could not even get out of the way
    // for another reason (blocked 60 s) fails its task below, with the navigator's reason.
    if (a != DriverActivity::kFailed || d.Feedback().error.code() == StatusCode::kNotFound) {
      (void)traffic_.Navigate(r, run.nav_goal);
      return;
    }
  }
  if (run.task < 0) {
    // The queue's next task, and whether the material area has a block for it now.
    while (!run.queue.empty() && task_state_[run.queue.front()] != kQueued) run.queue.pop_front();
    const bool can_fetch =
        run_ == RunState::kRunning && !run.queue.empty() &&
        (run.fault_pending || traffic_.ChooseBlock(r, tasks_[run.queue.front()].action.block,
                                          tasks_[run.queue.front()].block_id) >= 0);
    if (run.phase == Phase::kGoingHome) {
      const MobileFeedback fb = d.Feedback();
      // Material arrived (or the lane came free) while it drove home to wait: it goes at once.
      if (fb.activity == DriverActivity::kRunning &&
          !((run.material_wait >= 0 || run.lane_wait) && can_fetch)) {
        return;
      }
      // Home found unreachable: park near it instead (else it would retry, and fail, every tick).
      if (fb.activity == DriverActivity::kFailed && fb.error.code() == StatusCode::kNotFound) {
        run.home_wait = run.home_wait ? fb.pose : traffic_.HomeFallback(r);
      }
      run.phase = Phase::kToPreGrip;
    }
    if (can_fetch) {
      SetMaterialWait(r, -1);
      run.lane_wait = false;
      const size_t next = run.queue.front();
      run.queue.pop_front();
      StartFetch(r, next);
      return;
    }
    // Its blocks lie only in the lane the other robot holds: wait (at home) until it has left.
    // No block of the type in the material area: wait (at home) for the supply or a restock.
    if (run_ == RunState::kRunning && !run.queue.empty()) {
      const Task& next = tasks_[run.queue.front()];
      run.lane_wait = traffic_.ChooseBlock(r, next.action.block, next.block_id, nullptr, false) >= 0;
      if (!run.lane_wait) SetMaterialWait(r, next.action.block);
    }
    // Nothing to do: park at home so the unloading area stays clear; after a run, a few tries.
    const Pose2 home = traffic_.HomeFor(r);
    const Pose2 at = d.Feedback().pose;
    const bool park = run_ == RunState::kRunning || (homing_ && run.home_trips < 3);
    if (park && Distance(at.position(), home.position()) > 0.02) {
      if (run_ != RunState::kRunning) ++run.home_trips;
      run.phase = Phase::kGoingHome;
      run.state = RobotState::kIdle;
      (void)traffic_.Navigate(r, home);
    }
    return;
  }
  const MobileFeedback fb = d.Feedback();
  if (fb.activity == DriverActivity::kRunning) {
    // Held up on the way to its slot by the other robot standing in that slot's approach.
    if (run.phase == Phase::kToPreDrop && run.navigating && run.waited > 1.0) (void)traffic_.SwitchSlot(r);
    return;
  }
  Task& t = tasks_[static_cast<size_t>(run.task)];
  auto fail_task = [&](const std::string& why) {
    TeamEvent e;
    e.kind = EventKind::kTaskFailed;
    e.task = t.index;
    e.task_kind = t.kind;
    e.step = t.step;
    e.action = t.action;
    e.robot = r;
    e.block_id = run.block;
    e.message = why;
    Emit(e);
    TeamEvent err = e;
    err.kind = EventKind::kError;
    Emit(err);
    task_state_[static_cast<size_t>(t.index)] = kFailedTask;
    run.task = -1;
    run.slot = -1;
    run.state = RobotState::kIdle;
    if (manual_) {
      manual_ = false;
      report_.message = why;
      return;
    }
    EndRun(RunState::kFailed, "FETCH step " + std::to_string(t.step) + " (" + RobotName(r) +
                                  "): " + why);
  };
  if (fb.activity == DriverActivity::kFailed) {
    if (run.phase != Phase::kChooseSlot || fb.error.code() != StatusCode::kNotFound) {
      fail_task(fb.error.message());
      return;
    }
    // Carrying, waiting for a slot, and the drive home (or aside) found no path: that is no
    // reason to fail the build. Wait near home instead (HomeFallback), or, when that fails too,
    // where it stands; the slot wait's 120 s limit still applies.
    const bool to_home = Distance(run.drive_goal.position(), RobotHome(r).position()) < 1e-6;
    run.home_wait = to_home && !run.home_wait ? traffic_.HomeFallback(r) : fb.pose;
  }
  BlockState* b = world_->Find(run.block);
  auto start = [&](Status s) {
    if (!s.ok()) fail_task(s.message());
  };
  switch (run.phase) {
    case Phase::kToPreGrip: {
      // The other robot (its lifted block, typically) over the block: wait until it has gone.
      // ResolveDeadlock may move this robot aside meanwhile (dock_wait), as while it drives.
      const Obb lift = BlockFootprint(b->pose).Inflated(0.005);
      bool covered = false;
      for (int o = 0; o < kRobotCount; ++o) {
        if (o == r) continue;
        for (const Obb& part : world_->reservation[static_cast<size_t>(o)]) {
          covered = covered || Intersects(lift, part);
        }
      }
      run.dock_wait = covered;
      if (covered) break;
      run.phase = Phase::kDockIn;
      run.navigating = false;
      start(d.DriveStraight(kDockDistance, run.block));
      break;
    }
    case Phase::kDockIn:
      run.phase = Phase::kGripping;
      start(d.Grip(run.block));
      break;
    case Phase::kGripping: {
      OnGripped(run.block);
      TeamEvent e;
      e.kind = EventKind::kBlockPicked;
      e.task = t.index;
      e.step = t.step;
      e.action = t.action;
      e.robot = r;
      e.block_id = run.block;
      Emit(e);
      run.phase = Phase::kDockOut;
      start(d.DriveStraight(-kDockDistance, run.block));
      break;
    }
    case Phase::kDockOut:
      run.phase = Phase::kChooseSlot;
      [[fallthrough]];
    case Phase::kChooseSlot: {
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
        for (const BlockState& blk : world_->blocks) {
          used = used || (blk.area == BlockArea::kUnloading && blk.slot == s);
        }
        for (int o = 0; o < kRobotCount; ++o) used = used || (o != r && rr_[static_cast<size_t>(o)].slot == s);
        empty += used ? 0 : 1;
      }
      const bool in_window = manual_ || t.step <= next_place_ + n - 1 || empty >= 2;
      // A slot whose approach the other robot stands in comes last.
      for (bool clear : {true, false}) {
        for (int k = 0; k < n && slot < 0 && in_window; ++k) {
          const int s = manual_ ? k : (t.slot + k) % n;
          if (traffic_.SlotUsable(s, r) && (!clear || traffic_.ApproachClear(s, r))) slot = s;
        }
      }
      const bool own_earlier = std::any_of(run.queue.begin(), run.queue.end(), [&](size_t q) {
        return task_state_[q] == kQueued && tasks_[q].step < t.step;
      });
      if (slot < 0 && !in_window && own_earlier) {
        // It holds a later block while an earlier step is its own to fetch (after a fault moved
        // it here): set this block down where it stands and fetch the earlier one first.
        run.phase = Phase::kPuttingDown;
        start(d.Release());
        break;
      }
      if (slot < 0) {
        run.slot_wait += config_.step;
        if (run.slot_wait > 120.0) {
          std::string why = "no unloading slot usable for 120 s:";
          for (int s = 0; s < n; ++s) {
            why += " slot " + std::to_string(s) + (traffic_.SlotUsable(s, r) ? " free" : " unusable") +
                   (s + 1 < n ? "," : "");
          }
          why += " (a failed robot near a slot makes it unusable)";
          fail_task(why);
          break;
        }
        // Wait for the arm to clear one, parked at home where nobody needs to pass.
        const Pose2 home = traffic_.HomeFor(r);
        if (Distance(fb.pose.position(), home.position()) > 0.02) start(traffic_.Navigate(r, home));
        break;
      }
      run.slot = slot;
      run.slot_wait = 0.0;
      run.home_wait.reset();
      t.slot = slot;
      if (!manual_) tasks_[static_cast<size_t>(t.index) + 0].slot = slot;
      run.phase = Phase::kToPreDrop;
      const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
      start(traffic_.Navigate(r, PreGripPose(ds.position, ds.approach_heading)));
      break;
    }
    case Phase::kPuttingDown: {
      // The block lies on the table again (area material): the step is fetched anew later.
      task_state_[static_cast<size_t>(t.index)] = kCancelledTask;
      TeamEvent e;
      e.kind = EventKind::kTaskCancelled;
      e.task = t.index;
      e.step = t.step;
      e.action = t.action;
      e.robot = r;
      e.block_id = run.block;
      e.message = "set down to fetch an earlier step first";
      Emit(e);
      Task copy = t;
      copy.index = static_cast<int>(tasks_.size());
      copy.block_id = run.block;
      tasks_.push_back(copy);
      task_state_.push_back(kQueued);
      auto pos = std::find_if(run.queue.begin(), run.queue.end(),
                              [&](size_t q) { return tasks_[q].step > copy.step; });
      run.queue.insert(pos, static_cast<size_t>(copy.index));
      ++report_.reassigned_tasks;
      run.task = -1;
      run.slot = -1;
      run.state = RobotState::kIdle;
      break;
    }
    case Phase::kToPreDrop: {
      // The other robot (its body, its carried block, its reservation) in the docking run: wait
      // at the pre-drop pose until it has gone. Meanwhile ResolveDeadlock may move this robot
      // aside (dock_wait), as while it drives: a robot stuck near its home may only get out past
      // here (mobile-2 at its home, carrying, turned into slot 2's docking run).
      const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(run.slot)];
      const Vec2 ahead = Heading(fb.pose.theta);
      const Obb chassis{fb.pose.position() + (kDockDistance / 2) * ahead, fb.pose.theta,
                        kRobotLength / 2 + kDockDistance / 2 + 0.005, kRobotWidth / 2 + 0.005};
      const Obb block{ds.position - (kDockDistance / 2) * ahead, fb.pose.theta,
                      kBlockSize / 2 + kDockDistance / 2 + 0.005, kBlockSize / 2 + 0.005};
      bool covered = false;
      for (int o = 0; o < kRobotCount; ++o) {
        if (o == r) continue;
        for (const Obb& part : world_->reservation[static_cast<size_t>(o)]) {
          covered = covered || Intersects(chassis, part) || Intersects(block, part);
        }
      }
      run.dock_wait = covered;
      if (covered) {
        (void)traffic_.SwitchSlot(r);
        break;
      }
      run.phase = Phase::kDockInDrop;
      run.navigating = false;
      start(d.DriveStraight(kDockDistance, -1));
      break;
    }
    case Phase::kDockInDrop:
      run.phase = Phase::kReleasing;
      start(d.Release());
      break;
    case Phase::kReleasing: {
      TeamEvent e;
      e.kind = EventKind::kBlockDelivered;
      e.task = t.index;
      e.step = t.step;
      e.action = t.action;
      e.robot = r;
      e.block_id = run.block;
      e.message = "slot " + std::to_string(run.slot);
      Emit(e);
      run.phase = Phase::kDockOutDrop;
      start(d.DriveStraight(-kDockDistance, run.block));
      break;
    }
    case Phase::kDockOutDrop: {
      if (b != nullptr && b->area == BlockArea::kUnloading && t.step >= 0 &&
          static_cast<size_t>(t.step) < delivered_block_.size()) {
        delivered_block_[static_cast<size_t>(t.step)] = run.block;
      }
      task_state_[static_cast<size_t>(t.index)] = kDone;
      TeamEvent e;
      e.kind = EventKind::kTaskFinished;
      e.task = t.index;
      e.task_kind = TaskKind::kFetch;
      e.step = t.step;
      e.action = t.action;
      e.robot = r;
      e.block_id = run.block;
      Emit(e);
      run.task = -1;
      run.slot = -1;
      run.state = RobotState::kIdle;
      if (manual_) manual_ = false;
      break;
    }
    default: break;
  }
}

void TeamExecutor::TickArm() {
  ArmDriver& arm = *sim_arm_;
  const ArmFeedback fb = arm.Feedback();
  if (arm_task_ == -1) {
    if (manual_ || run_ != RunState::kRunning || next_place_ >= steps_) return;
    const int block = delivered_block_[static_cast<size_t>(next_place_)];
    if (block < 0) return;
    // PLACE task of this step: 2*step+1 in the allocation's numbering.
    const size_t ti = static_cast<size_t>(2 * next_place_ + 1);
    Task& t = tasks_[ti];
    const BlockState* b = world_->Find(block);
    const bool cube = config_.spec->BlockName(t.action.block) == "CUBE";
    StatusOr<std::vector<ArmWaypoint>> plan =
        PlanPlacement(arm_, fb.joints, UnloadingSlots()[static_cast<size_t>(b->slot)], b->pose.theta,
                      cube, t.action.cell);
    TeamEvent e;
    e.task = t.index;
    e.task_kind = TaskKind::kPlace;
    e.step = t.step;
    e.action = t.action;
    e.robot = kArmRobot;
    e.block_id = block;
    if (!plan.ok()) {
      e.kind = EventKind::kTaskFailed;
      e.message = plan.status().message();
      Emit(e);
      task_state_[ti] = kFailedTask;
      EndRun(RunState::kFailed, "PLACE step " + std::to_string(t.step) + ": " + e.message);
      return;
    }
    t.block_id = block;
    t.slot = b->slot;
    arm_plan_ = std::move(*plan);
    arm_leg_ = 0;
    arm_switching_ = false;
    arm_block_ = block;
    arm_task_ = static_cast<int>(ti);
    task_state_[ti] = kRunning;
    e.kind = EventKind::kTaskStarted;
    Emit(e);
    const ArmWaypoint& w = arm_plan_[0];
    (void)arm.MoveTo(w.target, w.duration);
    arm_busy_ += w.duration;
    return;
  }
  if (fb.activity == DriverActivity::kRunning) return;
  const ArmWaypoint& w = arm_plan_[arm_leg_];
  if (!arm_switching_ && w.magnet_on != fb.magnet_on) {
    // The move took duration - magnet_time; now switch the magnet.
    arm_switching_ = true;
    (void)arm.SetMagnet(w.magnet_on, arm_.config().magnet_time);
    return;
  }
  BlockState* b = world_->Find(arm_block_);
  const Task* t = arm_task_ >= 0 ? &tasks_[static_cast<size_t>(arm_task_)] : nullptr;
  auto event = [&](EventKind k) {
    TeamEvent e;
    e.kind = k;
    e.robot = kArmRobot;
    e.block_id = arm_block_;
    if (t != nullptr) {
      e.task = t->index;
      e.task_kind = TaskKind::kPlace;
      e.step = t->step;
      e.action = t->action;
    } else if (manual_cell_) {
      e.action = Action{*manual_cell_, b->type};
    }
    return e;
  };
  if (arm_switching_) {
    arm_switching_ = false;
    if (fb.magnet_on) {
      // Gripped from the slot: the block rides on the arm; the slot is free.
      b->area = BlockArea::kCarried;
      b->carrier = kArmRobot;
      b->slot = -1;
      world_->map.RemoveBlock(b->id);
      Emit(event(EventKind::kBlockPicked));
    } else {
      const Cell cell = t != nullptr ? t->action.cell : *manual_cell_;
      const Vec3 c = *CellCentre(cell);
      b->area = BlockArea::kConstruction;
      b->carrier = -1;
      b->cell = cell;
      b->pose = {c.x, c.y, 0.0};
      b->z = kBlockSize * cell.level;
      built_.Set(cell, b->type);
      if (state_ && t != nullptr) {
        Status s = state_->Apply(t->action);
        if (!s.ok()) {
          TeamEvent e = event(EventKind::kError);
          e.message = s.message();
          Emit(e);
        }
      }
      last_place_end_ = time_;
      Emit(event(EventKind::kBlockPlaced));
    }
  }
  if (b != nullptr && b->area == BlockArea::kCarried && b->carrier == kArmRobot) {
    const ToolPose tp = arm_.Forward(fb.joints);
    b->pose = {tp.tip.x, tp.tip.y, tp.yaw};
    b->z = tp.tip.z - kBlockSize;
  }
  ++arm_leg_;
  if (arm_leg_ < arm_plan_.size()) {
    const ArmWaypoint& nw = arm_plan_[arm_leg_];
    const bool switches = nw.magnet_on != arm_plan_[arm_leg_ - 1].magnet_on;
    const double move = nw.duration - (switches ? arm_.config().magnet_time : 0.0);
    (void)arm.MoveTo(nw.target, std::max(move, 1e-6));
    arm_busy_ += nw.duration;
    return;
  }
  // Placement done.
  if (t != nullptr) {
    task_state_[static_cast<size_t>(arm_task_)] = kDone;
    Emit(event(EventKind::kTaskFinished));
    ++next_place_;
    arm_task_ = -1;
    arm_block_ = -1;
    if (next_place_ >= steps_) {
      EndRun(RunState::kSucceeded, std::to_string(steps_) + " blocks placed; the construction equals the structure");
    }
  } else {
    arm_task_ = -1;
    arm_block_ = -1;
    manual_cell_.reset();
    manual_ = false;
  }
}

void TeamExecutor::FailRobot(int r, const std::string& why) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  robots_[static_cast<size_t>(r)]->Stop();
  run.state = RobotState::kFault;
  run.fault_pending = false;
  run.fault_reason = why;
  TeamEvent f;
  f.kind = EventKind::kRobotFault;
  f.robot = r;
  f.message = why;
  Emit(f);
  if (run.task >= 0) {
    Task& t = tasks_[static_cast<size_t>(run.task)];
    TeamEvent e;
    e.task = t.index;
    e.step = t.step;
    e.action = t.action;
    e.robot = r;
    e.block_id = run.block;
    if (run.phase == Phase::kDockOutDrop) {
      // Already dropped in its slot: the delivery stands; only the robot is stuck there.
      delivered_block_[static_cast<size_t>(t.step)] = run.block;
      task_state_[static_cast<size_t>(t.index)] = kDone;
      e.kind = EventKind::kTaskFinished;
      e.message = "delivered before " + RobotName(r) + " failed";
      Emit(e);
    } else {
      task_state_[static_cast<size_t>(t.index)] = kFailedTask;
      e.kind = EventKind::kTaskFailed;
      e.message = RobotName(r) + " failed: " + why;
      Emit(e);
      run.queue.push_front(static_cast<size_t>(t.index));
    }
    run.task = -1;
    run.slot = -1;
  }
  Reassign(r);
}

void TeamExecutor::Reassign(int from) {
  RobotRun& run = rr_[static_cast<size_t>(from)];
  const int to = 1 - from;
  RobotRun& other = rr_[static_cast<size_t>(to)];
  std::vector<size_t> moved(run.queue.begin(), run.queue.end());
  run.queue.clear();
  if (run_ != RunState::kRunning) return;
  if (other.state == RobotState::kFault) {
    if (!moved.empty() || !other.queue.empty() || next_place_ < steps_) {
      EndRun(RunState::kFailed,
             "both mobile robots failed (" + RobotName(0) + ": " + rr_[0].fault_reason + "; " +
                 RobotName(1) + ": " + rr_[1].fault_reason + "); " +
                 std::to_string(built_.block_count()) + " of " + std::to_string(steps_) +
                 " blocks placed");
      for (size_t i = 0; i < task_state_.size(); ++i) {
        if (task_state_[i] == kQueued) {
          task_state_[i] = kCancelledTask;
          TeamEvent e;
          e.kind = EventKind::kTaskCancelled;
          e.task = static_cast<int>(i);
          e.task_kind = tasks_[i].kind;
          e.step = tasks_[i].step;
          e.action = tasks_[i].action;
          e.robot = tasks_[i].robot;
          Emit(e);
        }
      }
    }
    return;
  }
  for (size_t old : moved) {
    if (task_state_[old] == kDone) continue;
    Task copy = tasks_[old];
    if (task_state_[old] == kQueued) task_state_[old] = kCancelledTask;
    copy.index = static_cast<int>(tasks_.size());
    copy.robot = to;
    tasks_.push_back(copy);
    task_state_.push_back(kQueued);
    // Keep the receiving queue in step order.
    auto pos = std::find_if(other.queue.begin(), other.queue.end(), [&](size_t q) {
      return tasks_[q].step > copy.step;
    });
    other.queue.insert(pos, static_cast<size_t>(copy.index));
    ++report_.reassigned_tasks;
    TeamEvent e;
    e.kind = EventKind::kTaskReassigned;
    e.task = copy.index;
    e.step = copy.step;
    e.action = copy.action;
    e.robot = to;
    e.message = "task " + std::to_string(old) + " moved from " + RobotName(from);
    Emit(e);
  }
}

Status TeamExecutor::InjectFault(int robot, FaultTiming when) {
  if (robot < 0 || robot >= kRobotCount) {
    return Status::InvalidArgument("robot " + std::to_string(robot) + " is not a mobile robot (0.." +
                                   std::to_string(kRobotCount - 1) + ")");
  }
  RobotRun& run = rr_[static_cast<size_t>(robot)];
  if (run.state == RobotState::kFault) return Status::Ok();
  const std::string why = "injected fault at t=" + F(time_);
  if (when == FaultTiming::kNow) {
    FailRobot(robot, why);
  } else {
    run.fault_pending = true;
    run.fault_reason = "injected fault at its next task (requested at t=" + F(time_) + ")";
  }
  return Status::Ok();
}

void TeamExecutor::Pause() {
  if (paused_) return;
  paused_ = true;
  TeamEvent e;
  e.kind = EventKind::kPaused;
  Emit(e);
}

void TeamExecutor::Resume() {
  if (!paused_) return;
  paused_ = false;
  TeamEvent e;
  e.kind = EventKind::kResumed;
  Emit(e);
}

void TeamExecutor::Cancel() {
  if (run_ != RunState::kRunning) return;
  for (auto& r : robots_) r->Stop();
  sim_arm_->Stop();
  for (size_t i = 0; i < task_state_.size(); ++i) {
    if (task_state_[i] != kQueued && task_state_[i] != kRunning) continue;
    task_state_[i] = kCancelledTask;
    TeamEvent e;
    e.kind = EventKind::kTaskCancelled;
    e.task = static_cast<int>(i);
    e.task_kind = tasks_[i].kind;
    e.step = tasks_[i].step;
    e.action = tasks_[i].action;
    e.robot = tasks_[i].robot;
    Emit(e);
  }
  for (RobotRun& run : rr_) {
    run.queue.clear();
    run.task = -1;
    run.slot = -1;
    if (run.state != RobotState::kFault) run.state = RobotState::kStopped;
  }
  arm_task_ = -1;
  EndRun(RunState::kCancelled, "cancelled: " + std::to_string(built_.block_count()) + " of " +
                                   std::to_string(steps_) + " blocks placed");
}

void TeamExecutor::EmergencyStop() {
  homing_ = false;
  for (auto& r : robots_) r->Stop();
  sim_arm_->Stop();
  const bool was = estop_;
  estop_ = true;
  for (RobotRun& run : rr_) {
    if (run.state != RobotState::kFault) run.state = RobotState::kStopped;
  }
  if (!was) {
    TeamEvent e;
    e.kind = EventKind::kEmergencyStop;
    e.message = "every robot stopped; latched until cleared";
    Emit(e);
  }
  if (run_ == RunState::kRunning) {
    for (size_t i = 0; i < task_state_.size(); ++i) {
      if (task_state_[i] != kQueued && task_state_[i] != kRunning) continue;
      task_state_[i] = kCancelledTask;
      TeamEvent e;
      e.kind = EventKind::kTaskCancelled;
      e.task = static_cast<int>(i);
      e.task_kind = tasks_[i].kind;
      e.step = tasks_[i].step;
      e.action = tasks_[i].action;
      e.robot = tasks_[i].robot;
      e.message = "emergency stop";
      Emit(e);
    }
    for (RobotRun& run : rr_) {
      run.queue.clear();
      run.task = -1;
      run.slot = -1;
    }
    arm_task_ = -1;
    EndRun(RunState::kAborted, "emergency stop: " + std::to_string(built_.block_count()) + " of " +
                                   std::to_string(steps_) + " blocks placed");
  }
  manual_ = false;
}

void TeamExecutor::ClearEmergencyStop() {
  estop_ = false;
  for (RobotRun& run : rr_) {
    if (run.state == RobotState::kStopped) run.state = RobotState::kIdle;
  }
}

TeamStatus TeamExecutor::Snapshot() const {
  TeamStatus s;
  s.time = time_;
  s.run = run_;
  s.run_message = report_.message;
  s.paused = paused_;
  s.estop_latched = estop_;
  for (int r = 0; r < kRobotCount; ++r) {
    const MobileFeedback fb = robots_[static_cast<size_t>(r)]->Feedback();
    RobotStatus& rs = s.robots[static_cast<size_t>(r)];
    rs.name = RobotName(r);
    rs.pose = fb.pose;
    rs.state = rr_[static_cast<size_t>(r)].state;
    if (rs.state == RobotState::kIdle && fb.activity == DriverActivity::kRunning) rs.state = RobotState::kBusy;
    rs.task = rr_[static_cast<size_t>(r)].task;
    rs.battery = fb.battery;
    rs.held_block = fb.held_block;
  }
  const JointAngles q = sim_arm_->Feedback().joints;
  for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) s.arm_joints_deg[j] = Deg(q.q[j]);
  s.arm_task = arm_task_ >= 0 ? arm_task_ : -1;
  s.blocks = world_->blocks;
  s.construction = built_;
  s.placed = built_.block_count();
  s.total_steps = steps_;
  s.reassigned_tasks = report_.reassigned_tasks;
  s.supply = config_.supply.mode;
  s.material_available = CountAvailable(
      [&] {
        std::vector<BlockInfo> m;
        for (const BlockState& b : world_->blocks) {
          if (b.area == BlockArea::kMaterial) m.push_back({b.id, b.type, b.pose});
        }
        return m;
      }(),
      config_.spec->type_count());
  for (const Place& p : places_) s.material_free_places += p.block < 0 && !PlaceUnderRobot(p.pose);
  s.material_shortfall = Shortfall();
  std::vector<int> waits;
  for (const RobotRun& run : rr_) {
    if (run.material_wait >= 0 && std::find(waits.begin(), waits.end(), run.material_wait) == waits.end()) {
      waits.push_back(run.material_wait);
      s.material_wait += (s.material_wait.empty() ? "" : "; ") + DescribeWait(run.material_wait);
    }
  }
  return s;
}

}  // namespace robotteam::robots
