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

enum TaskStateCode { kQueued = 0, kRunning = 1, kDone = 2, kFailedTask = 3, kCancelledTask = 4 };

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
  time_ = carry_ = next_parking_search_ = 0.0;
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
  ReleaseLanes();
  if (run_ == RunState::kRunning || manual_) {
    ResolveDeadlock();
    for (int r = 0; r < kRobotCount; ++r) TickRobot(r);
    TickArm();
    TickSupply();
  } else if (homing_) {
    // The run is over: robots without a task park at home (a robot a failed run left mid-task
    // stays where it is, as before).
    ResolveDeadlock();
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

bool TeamExecutor::Obstructed(int robot, const BlockState& b) const {
  const Vec2 p = b.pose.position();
  const double h = GripHeadingFor(p, robots_[static_cast<size_t>(robot)]->Feedback().pose.position());
  const std::array<Obb, 2> lane = ApproachLane(p, h, 0.19);  // room to turn at the pre-grip pose
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == robot || rr_[static_cast<size_t>(o)].state != RobotState::kFault) continue;
    const RobotBody body = BodyAt(world_->robot_pose[static_cast<size_t>(o)],
                                  world_->robot_carrying[static_cast<size_t>(o)]);
    for (int k = 0; k < body.count; ++k) {
      if (Intersects(lane[0], body.parts[k])) return true;
    }
  }
  return false;
}

void TeamExecutor::ReleaseLanes() {
  for (int r = 0; r < kRobotCount; ++r) {
    RobotRun& run = rr_[static_cast<size_t>(r)];
    if (run.lane < 0) continue;
    // Held from the fetch's start until it has gripped and left (a robot moved aside before it
    // gripped comes back, so it keeps the lane meanwhile).
    if (run.task >= 0 && run.phase <= Phase::kGripping) continue;
    const RobotBody body = BodyAt(world_->robot_pose[static_cast<size_t>(r)],
                                  world_->robot_carrying[static_cast<size_t>(r)]);
    bool inside = false;
    for (int k = 0; k < body.count; ++k) inside = inside || Intersects(LaneBox(run.lane), body.parts[k]);
    if (!inside) run.lane = -1;
  }
}

int TeamExecutor::ChooseBlock(int robot, int type, int preferred, double* heading,
                              bool lanes) const {
  auto targeted = [&](int id) {
    for (int o = 0; o < kRobotCount; ++o) {
      const RobotRun& run = rr_[static_cast<size_t>(o)];
      if (o != robot && run.task >= 0 && run.block == id) return true;
    }
    return false;
  };
  // A block whose approach a failed robot blocks is skipped.
  auto obstructed = [&](const BlockState& b) { return Obstructed(robot, b); };
  const Vec2 at = robots_[static_cast<size_t>(robot)]->Feedback().pose.position();
  const int other = 1 - robot;
  const int held = rr_[static_cast<size_t>(other)].state == RobotState::kFault
                       ? -1 : rr_[static_cast<size_t>(other)].lane;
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
  for (const BlockState& b : world_->blocks) {
    if (b.id == preferred && b.area == BlockArea::kMaterial && !targeted(b.id) && !obstructed(b) &&
        choose(b)) {
      return b.id;
    }
  }
  int best = -1;
  double best_d = std::numeric_limits<double>::infinity();
  for (const BlockState& b : world_->blocks) {
    if (b.type != type || b.area != BlockArea::kMaterial || targeted(b.id) || obstructed(b)) continue;
    if (!grip_heading(b)) continue;
    const double d = Distance(b.pose.position(), at);
    if (d < best_d) best_d = d, best = b.id;
  }
  if (best >= 0) {
    for (const BlockState& b : world_->blocks) {
      if (b.id == best) choose(b);
    }
  }
  return best;
}

