#include "services/gateway/team_control.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>

#include "core/replay.h"
#include "core/state.h"
#include "services/common/convert.h"
#include "services/common/files.h"

namespace robotteam::gateway {
namespace {

namespace fs = std::filesystem;
constexpr std::string_view kJobs = "jobs";
constexpr std::string_view kSessions = "manualSessions";
constexpr double kRadToDeg = 180.0 / M_PI;
constexpr auto kMapPeriod = std::chrono::milliseconds(200);
constexpr double kMaxTicksPerStep = 4;

int64_t NowMillis() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
void Stamp(google::protobuf::Timestamp* ts) { convert::MillisToTimestamp(NowMillis(), ts); }

std::string RobotResource(int robot) {
  return "robots/" + (robot == robots::kArmRobot ? std::string("arm") : robots::RobotName(robot));
}

StatusOr<int> ParseMobileRobot(const std::string& name) {
  for (int r = 0; r < robots::kRobotCount; ++r) {
    if (name == RobotResource(r) || name == robots::RobotName(r)) return r;
  }
  return Status::InvalidArgument("robot: \"" + name +
                                 "\" is not a mobile robot (robots/mobile-1, robots/mobile-2)");
}

// Per-type counts as a map by type name; zeros left out unless `zeros`.
void CountsToProto(const WorkspaceSpec& spec, const std::vector<int>& counts,
                   google::protobuf::Map<std::string, int32_t>* out, bool zeros = false) {
  for (size_t t = 0; t < counts.size(); ++t) {
    if (counts[t] != 0 || zeros) (*out)[spec.BlockName(static_cast<int>(t))] = counts[t];
  }
}

void PoseToProto(const robots::Pose2& p, v1::Pose2D* out) {
  out->set_x(p.x);
  out->set_y(p.y);
  out->set_heading_deg(std::remainder(p.theta * kRadToDeg, 360.0));
}

bool Ended(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED ||
         s == v1::Job::ABORTED;
}

v1::Job::State JobStateOf(robots::RunState s) {
  switch (s) {
    case robots::RunState::kSucceeded: return v1::Job::SUCCEEDED;
    case robots::RunState::kFailed: return v1::Job::FAILED;
    case robots::RunState::kCancelled: return v1::Job::CANCELLED;
    case robots::RunState::kAborted: return v1::Job::ABORTED;
    case robots::RunState::kRunning: return v1::Job::RUNNING;
    case robots::RunState::kIdle: return v1::Job::QUEUED;
  }
  return v1::Job::STATE_UNSPECIFIED;
}

v1::MapBlock::Area AreaOf(robots::BlockArea a) {
  switch (a) {
    case robots::BlockArea::kMaterial: return v1::MapBlock::MATERIAL;
    case robots::BlockArea::kUnloading: return v1::MapBlock::UNLOADING;
    case robots::BlockArea::kCarried: return v1::MapBlock::CARRIED;
    case robots::BlockArea::kConstruction: return v1::MapBlock::CONSTRUCTION;
  }
  return v1::MapBlock::AREA_UNSPECIFIED;
}

// The plan's steps as core actions; INVALID_ARGUMENT naming the step.
StatusOr<std::vector<Action>> PlanActions(const WorkspaceSpec& spec, const v1::Plan& plan) {
  std::vector<Action> actions;
  for (int i = 0; i < plan.steps_size(); ++i) {
    const std::string step = "plan: step " + std::to_string(i + 1);
    StatusOr<Action> a = convert::ActionFromProto(spec, plan.steps(i).action());
    if (!a.ok()) return a.status().WithContext(step);
    if (!spec.Contains(a->cell)) {
      return Status::InvalidArgument(step + ": " + DescribeCell(a->cell) + " is outside the " +
                                     spec.ToString() + " workspace");
    }
    actions.push_back(*a);
  }
  return actions;
}

// The map from the simulation's own state: what a perfect camera would see.
class TruthMap final : public MapSource {
 public:
  void Update(const robots::TeamStatus& truth, v1::WorkspaceMap* map) override {
    map->clear_blocks();
    for (const robots::BlockState& b : truth.blocks) {
      v1::MapBlock* out = map->add_blocks();
      out->set_id(b.id);
      out->set_block(truth.construction.spec().block_types()[b.type].name);
      PoseToProto(b.pose, out->mutable_pose());
      out->set_area(AreaOf(b.area));
      if (b.cell) convert::ActionToProto(truth.construction.spec(), Action{*b.cell, b.type},
                                         out->mutable_placed_at());
    }
    map->set_frames(map->frames() + 1);
    Stamp(map->mutable_update_time());
  }
  StatusOr<v1::CameraFrame> Frame(const robots::TeamStatus&, bool) override {
    return Status::Unimplemented("no camera: this gateway maps the simulation's ground truth");
  }
};

}  // namespace

TeamControl::TeamControl(TeamControlOptions options, std::unique_ptr<robots::TeamExecutor> team,
                         PlanSource* planner, DemonstrationSink* store, MapSource* map)
    : options_(std::move(options)),
      team_(std::move(team)),
      planner_(planner),
      store_(store),
      map_(map),
      spec_(team_->construction().spec()) {
  if (!map_) {
    static TruthMap truth;
    map_ = &truth;
  }
  team_->SetEventSink([this](const robots::TeamEvent& e) { OnEvent(e); });
  std::lock_guard lock(mu_);
  PublishStatus();
}

TeamControl::~TeamControl() { Shutdown(); }

Status TeamControl::Start() {
  const fs::path dir = fs::path(options_.data_dir) / "sessions";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Status::InvalidArgument("data dir " + dir.string() + ": " + ec.message());
  std::unique_lock lock(mu_);
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().extension() != ".binpb") continue;
    StatusOr<std::string> bytes = server::ReadFile(entry.path());
    if (!bytes.ok()) return bytes.status();
    v1::ManualSession session;
    if (!session.ParseFromString(*bytes)) {
      return Status::DataLoss(entry.path().string() + ": not a manual session record");
    }
    StatusOr<int64_t> id = convert::ParseName(session.name(), kSessions);
    if (!id.ok()) return id.status().WithContext(entry.path().string());
    if (session.state() == v1::ManualSession::ACTIVE) {
      // The team restarted with it: the blocks it placed are gone from the simulation.
      session.set_state(v1::ManualSession::DRAFT);
      session.set_last_message("the gateway restarted during the session; kept as a draft");
      PersistSession(session);
    }
    sessions_[*id] = session;
    next_session_ = std::max(next_session_, *id + 1);
  }
  // The job logs of an earlier run: their ids are about to be reused.
  const fs::path jobs_dir = fs::path(options_.data_dir) / "jobs";
  fs::remove_all(jobs_dir, ec);
  fs::create_directories(jobs_dir, ec);
  if (ec) return Status::InvalidArgument("data dir " + jobs_dir.string() + ": " + ec.message());
  RefreshMap(lock, /*supersede=*/true);
  pacer_ = std::thread([this] { PacingLoop(); });
  return Status::Ok();
}

