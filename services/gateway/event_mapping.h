// The robot team (core/robots) in the wire's terms: robot names, poses, material counts, plans,
// the executor's events as a job's events and the team's state as a TeamStatus. Functions of
// their arguments alone: no state, no lock; safe from any thread.
//
//   v1::JobEvent event;
//   if (MapTeamEvent(e, executor, job_start_time, &job, &event)) log.Append(job.name(), event);
#pragma once

#include <string>
#include <vector>

#include "core/robots/team.h"
#include "core/status.h"
#include "robotteam/v1/gateway.pb.h"
#include "robotteam/v1/predictor.pb.h"

namespace robotteam::gateway {

// Now, on the wall clock.
void Stamp(google::protobuf::Timestamp* ts);
// "robots/mobile-1", "robots/arm".
std::string RobotResource(int robot);
// A mobile robot by its resource name or its short one; INVALID_ARGUMENT "robot: ..." otherwise.
[[nodiscard]] StatusOr<int> ParseMobileRobot(const std::string& name);
// Per-type counts as a map by type name; zeros left out unless `zeros`.
void CountsToProto(const WorkspaceSpec& spec, const std::vector<int>& counts,
                   google::protobuf::Map<std::string, int32_t>* out, bool zeros = false);
void PoseToProto(const robots::Pose2& pose, v1::Pose2D* out);
void BlockToProto(const WorkspaceSpec& spec, const robots::BlockState& block, v1::MapBlock* out);
bool JobEnded(v1::Job::State state);
// The executor's tasks for a job that has just started, all QUEUED.
void TasksToProto(const WorkspaceSpec& spec, const std::vector<robots::Task>& tasks, v1::Job* job);

// One executor event of the job running since executor time `start_time`: updates `job` (its
// tasks, state, material wait and, when the run has finished, its end and report) and fills
// `event` (all but the fields the log stamps). False for an event the log leaves out (the arm's
// pose: the arm does not move on the table).
bool MapTeamEvent(const robots::TeamEvent& e, const robots::TeamExecutor& team, double start_time,
                  v1::Job* job, v1::JobEvent* event);

// The team's state, with the job it runs (empty: none) and the workspace map.
void TeamStatusToProto(const robots::TeamStatus& st, const std::string& active_job,
                       const v1::WorkspaceMap& map, v1::TeamStatus* out);

}  // namespace robotteam::gateway
