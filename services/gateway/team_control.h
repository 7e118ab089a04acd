// The robot gateway's coordinator: the robot team (core/robots' TeamExecutor), the jobs it runs
// (job_log.h: their records and event logs), manual (AR tablet) sessions (manual_sessions.h) and
// the workspace map, with the pacing thread that runs simulated time. The team's events become
// the jobs' events through event_mapping.h. The gRPC service is a thin edge over this class.
//
//   TeamControl team(options, std::move(executor), &planner, &store);
//   team.Start();                                  // the pacing thread: simulated time runs
//   StatusOr<v1::Job> job = team.Build(request);   // plans (predictor), checks, starts
//   team.WaitForEvents(job->name(), /*after=*/0, &events, deadline);
//
// Jobs run one at a time: Build and ExecutePlan are refused (FAILED_PRECONDITION) while a job
// is running or paused, while the emergency stop is latched, or while the construction area
// holds blocks (ResetWorkspace first), and every check (structure, plan, material, predictor)
// happens before anything moves. A structure needing more of a type than the material area
// holds is no error: the job waits for material (Job.waiting_for, MaterialEvent) while the
// executor's supply (automatic in the simulation) or an operator's Restock refills the area.
// ResetWorkspace and Restock are refused while the emergency stop is latched. Simulated time advances on the pacing thread at
// options.speed times the wall clock, as far as the machine keeps up: one tick advances at most
// four ticks' worth, so on a starved machine the simulation slows down rather than holding the
// state lock through one long step.
//
// Manual sessions command the same team when no job runs (no Build meanwhile). A running job's
// event log is in memory; when the job ends it moves to data_dir/jobs/{id}.events. Job ids start
// again at 1 with each run of the gateway; sessions survive a restart (data_dir/sessions).
//
// Thread-safe: every method may be called from any thread (one mutex serialises the executor;
// the camera has its own, so a frame being localised holds up no other call). GetStatus takes
// neither: it answers from a snapshot published after every pacing step, map update and
// command, so a status poll never waits for a long simulation step or a command in progress,
// and a command's result is in the next GetStatus once the command has returned. Event streams
// (WaitForEvents) and session reads wait on the job log's and the sessions' own locks only.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "core/robots/team.h"
#include "core/status.h"
#include "robotteam/v1/gateway.pb.h"
#include "robotteam/v1/predictor.pb.h"
#include "services/gateway/job_log.h"
#include "services/gateway/manual_sessions.h"

namespace robotteam::gateway {

// Where plans come from (the predictor service in production; a test may give its own).
class PlanSource {
 public:
  virtual ~PlanSource() = default;
  // UNAVAILABLE when the planner cannot be reached; its own errors otherwise.
  virtual StatusOr<v1::Plan> Plan(const v1::PlanRequest& request) = 0;
};

// Produces the workspace map; by default it is read off the simulation's ground truth, and the
// camera localiser replaces it (services/gateway/camera_map.h).
class MapSource {
 public:
  virtual ~MapSource() = default;
  // Called with a snapshot of the simulation's state; fills the map (and may keep the last one
  // when a frame is rejected). TeamControl calls Update and Frame one at a time, but not under
  // its state lock: a camera frame takes long to render and localise, and status calls, job
  // events and commands go on meanwhile.
  virtual void Update(const robots::TeamStatus& truth, v1::WorkspaceMap* map) = 0;
  // The latest frame as PNG, annotated on request; UNIMPLEMENTED without a camera.
  virtual StatusOr<v1::CameraFrame> Frame(const robots::TeamStatus& truth, bool annotate) = 0;
};

struct TeamControlOptions {
  // Simulated seconds per wall-clock second.
  double speed = 10;
  std::chrono::milliseconds tick{20};
  // Manual sessions persist here (sessions/), ended jobs' event logs are kept here (jobs/).
  std::string data_dir = "gateway-data";
  // Ended jobs kept (oldest dropped first, with their event logs).
  int max_jobs_kept = 200;
  uint64_t layout_seed = 1;
  // A job's whole-run time budget in simulated seconds.
  double max_job_seconds = 6 * 3600;
};

class TeamControl {
 public:
  TeamControl(TeamControlOptions options, std::unique_ptr<robots::TeamExecutor> team,
              PlanSource* planner, DemonstrationSink* store, MapSource* map);
  ~TeamControl();

  // Loads the sessions of an earlier run and starts the pacing thread.
  [[nodiscard]] Status Start();
  // Stops the pacing thread; a running job is cancelled (its robots stop where they are).
  void Shutdown();