void TeamControl::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) return;
    shutdown_ = true;
    if (active_) team_->Cancel();  // ends the job CANCELLED through its events
    PublishStatus();
  }
  changed_.notify_all();
  if (pacer_.joinable()) pacer_.join();
}

void TeamControl::PacingLoop() {
  auto last = std::chrono::steady_clock::now();
  auto last_map = last;
  double mapped_time = -1;
  std::unique_lock lock(mu_);
  while (!shutdown_) {
    changed_.wait_for(lock, options_.tick);
    if (shutdown_) break;
    const auto now = std::chrono::steady_clock::now();
    const double wall =
        std::min(std::chrono::duration<double>(now - last).count(),
                 kMaxTicksPerStep * std::chrono::duration<double>(options_.tick).count());
    last = now;
    // After a job the team drives home: that is stepped too.
    if ((active_ && team_->run_state() == robots::RunState::kRunning) || team_->homing()) {
      team_->Step(options_.speed * wall);
      if (active_ && team_->time() - active_->start_time > options_.max_job_seconds) {
        spdlog::warn("{}: over its time budget of {} simulated seconds; cancelling",
                     active_->job.name(), options_.max_job_seconds);
        team_->Cancel();
      }
      PublishStatus();
    }
    if (now - last_map >= kMapPeriod && team_->time() != mapped_time) {
      mapped_time = team_->time();
      RefreshMap(lock, /*supersede=*/false);
      last_map = std::chrono::steady_clock::now();
    }
  }
}

void TeamControl::RefreshMap(std::unique_lock<std::mutex>& lock, bool supersede) {
  const robots::TeamStatus truth = team_->Snapshot();
  v1::WorkspaceMap map = map_state_;
  const uint64_t version = supersede ? ++map_version_ : map_version_;
  lock.unlock();  // a camera frame takes a while (MapSource)
  {
    std::lock_guard camera(map_mu_);
    map_->Update(truth, &map);
  }
  lock.lock();
  if (map_version_ == version) {
    map_state_ = std::move(map);
    ++map_version_;
    PublishStatus();
  }
}

// ---- Jobs.

Status TeamControl::CheckCanStart(const char* what) const {
  if (team_->estop_latched()) {
    return Status::FailedPrecondition(std::string(what) +
                                      ": the emergency stop is latched (ClearEmergencyStop first)");
  }
  if (active_) {
    return Status::FailedPrecondition(std::string(what) + ": " + active_->job.name() +
                                      " is running; the team runs one job at a time");
  }
  if (!active_session_.empty()) {
    return Status::FailedPrecondition(std::string(what) + ": manual session " + active_session_ +
                                      " is commanding the team");
  }
  if (!team_->construction().empty()) {
    return Status::FailedPrecondition(
        std::string(what) + ": the construction area holds " +
        std::to_string(team_->construction().block_count()) + " blocks (ResetWorkspace first)");
  }
  return Status::Ok();
}

StatusOr<v1::Job> TeamControl::Build(const v1::BuildRequest& request) {
  {
    std::lock_guard lock(mu_);
    if (auto it = by_request_id_.find(request.client_request_id());
        !request.client_request_id().empty() && it != by_request_id_.end()) {
      return FindJob(it->second)->job;
    }
    RT_RETURN_IF_ERROR(CheckCanStart("Build"));
  }
  if (request.grid().empty()) return Status::InvalidArgument("grid: required");
  StatusOr<Structure> structure = Structure::ParseValid(spec_, request.grid());
  if (!structure.ok()) return structure.status().WithContext("grid");
  {
    // A short type is refilled during the build; only an operator supply without room refuses.
    std::lock_guard lock(mu_);
    RT_RETURN_IF_ERROR(team_->CheckMaterial(*structure));
  }
  v1::PlanRequest plan_request;
  plan_request.set_grid(structure->ToText());
  plan_request.set_strategy(request.strategy());
  plan_request.set_beam_width(request.beam_width());
  plan_request.mutable_selector()->set_model(request.model());
  plan_request.mutable_selector()->set_demonstrator(request.demonstrator());
  StatusOr<v1::Plan> plan = planner_->Plan(plan_request);
  if (!plan.ok()) return plan.status().WithContext("predictor");
  StatusOr<std::vector<Action>> actions = PlanActions(spec_, *plan);
  if (!actions.ok()) return actions.status().WithContext("the predictor's plan");
  return StartJob(v1::Job::BUILD, structure->ToText(), *actions, *plan, request.client_request_id());
}

