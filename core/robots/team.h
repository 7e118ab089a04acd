// The robot team: the executor that runs a plan's tasks in fixed time steps on a robot cell
// (cell.h: the drivers of drivers.h and a world model), by default the simulated one.
//
//   StatusOr<std::unique_ptr<TeamExecutor>> team = TeamExecutor::Create(TeamConfig{.seed = 7});
//   (*team)->SetEventSink([](const TeamEvent& e) { std::cout << Describe(e) << "\n"; });
//   Status s = (*team)->StartPlan(plan);   // a short block type is refilled during the build
//   while ((*team)->run_state() == RunState::kRunning) (*team)->Step(0.1);   // sim seconds
//   TeamStatus st = (*team)->Snapshot();   // poses, tasks, batteries, blocks, construction
//
// ## The driver seam
// cell.h: RobotCell, what the executor is given: MobileRobotDriver and ArmDriver (drivers.h),
// what it asks of hardware, and the WorldModel it reads. sim_drivers.h: SimCell, the simulation
// in process (the default); services/robotsim: a cell in another process over gRPC.
//
// ## Parts
// The executor coordinates (plans, time, faults, cancel and stop, status); each step it ticks the
// traffic rule (traffic.h), one fetch sequence per mobile robot (fetch_sequence.h), the arm's
// place sequence (place_sequence.h) and the supply (team_material.cc). Manual mode:
// team_manual.cc.
//
// ## Material
// The material area has places (those of the layout for kMaterialCapacity blocks, or more when
// the layout holds more); a block gripped from a place frees it. A plan may need more blocks of
// a type than the area holds: the run then waits for material ("waiting for 6 CYLINDER":
// TeamStatus::material_wait, a MATERIAL_WAIT event) until the supply fills free places.
// SupplyMode::kAutomatic (the simulated cell) does so itself: a place free for refill_time and
// clear of both robots gets a block of the type the run lacks most, one block per refill_time;
// when no place is free and the area holds blocks the run does not need, it takes one of those
// away first. SupplyMode::kOperator (a real cell) waits for Restock. Refilled blocks lie where a
// layout block lay, so every block keeps its free approach lane. The supply only acts while the
// run lacks a type: a run the area covers behaves exactly as without it.
//
// ## Time and threads
// The executor is deterministic given its seed: it runs in fixed steps of TeamConfig::step
// seconds of simulated time; Step(dt) runs as many whole steps as fit in dt plus any remainder
// carried from earlier calls. A caller paces it against the wall clock by calling Step(factor *
// elapsed_wall_seconds) from one thread. TeamExecutor is NOT thread-safe: a gateway that calls
// it from a worker thread and answers status/cancel requests from others must serialise every
// call (one mutex around the executor). The event sink is called synchronously from inside
// Step/Cancel/EmergencyStop/...; it must not call back into the executor.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/robots/allocation.h"
#include "core/robots/arm.h"
#include "core/robots/cell.h"
#include "core/robots/drivers.h"
#include "core/robots/fetch_sequence.h"
#include "core/robots/geometry.h"
#include "core/robots/navigation.h"
#include "core/robots/place_sequence.h"
#include "core/robots/sim_drivers.h"
#include "core/robots/traffic.h"
#include "core/state.h"
#include "core/status.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::robots {

// ---------------------------------------------------------------------------------------------
// Events.

enum class EventKind {
  kRunStarted,
  kTaskStarted,
  kTaskFinished,
  kTaskFailed,
  kTaskCancelled,
  kTaskReassigned,
  kRobotPose,      // every TeamConfig::pose_period, one per mobile robot and one for the arm
  kBlockPicked,    // a mobile robot gripped a block (robot), or the arm took it (kArmRobot)
  kBlockDelivered, // dropped in an unloading slot
  kBlockPlaced,    // put into its construction cell
  kRobotFault,
  kError,
  kPaused,
  kResumed,
  kEmergencyStop,
  kRunFinished,    // message: "succeeded", or the reason it failed / was cancelled / aborted
  kMaterialWait,   // a robot waits for material ("waiting for 6 CYLINDER"; counts: shortfall)
  kMaterialWaitOver,
  kRestocked,      // blocks added to the material area (counts: per type; message: by whom)
};
const char* EventKindName(EventKind k);