bool TeamExecutor::SlotUsable(int slot, int robot) const {
  for (const BlockState& b : world_->blocks) {
    if (b.area == BlockArea::kUnloading && b.slot == slot) return false;
  }
  // A failed robot parked near the slot's approach makes it unusable.
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
  const Pose2 pre = PreGripPose(ds.position, ds.approach_heading);
  // The chassis at the pre-drop pose and along the docking run.
  const Obb approach{pre.position() + 0.05 * Heading(pre.theta), pre.theta, 0.20, 0.11};
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == robot || rr_[static_cast<size_t>(o)].state != RobotState::kFault) continue;
    const RobotBody body = BodyAt(world_->robot_pose[static_cast<size_t>(o)],
                                  world_->robot_carrying[static_cast<size_t>(o)]);
    for (int k = 0; k < body.count; ++k) {
      if (Intersects(approach, body.parts[k])) return false;
    }
  }
  // Slots are 20 cm apart, exactly a robot's width: two robots never dock at neighbouring slots
  // at once (they would touch), so a slot next to the other robot's is not usable either.
  for (int o = 0; o < kRobotCount; ++o) {
    const int other = rr_[static_cast<size_t>(o)].slot;
    if (o != robot && other >= 0 && std::abs(other - slot) <= 1) return false;
  }
  return true;
}

bool TeamExecutor::ApproachClear(int slot, int robot) const {
  const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
  const Pose2 pre = PreGripPose(ds.position, ds.approach_heading);
  const Vec2 ahead = Heading(pre.theta);
  const Obb chassis{pre.position() + (kDockDistance / 2) * ahead, pre.theta,
                    kRobotLength / 2 + kDockDistance / 2 + 0.005, kRobotWidth / 2 + 0.005};
  const Obb block{ds.position - (kDockDistance / 2) * ahead, pre.theta,
                  kBlockSize / 2 + kDockDistance / 2 + 0.005, kBlockSize / 2 + 0.005};
  for (int o = 0; o < kRobotCount; ++o) {
    if (o == robot) continue;
    for (const Obb& part : world_->reservation[static_cast<size_t>(o)]) {
      if (Intersects(chassis, part) || Intersects(block, part)) return false;
    }
  }
  return true;
}

bool TeamExecutor::SwitchSlot(int r) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  const int n = static_cast<int>(UnloadingSlots().size());
  if (run.task < 0 || run.slot < 0 || ApproachClear(run.slot, r)) return false;
  for (int k = 1; k < n; ++k) {
    const int s = (run.slot + k) % n;
    if (!SlotUsable(s, r) || !ApproachClear(s, r)) continue;
    run.slot = s;
    tasks_[static_cast<size_t>(run.task)].slot = s;
    run.dock_wait = false;
    robots_[static_cast<size_t>(r)]->Stop();
    const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(s)];
    (void)Navigate(r, PreGripPose(ds.position, ds.approach_heading));
    return true;
  }
  return false;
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
  const int block = ChooseBlock(r, t.action.block, t.block_id, &heading);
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
  run.lane = LaneOf(b->pose.position(), heading);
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
  Status s = Navigate(r, PreGripPose(b->pose.position(), run.heading));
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
      (void)Navigate(r, run.nav_goal);
      return;
    }
  }
  if (run.task < 0) {
    // The queue's next task, and whether the material area has a block for it now.
    while (!run.queue.empty() && task_state_[run.queue.front()] != kQueued) run.queue.pop_front();
    const bool can_fetch =
        run_ == RunState::kRunning && !run.queue.empty() &&
        (run.fault_pending || ChooseBlock(r, tasks_[run.queue.front()].action.block,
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
        run.home_wait = run.home_wait ? fb.pose : HomeFallback(r);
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
      run.lane_wait = ChooseBlock(r, next.action.block, next.block_id, nullptr, false) >= 0;
      if (!run.lane_wait) SetMaterialWait(r, next.action.block);
    }
    // Nothing to do: park at home so the unloading area stays clear; after a run, a few tries.
    const Pose2 home = HomeFor(r);
    const Pose2 at = d.Feedback().pose;
    const bool park = run_ == RunState::kRunning || (homing_ && run.home_trips < 3);
    if (park && Distance(at.position(), home.position()) > 0.02) {
      if (run_ != RunState::kRunning) ++run.home_trips;
      run.phase = Phase::kGoingHome;
      run.state = RobotState::kIdle;
      (void)Navigate(r, home);
    }
    return;
  }
  const MobileFeedback fb = d.Feedback();
  if (fb.activity == DriverActivity::kRunning) {
    // Held up on the way to its slot by the other robot standing in that slot's approach.
    if (run.phase == Phase::kToPreDrop && run.navigating && run.waited > 1.0) (void)SwitchSlot(r);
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
    run.home_wait = to_home && !run.home_wait ? HomeFallback(r) : fb.pose;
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
          if (SlotUsable(s, r) && (!clear || ApproachClear(s, r))) slot = s;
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
            why += " slot " + std::to_string(s) + (SlotUsable(s, r) ? " free" : " unusable") +
                   (s + 1 < n ? "," : "");
          }
          why += " (a failed robot near a slot makes it unusable)";
          fail_task(why);
          break;
        }
        // Wait for the arm to clear one, parked at home where nobody needs to pass.
        const Pose2 home = HomeFor(r);
        if (Distance(fb.pose.position(), home.position()) > 0.02) start(Navigate(r, home));
        break;
      }
      run.slot = slot;
      run.slot_wait = 0.0;
      run.home_wait.reset();
      t.slot = slot;
      if (!manual_) tasks_[static_cast<size_t>(t.index) + 0].slot = slot;
      run.phase = Phase::kToPreDrop;
      const DropSlot& ds = UnloadingSlots()[static_cast<size_t>(slot)];
      start(Navigate(r, PreGripPose(ds.position, ds.approach_heading)));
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
        (void)SwitchSlot(r);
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