StatusOr<v1::Job> TeamControl::ExecutePlan(const v1::ExecutePlanRequest& request) {
  {
    std::lock_guard lock(mu_);
    if (auto it = by_request_id_.find(request.client_request_id());
        !request.client_request_id().empty() && it != by_request_id_.end()) {
      return FindJob(it->second)->job;
    }
  }
  if (request.plan().steps_size() == 0) return Status::InvalidArgument("plan: no steps");
  StatusOr<std::vector<Action>> actions = PlanActions(spec_, request.plan());
  if (!actions.ok()) return actions.status();
  // The structure is what the steps build; a grid given with the plan must be the same.
  Structure built(spec_);
  for (const Action& a : *actions) built.Set(a.cell, a.block);
  Demonstration as_demo{.structure = built, .actions = *actions};
  RT_RETURN_IF_ERROR(ValidateDemonstration(as_demo).WithContext("plan"));
  if (!request.plan().grid().empty()) {
    StatusOr<Structure> grid = Structure::Parse(spec_, request.plan().grid());
    if (!grid.ok()) return grid.status().WithContext("plan.grid");
    if (!(*grid == built)) {
      return Status::InvalidArgument("plan.grid: the steps build " + built.ToText() + ", not " +
                                     request.plan().grid());
    }
  }
  return StartJob(v1::Job::EXECUTE_PLAN, built.ToText(), *actions, request.plan(),
                  request.client_request_id());
}

StatusOr<v1::Job> TeamControl::StartJob(v1::Job::Kind kind, const std::string& grid,
                                        const std::vector<Action>& plan,
                                        const v1::Plan& plan_proto,
                                        const std::string& client_request_id) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};
  if (shutdown_) return Status::Unavailable("the gateway is shutting down");
  RT_RETURN_IF_ERROR(CheckCanStart(kind == v1::Job::BUILD ? "Build" : "ExecutePlan"));
  const int64_t id = next_job_;
  auto record = std::make_unique<JobRecord>();
  v1::Job& job = record->job;
  job.set_name(convert::MakeName(kJobs, id));
  job.set_kind(kind);
  job.set_state(v1::Job::QUEUED);
  job.set_grid(grid);
  *job.mutable_plan() = plan_proto;
  job.mutable_plan()->set_grid(grid);
  job.set_client_request_id(client_request_id);
  Stamp(job.mutable_create_time());
  record->start_time = team_->time();
  active_ = record.get();
  // StartPlan checks the plan and the material before anything moves; its first event
  // (RUN_STARTED) already lands in this job's log.
  Status started = team_->StartPlan(plan);
  if (!started.ok()) {
    active_ = nullptr;
    return started;
  }
  for (const robots::Task& t : team_->tasks()) {
    v1::Task* task = job.add_tasks();
    task->set_index(t.index);
    task->set_kind(t.kind == robots::TaskKind::kFetch ? v1::Task::FETCH : v1::Task::PLACE);
    task->set_robot(RobotResource(t.robot));
    convert::ActionToProto(spec_, t.action, task->mutable_action());
    task->set_step(t.step + 1);
    task->set_state(v1::Task::QUEUED);
    task->set_block_id(t.block_id);
  }
  ++next_job_;
  if (!client_request_id.empty()) by_request_id_[client_request_id] = job.name();
  spdlog::info("{}: {} of {} ({} steps, {} tasks)", job.name(), v1::Job::Kind_Name(kind), grid,
               plan.size(), job.tasks_size());
  v1::Job out = job;
  jobs_[id] = std::move(record);
  while (static_cast<int>(jobs_.size()) > options_.max_jobs_kept &&
         jobs_.begin()->second.get() != active_) {
    std::error_code ignored;  // a log never written (or already gone) is not an error
    fs::remove(EventLogPath(jobs_.begin()->second->job.name()), ignored);
    jobs_.erase(jobs_.begin());
  }
  changed_.notify_all();
  return out;
}

void TeamControl::Append(JobRecord& record, v1::JobEvent event) {
  event.set_job(record.job.name());
  event.set_sequence(static_cast<int64_t>(record.events.size()) + 1);
  Stamp(event.mutable_time());
  event.set_construction_grid(team_->construction().ToText());
  record.events.push_back(std::move(event));
  changed_.notify_all();
}