struct TeamEvent {
  EventKind kind = EventKind::kError;
  double time = 0.0;          // simulated seconds since the executor was created / reset
  int task = -1;              // index into the run's task list
  TaskKind task_kind = TaskKind::kFetch;
  int robot = -1;             // 0, 1: mobile robots; kArmRobot: the arm
  int step = -1;              // plan step
  Action action;
  int block_id = -1;
  Pose2 pose;                 // kRobotPose of a mobile robot
  std::array<double, kArmJoints> joints_deg{};  // kRobotPose of the arm
  std::vector<int> counts;    // per block type: kMaterialWait's shortfall, kRestocked's blocks
  std::string message;
};
// One line for logs: "t=12.35 TASK_STARTED task 4 FETCH step 2 mobile-1 block 17 ...".
std::string Describe(const TeamEvent& e);

// ---------------------------------------------------------------------------------------------
// The executor.

enum class RunState { kIdle, kRunning, kSucceeded, kFailed, kCancelled, kAborted };
const char* RunStateName(RunState s);
enum class RobotState { kIdle, kBusy, kStopped, kFault };
const char* RobotStateName(RobotState s);
enum class FaultTiming { kNow, kAtNextTask };

// Who refills the material area during a run (see "Material" above).
enum class SupplyMode { kAutomatic, kOperator };
const char* SupplyModeName(SupplyMode m);  // "automatic", "operator"
struct SupplyConfig {
  SupplyMode mode = SupplyMode::kAutomatic;
  double refill_time = 3.0;  // s a place stays free before it is refilled; s between two refills
};

struct TeamConfig {
  uint64_t seed = 1;                           // the material layout's seed
  std::vector<int> block_counts = DefaultBlockCounts();
  SupplyConfig supply;
  double step = 0.05;                          // fixed simulation step (s)
  double pose_period = 0.2;                    // pose events every this many simulated seconds
                                               // (rounded to whole steps)
  SimTiming timing;
  ArmConfig arm;
  const WorkspaceSpec* spec = &WorkspaceSpec::Default();  // must outlive the executor
};

struct RobotStatus {
  std::string name;
  Pose2 pose;
  RobotState state = RobotState::kIdle;
  int task = -1;          // current task index, -1 none
  double battery = 1.0;
  int held_block = -1;
};

struct TeamStatus {
  double time = 0.0;
  RunState run = RunState::kIdle;
  std::string run_message;
  bool paused = false;
  bool estop_latched = false;
  std::array<RobotStatus, kRobotCount> robots;
  std::array<double, kArmJoints> arm_joints_deg{};
  int arm_task = -1;
  std::vector<BlockState> blocks;
  Structure construction;           // what is built (on the executor's spec)
  int placed = 0;
  int total_steps = 0;
  int reassigned_tasks = 0;
  SupplyMode supply = SupplyMode::kAutomatic;
  std::vector<int> material_available;  // per block type: blocks lying in the material area
  int material_free_places = 0;         // places without a block (what Restock may fill)
  std::vector<int> material_shortfall;  // per block type: what the run needs beyond the area
  std::string material_wait;            // "waiting for 6 CYLINDER" while a robot waits, else ""
};

struct RunReport {
  RunState state = RunState::kIdle;
  std::string message;
  int placed = 0;             // blocks placed by the run
  int total = 0;              // the plan's steps
  double makespan = 0.0;      // run start to the last placement (s); unfinished: to its end
  double material_wait = 0.0; // seconds some robot waited for material
  double arm_busy = 0.0;      // seconds the arm was moving
  double arm_idle = 0.0;      // makespan - arm_busy
  ScheduleEstimate estimate;  // the allocation's estimate; lower_bound: MakespanLowerBound of
                              // the run (its blocks and the places the supply may refill)
  int reassigned_tasks = 0;
  int astar_fallbacks = 0;
  double distance_driven = 0.0;
};