Pose2 TeamExecutor::HomeFor(int r) const {
  const RobotRun& run = rr_[static_cast<size_t>(r)];
  return run.home_wait ? *run.home_wait : RobotHome(r);
}

Pose2 TeamExecutor::HomeFallback(int r) const {
  const Pose2 at = world_->robot_pose[static_cast<size_t>(r)];
  const NavContext ctx = ContextFor(world_->robot_carrying[static_cast<size_t>(r)], nullptr, false);
  const Navigator planner(config_.timing.limits, config_.timing.nav);
  const Pose2 home = RobotHome(r);
  for (double d : {0.02, 0.04, 0.06, 0.08, 0.10, 0.15, 0.20}) {
    const Vec2 p = home.position() - d * Heading(home.theta);
    const Pose2 spot{p.x, p.y, home.theta};
    if (Fits(spot, ctx) && planner.LatticeReachable(at, spot, ctx)) return spot;
  }
  return at;
}

NavContext TeamExecutor::ContextFor(bool carrying, const Pose2* other, bool other_carrying) const {
  NavContext ctx;
  ctx.map = &world_->map;
  ctx.carrying = carrying;
  if (other) {
    const RobotBody b = BodyAt(*other, other_carrying);
    ctx.others.assign(b.parts, b.parts + b.count);
  }
  return ctx;
}

bool TeamExecutor::Fits(const Pose2& pose, const NavContext& ctx) const {
  const RobotBody b = BodyAt(pose, ctx.carrying);
  for (int k = 0; k < b.count; ++k) {
    if (!world_->map.Free(b.parts[k], -1, /*blocks=*/k == 0)) return false;  // lifted block
    for (const Obb& other : ctx.others) {
      if (Intersects(b.parts[k], other)) return false;
    }
  }
  return true;
}