void TeamControl::OnEvent(const robots::TeamEvent& e) {
  if (!active_) return;  // manual commands: recorded by their session instead
  JobRecord& record = *active_;
  v1::Job& job = record.job;
  v1::JobEvent event;
  event.set_sim_time_s(e.time - record.start_time);
  auto task_update = [&](v1::Task::State state) {
    if (e.task < 0 || e.task >= job.tasks_size()) return;
    v1::Task* task = job.mutable_tasks(e.task);
    task->set_state(state);
    if (e.robot >= 0) task->set_robot(RobotResource(e.robot));
    if (e.block_id >= 0) task->set_block_id(e.block_id);
    if (state == v1::Task::RUNNING) task->set_start_time_s(e.time - record.start_time);
    if (state != v1::Task::RUNNING && state != v1::Task::QUEUED) {
      task->set_end_time_s(e.time - record.start_time);
    }
    if (!e.message.empty() && state == v1::Task::FAILED) task->set_error(e.message);
    *event.mutable_task() = *task;
  };
  auto block = [&](v1::BlockEvent::Kind kind) {
    v1::BlockEvent* b = event.mutable_block();
    b->set_kind(kind);
    b->set_block_id(e.block_id);
    b->set_robot(RobotResource(e.robot));
    if (e.step >= 0) convert::ActionToProto(spec_, e.action, b->mutable_action());
  };
  switch (e.kind) {
    case robots::EventKind::kRunStarted:
      job.set_state(v1::Job::RUNNING);
      event.set_job_state(v1::Job::RUNNING);
      break;
    case robots::EventKind::kTaskStarted: task_update(v1::Task::RUNNING); break;
    case robots::EventKind::kTaskFinished: task_update(v1::Task::DONE); break;
    case robots::EventKind::kTaskFailed: task_update(v1::Task::FAILED); break;
    case robots::EventKind::kTaskCancelled: task_update(v1::Task::CANCELLED); break;
    case robots::EventKind::kTaskReassigned: task_update(v1::Task::QUEUED); break;
    case robots::EventKind::kRobotPose:
      if (e.robot == robots::kArmRobot) return;  // the arm does not move on the table
      event.mutable_robot_pose()->set_robot(RobotResource(e.robot));
      PoseToProto(e.pose, event.mutable_robot_pose()->mutable_pose());
      break;
    case robots::EventKind::kBlockPicked: block(v1::BlockEvent::PICKED); break;
    case robots::EventKind::kBlockDelivered: block(v1::BlockEvent::DELIVERED); break;
    case robots::EventKind::kBlockPlaced: block(v1::BlockEvent::PLACED); break;
    case robots::EventKind::kRobotFault:
    case robots::EventKind::kError:
    case robots::EventKind::kEmergencyStop:
      event.set_error((e.robot >= 0 ? RobotResource(e.robot) + ": " : std::string()) + e.message);
      break;
    case robots::EventKind::kPaused:
      job.set_state(v1::Job::PAUSED);
      event.set_job_state(v1::Job::PAUSED);
      break;
    case robots::EventKind::kResumed:
      job.set_state(v1::Job::RUNNING);
      event.set_job_state(v1::Job::RUNNING);
      break;
    case robots::EventKind::kMaterialWait:
    case robots::EventKind::kMaterialWaitOver:
    case robots::EventKind::kRestocked: {
      v1::MaterialEvent* m = event.mutable_material();
      m->set_kind(e.kind == robots::EventKind::kMaterialWait       ? v1::MaterialEvent::WAITING
                  : e.kind == robots::EventKind::kMaterialWaitOver ? v1::MaterialEvent::WAIT_OVER
                                                                   : v1::MaterialEvent::RESTOCKED);
      CountsToProto(spec_, e.counts, m->mutable_blocks());
      m->set_message(e.message);
      job.set_waiting_for(team_->Snapshot().material_wait);
      break;
    }
    case robots::EventKind::kRunFinished: {
      const robots::RunReport& r = team_->report();
      const v1::Job::State state = JobStateOf(r.state);
      job.set_state(state);
      job.clear_waiting_for();
      if (state != v1::Job::SUCCEEDED) job.set_error(r.message);
      Stamp(job.mutable_end_time());
      v1::ExecutionReport* report = job.mutable_report();
      report->set_makespan_s(r.makespan);
      report->set_arm_idle_s(r.arm_idle);
      // The bound is the whole structure's: beside a partial build it would mislead.
      if (state == v1::Job::SUCCEEDED) report->set_makespan_lower_bound_s(r.estimate.lower_bound);
      report->set_reassigned_tasks(r.reassigned_tasks);
      report->set_placed(r.placed);
      report->set_total(r.total);
      job.set_construction_grid(team_->construction().ToText());
      event.set_job_state(state);
      Append(record, std::move(event));
      ArchiveEvents(record);
      if (state == v1::Job::SUCCEEDED) {
        spdlog::info("{} {}: {} (makespan {:.1f} s simulated, lower bound {:.1f} s)", job.name(),
                     v1::Job::State_Name(state), r.message, r.makespan, r.estimate.lower_bound);
      } else {
        spdlog::info("{} {}: {} (placed {} of {} blocks in {:.1f} s simulated)", job.name(),
                     v1::Job::State_Name(state), r.message, r.placed, r.total, r.makespan);
      }
      active_ = nullptr;
      return;
    }
  }
  Append(record, std::move(event));
}

TeamControl::JobRecord* TeamControl::FindJob(const std::string& name) {
  StatusOr<int64_t> id = convert::ParseName(name, kJobs);
  if (!id.ok()) return nullptr;
  auto it = jobs_.find(*id);
  return it == jobs_.end() ? nullptr : it->second.get();
}
const TeamControl::JobRecord* TeamControl::FindJob(const std::string& name) const {
  return const_cast<TeamControl*>(this)->FindJob(name);
}