class TeamExecutor {
 public:
  // Lays out the material area (GenerateMaterialLayout with config.seed) and parks the team, on
  // `cell` (nullptr: a SimCell with config.timing). Errors are the layout's and the cell's
  // Reset's.
  static StatusOr<std::unique_ptr<TeamExecutor>> Create(TeamConfig config,
                                                        std::unique_ptr<RobotCell> cell = nullptr);
  ~TeamExecutor();

  void SetEventSink(std::function<void(const TeamEvent&)> sink) { sink_ = std::move(sink); }

  // Allocates `plan` and starts running it. Nothing moves on error: INVALID_ARGUMENT for an
  // invalid plan (naming the step); FAILED_PRECONDITION when the emergency stop is latched, a
  // run is in progress, the construction area is not empty (Reset first), or (operator supply
  // only) a block type is short and the area has no place it could be restocked into ("material
  // area lacks blocks: ...; no free place to restock and no block there the plan uses"). A
  // shortage is otherwise no error: the run waits for material (see "Material").
  Status StartPlan(const std::vector<Action>& plan);

  // StartPlan's material check for the structure `s`, without starting (a gateway asks before
  // it plans): OK, or FAILED_PRECONDITION (operator supply without room; see StartPlan).
  Status CheckMaterial(const Structure& s) const;

  // Advances simulated time by dt seconds (fixed steps; see above). Does nothing while paused or
  // stopped.
  void Step(double dt);
  // Steps until simulated time `t` or the run ends.
  void RunUntil(double t);
  // Steps until the run ends or `max_seconds` more have passed; returns the run's outcome
  // (OK when it succeeded, DEADLINE_EXCEEDED when time ran out).
  Status RunToEnd(double max_seconds = 3600.0);

  void Pause();
  void Resume();
  // Cancels the remaining tasks (TASK_CANCELLED each) and stops every robot where it is; a held
  // block stays held, placed blocks stay placed. The run ends CANCELLED. No-op without a run.
  void Cancel();
  // Every robot stops at once; the run (if any) ends ABORTED; the stop latches: StartPlan, manual
  // commands and Step do nothing until ClearEmergencyStop().
  void EmergencyStop();
  void ClearEmergencyStop();
  bool estop_latched() const { return estop_; }

  // Fault injection: mobile robot `robot` fails now (mid-task) or when it next starts a task.
  // Its tasks go to the other robot (TASK_REASSIGNED); a block it holds stays on it. When both
  // robots have failed and fetches remain, the run fails with the reason. INVALID_ARGUMENT for a
  // bad robot index.
  Status InjectFault(int robot, FaultTiming when);

  // Manual mode (the AR tablet), each run to completion in simulated time. No run may be in
  // progress. ManualFetch: robot `robot` fetches a block of type `block_type` (nearest free one)
  // to a free unloading slot; returns the block id. NOT_FOUND when no such block is left;
  // FAILED_PRECONDITION when the robot has failed, every slot is full or the stop is latched.
  StatusOr<int> ManualFetch(int robot, int block_type);
  // The arm places the block that has waited longest in the unloading area (or `block_id`) at
  // `cell`. INVALID_ARGUMENT when the cell is outside the grid, already filled or unsupported
  // (core::State's message, e.g. "CUBE at (level 1, row 0, col 2): nothing beneath it yet");
  // FAILED_PRECONDITION when no block is waiting.
  Status ManualPlace(const Cell& cell, int block_id = -1);

