#include "core/robots/team.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace robotteam::robots {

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
  std::string s = "t=" + Fixed(e.time, 2) + " " + EventKindName(e.kind);
  if (e.task >= 0) s += std::string(" task ") + std::to_string(e.task) + " " + TaskKindName(e.task_kind);
  if (e.step >= 0) s += " step " + std::to_string(e.step);
  if (e.robot >= 0) s += " " + RobotLabel(e.robot);
  if (e.block_id >= 0) s += " block " + std::to_string(e.block_id);
  if (e.kind == EventKind::kRobotPose && e.robot != kArmRobot) {
    s += " (" + Fixed(e.pose.x, 3) + ", " + Fixed(e.pose.y, 3) + ", " + Fixed(Deg(e.pose.theta), 1) + " deg)";
  }
  if (!e.message.empty()) s += ": " + e.message;
  return s;
}

// ---------------------------------------------------------------------------------------------
TeamExecutor::TeamExecutor(TeamConfig config, std::unique_ptr<RobotCell> cell)
    : config_(std::move(config)), arm_(config_.arm), cell_(std::move(cell)), built_(*config_.spec) {
  if (cell_ == nullptr) cell_ = std::make_unique<SimCell>(config_.timing, &arm_);
}

TeamExecutor::~TeamExecutor() = default;

StatusOr<std::unique_ptr<TeamExecutor>> TeamExecutor::Create(TeamConfig config,
                                                              std::unique_ptr<RobotCell> cell) {
  if (!(config.step > 0) || !(config.pose_period > 0)) {
    return Status::InvalidArgument("step and pose_period must be positive");
  }
  std::unique_ptr<TeamExecutor> t(new TeamExecutor(std::move(config), std::move(cell)));
  RT_RETURN_IF_ERROR(t->Init(t->config_.seed, t->config_.block_counts));
  return t;
}

Status TeamExecutor::Init(uint64_t seed, const std::vector<int>& block_counts) {
  // The area always has kMaterialCapacity places: fewer blocks are laid out as a full area with
  // stand-ins (an extra type) whose places start free. The default 24 blocks need none, so their
  // layout is exactly GenerateMaterialLayout's.
  std::vector<int> counts = block_counts;
  int total = 0;
  for (int c : counts) total += std::max(c, 0);
  const int stand_in = static_cast<int>(counts.size());
  if (total < kMaterialCapacity) counts.push_back(kMaterialCapacity - total);
  StatusOr<std::vector<BlockInfo>> layout = GenerateMaterialLayout(counts, seed);
  if (!layout.ok()) return layout.status();
  std::vector<Place> places;
  std::vector<BlockState> blocks;
  int next_id = kFirstBlockMarkerId;
  for (const BlockInfo& b : *layout) {
    Place place;
    place.pose = b.pose;
    if (b.type != stand_in) {
      BlockState s;
      s.id = next_id++;  // ids without gaps where stand-ins were
      s.type = b.type;
      s.pose = b.pose;
      blocks.push_back(s);
      place.block = s.id;
    }
    places.push_back(place);
  }
  RT_RETURN_IF_ERROR(cell_->Reset(blocks, arm_.Ready()));
  config_.seed = seed;
  config_.block_counts = block_counts;
  places_ = std::move(places);
  supply_busy_until_ = 0.0;
  homing_ = false;
  for (RobotRun& run : rr_) run = RobotRun{};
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
  place_.Reset();
  manual_ = false;
  return Status::Ok();
}

Status TeamExecutor::Reset(uint64_t seed, std::optional<std::vector<int>> block_counts) {
  if (run_ == RunState::kRunning) {
    return Status::FailedPrecondition("a run is in progress; cancel it before a reset");
  }
  if (estop_) {
    return Status::FailedPrecondition(
        "the emergency stop is latched; clear it first (nothing was reset)");
  }
  return Init(seed, block_counts ? *block_counts : config_.block_counts);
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
    e.pose = cell_->mobile(r).Feedback().pose;
    e.task = rr_[static_cast<size_t>(r)].task;
    if (e.task >= 0) e.step = tasks_[static_cast<size_t>(e.task)].step;
    Emit(e);
  }
  TeamEvent a;
  a.kind = EventKind::kRobotPose;
  a.robot = kArmRobot;
  const JointAngles q = cell_->arm().Feedback().joints;
  for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) a.joints_deg[j] = Deg(q.q[j]);
  Emit(a);
}

std::vector<BlockInfo> TeamExecutor::MaterialBlocks() const {
  std::vector<BlockInfo> material;
  for (const BlockState& b : world().blocks) {
    if (b.area == BlockArea::kMaterial) material.push_back({b.id, b.type, b.pose});
  }
  return material;
}