fs::path TeamControl::EventLogPath(const std::string& job) const {
  return fs::path(options_.data_dir) / "jobs" /
         (std::to_string(convert::ParseName(job, kJobs).value()) + ".events");
}

void TeamControl::ArchiveEvents(JobRecord& record) {
  if (Status s = server::WriteRecordsAtomically(EventLogPath(record.job.name()), record.events);
      !s.ok()) {
    spdlog::error("{}: its event log stays in memory: {}", record.job.name(), s.ToString());
    return;
  }
  std::vector<v1::JobEvent>().swap(record.events);
  record.events_in_file = true;
}

void TeamControl::RefreshJob(JobRecord& record) const {
  if (&record == active_) record.job.set_construction_grid(team_->construction().ToText());
}

StatusOr<TeamControl::JobRecord*> TeamControl::LookUpJob(const std::string& name) const {
  RT_RETURN_IF_ERROR(convert::ParseName(name, kJobs).status().WithContext("name"));
  JobRecord* record = const_cast<TeamControl*>(this)->FindJob(name);
  if (!record) return Status::NotFound(name + " does not exist");
  return record;
}

StatusOr<v1::Job> TeamControl::GetJob(const std::string& name) const {
  std::lock_guard lock(mu_);
  StatusOr<JobRecord*> found = LookUpJob(name);
  if (!found.ok()) return found.status();
  JobRecord* record = *found;
  RefreshJob(*record);
  return record->job;
}

std::vector<v1::Job> TeamControl::ListJobs(int64_t after, int limit, int64_t* next) const {
  std::lock_guard lock(mu_);
  std::vector<v1::Job> out;
  *next = 0;
  for (auto it = jobs_.rbegin(); it != jobs_.rend(); ++it) {
    if (after > 0 && it->first >= after) continue;
    if (static_cast<int>(out.size()) == limit) {
      *next = convert::ParseName(out.back().name(), kJobs).value();
      break;
    }
    RefreshJob(*it->second);
    v1::Job job = it->second->job;
    job.clear_tasks();  // listings stay small; GetJob has them
    out.push_back(std::move(job));
  }
  return out;
}

StatusOr<bool> TeamControl::WaitForEvents(const std::string& name, int64_t after,
                                          std::vector<v1::JobEvent>* events,
                                          std::chrono::steady_clock::time_point deadline) const {
  std::unique_lock lock(mu_);
  events->clear();
  while (true) {
    const JobRecord* record = FindJob(name);
    if (!record) return false;
    if (record->events_in_file) {
      // An ended job: its log no longer changes, so it is read without the lock.
      const fs::path path = EventLogPath(name);
      lock.unlock();
      StatusOr<std::vector<v1::JobEvent>> log = server::ReadRecords<v1::JobEvent>(path);
      if (log.status().code() == StatusCode::kNotFound) return false;  // dropped meanwhile
      if (!log.ok()) return log.status();
      for (v1::JobEvent& e : *log) {
        if (e.sequence() > after) events->push_back(std::move(e));
      }
      return false;
    }
    const auto& log = record->events;
    if (static_cast<int64_t>(log.size()) > after) {
      events->assign(log.begin() + std::max<int64_t>(after, 0), log.end());
      return true;
    }
    if (Ended(record->job.state()) || shutdown_) return false;
    if (changed_.wait_until(lock, deadline) == std::cv_status::timeout) return true;
  }
}

StatusOr<v1::Job> TeamControl::Cancel(const std::string& name) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};
  StatusOr<JobRecord*> found = LookUpJob(name);
  if (!found.ok()) return found.status();
  JobRecord* record = *found;
  if (record == active_) team_->Cancel();  // synchronous: the job has ended when it returns
  RefreshJob(*record);
  return record->job;
}

StatusOr<v1::Job> TeamControl::CommandActiveJob(const std::string& name, const char* must_be,
                                                void (robots::TeamExecutor::*command)()) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};
  StatusOr<JobRecord*> found = LookUpJob(name);
  if (!found.ok()) return found.status();
  JobRecord* record = *found;
  if (record != active_) {
    return Status::FailedPrecondition(name + " is " + v1::Job::State_Name(record->job.state()) +
                                      ", not " + must_be);
  }
  (team_.get()->*command)();  // synchronous: its event has updated the job
  return record->job;
}

StatusOr<v1::Job> TeamControl::Pause(const std::string& name) {
  return CommandActiveJob(name, "running", &robots::TeamExecutor::Pause);
}

StatusOr<v1::Job> TeamControl::Resume(const std::string& name) {
  return CommandActiveJob(name, "paused", &robots::TeamExecutor::Resume);
}

// ---- The team.