  // Everything back to the start: a new layout from `seed` (of `block_counts` blocks per type
  // when given, else those of the last layout), robots home and healthy, arm ready, construction
  // empty, time 0. FAILED_PRECONDITION, changing nothing, while a run is in progress (Cancel
  // first) or the emergency stop is latched (clear it first); the layout's errors (counts the
  // area cannot hold) and the cell's change nothing either.
  Status Reset(uint64_t seed, std::optional<std::vector<int>> block_counts = std::nullopt);

  // An operator puts counts[t] blocks of type t into free material places (new marker ids;
  // places nearest the middle of the area first, clear of both robots), during a run or not.
  // Nothing changes on error: INVALID_ARGUMENT "counts: ..." when the vector's size is not the
  // spec's type count, "<TYPE>: count -1 is negative", "... more than the material area's N
  // free places" (a place under a robot is not free) or when it would need more marker ids than
  // kFirstBlockMarkerId..kLastBlockMarkerId allow; FAILED_PRECONDITION while the emergency stop
  // is latched. A RESTOCKED event reports what was added.
  Status Restock(const std::vector<int>& counts);

  TeamStatus Snapshot() const;
  RunState run_state() const { return run_; }
  // After a run SUCCEEDED or FAILED its healthy robots drive home: Step moves them until this
  // turns false (a caller pacing only running runs would leave them BUSY where they stopped).
  bool homing() const { return homing_; }
  const RunReport& report() const { return report_; }
  const std::vector<Task>& tasks() const { return tasks_; }
  double time() const { return time_; }
  const Structure& construction() const { return built_; }
  const ArmKinematics& arm() const { return arm_; }
  const TeamConfig& config() const { return config_; }
  const WorldModel& world() const { return cell_->world(); }

 private:
  // The executor's parts (each in its own file, with its contract): they read and write the
  // state below, one tick at a time, and the executor coordinates them.
  friend class FetchSequence;
  friend class PlaceSequence;
  friend class Traffic;

  TeamExecutor(TeamConfig config, std::unique_ptr<RobotCell> cell);
  Status Init(uint64_t seed, const std::vector<int>& block_counts);
  // The cell stopped answering (RobotCell::Health): the team stops as at an emergency stop and
  // the run fails with the reason.
  void LoseCell(const Status& why);
  void Tick();
  void Emit(TeamEvent e);
  void EmitPoses();
  void EndRun(RunState s, std::string message);
  // An event about task `t` by `robot` (block `block`): kind, task, task kind, step, action.
  TeamEvent TaskEvent(EventKind kind, const Task& t, int robot, int block = -1) const;
  // Robot `robot` takes a copy of a task (a new index, queued in step order, counted as
  // reassigned); returns the copy's index.
  size_t QueueCopy(int robot, Task copy);
  // Cancels every queued task (and, with running_too, every running one): TASK_CANCELLED each.
  void CancelOpenTasks(bool running_too, const std::string& message);
  // Ends the run as `s` at once (cancel, emergency stop): open tasks cancelled, no robot keeps a
  // task or a slot, the arm abandons its placement; the run's message "<why>: 3 of 12 blocks placed".
  void StopRun(RunState s, const std::string& task_message, const std::string& why);
  std::string PlacedSummary() const;  // "3 of 12 blocks placed"
  std::vector<BlockInfo> MaterialBlocks() const;  // the blocks lying in the material area
  // The material area's places and its supply (see "Material"; team_material.cc).
  struct Place {
    Pose2 pose;
    int block = -1;            // block id lying there, -1 free
    double free_since = 0.0;   // simulated time it became free
  };
  // Per block type: blocks the run still has to grip beyond those lying in the material area.
  std::vector<int> Shortfall() const;
  std::string DescribeWait(int type) const;  // "waiting for 6 CYLINDER"
  // Whether a block at `p` would touch a robot or what it has reserved.
  bool PlaceUnderRobot(const Pose2& p) const;
  // Puts a new block of `type` at place `k`; its marker id: the lowest unused.
  void FillPlace(size_t k, int type);
  int FreeMarkerId() const;
  void TickSupply();
  // Robot r waits for material of `type` (or stops waiting, type -1): events and the report.
  void SetMaterialWait(int r, int type);
  // The robots waiting for material hear the new shortfall (after blocks were added).
  void RefreshMaterialWaits();
  void OnGripped(int block_id);
  // Every healthy robot drives home after a run succeeded or failed, then is idle.
  bool homing_ = false;
  std::vector<Place> places_;
  double supply_busy_until_ = 0.0;
  // Robot r fails (a fault): its task and queue go to the other robot.
  void FailRobot(int r, const std::string& why);
  void Reassign(int from_robot);
  // Manual mode (team_manual.cc): ticks until `done` (at most 600 simulated s).
  Status RunManual(const std::function<bool()>& done, const char* what);