Status TeamExecutor::CheckMaterial(const Structure& s) const {
  if (config_.supply.mode != SupplyMode::kOperator) return Status::Ok();  // the supply copes
  const std::vector<BlockInfo> material = MaterialBlocks();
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
  std::vector<BlockInfo> material = MaterialBlocks();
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
  for (int r = 0; r < kRobotCount; ++r) poses[static_cast<size_t>(r)] = cell_->mobile(r).Feedback().pose;
  AllocationTimes times;
  times.limits = config_.timing.limits;
  times.grip_time = config_.timing.grip_time;
  times.release_time = config_.timing.release_time;
  StatusOr<TaskPlan> tp = AllocateTasks(*config_.spec, plan, material, poses, arm_, times);
  if (!tp.ok()) return tp.status();
  tasks_ = tp->tasks;
  task_state_.assign(tasks_.size(), kQueued);
  state_.emplace(*wanted);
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
    for (const BlockState& b : world().blocks) {
      if (b.area == BlockArea::kMaterial) sources[static_cast<size_t>(b.type)].push_back(b.pose.position());
    }
    for (size_t t = 0; t < sources.size(); ++t) {
      const bool refilled = config_.supply.mode == SupplyMode::kOperator ||
                            std::any_of(shortages.begin(), shortages.end(),
                                        [&](const Shortage& sh) { return sh.type == static_cast<int>(t); });
      if (!refilled) continue;
      for (const Place& p : places_) sources[t].push_back(p.pose.position());
    }
    StatusOr<double> bound = MakespanLowerBound(plan, sources, poses, arm_, cell_->arm().Feedback().joints, times);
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
  // A failed robot cannot take tasks: hand them to the healthy one before anything moves.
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
  place_.ResetBusy();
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
  while (carry_ >= h - 1e-12 && !estop_) {  // a lost cell stops the team mid-step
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
      return Status::DeadlineExceeded("run not finished after " + Fixed(max_seconds, 0) + " s");
    case RunState::kCancelled: return Status::Cancelled(report_.message);
    case RunState::kAborted: return Status::Aborted(report_.message);
    default: return Status::FailedPrecondition(report_.message);
  }
}

void TeamExecutor::Tick() {
  ++ticks_;
  time_ = static_cast<double>(ticks_) * config_.step;
  cell_->Advance(config_.step);
  if (Status health = cell_->Health(); !health.ok()) return LoseCell(health);
  traffic_.ReleaseLanes();
  if (run_ == RunState::kRunning || manual_) {
    traffic_.ResolveDeadlock();
    for (FetchSequence& f : fetch_) f.Tick();
    place_.Tick();
    TickSupply();
  } else if (homing_) {
    // The run is over: robots without a task park at home (a robot a failed run left mid-task
    // stays where it is, as before).
    traffic_.ResolveDeadlock();
    homing_ = false;
    for (int r = 0; r < kRobotCount; ++r) {
      RobotRun& run = rr_[static_cast<size_t>(r)];
      if (run.task >= 0 || run.state == RobotState::kFault || run.state == RobotState::kStopped) continue;
      fetch_[static_cast<size_t>(r)].Tick();
      const bool driving = cell_->mobile(r).Feedback().activity == DriverActivity::kRunning;
      homing_ = homing_ || driving || run.phase == FetchPhase::kGoingHome || run.yielding;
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
  report_.makespan = (s == RunState::kSucceeded ? place_.last_place_end() : time_) - run_start_;
  report_.arm_busy = place_.busy();
  report_.arm_idle = report_.makespan - place_.busy();
  report_.distance_driven = 0.0;
  report_.astar_fallbacks = 0;
  for (int r = 0; r < kRobotCount; ++r) {
    const MobileFeedback fb = cell_->mobile(r).Feedback();
    report_.distance_driven += fb.odometer;
    report_.astar_fallbacks += fb.path_fallbacks;
  }
  TeamEvent e;
  e.kind = EventKind::kRunFinished;
  e.message = std::string(RunStateName(s)) + ": " + message;
  Emit(e);
}

void TeamExecutor::FailRobot(int r, const std::string& why) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  cell_->mobile(r).Stop();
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
    if (run.phase == FetchPhase::kDockOutDrop) {
      // Already dropped in its slot: the delivery stands; only the robot is stuck there.
      delivered_block_[static_cast<size_t>(t.step)] = run.block;
      task_state_[static_cast<size_t>(t.index)] = kDone;
      TeamEvent e = TaskEvent(EventKind::kTaskFinished, t, r, run.block);
      e.message = "delivered before " + RobotName(r) + " failed";
      Emit(e);
    } else {
      task_state_[static_cast<size_t>(t.index)] = kFailedTask;
      TeamEvent e = TaskEvent(EventKind::kTaskFailed, t, r, run.block);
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
                 RobotName(1) + ": " + rr_[1].fault_reason + "); " + PlacedSummary());
      CancelOpenTasks(/*running_too=*/false, "");
    }
    return;
  }
  for (size_t old : moved) {
    if (task_state_[old] == kDone) continue;
    Task copy = tasks_[old];
    if (task_state_[old] == kQueued) task_state_[old] = kCancelledTask;
    copy.robot = to;
    TeamEvent e = TaskEvent(EventKind::kTaskReassigned, tasks_[QueueCopy(to, copy)], to);
    e.message = "task " + std::to_string(old) + " moved from " + RobotName(from);
    Emit(e);
  }
}