void TeamControl::FillStatus(v1::TeamStatus* out) const {
  const robots::TeamStatus st = team_->Snapshot();
  for (int r = 0; r < robots::kRobotCount; ++r) {
    const robots::RobotStatus& rs = st.robots[static_cast<size_t>(r)];
    v1::Robot* robot = out->add_robots();
    robot->set_name(RobotResource(r));
    robot->set_kind(v1::Robot::MOBILE);
    PoseToProto(rs.pose, robot->mutable_pose());
    switch (rs.state) {
      case robots::RobotState::kIdle: robot->set_state(v1::Robot::IDLE); break;
      case robots::RobotState::kBusy: robot->set_state(v1::Robot::BUSY); break;
      case robots::RobotState::kStopped: robot->set_state(v1::Robot::STOPPED); break;
      case robots::RobotState::kFault: robot->set_state(v1::Robot::FAULT); break;
    }
    if (rs.task >= 0 && active_) {
      robot->set_current_task(active_->job.name() + "/tasks/" + std::to_string(rs.task));
    }
    robot->set_battery(rs.battery);
  }
  v1::Robot* arm = out->add_robots();
  arm->set_name(RobotResource(robots::kArmRobot));
  arm->set_kind(v1::Robot::ARM);
  PoseToProto(robots::Pose2{robots::kArmBase.x, robots::kArmBase.y, 0}, arm->mutable_pose());
  arm->set_state(team_->estop_latched() ? v1::Robot::STOPPED
                 : st.arm_task >= 0     ? v1::Robot::BUSY
                                        : v1::Robot::IDLE);
  if (st.arm_task >= 0 && active_) {
    arm->set_current_task(active_->job.name() + "/tasks/" + std::to_string(st.arm_task));
  }
  arm->set_battery(1.0);  // mains-powered
  for (double q : st.arm_joints_deg) arm->add_joint_deg(q);
  *out->mutable_map() = map_state_;
  out->set_construction_grid(st.construction.ToText());
  out->set_emergency_stopped(st.estop_latched);
  if (active_) out->set_active_job(active_->job.name());
  v1::MaterialStatus* m = out->mutable_material();
  CountsToProto(spec_, st.material_available, m->mutable_available(), /*zeros=*/true);
  m->set_free_places(st.material_free_places);
  CountsToProto(spec_, st.material_shortfall, m->mutable_shortfall());
  m->set_waiting_for(st.material_wait);
  m->set_supply(st.supply == robots::SupplyMode::kAutomatic ? v1::MaterialStatus::AUTOMATIC
                                                             : v1::MaterialStatus::OPERATOR);
}

std::shared_ptr<const v1::TeamStatus> TeamControl::PublishStatus() {
  auto status = std::make_shared<v1::TeamStatus>();
  FillStatus(status.get());
  std::lock_guard lock(status_mu_);
  status_ = status;
  return status;
}

v1::TeamStatus TeamControl::GetStatus() const {
  std::shared_ptr<const v1::TeamStatus> status;
  {
    std::lock_guard lock(status_mu_);
    status = status_;
  }
  return *status;  // copied outside every lock
}

StatusOr<v1::CameraFrame> TeamControl::CameraFrame(bool annotate) const {
  robots::TeamStatus truth;
  {
    std::lock_guard lock(mu_);
    truth = team_->Snapshot();
  }
  std::lock_guard camera(map_mu_);
  return map_->Frame(truth, annotate);
}

v1::TeamStatus TeamControl::EmergencyStop(const std::string& reason) {
  std::lock_guard lock(mu_);
  spdlog::warn("EMERGENCY STOP{}{}", reason.empty() ? "" : ": ", reason);
  team_->EmergencyStop();
  return *PublishStatus();
}

v1::TeamStatus TeamControl::ClearEmergencyStop() {
  std::lock_guard lock(mu_);
  team_->ClearEmergencyStop();
  spdlog::info("emergency stop cleared");
  return *PublishStatus();
}

StatusOr<v1::TeamStatus> TeamControl::ResetWorkspace(const v1::ResetWorkspaceRequest& request) {
  std::unique_lock lock(mu_);
  if (active_) {
    return Status::FailedPrecondition("ResetWorkspace: " + active_->job.name() +
                                      " is running (cancel it first)");
  }
  if (!active_session_.empty()) {
    return Status::FailedPrecondition("ResetWorkspace: manual session " + active_session_ +
                                      " is active (end it first)");
  }
  if (team_->estop_latched()) {
    return Status::FailedPrecondition(
        "ResetWorkspace: the emergency stop is latched; clear it first (ClearEmergencyStop); "
        "nothing was reset");
  }
  const uint64_t seed = request.seed() ? request.seed() : options_.layout_seed;
  if (!request.material().empty()) {
    std::vector<int> counts(spec_.type_count(), 0);
    for (const auto& [name, count] : request.material()) {
      std::optional<int> type = spec_.BlockByName(name);
      if (!type) return Status::InvalidArgument("material: unknown block type \"" + name + "\"");
      if (count < 0) return Status::InvalidArgument("material: " + name + ": negative count");
      counts[static_cast<size_t>(*type)] = count;
    }
    robots::TeamConfig config = team_->config();  // its supply and timing stay
    config.seed = seed;
    config.block_counts = counts;
    config.spec = &spec_;
    StatusOr<std::unique_ptr<robots::TeamExecutor>> fresh = robots::TeamExecutor::Create(config);
    if (!fresh.ok()) return fresh.status().WithContext("material");
    team_ = std::move(*fresh);
    team_->SetEventSink([this](const robots::TeamEvent& e) { OnEvent(e); });
  } else {
    RT_RETURN_IF_ERROR(team_->Reset(seed));
  }
  RefreshMap(lock, /*supersede=*/true);
  return *PublishStatus();
}