  TeamConfig config_;
  ArmKinematics arm_;
  std::unique_ptr<RobotCell> cell_;
  std::function<void(const TeamEvent&)> sink_;

  double time_ = 0.0;         // ticks_ * step: no drift from adding steps
  int64_t ticks_ = 0;
  double carry_ = 0.0;        // simulated time not yet stepped
  int64_t pose_every_ = 4;    // ticks between pose events
  bool paused_ = false;
  bool estop_ = false;
  RunState run_ = RunState::kIdle;
  RunReport report_;
  double run_start_ = 0.0;
  bool manual_ = false;       // a manual command is running (no plan)

  // The run.
  std::vector<Task> tasks_;
  // What has become of each task.
  enum TaskStateCode { kQueued = 0, kRunning = 1, kDone = 2, kFailedTask = 3, kCancelledTask = 4 };
  std::vector<int> task_state_;
  std::optional<State> state_;   // the target and what is built toward it
  Structure built_;
  int next_place_ = 0;           // plan step the arm places next
  int steps_ = 0;
  std::vector<int> delivered_block_;  // per step: block id waiting in its slot, -1 not yet

  // Per mobile robot: its fetch (fetch_sequence.h) and its part in the traffic (traffic.h).
  struct RobotRun {
    RobotState state = RobotState::kIdle;
    bool fault_pending = false;
    std::string fault_reason;
    int task = -1;
    FetchPhase phase = FetchPhase::kToPreGrip;
    int block = -1;
    double heading = 0.0;
    int slot = -1;
    std::deque<size_t> queue;  // FETCH task indices assigned, in step order
    Pose2 nav_goal;            // the goal of the last NavigateTo, to resume after yielding
    Pose2 drive_goal;          // where it is driving now (the parking pose while yielding)
    std::deque<Pose2> trail;   // its last poses, 5 cm apart, newest last (parking candidates)
    bool navigating = false;   // the current command is a NavigateTo
    bool yielding = false;     // parking out of the way to let the other robot pass
    double waited = 0.0;       // seconds held up by the other robot, in a row
    int yields = 0;            // times it made way during the current task
    double slot_wait = 0.0;    // seconds waiting for an unloading slot
    std::optional<Pose2> home_wait;  // HomeFallback's pose, used instead of home (until next task)
    int material_wait = -1;    // block type it waits for, -1 none
    int lane = -1;             // material lane it holds (ReleaseLanes), -1 none
    bool lane_wait = false;    // waiting for the lane its next block lies in
    bool dock_wait = false;    // at the pre-grip pose, waiting for the other robot's body to clear
                               // the block (a lifted block must not meet it)
    int home_trips = 0;        // drives home since the run ended (bounded: home may be blocked)
    std::string wait_message;  // the last MATERIAL_WAIT message it emitted
  };
  std::array<RobotRun, kRobotCount> rr_;
  std::array<FetchSequence, kRobotCount> fetch_{FetchSequence(*this, 0), FetchSequence(*this, 1)};
  PlaceSequence place_{*this};
  Traffic traffic_{*this};
};

}  // namespace robotteam::robots