TeamEvent TeamExecutor::TaskEvent(EventKind kind, const Task& t, int robot, int block) const {
  TeamEvent e;
  e.kind = kind;
  e.task = t.index;
  e.task_kind = t.kind;
  e.step = t.step;
  e.action = t.action;
  e.robot = robot;
  e.block_id = block;
  return e;
}

size_t TeamExecutor::QueueCopy(int robot, Task copy) {
  copy.index = static_cast<int>(tasks_.size());
  tasks_.push_back(copy);
  task_state_.push_back(kQueued);
  // Keep the queue in step order.
  std::deque<size_t>& queue = rr_[static_cast<size_t>(robot)].queue;
  auto pos = std::find_if(queue.begin(), queue.end(),
                          [&](size_t q) { return tasks_[q].step > copy.step; });
  queue.insert(pos, static_cast<size_t>(copy.index));
  ++report_.reassigned_tasks;
  return static_cast<size_t>(copy.index);
}

void TeamExecutor::CancelOpenTasks(bool running_too, const std::string& message) {
  for (size_t i = 0; i < task_state_.size(); ++i) {
    if (task_state_[i] != kQueued && !(running_too && task_state_[i] == kRunning)) continue;
    task_state_[i] = kCancelledTask;
    TeamEvent e = TaskEvent(EventKind::kTaskCancelled, tasks_[i], tasks_[i].robot);
    e.message = message;
    Emit(e);
  }
}

void TeamExecutor::StopRun(RunState s, const std::string& task_message, const std::string& why) {
  CancelOpenTasks(/*running_too=*/true, task_message);
  for (RobotRun& run : rr_) {
    run.queue.clear();
    run.task = -1;
    run.slot = -1;
  }
  place_.Abandon();
  EndRun(s, why + ": " + PlacedSummary());
}

std::string TeamExecutor::PlacedSummary() const {
  return std::to_string(built_.block_count()) + " of " + std::to_string(steps_) + " blocks placed";
}

Status TeamExecutor::InjectFault(int robot, FaultTiming when) {
  if (robot < 0 || robot >= kRobotCount) {
    return Status::InvalidArgument("robot " + std::to_string(robot) + " is not a mobile robot (0.." +
                                   std::to_string(kRobotCount - 1) + ")");
  }
  RobotRun& run = rr_[static_cast<size_t>(robot)];
  if (run.state == RobotState::kFault) return Status::Ok();
  const std::string why = "injected fault at t=" + Fixed(time_, 2);
  if (when == FaultTiming::kNow) {
    FailRobot(robot, why);
  } else {
    run.fault_pending = true;
    run.fault_reason = "injected fault at its next task (requested at t=" + Fixed(time_, 2) + ")";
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
  for (int r = 0; r < kRobotCount; ++r) cell_->mobile(r).Stop();
  cell_->arm().Stop();
  for (RobotRun& run : rr_) {
    if (run.state != RobotState::kFault) run.state = RobotState::kStopped;
  }
  StopRun(RunState::kCancelled, "", "cancelled");
}

void TeamExecutor::EmergencyStop() {
  homing_ = false;
  for (int r = 0; r < kRobotCount; ++r) cell_->mobile(r).Stop();
  cell_->arm().Stop();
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
  if (run_ == RunState::kRunning) StopRun(RunState::kAborted, "emergency stop", "emergency stop");
  manual_ = false;
}

void TeamExecutor::LoseCell(const Status& why) {
  const bool running = run_ == RunState::kRunning;
  homing_ = false;
  manual_ = false;
  estop_ = true;
  for (int r = 0; r < kRobotCount; ++r) cell_->mobile(r).Stop();
  cell_->arm().Stop();
  for (RobotRun& run : rr_) {
    if (run.state != RobotState::kFault) run.state = RobotState::kStopped;
  }
  TeamEvent e;
  e.kind = EventKind::kEmergencyStop;
  e.message = "robot cell lost: " + why.message() + "; every robot stopped; latched until cleared";
  Emit(e);
  if (running) StopRun(RunState::kFailed, "robot cell lost", "robot cell lost: " + why.message());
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
    const MobileFeedback fb = cell_->mobile(r).Feedback();
    RobotStatus& rs = s.robots[static_cast<size_t>(r)];
    rs.name = RobotName(r);
    rs.pose = fb.pose;
    rs.state = rr_[static_cast<size_t>(r)].state;
    if (rs.state == RobotState::kIdle && fb.activity == DriverActivity::kRunning) rs.state = RobotState::kBusy;
    rs.task = rr_[static_cast<size_t>(r)].task;
    rs.battery = fb.battery;
    rs.held_block = fb.held_block;
  }
  const JointAngles q = cell_->arm().Feedback().joints;
  for (size_t j = 0; j < static_cast<size_t>(kArmJoints); ++j) s.arm_joints_deg[j] = Deg(q.q[j]);
  s.arm_task = place_.task();
  s.blocks = world().blocks;
  s.construction = built_;
  s.placed = built_.block_count();
  s.total_steps = steps_;
  s.reassigned_tasks = report_.reassigned_tasks;
  s.supply = config_.supply.mode;
  s.material_available = CountAvailable(MaterialBlocks(), config_.spec->type_count());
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
