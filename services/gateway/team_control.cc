#include "services/gateway/team_control.h"

#include <spdlog/spdlog.h>

#include "services/common/convert.h"
#include "services/gateway/event_mapping.h"

namespace robotteam::gateway {
namespace {

constexpr auto kMapPeriod = std::chrono::milliseconds(200);
constexpr double kMaxTicksPerStep = 4;

// The map from the simulation's own state: what a perfect camera would see.
class TruthMap final : public MapSource {
 public:
  void Update(const robots::TeamStatus& truth, v1::WorkspaceMap* map) override {
    map->clear_blocks();
    for (const robots::BlockState& b : truth.blocks) {
      BlockToProto(truth.construction.spec(), b, map->add_blocks());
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
      map_(map),
      spec_(team_->construction().spec()),
      jobs_(options_.data_dir, options_.max_jobs_kept),
      sessions_(options_.data_dir, spec_, store) {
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
  RT_RETURN_IF_ERROR(sessions_.Open());
  RT_RETURN_IF_ERROR(jobs_.Open());
  std::unique_lock lock(mu_);
  RefreshMap(lock, /*supersede=*/true);
  pacer_ = std::thread([this] { PacingLoop(); });
  return Status::Ok();
}

void TeamControl::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) return;
    shutdown_ = true;
    if (!active_.empty()) team_->Cancel();  // ends the job CANCELLED through its events
    PublishStatus();
  }
  jobs_.Shutdown();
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
    if ((!active_.empty() && team_->run_state() == robots::RunState::kRunning) || team_->homing()) {
      team_->Step(options_.speed * wall);
      if (!active_.empty() && team_->time() - active_start_ > options_.max_job_seconds) {
        spdlog::warn("{}: over its time budget of {} simulated seconds; cancelling", active_,
                     options_.max_job_seconds);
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
  if (!active_.empty()) {
    return Status::FailedPrecondition(std::string(what) + ": " + active_ +
                                      " is running; the team runs one job at a time");
  }
  if (!sessions_.active().empty()) {
    return Status::FailedPrecondition(std::string(what) + ": manual session " + sessions_.active() +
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
    if (auto found = jobs_.FindByRequestId(request.client_request_id())) return *found;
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
  StatusOr<std::vector<Action>> actions = convert::PlanActions(spec_, *plan);
  if (!actions.ok()) return actions.status().WithContext("the predictor's plan");
  return StartJob(v1::Job::BUILD, structure->ToText(), *actions, *plan, request.client_request_id());
}

StatusOr<v1::Job> TeamControl::ExecutePlan(const v1::ExecutePlanRequest& request) {
  {
    std::lock_guard lock(mu_);
    if (auto found = jobs_.FindByRequestId(request.client_request_id())) return *found;
  }
  StatusOr<convert::CheckedPlan> plan = convert::CheckPlan(spec_, request.plan());
  if (!plan.ok()) return plan.status();
  return StartJob(v1::Job::EXECUTE_PLAN, plan->structure.ToText(), plan->actions, request.plan(),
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
  v1::Job job;
  job.set_name(jobs_.NextName());
  job.set_kind(kind);
  job.set_state(v1::Job::QUEUED);
  job.set_grid(grid);
  *job.mutable_plan() = plan_proto;
  job.mutable_plan()->set_grid(grid);
  job.set_client_request_id(client_request_id);
  Stamp(job.mutable_create_time());
  RT_RETURN_IF_ERROR(jobs_.Add(job));
  active_ = job.name();
  active_start_ = team_->time();
  // StartPlan checks the plan and the material before anything moves; its first event
  // (RUN_STARTED) already lands in this job's log.
  if (Status started = team_->StartPlan(plan); !started.ok()) {
    jobs_.Discard(active_);
    active_.clear();
    return started;
  }
  jobs_.Update(job.name(), [&](v1::Job& j) {
    TasksToProto(spec_, team_->tasks(), &j);
    job = j;
  });
  spdlog::info("{}: {} of {} ({} steps, {} tasks)", job.name(), v1::Job::Kind_Name(kind), grid,
               plan.size(), job.tasks_size());
  jobs_.DropOldest(/*active=*/job.name());
  return job;
}

void TeamControl::OnEvent(const robots::TeamEvent& e) {
  if (active_.empty()) return;  // manual commands: recorded by their session instead
  v1::JobEvent event;
  bool logged = false;
  v1::Job::State state = v1::Job::STATE_UNSPECIFIED;
  jobs_.Update(active_, [&](v1::Job& job) {
    logged = MapTeamEvent(e, *team_, active_start_, &job, &event);
    state = job.state();
  });
  if (!logged) return;
  jobs_.Append(active_, std::move(event), team_->construction().ToText());
  if (e.kind != robots::EventKind::kRunFinished) return;
  jobs_.End(active_);
  const robots::RunReport& r = team_->report();
  if (state == v1::Job::SUCCEEDED) {
    spdlog::info("{} {}: {} (makespan {:.1f} s simulated, lower bound {:.1f} s)", active_,
                 v1::Job::State_Name(state), r.message, r.makespan, r.estimate.lower_bound);
  } else {
    spdlog::info("{} {}: {} (placed {} of {} blocks in {:.1f} s simulated)", active_,
                 v1::Job::State_Name(state), r.message, r.placed, r.total, r.makespan);
  }
  active_.clear();
}

void TeamControl::RefreshActiveJob() const {
  if (active_.empty()) return;
  jobs_.Update(active_,
               [&](v1::Job& job) { job.set_construction_grid(team_->construction().ToText()); });
}

StatusOr<v1::Job> TeamControl::GetJob(const std::string& name) const {
  std::lock_guard lock(mu_);
  RefreshActiveJob();
  return jobs_.Get(name);
}

std::vector<v1::Job> TeamControl::ListJobs(int64_t after, int limit, int64_t* next) const {
  std::lock_guard lock(mu_);
  RefreshActiveJob();
  return jobs_.List(after, limit, next);
}

StatusOr<bool> TeamControl::WaitForEvents(const std::string& name, int64_t after,
                                          std::vector<v1::JobEvent>* events,
                                          std::chrono::steady_clock::time_point deadline) const {
  return jobs_.WaitForEvents(name, after, events, deadline);
}

StatusOr<v1::Job> TeamControl::Cancel(const std::string& name) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};
  StatusOr<v1::Job> job = jobs_.Get(name);
  if (!job.ok()) return job.status();
  if (job->name() == active_) team_->Cancel();  // synchronous: the job has ended when it returns
  RefreshActiveJob();
  return jobs_.Get(job->name());
}

StatusOr<v1::Job> TeamControl::CommandActiveJob(const std::string& name, const char* must_be,
                                                void (robots::TeamExecutor::*command)()) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};
  StatusOr<v1::Job> job = jobs_.Get(name);
  if (!job.ok()) return job.status();
  if (job->name() != active_) {
    return Status::FailedPrecondition(name + " is " + v1::Job::State_Name(job->state()) +
                                      ", not " + must_be);
  }
  (team_.get()->*command)();  // synchronous: its event has updated the job
  return jobs_.Get(job->name());
}

StatusOr<v1::Job> TeamControl::Pause(const std::string& name) {
  return CommandActiveJob(name, "running", &robots::TeamExecutor::Pause);
}

StatusOr<v1::Job> TeamControl::Resume(const std::string& name) {
  return CommandActiveJob(name, "paused", &robots::TeamExecutor::Resume);
}

// ---- The team.

void TeamControl::FillStatus(v1::TeamStatus* out) const {
  TeamStatusToProto(team_->Snapshot(), active_, map_state_, out);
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
  if (!active_.empty()) {
    return Status::FailedPrecondition("ResetWorkspace: " + active_ +
                                      " is running (cancel it first)");
  }
  if (!sessions_.active().empty()) {
    return Status::FailedPrecondition("ResetWorkspace: manual session " + sessions_.active() +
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
    const Status s = team_->Reset(seed, counts);
    if (s.code() == StatusCode::kInvalidArgument) return s.WithContext("material");
    RT_RETURN_IF_ERROR(s);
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

StatusOr<v1::ManualSession> TeamControl::StartManualSession(
    const v1::StartManualSessionRequest& request) {
  StatusOr<Structure> target = sessions_.Target(request);
  if (!target.ok()) return target.status();
  std::lock_guard lock(mu_);
  RT_RETURN_IF_ERROR(CheckCanStart("StartManualSession"));
  return sessions_.Start(*target, request.demonstrator(), *team_);
}

StatusOr<v1::ManualSession> TeamControl::SendManualCommand(
    const v1::SendManualCommandRequest& request) {
  std::lock_guard lock(mu_);
  const PublishAtExit publish{this};  // a fetch that failed part-way has moved a robot
  return sessions_.Command(request, *team_);
}

StatusOr<v1::ManualSession> TeamControl::GetManualSession(const std::string& name) const {
  return sessions_.Get(name);
}

std::vector<v1::ManualSession> TeamControl::ListManualSessions(int64_t after, int limit,
                                                               int64_t* next) const {
  return sessions_.List(after, limit, next);
}

StatusOr<v1::ManualSession> TeamControl::EndManualSession(const std::string& name) {
  std::lock_guard lock(mu_);
  return sessions_.End(name);
}

}  // namespace robotteam::gateway