StatusOr<v1::TeamStatus> TeamControl::Restock(const v1::RestockRequest& request) {
  if (request.material().empty()) return Status::InvalidArgument("material: required");
  std::vector<int> counts(static_cast<size_t>(spec_.type_count()), 0);
  for (const auto& [name, count] : request.material()) {
    std::optional<int> type = spec_.BlockByName(name);
    if (!type) return Status::InvalidArgument("material: unknown block type \"" + name + "\"");
    if (count < 0) {
      return Status::InvalidArgument("material: " + name + ": count " + std::to_string(count) +
                                     " is negative");
    }
    counts[static_cast<size_t>(*type)] = count;
  }
  std::unique_lock lock(mu_);
  if (team_->estop_latched()) {
    return Status::FailedPrecondition(
        "Restock: the emergency stop is latched; clear it first (ClearEmergencyStop); nothing "
        "was restocked");
  }
  if (Status s = team_->Restock(counts); !s.ok()) {
    // The executor names its vector "counts"; here the field is the request's material.
    std::string m = s.message();
    if (m.rfind("counts: ", 0) == 0) m = m.substr(8);
    return Status(s.code(), "material: " + m);
  }
  spdlog::info("material area restocked by an operator");
  RefreshMap(lock, /*supersede=*/true);
  return *PublishStatus();
}

StatusOr<v1::TeamStatus> TeamControl::InjectFault(const v1::InjectFaultRequest& request) {
  StatusOr<int> robot = ParseMobileRobot(request.robot());
  if (!robot.ok()) return robot.status();
  if (request.clear()) {
    return Status::Unimplemented("clearing one robot's fault: use ResetWorkspace, which "
                                 "brings every robot home healthy");
  }
  std::lock_guard lock(mu_);
  RT_RETURN_IF_ERROR(team_->InjectFault(*robot, request.when() == v1::InjectFaultRequest::NEXT_TASK
                                                    ? robots::FaultTiming::kAtNextTask
                                                    : robots::FaultTiming::kNow));
  spdlog::warn("fault injected into {}", request.robot());
  return *PublishStatus();
}

// ---- Manual sessions.

v1::ManualSession* TeamControl::FindSession(const std::string& name) {
  StatusOr<int64_t> id = convert::ParseName(name, kSessions);
  if (!id.ok()) return nullptr;
  auto it = sessions_.find(*id);
  return it == sessions_.end() ? nullptr : &it->second;
}

void TeamControl::PersistSession(const v1::ManualSession& session) const {
  StatusOr<int64_t> id = convert::ParseName(session.name(), kSessions);
  const fs::path path = fs::path(options_.data_dir) / "sessions" /
                        (std::to_string(id.ok() ? *id : 0) + ".binpb");
  if (Status s = server::WriteFileAtomically(path, session.SerializeAsString()); !s.ok()) {
    spdlog::error("{}: cannot persist the session: {}", session.name(), s.ToString());
  }
}

StatusOr<std::string> TeamControl::Submit(const v1::ManualSession& session) {
  v1::SubmitDemonstrationRequest submit;
  v1::Demonstration* demo = submit.mutable_demonstration();
  demo->set_grid(session.grid());
  demo->set_demonstrator(session.demonstrator());
  demo->set_source(v1::AR_TABLET);
  *demo->mutable_actions() = session.actions();
  // A retry stores it once; the creation time keeps sessions of different gateways (or data
  // directories) that share a number apart.
  submit.set_client_request_id("gateway:" + session.name() + ":" +
                               std::to_string(convert::TimestampToMillis(session.create_time())) +
                               ":" + session.demonstrator());
  return store_->Submit(submit);
}

StatusOr<v1::ManualSession> TeamControl::StartManualSession(
    const v1::StartManualSessionRequest& request) {
  if (request.demonstrator().empty()) return Status::InvalidArgument("demonstrator: required");
  StatusOr<Structure> target = Structure::ParseValid(spec_, request.grid());
  if (!target.ok()) return target.status().WithContext("grid");
  std::lock_guard lock(mu_);
  RT_RETURN_IF_ERROR(CheckCanStart("StartManualSession"));
  v1::ManualSession session;
  session.set_name(convert::MakeName(kSessions, next_session_));
  session.set_grid(target->ToText());
  session.set_demonstrator(request.demonstrator());
  session.set_state(v1::ManualSession::ACTIVE);
  session.set_construction_grid(team_->construction().ToText());
  Stamp(session.mutable_create_time());
  sessions_[next_session_++] = session;
  active_session_ = session.name();
  PersistSession(session);
  spdlog::info("{}: {} builds {}", session.name(), session.demonstrator(), session.grid());
  return session;
}