  [[nodiscard]] StatusOr<v1::Job> Build(const v1::BuildRequest& request);
  [[nodiscard]] StatusOr<v1::Job> ExecutePlan(const v1::ExecutePlanRequest& request);
  [[nodiscard]] StatusOr<v1::Job> GetJob(const std::string& name) const;
  // Newest first; `after` is a job id (0: from the newest).
  std::vector<v1::Job> ListJobs(int64_t after, int limit, int64_t* next) const;
  // Events of `name` with sequence > after, waiting until there is one, the job has ended,
  // `deadline` passes or shutdown. Returns false when nothing more will come; DATA_LOSS naming
  // the file when an ended job's log cannot be read back.
  [[nodiscard]] StatusOr<bool> WaitForEvents(const std::string& name, int64_t after,
                                             std::vector<v1::JobEvent>* events,
                                             std::chrono::steady_clock::time_point deadline) const;
  [[nodiscard]] StatusOr<v1::Job> Cancel(const std::string& name);
  [[nodiscard]] StatusOr<v1::Job> Pause(const std::string& name);
  [[nodiscard]] StatusOr<v1::Job> Resume(const std::string& name);
  v1::TeamStatus EmergencyStop(const std::string& reason);
  v1::TeamStatus ClearEmergencyStop();
  // The team as of the last published snapshot (see above); never waits for the state lock.
  v1::TeamStatus GetStatus() const;
  [[nodiscard]] StatusOr<v1::CameraFrame> CameraFrame(bool annotate) const;
  [[nodiscard]] StatusOr<v1::TeamStatus> ResetWorkspace(const v1::ResetWorkspaceRequest& request);
  // An operator's restock of the material area (TeamExecutor::Restock; also during a job).
  [[nodiscard]] StatusOr<v1::TeamStatus> Restock(const v1::RestockRequest& request);
  [[nodiscard]] StatusOr<v1::TeamStatus> InjectFault(const v1::InjectFaultRequest& request);

  [[nodiscard]] StatusOr<v1::ManualSession> StartManualSession(
      const v1::StartManualSessionRequest& request);
  [[nodiscard]] StatusOr<v1::ManualSession> SendManualCommand(
      const v1::SendManualCommandRequest& request);
  [[nodiscard]] StatusOr<v1::ManualSession> GetManualSession(const std::string& name) const;
  std::vector<v1::ManualSession> ListManualSessions(int64_t after, int limit, int64_t* next) const;
  [[nodiscard]] StatusOr<v1::ManualSession> EndManualSession(const std::string& name);

 private:
  StatusOr<v1::Job> StartJob(v1::Job::Kind kind, const std::string& grid,
                             const std::vector<Action>& plan, const v1::Plan& plan_proto,
                             const std::string& client_request_id);
  Status CheckCanStart(const char* what) const;  // under mu_
  void OnEvent(const robots::TeamEvent& e);      // under mu_ (the executor's sink)
  // The active job's record gets the construction as it is now.
  void RefreshActiveJob() const;                 // under mu_
  void FillStatus(v1::TeamStatus* out) const;    // under mu_
  // Replaces the snapshot GetStatus answers from with the present state; returns it.
  std::shared_ptr<const v1::TeamStatus> PublishStatus();  // under mu_
  // Publishes when it goes out of scope: declared after the lock, it runs while mu_ is held, on
  // every return path of a command (an error part-way may already have moved robots).
  struct PublishAtExit {
    TeamControl* team;
    ~PublishAtExit() { team->PublishStatus(); }
  };
  // Renders a camera frame of the team's present state outside mu_ (`lock`, held on entry and
  // on return) and installs it unless another map was installed meanwhile. With `supersede`,
  // an update already in flight is discarded (the team was just replaced or reset).
  void RefreshMap(std::unique_lock<std::mutex>& lock, bool supersede);
  // Runs `command` on the executor when `name` is the active job; FAILED_PRECONDITION
  // "... is STATE, not <must_be>" otherwise.
  StatusOr<v1::Job> CommandActiveJob(const std::string& name, const char* must_be,
                                     void (robots::TeamExecutor::*command)());
  void PacingLoop();

  const TeamControlOptions options_;
  std::unique_ptr<robots::TeamExecutor> team_;
  PlanSource* planner_;
  MapSource* map_;
  const WorkspaceSpec spec_;  // a value: a replaced executor must not take it along

  mutable std::mutex mu_;
  std::condition_variable changed_;  // wakes the pacer
  // Readers refresh the active job's construction, hence mutable; its lock is taken after mu_.
  mutable JobLog jobs_;
  std::string active_;        // the job the executor runs, if any
  double active_start_ = 0;   // executor time at its start
  ManualSessions sessions_;   // under mu_ but for Get and List
  // Serialises the calls to map_; taken alone or after mu_, never before it.
  mutable std::mutex map_mu_;
  v1::WorkspaceMap map_state_;
  // Counts writes of map_state_ and supersessions, so a slow update cannot undo a newer one.
  uint64_t map_version_ = 0;
  // GetStatus's snapshot; status_mu_ guards only the pointer (held for a copy of it).
  mutable std::mutex status_mu_;
  std::shared_ptr<const v1::TeamStatus> status_;
  bool shutdown_ = false;
  std::thread pacer_;
};

}  // namespace robotteam::gateway