Status TeamExecutor::Navigate(int r, const Pose2& goal) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  run.nav_goal = goal;
  run.drive_goal = goal;
  run.navigating = true;
  return robots_[static_cast<size_t>(r)]->NavigateTo(goal);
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
void TeamExecutor::ResolveDeadlock() {
  for (int r = 0; r < kRobotCount; ++r) {
    RobotRun& run = rr_[static_cast<size_t>(r)];
    const MobileFeedback fb = robots_[static_cast<size_t>(r)]->Feedback();
    run.waited = fb.waiting ? run.waited + config_.step : 0.0;
    // Where it has been: poses it occupied are free of walls and blocks (it was there), so they
    // are the likeliest parking poses when the way forward is blocked.
    if (run.trail.empty() || Distance(run.trail.back().position(), fb.pose.position()) > 0.05) {
      run.trail.push_back(fb.pose);
      if (run.trail.size() > 16) run.trail.pop_front();
    }
  }
  // Whether robot r is on a NavigateTo drive now (which it resumes after making way).
  auto driving = [&](int r) {
    return rr_[static_cast<size_t>(r)].navigating &&
           robots_[static_cast<size_t>(r)]->Feedback().activity == DriverActivity::kRunning;
  };
  // Whether robot r may be moved aside now. A robot already making way may move again (its
  // first parking pose did not help); the budget bounds how often.
  auto can_move = [&](int r) {
    const RobotRun& run = rr_[static_cast<size_t>(r)];
    if (run.state == RobotState::kFault || run.yields >= kMaxYields) return false;
    // Only while driving somewhere (resumed afterwards), idle, or waiting for a slot: a robot
    // between the steps of a grip or a drop stays put.
    return driving(r) || run.task < 0 || run.phase == Phase::kChooseSlot || run.dock_wait;
  };
  auto can_go_home = [&](int r) {
    const RobotRun& run = rr_[static_cast<size_t>(r)];
    if (!can_move(r) || run.yielding) return false;
    // Already driving home (to wait for a slot, or parked there by this rule before): sending it
    // home again changes nothing, and would keep the parking search below from ever running.
    if (driving(r) && Distance(run.nav_goal.position(), RobotHome(r).position()) < 1e-6) return false;
    const Pose2 at = robots_[static_cast<size_t>(r)]->Feedback().pose;
    return Distance(at.position(), RobotHome(r).position()) > 0.05;
  };
  const bool w0 = rr_[0].waited > 0.5, w1 = rr_[1].waited > 0.5;
  const bool long_wait = rr_[0].waited > 3.0 || rr_[1].waited > 3.0;
  if (!long_wait) return;
  std::vector<int> candidates;  // robots that might make way, in order of preference
  if (w0 && w1) {
    candidates = {1, 0};
  } else {
    const int other = rr_[0].waited > 3.0 ? 1 : 0;
    const MobileFeedback fb = robots_[static_cast<size_t>(other)]->Feedback();
    if (fb.activity != DriverActivity::kRunning) candidates = {other};
  }
  int yielder = -1;
  Pose2 park;
  // The plain rule first, home, by the first robot that can go there: it resolves most encounters.
  for (int y : candidates) {
    if (yielder < 0 && can_go_home(y)) yielder = y, park = RobotHome(y);
  }
  if (yielder < 0 && time_ < next_parking_search_) return;
  const Navigator planner(config_.timing.limits, config_.timing.nav);
  for (int y : candidates) {
    if (!can_move(y) || yielder >= 0) continue;
    const int o = 1 - y;
    const Pose2 ypose = world_->robot_pose[static_cast<size_t>(y)];
    const Pose2 opose = world_->robot_pose[static_cast<size_t>(o)];
    const bool ycarry = world_->robot_carrying[static_cast<size_t>(y)];
    const bool ocarry = world_->robot_carrying[static_cast<size_t>(o)];
    // Where the other robot is heading: its current drive (home, when it is making way itself).
    // A robot standing still is not going anywhere: any pose the yielder can reach helps.
    const RobotRun& orun = rr_[static_cast<size_t>(o)];
    const bool o_driving = driving(o);
    std::vector<Pose2> spots;
    if (Distance(ypose.position(), RobotHome(y).position()) > 0.05) spots.push_back(RobotHome(y));
    const std::deque<Pose2>& trail = rr_[static_cast<size_t>(y)].trail;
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
    const Pose2 onward = driving(y) ? rr_[static_cast<size_t>(y)].nav_goal : RobotHome(y);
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
    next_parking_search_ = time_ + kParkingSearchPeriod;
    return;
  }
  RobotRun& run = rr_[static_cast<size_t>(yielder)];
  MobileRobotDriver& d = *robots_[static_cast<size_t>(yielder)];
  const Pose2 resume = run.nav_goal;
  // Waiting to dock counts as driving: it drives back to its pre-grip pose afterwards.
  const bool was_navigating = driving(yielder) || run.dock_wait;
  run.dock_wait = false;
  d.Stop();
  ++run.yields;
  run.yielding = was_navigating;
  (void)Navigate(yielder, park);
  if (was_navigating) run.nav_goal = resume;
  rr_[0].waited = rr_[1].waited = 0.0;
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

Status TeamExecutor::RunManual(const std::function<bool()>& done, const char* what) {
  const double until = time_ + 600.0;
  while (!done() && time_ < until && !estop_) Tick();
  if (estop_) return Status::Aborted(std::string(what) + ": emergency stop");
  if (!done()) return Status::DeadlineExceeded(std::string(what) + " did not finish in 600 s");
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Material: places, the supply, restocking.

std::vector<int> TeamExecutor::Shortfall() const {
  const size_t types = static_cast<size_t>(config_.spec->type_count());
  std::vector<int> need(types, 0);
  if (run_ != RunState::kRunning) return need;
  auto material = [&](int id) {
    const BlockState* b = const_cast<SimWorld&>(*world_).Find(id);
    return b != nullptr && b->area == BlockArea::kMaterial;
  };
  for (size_t i = 0; i < tasks_.size(); ++i) {
    if (tasks_[i].kind != TaskKind::kFetch || tasks_[i].step < 0) continue;
    bool pending = task_state_[i] == kQueued;
    for (const RobotRun& run : rr_) {
      // Running and not yet gripped: its block still lies in the area (counted below).
      pending = pending || (task_state_[i] == kRunning && run.task == static_cast<int>(i) &&
                            material(run.block));
    }
    const size_t t = static_cast<size_t>(tasks_[i].action.block);
    if (pending && t < types) ++need[t];
  }
  for (const BlockState& b : world_->blocks) {
    if (b.area != BlockArea::kMaterial || b.type < 0 || static_cast<size_t>(b.type) >= types) continue;
    // A block only a failed robot's body fences in is no supply (ChooseBlock skips it).
    bool usable = false;
    for (int r = 0; r < kRobotCount && !usable; ++r) {
      usable = rr_[static_cast<size_t>(r)].state != RobotState::kFault && !Obstructed(r, b);
    }
    if (usable) --need[static_cast<size_t>(b.type)];
  }
  for (int& n : need) n = std::max(n, 0);
  return need;
}

std::string TeamExecutor::DescribeWait(int type) const {
  const std::vector<int> s = Shortfall();
  const int n = type >= 0 && static_cast<size_t>(type) < s.size() ? s[static_cast<size_t>(type)] : 0;
  return "waiting for " + std::to_string(std::max(n, 1)) + " " + config_.spec->BlockName(type);
}

bool TeamExecutor::PlaceUnderRobot(const Pose2& p) const {
  const Obb fp = BlockFootprint(p).Inflated(0.02);
  for (int r = 0; r < kRobotCount; ++r) {
    const RobotBody body = BodyAt(world_->robot_pose[static_cast<size_t>(r)],
                                  world_->robot_carrying[static_cast<size_t>(r)]);
    for (int k = 0; k < body.count; ++k) {
      if (Intersects(fp, body.parts[k])) return true;
    }
    for (const Obb& o : world_->reservation[static_cast<size_t>(r)]) {
      if (Intersects(fp, o)) return true;
    }
  }
  return false;
}

int TeamExecutor::FreeMarkerId() const {
  for (int id = kFirstBlockMarkerId; id <= kLastBlockMarkerId; ++id) {
    if (const_cast<SimWorld&>(*world_).Find(id) == nullptr) return id;
  }
  return -1;
}

void TeamExecutor::FillPlace(size_t k, int type) {
  BlockState s;
  s.id = FreeMarkerId();
  s.type = type;
  s.pose = places_[k].pose;
  world_->blocks.push_back(s);
  world_->map.SetBlock(s.id, BlockFootprint(s.pose));
  places_[k].block = s.id;
}

void TeamExecutor::OnGripped(int block_id) {
  for (Place& p : places_) {
    if (p.block == block_id) {
      p.block = -1;
      p.free_since = time_;
    }
  }
}

void TeamExecutor::SetMaterialWait(int r, int type) {
  RobotRun& run = rr_[static_cast<size_t>(r)];
  TeamEvent e;
  e.robot = r;
  if (type < 0) {
    if (run.material_wait < 0) return;
    e.kind = EventKind::kMaterialWaitOver;
    e.message = "material for " + RobotName(r) + " arrived";
    run.material_wait = -1;
    run.wait_message.clear();
    Emit(e);
    return;
  }
  // A new event when the wait begins or what it lacks changes; not when material has come and
  // the robot takes it next tick (its WAIT_OVER follows).
  const std::string m = DescribeWait(type);
  const int lacking = Shortfall()[static_cast<size_t>(type)];
  if (run.material_wait == type && (run.wait_message == m || lacking == 0)) return;
  run.material_wait = type;
  run.wait_message = m;
  e.kind = EventKind::kMaterialWait;
  e.counts = Shortfall();
  e.message = m;
  Emit(e);
}

void TeamExecutor::TickSupply() {
  if (run_ != RunState::kRunning) return;
  bool waiting = false;
  for (const RobotRun& run : rr_) waiting = waiting || run.material_wait >= 0;
  if (waiting) report_.material_wait += config_.step;
  if (config_.supply.mode != SupplyMode::kAutomatic || time_ < supply_busy_until_ - 1e-9) return;
  const std::vector<int> lack = Shortfall();
  int most = -1, lacking = 0;
  for (size_t t = 0; t < lack.size(); ++t) {
    lacking += lack[t];
    if (lack[t] > 0 && (most < 0 || lack[t] > lack[static_cast<size_t>(most)])) most = static_cast<int>(t);
  }
  if (most < 0) return;  // the area covers the run: the supply never acts
  const double refill = config_.supply.refill_time;
  // The free place nearest the unloading area that has waited long enough and no robot is on.
  int best = -1, free_places = 0;
  for (size_t k = 0; k < places_.size(); ++k) {
    if (places_[k].block >= 0) continue;
    ++free_places;
    if (time_ - places_[k].free_since < refill - 1e-9 || PlaceUnderRobot(places_[k].pose)) continue;
    if (best < 0 || places_[k].pose.x > places_[static_cast<size_t>(best)].pose.x) best = static_cast<int>(k);
  }
  TeamEvent e;
  e.kind = EventKind::kRestocked;
  e.counts.assign(lack.size(), 0);
  if (best >= 0 && FreeMarkerId() >= 0) {
    FillPlace(static_cast<size_t>(best), most);
    supply_busy_until_ = time_ + refill;
    e.counts[static_cast<size_t>(most)] = 1;
    e.block_id = places_[static_cast<size_t>(best)].block;
    e.message = "supply: restocked 1 " + config_.spec->BlockName(most);
    Emit(e);
    for (int r = 0; r < kRobotCount; ++r) {
      if (rr_[static_cast<size_t>(r)].material_wait >= 0) {
        SetMaterialWait(r, rr_[static_cast<size_t>(r)].material_wait);  // the count went down
      }
    }
    return;
  }
  if (free_places >= lacking) return;  // places will free up as robots leave them
  // No room for what the run lacks: take away a block the run does not need, from its place.
  std::vector<int> spare(lack.size(), 0);
  {
    // Blocks of a type beyond what the remaining fetches use.
    std::vector<int> need(lack.size(), 0);
    for (size_t i = 0; i < tasks_.size(); ++i) {
      const bool open = task_state_[i] == kQueued || task_state_[i] == kRunning;
      if (tasks_[i].kind == TaskKind::kFetch && open && tasks_[i].step >= 0) {
        ++need[static_cast<size_t>(tasks_[i].action.block)];
      }
    }
    for (const BlockState& b : world_->blocks) {
      if (b.area == BlockArea::kMaterial) ++spare[static_cast<size_t>(b.type)];
    }
    for (size_t t = 0; t < spare.size(); ++t) spare[t] -= need[t];
  }
  for (size_t k = 0; k < places_.size(); ++k) {
    const int id = places_[k].block;
    if (id < 0) continue;
    const BlockState* b = world_->Find(id);
    if (b == nullptr || spare[static_cast<size_t>(b->type)] <= 0 || PlaceUnderRobot(b->pose)) continue;
    bool targeted = false;
    for (const RobotRun& run : rr_) targeted = targeted || (run.task >= 0 && run.block == id);
    if (targeted) continue;
    const int type = b->type;
    world_->map.RemoveBlock(id);
    world_->blocks.erase(std::find_if(world_->blocks.begin(), world_->blocks.end(),
                                      [&](const BlockState& x) { return x.id == id; }));
    places_[k].block = -1;
    places_[k].free_since = time_;
    supply_busy_until_ = time_ + refill;
    e.counts[static_cast<size_t>(type)] = -1;
    e.block_id = id;
    e.message = "supply: took away 1 " + config_.spec->BlockName(type) +
                " the build does not need, to make room";
    Emit(e);
    return;
  }
}

Status TeamExecutor::Restock(const std::vector<int>& counts) {
  if (estop_) {
    return Status::FailedPrecondition(
        "the emergency stop is latched; clear it first (nothing was restocked)");
  }
  const WorkspaceSpec& spec = *config_.spec;
  if (static_cast<int>(counts.size()) != spec.type_count()) {
    return Status::InvalidArgument("counts: " + std::to_string(counts.size()) +
                                   " entries for " + std::to_string(spec.type_count()) +
                                   " block types");
  }
  int total = 0;
  for (size_t t = 0; t < counts.size(); ++t) {
    if (counts[t] < 0) {
      return Status::InvalidArgument(spec.BlockName(static_cast<int>(t)) + ": count " +
                                     std::to_string(counts[t]) + " is negative");
    }
    total += counts[t];
  }
  if (total == 0) return Status::InvalidArgument("counts: no blocks to restock");
  std::vector<size_t> free;
  int held = 0;
  for (size_t k = 0; k < places_.size(); ++k) {
    if (places_[k].block >= 0) ++held;
    else if (!PlaceUnderRobot(places_[k].pose)) free.push_back(k);
  }
  if (total > static_cast<int>(free.size())) {
    return Status::InvalidArgument(
        "counts: " + std::to_string(total) + " blocks are more than the material area holds: " +
        std::to_string(free.size()) + " free places (" + std::to_string(places_.size()) +
        " places, " + std::to_string(held) + " hold blocks" +
        (static_cast<int>(places_.size()) - held > static_cast<int>(free.size())
             ? ", the rest under a robot)"
             : ")"));
  }
  int ids = 0;
  for (int id = kFirstBlockMarkerId; id <= kLastBlockMarkerId; ++id) ids += world_->Find(id) ? 0 : 1;
  if (total > ids) {
    return Status::InvalidArgument("counts: " + std::to_string(total) +
                                   " blocks need more marker ids than are unused (" +
                                   std::to_string(ids) + " of " +
                                   std::to_string(kFirstBlockMarkerId) + ".." +
                                   std::to_string(kLastBlockMarkerId) + ")");
  }
  // Nearest the unloading area first: the shortest fetches.
  std::stable_sort(free.begin(), free.end(), [&](size_t a, size_t b) {
    return places_[a].pose.x > places_[b].pose.x;
  });
  size_t next = 0;
  std::string what;
  for (size_t t = 0; t < counts.size(); ++t) {
    for (int i = 0; i < counts[t]; ++i) FillPlace(free[next++], static_cast<int>(t));
    if (counts[t] > 0) {
      what += (what.empty() ? "" : ", ") + std::to_string(counts[t]) + " " +
              spec.BlockName(static_cast<int>(t));
    }
  }
  TeamEvent e;
  e.kind = EventKind::kRestocked;
  e.counts = counts;
  e.message = "operator: restocked " + what;
  Emit(e);
  for (int r = 0; r < kRobotCount; ++r) {
    if (rr_[static_cast<size_t>(r)].material_wait >= 0) {
      SetMaterialWait(r, rr_[static_cast<size_t>(r)].material_wait);
    }
  }
  return Status::Ok();
}

StatusOr<int> TeamExecutor::ManualFetch(int robot, int block_type) {
  if (estop_) return Status::FailedPrecondition("the emergency stop is latched; clear it first");
  if (run_ == RunState::kRunning) return Status::FailedPrecondition("a run is in progress");
  if (robot < 0 || robot >= kRobotCount) {
    return Status::InvalidArgument("robot " + std::to_string(robot) + " is not a mobile robot");
  }
  if (!config_.spec->IsValidBlock(block_type)) {
    return Status::InvalidArgument("block type " + std::to_string(block_type) + " unknown");
  }
  RobotRun& run = rr_[static_cast<size_t>(robot)];
  if (run.state == RobotState::kFault) {
    return Status::FailedPrecondition(RobotName(robot) + " has failed: " + run.fault_reason);
  }
  bool slot_free = false;
  for (int s = 0; s < static_cast<int>(UnloadingSlots().size()); ++s) slot_free = slot_free || SlotUsable(s, robot);
  if (!slot_free) return Status::FailedPrecondition("every unloading slot holds a block");
  if (ChooseBlock(robot, block_type, -1) < 0) {
    return Status::NotFound("no " + config_.spec->BlockName(block_type) +
                            " left in the material area (Restock adds blocks)");
  }
  Task t;
  t.index = static_cast<int>(tasks_.size());
  t.kind = TaskKind::kFetch;
  t.step = -1;
  t.action = Action{Cell{}, block_type};
  t.robot = robot;
  tasks_.push_back(t);
  task_state_.push_back(kQueued);
  manual_ = true;
  report_.message.clear();
  run.state = RobotState::kIdle;
  if (!StartFetch(robot, static_cast<size_t>(t.index))) {
    manual_ = false;
    return Status::FailedPrecondition(RobotName(robot) + " could not start: " + report_.message);
  }
  const int block = run.block;
  RT_RETURN_IF_ERROR(RunManual([&] { return !manual_; }, "manual fetch"));
  if (task_state_[static_cast<size_t>(t.index)] != kDone) {
    return Status::Aborted("manual fetch by " + RobotName(robot) + " failed: " + report_.message);
  }
  // Park out of the way of the other robot.
  (void)robots_[static_cast<size_t>(robot)]->NavigateTo(RobotHome(robot));
  RT_RETURN_IF_ERROR(RunManual(
      [&] { return robots_[static_cast<size_t>(robot)]->Feedback().activity != DriverActivity::kRunning; },
      "parking"));
  return block;
}

Status TeamExecutor::ManualPlace(const Cell& cell, int block_id) {
  if (estop_) return Status::FailedPrecondition("the emergency stop is latched; clear it first");
  if (run_ == RunState::kRunning) return Status::FailedPrecondition("a run is in progress");
  const WorkspaceSpec& spec = *config_.spec;
  if (!spec.Contains(cell) || !CellCentre(cell).ok()) {
    return Status::InvalidArgument(DescribeCell(cell) + ": outside the " +
                                   std::to_string(spec.levels()) + "x" + std::to_string(spec.rows()) +
                                   "x" + std::to_string(spec.cols()) + " workspace");
  }
  // The requested block, or the one that has waited longest.
  BlockState* b = nullptr;
  for (BlockState& s : world_->blocks) {
    if (s.area != BlockArea::kUnloading) continue;
    if (block_id >= 0 ? s.id == block_id : (b == nullptr || s.drop_seq < b->drop_seq)) b = &s;
  }
  if (b == nullptr) {
    return Status::FailedPrecondition(block_id >= 0 ? "block " + std::to_string(block_id) +
                                                          " is not in the unloading area"
                                                    : "no block is waiting in the unloading area");
  }
  // Support rules through core::State: a target of what is built plus this block.
  const Action a{cell, b->type};
  if (built_.BlockAt(cell).has_value()) {
    return Status::InvalidArgument(spec.Describe(a) + ": the cell is already filled");
  }
  Structure target = built_;
  target.Set(cell, b->type);
  State check(target);
  for (int i = 0; i < spec.cell_count(); ++i) {  // cell order is level-major: supports first
    const std::optional<int> t = built_.BlockAtIndex(i);
    if (t) RT_RETURN_IF_ERROR(check.Apply(Action{spec.CellAt(i), *t}));
  }
  RT_RETURN_IF_ERROR(check.Check(a));
  StatusOr<std::vector<ArmWaypoint>> plan =
      PlanPlacement(arm_, sim_arm_->Feedback().joints, UnloadingSlots()[static_cast<size_t>(b->slot)],
                    b->pose.theta, spec.BlockName(b->type) == "CUBE", cell);
  if (!plan.ok()) return plan.status();
  arm_plan_ = std::move(*plan);
  arm_leg_ = 0;
  arm_switching_ = false;
  arm_block_ = b->id;
  arm_task_ = -2;  // manual
  manual_cell_ = cell;
  manual_ = true;
  (void)sim_arm_->MoveTo(arm_plan_[0].target, arm_plan_[0].duration);
  const int id = b->id;
  RT_RETURN_IF_ERROR(RunManual([&] { return !manual_; }, "manual place"));
  const BlockState* placed = world_->Find(id);
  if (placed->area != BlockArea::kConstruction) return Status::Internal("the block was not placed");
  return Status::Ok();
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