StatusOr<v1::ManualSession> TeamControl::SendManualCommand(
    const v1::SendManualCommandRequest& request) {
  RT_RETURN_IF_ERROR(convert::ParseName(request.session(), kSessions).status().WithContext("session"));
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};  // a fetch that failed part-way has moved a robot
  v1::ManualSession* session = FindSession(request.session());
  if (!session) return Status::NotFound(request.session() + " does not exist");
  if (session->state() != v1::ManualSession::ACTIVE || active_session_ != session->name()) {
    return Status::FailedPrecondition(request.session() + " is " +
                                      v1::ManualSession::State_Name(session->state()) +
                                      ", not active");
  }
  if (team_->estop_latched()) {
    return Status::FailedPrecondition("the emergency stop is latched (ClearEmergencyStop first)");
  }
  StatusOr<Structure> target = Structure::ParseValid(spec_, session->grid());
  if (!target.ok()) return target.status();
  State state(*target);
  for (const v1::Action& a : session->actions()) {
    StatusOr<Action> action = convert::ActionFromProto(spec_, a);
    if (action.ok()) state.ApplyUnchecked(spec_.ActionId(*action));
  }
  if (request.has_fetch()) {
    std::optional<int> type = spec_.BlockByName(request.fetch().block());
    if (!type) {
      return Status::InvalidArgument("fetch.block: unknown block type \"" +
                                     request.fetch().block() + "\"");
    }
    int robot = 0;
    if (!request.fetch().robot().empty()) {
      StatusOr<int> parsed = ParseMobileRobot(request.fetch().robot());
      if (!parsed.ok()) return parsed.status().WithContext("fetch");
      robot = *parsed;
    } else {
      // The gateway chooses: the first robot that has not failed.
      const robots::TeamStatus st = team_->Snapshot();
      while (robot + 1 < robots::kRobotCount &&
             st.robots[static_cast<size_t>(robot)].state == robots::RobotState::kFault) {
        ++robot;
      }
    }
    StatusOr<int> block = team_->ManualFetch(robot, *type);
    if (!block.ok()) return block.status().WithContext("fetch");
    session->set_last_message(RobotResource(robot) + " brought " + request.fetch().block() +
                              " block " + std::to_string(*block) + " to the unloading area");
  } else if (request.has_place()) {
    const Cell cell{request.place().level(), request.place().row(), request.place().col()};
    if (!spec_.Contains(cell)) {
      return Status::InvalidArgument("place: " + DescribeCell(cell) + " is outside the " +
                                     spec_.ToString() + " workspace");
    }
    // The block the arm takes: the one that has waited longest in the unloading area.
    const robots::BlockState* waiting = nullptr;
    const robots::TeamStatus st = team_->Snapshot();
    for (const robots::BlockState& b : st.blocks) {
      if (b.area == robots::BlockArea::kUnloading && (!waiting || b.drop_seq < waiting->drop_seq)) {
        waiting = &b;
      }
    }
    if (!waiting) {
      return Status::FailedPrecondition("place: no block is waiting in the unloading area "
                                        "(fetch one first)");
    }
    const Action action{cell, waiting->type};
    RT_RETURN_IF_ERROR(state.Check(action).WithContext("place"));
    RT_RETURN_IF_ERROR(team_->ManualPlace(cell, waiting->id).WithContext("place"));
    state.ApplyUnchecked(spec_.ActionId(action));
    convert::ActionToProto(spec_, action, session->add_actions());
    session->set_last_message("placed " + spec_.Describe(action));
  } else {
    return Status::InvalidArgument("command: give fetch or place");
  }
  session->set_construction_grid(team_->construction().ToText());
  if (state.IsComplete()) {
    StatusOr<std::string> stored = Submit(*session);
    if (stored.ok()) {
      session->set_state(v1::ManualSession::SUBMITTED);
      session->set_demonstration(*stored);
      session->set_last_message(session->last_message() + "; the structure is complete and was "
                                "stored as " + *stored);
      active_session_.clear();
      spdlog::info("{}: complete, stored as {}", session->name(), *stored);
    } else {
      session->set_last_message(session->last_message() +
                                "; the structure is complete but the store refused it (" +
                                stored.status().ToString() +
                                "); EndManualSession retries the submission");
      spdlog::error("{}: {}", session->name(), stored.status().ToString());
    }
  }
  PersistSession(*session);
  return *session;
}

StatusOr<v1::ManualSession> TeamControl::GetManualSession(const std::string& name) const {
  RT_RETURN_IF_ERROR(convert::ParseName(name, kSessions).status().WithContext("name"));
  std::lock_guard lock(mu_);
  const v1::ManualSession* session = const_cast<TeamControl*>(this)->FindSession(name);
  if (!session) return Status::NotFound(name + " does not exist");
  return *session;
}

std::vector<v1::ManualSession> TeamControl::ListManualSessions(int64_t after, int limit,
                                                               int64_t* next) const {
  std::lock_guard lock(mu_);
  std::vector<v1::ManualSession> out;
  *next = 0;
  for (auto it = sessions_.rbegin(); it != sessions_.rend(); ++it) {
    if (after > 0 && it->first >= after) continue;
    if (static_cast<int>(out.size()) == limit) {
      *next = convert::ParseName(out.back().name(), kSessions).value();
      break;
    }
    out.push_back(it->second);
  }
  return out;
}

StatusOr<v1::ManualSession> TeamControl::EndManualSession(const std::string& name) {
  RT_RETURN_IF_ERROR(convert::ParseName(name, kSessions).status().WithContext("name"));
  std::lock_guard lock(mu_);
  v1::ManualSession* session = FindSession(name);
  if (!session) return Status::NotFound(name + " does not exist");
  if (session->state() != v1::ManualSession::ACTIVE) return *session;
  StatusOr<Structure> target = Structure::ParseValid(spec_, session->grid());
  const bool complete =
      target.ok() && session->actions_size() == target->block_count();
  if (complete) {
    StatusOr<std::string> stored = Submit(*session);
    if (!stored.ok()) return stored.status().WithContext("submitting " + name);
    session->set_state(v1::ManualSession::SUBMITTED);
    session->set_demonstration(*stored);
  } else {
    session->set_state(v1::ManualSession::DRAFT);
    session->set_last_message("ended unfinished after " + std::to_string(session->actions_size()) +
                              " placements; kept as a draft, not submitted");
  }
  if (active_session_ == name) active_session_.clear();
  PersistSession(*session);
  return *session;
}

}  // namespace robotteam::gateway
