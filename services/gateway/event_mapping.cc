#include "services/gateway/event_mapping.h"

#include <chrono>
#include <cmath>

#include "services/common/convert.h"

namespace robotteam::gateway {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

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

// The run's end: the job's state, error and report.
void FinishJob(const robots::TeamExecutor& team, v1::Job* job) {
  const robots::RunReport& r = team.report();
  const v1::Job::State state = JobStateOf(r.state);
  job->set_state(state);
  job->clear_waiting_for();
  if (state != v1::Job::SUCCEEDED) job->set_error(r.message);
  Stamp(job->mutable_end_time());
  v1::ExecutionReport* report = job->mutable_report();
  report->set_makespan_s(r.makespan);
  report->set_arm_idle_s(r.arm_idle);
  // The bound is the whole structure's: beside a partial build it would mislead.
  if (state == v1::Job::SUCCEEDED) report->set_makespan_lower_bound_s(r.estimate.lower_bound);
  report->set_reassigned_tasks(r.reassigned_tasks);
  report->set_placed(r.placed);
  report->set_total(r.total);
  job->set_construction_grid(team.construction().ToText());
}

}  // namespace

void Stamp(google::protobuf::Timestamp* ts) {
  convert::MillisToTimestamp(std::chrono::duration_cast<std::chrono::milliseconds>(
                                 std::chrono::system_clock::now().time_since_epoch())
                                 .count(),
                             ts);
}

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

void CountsToProto(const WorkspaceSpec& spec, const std::vector<int>& counts,
                   google::protobuf::Map<std::string, int32_t>* out, bool zeros) {
  for (size_t t = 0; t < counts.size(); ++t) {
    if (counts[t] != 0 || zeros) (*out)[spec.BlockName(static_cast<int>(t))] = counts[t];
  }
}

void PoseToProto(const robots::Pose2& p, v1::Pose2D* out) {
  out->set_x(p.x);
  out->set_y(p.y);
  out->set_heading_deg(std::remainder(p.theta * kRadToDeg, 360.0));
}

void BlockToProto(const WorkspaceSpec& spec, const robots::BlockState& b, v1::MapBlock* out) {
  out->set_id(b.id);
  out->set_block(spec.block_types()[b.type].name);
  PoseToProto(b.pose, out->mutable_pose());
  out->set_area(AreaOf(b.area));
  if (b.cell) convert::ActionToProto(spec, Action{*b.cell, b.type}, out->mutable_placed_at());
}

bool JobEnded(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED ||
         s == v1::Job::ABORTED;
}

void TasksToProto(const WorkspaceSpec& spec, const std::vector<robots::Task>& tasks, v1::Job* job) {
  for (const robots::Task& t : tasks) {
    v1::Task* task = job->add_tasks();
    task->set_index(t.index);
    task->set_kind(t.kind == robots::TaskKind::kFetch ? v1::Task::FETCH : v1::Task::PLACE);
    task->set_robot(RobotResource(t.robot));
    convert::ActionToProto(spec, t.action, task->mutable_action());
    task->set_step(t.step + 1);
    task->set_state(v1::Task::QUEUED);
    task->set_block_id(t.block_id);
  }
}

bool MapTeamEvent(const robots::TeamEvent& e, const robots::TeamExecutor& team, double start_time,
                  v1::Job* job, v1::JobEvent* event) {
  const WorkspaceSpec& spec = team.construction().spec();
  event->set_sim_time_s(e.time - start_time);
  auto task_update = [&](v1::Task::State state) {
    if (e.task < 0 || e.task >= job->tasks_size()) return;
    v1::Task* task = job->mutable_tasks(e.task);
    task->set_state(state);
    if (e.robot >= 0) task->set_robot(RobotResource(e.robot));
    if (e.block_id >= 0) task->set_block_id(e.block_id);
    if (state == v1::Task::RUNNING) task->set_start_time_s(e.time - start_time);
    if (state != v1::Task::RUNNING && state != v1::Task::QUEUED) {
      task->set_end_time_s(e.time - start_time);
    }
    if (!e.message.empty() && state == v1::Task::FAILED) task->set_error(e.message);
    *event->mutable_task() = *task;
  };
  auto block = [&](v1::BlockEvent::Kind kind) {
    v1::BlockEvent* b = event->mutable_block();
    b->set_kind(kind);
    b->set_block_id(e.block_id);
    b->set_robot(RobotResource(e.robot));
    if (e.step >= 0) convert::ActionToProto(spec, e.action, b->mutable_action());
  };
  auto job_state = [&](v1::Job::State state) {
    job->set_state(state);
    event->set_job_state(state);
  };
  switch (e.kind) {
    case robots::EventKind::kRunStarted: job_state(v1::Job::RUNNING); break;
    case robots::EventKind::kTaskStarted: task_update(v1::Task::RUNNING); break;
    case robots::EventKind::kTaskFinished: task_update(v1::Task::DONE); break;
    case robots::EventKind::kTaskFailed: task_update(v1::Task::FAILED); break;
    case robots::EventKind::kTaskCancelled: task_update(v1::Task::CANCELLED); break;
    case robots::EventKind::kTaskReassigned: task_update(v1::Task::QUEUED); break;
    case robots::EventKind::kRobotPose:
      if (e.robot == robots::kArmRobot) return false;
      event->mutable_robot_pose()->set_robot(RobotResource(e.robot));
      PoseToProto(e.pose, event->mutable_robot_pose()->mutable_pose());
      break;
    case robots::EventKind::kBlockPicked: block(v1::BlockEvent::PICKED); break;
    case robots::EventKind::kBlockDelivered: block(v1::BlockEvent::DELIVERED); break;
    case robots::EventKind::kBlockPlaced: block(v1::BlockEvent::PLACED); break;
    case robots::EventKind::kRobotFault:
    case robots::EventKind::kError:
    case robots::EventKind::kEmergencyStop:
      event->set_error((e.robot >= 0 ? RobotResource(e.robot) + ": " : std::string()) + e.message);
      break;
    case robots::EventKind::kPaused: job_state(v1::Job::PAUSED); break;
    case robots::EventKind::kResumed: job_state(v1::Job::RUNNING); break;
    case robots::EventKind::kMaterialWait:
    case robots::EventKind::kMaterialWaitOver:
    case robots::EventKind::kRestocked: {
      v1::MaterialEvent* m = event->mutable_material();
      m->set_kind(e.kind == robots::EventKind::kMaterialWait       ? v1::MaterialEvent::WAITING
                  : e.kind == robots::EventKind::kMaterialWaitOver ? v1::MaterialEvent::WAIT_OVER
                                                                   : v1::MaterialEvent::RESTOCKED);
      CountsToProto(spec, e.counts, m->mutable_blocks());
      m->set_message(e.message);
      job->set_waiting_for(team.Snapshot().material_wait);
      break;
    }
    case robots::EventKind::kRunFinished:
      FinishJob(team, job);
      event->set_job_state(job->state());
      break;
  }
  return true;
}

void TeamStatusToProto(const robots::TeamStatus& st, const std::string& active_job,
                       const v1::WorkspaceMap& map, v1::TeamStatus* out) {
  const WorkspaceSpec& spec = st.construction.spec();
  auto current_task = [&](int task) {
    return active_job + "/tasks/" + std::to_string(task);
  };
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
    if (rs.task >= 0 && !active_job.empty()) robot->set_current_task(current_task(rs.task));
    robot->set_battery(rs.battery);
  }
  v1::Robot* arm = out->add_robots();
  arm->set_name(RobotResource(robots::kArmRobot));
  arm->set_kind(v1::Robot::ARM);
  PoseToProto(robots::Pose2{robots::kArmBase.x, robots::kArmBase.y, 0}, arm->mutable_pose());
  arm->set_state(st.estop_latched ? v1::Robot::STOPPED
                 : st.arm_task >= 0 ? v1::Robot::BUSY
                                    : v1::Robot::IDLE);
  if (st.arm_task >= 0 && !active_job.empty()) arm->set_current_task(current_task(st.arm_task));
  arm->set_battery(1.0);  // mains-powered
  for (double q : st.arm_joints_deg) arm->add_joint_deg(q);
  *out->mutable_map() = map;
  out->set_construction_grid(st.construction.ToText());
  out->set_emergency_stopped(st.estop_latched);
  if (!active_job.empty()) out->set_active_job(active_job);
  v1::MaterialStatus* m = out->mutable_material();
  CountsToProto(spec, st.material_available, m->mutable_available(), /*zeros=*/true);
  m->set_free_places(st.material_free_places);
  CountsToProto(spec, st.material_shortfall, m->mutable_shortfall());
  m->set_waiting_for(st.material_wait);
  m->set_supply(st.supply == robots::SupplyMode::kAutomatic ? v1::MaterialStatus::AUTOMATIC
                                                             : v1::MaterialStatus::OPERATOR);
}

}  // namespace robotteam::gateway
