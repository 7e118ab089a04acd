// rtctl's commands over the robot gateway: build, execute, job control (cancel, pause,
// resume), estop, status, robots, reset, restock and fault. The camera's are camera_commands.cc.
#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "clients/rtctl/rtctl.h"

namespace robotteam::rtctl {
namespace {

std::string JobName(const std::string& id) {
  return id.rfind("jobs/", 0) == 0 ? id : "jobs/" + id;
}

void PrintJob(const v1::Job& job) {
  printf("%s  %s  %s", job.name().c_str(), v1::Job::Kind_Name(job.kind()).c_str(),
         v1::Job::State_Name(job.state()).c_str());
  if (!job.error().empty()) printf("  (%s)", job.error().c_str());
  if (!job.waiting_for().empty()) printf("  %s", job.waiting_for().c_str());
  printf("\n  target        %s\n  construction  %s\n", job.grid().c_str(),
         job.construction_grid().c_str());
  if (job.has_report()) {
    const auto& r = job.report();
    if (job.state() == v1::Job::SUCCEEDED) {
      printf("  makespan %.1f s simulated (lower bound %.1f s), arm idle %.1f s, %d tasks "
             "reassigned\n",
             r.makespan_s(), r.makespan_lower_bound_s(), r.arm_idle_s(), r.reassigned_tasks());
    } else {
      // A partial build: what it placed, not a makespan against the whole structure's bound.
      printf("  placed %d of %d blocks in %.1f s simulated, %d tasks reassigned\n", r.placed(),
             r.total(), r.makespan_s(), r.reassigned_tasks());
    }
  }
}

// Follows a job's events to its end, drawing progress; returns the final job.
Result FollowJob(const Client& client, const std::string& name, v1::Job* final_job) {
  grpc::ClientContext ctx;
  v1::StreamJobEventsRequest request;
  request.set_name(name);
  auto reader =
      client.OpenStream(&v1::RobotGateway::Stub::StreamJobEvents, &ctx, request, 24 * 3600);
  Progress progress("build " + name, 1);
  v1::JobEvent e;
  int placed = 0, steps = 0;
  v1::GetJobRequest get;
  get.set_name(name);
  {
    v1::Job job;
    if (!client.Call(&v1::RobotGateway::Stub::GetJob, get, &job, name)) {
      steps = job.plan().steps_size();
    }
  }
  while (reader->Read(&e)) {
    char text[200] = "";
    if (e.has_block() && e.block().kind() == v1::BlockEvent::PLACED) {
      ++placed;
      snprintf(text, sizeof text, "t=%.1fs placed %s at (%d,%d,%d)", e.sim_time_s(),
               e.block().action().block().c_str(), e.block().action().level(),
               e.block().action().row(), e.block().action().col());
    } else if (e.has_error()) {
      snprintf(text, sizeof text, "t=%.1fs %s", e.sim_time_s(), e.error().c_str());
    } else if (e.has_material()) {
      snprintf(text, sizeof text, "t=%.1fs %s", e.sim_time_s(), e.material().message().c_str());
    } else if (e.kind_case() == v1::JobEvent::kJobState) {
      snprintf(text, sizeof text, "t=%.1fs %s", e.sim_time_s(),
               v1::Job::State_Name(e.job_state()).c_str());
    } else {
      continue;
    }
    progress.Bar(steps > 0 ? static_cast<double>(placed) / steps : 0,
                 std::to_string(placed) + "/" + std::to_string(steps) + " " + text);
  }
  progress.Done();
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Fail(s, "events of " + name);
  return client.Call(&v1::RobotGateway::Stub::GetJob, get, final_job, name);
}

// Prints a started job, or follows it to its end with --wait (non-zero unless the construction
// equals the structure).
Result Started(const Client& client, const v1::Job& job, bool wait) {
  if (!wait) {
    if (!PrintedAsJson(client, job)) {
      printf("%s started (follow it with: rtctl build --watch %s)\n", job.name().c_str(),
             job.name().c_str());
    }
    return std::nullopt;
  }
  v1::Job done;
  if (Result r = FollowJob(client, job.name(), &done)) return r;
  if (!PrintedAsJson(client, done)) PrintJob(done);
  if (done.state() != v1::Job::SUCCEEDED || done.construction_grid() != done.grid()) {
    return Failure{kFailed, done.name() + " " + v1::Job::State_Name(done.state()) +
                                (done.error().empty() ? "" : ": " + done.error())};
  }
  return std::nullopt;
}

struct BuildFlags {
  std::string grid;
  std::string model;
  std::string person;
  int beam = 0;
  std::string request_id;
  std::string watch;
  bool wait = false;
};

struct ExecuteFlags {
  std::string plan_file;
  bool wait = false;
};

struct EstopFlags {
  std::string reason;
  bool clear = false;
};

struct ResetFlags {
  uint64_t seed = 0;
  int cubes = -1;  // -1: the default layout's count
  int cylinders = -1;
};

// A count not given (a negative one goes to the gateway, which names it).
constexpr int kNotGiven = std::numeric_limits<int>::min();

struct RestockFlags {
  int cubes = kNotGiven;
  int cylinders = kNotGiven;
};

struct FaultFlags {
  std::string robot;
  bool next_task = false;
};

Result Build(const Client& client, const BuildFlags& f) {
  if (!f.watch.empty()) {
    v1::Job job;
    job.set_name(JobName(f.watch));
    return Started(client, job, true);
  }
  if (f.grid.empty()) return Failure{kUsage, "build: give a GRID (or --watch JOB)"};
  v1::BuildRequest request;
  request.set_grid(f.grid);
  if (!f.model.empty()) request.set_model(ModelName(f.model));
  request.set_demonstrator(f.person);
  if (f.beam > 1) {
    request.set_strategy(v1::BEAM);
    request.set_beam_width(f.beam);
  }
  request.set_client_request_id(f.request_id);
  v1::Job job;
  if (Result r = client.Call(&v1::RobotGateway::Stub::Build, request, &job, "build")) return r;
  return Started(client, job, f.wait);
}

// A plan from a file: proto3 JSON of robotteam.v1.Plan (what `rtctl --json plan` prints).
Result Execute(const Client& client, const ExecuteFlags& f) {
  const std::string& path = f.plan_file;
  std::ifstream in(path);
  if (!in) return Failure{kInvalid, "cannot read " + path};
  std::stringstream text;
  text << in.rdbuf();
  v1::ExecutePlanRequest request;
  auto parsed = google::protobuf::util::JsonStringToMessage(text.str(), request.mutable_plan());
  if (!parsed.ok()) {
    return Failure{kInvalid, path + ": not a robotteam.v1.Plan in JSON: " + parsed.ToString()};
  }
  v1::Job job;
  if (Result r = client.Call(&v1::RobotGateway::Stub::ExecutePlan, request, &job,
                             "execute " + path)) {
    return r;
  }
  return Started(client, job, f.wait);
}

enum class JobVerb { kCancel, kPause, kResume, kGet };

// The call of a job verb: each request holds just the job's name.
template <typename Request>
Result JobCall(const Client& client,
               grpc::Status (v1::RobotGateway::Stub::*method)(grpc::ClientContext*,
                                                              const Request&, v1::Job*),
               const std::string& name, v1::Job* job) {
  Request request;
  request.set_name(name);
  return client.Call(method, request, job, name);
}

Result JobCommand(const Client& client, const std::string& id, JobVerb verb) {
  using Stub = v1::RobotGateway::Stub;
  const std::string name = JobName(id);
  v1::Job job;
  Result failed;
  switch (verb) {
    case JobVerb::kCancel: failed = JobCall(client, &Stub::CancelJob, name, &job); break;
    case JobVerb::kPause: failed = JobCall(client, &Stub::PauseJob, name, &job); break;
    case JobVerb::kResume: failed = JobCall(client, &Stub::ResumeJob, name, &job); break;
    case JobVerb::kGet: failed = JobCall(client, &Stub::GetJob, name, &job); break;
  }
  if (failed) return failed;
  if (!PrintedAsJson(client, job)) PrintJob(job);
  return std::nullopt;
}

void PrintStatus(const v1::TeamStatus& st, bool robots_only) {
  if (st.emergency_stopped()) printf("EMERGENCY STOP LATCHED\n");
  for (const auto& r : st.robots()) {
    printf("%-16s %-8s (%.3f, %.3f) %6.1f deg  battery %3.0f%%  %s%s\n", r.name().c_str(),
           v1::Robot::State_Name(r.state()).c_str(), r.pose().x(), r.pose().y(),
           r.pose().heading_deg(), 100 * r.battery(), r.current_task().c_str(),
           r.fault().empty() ? "" : ("  fault: " + r.fault()).c_str());
  }
  if (robots_only) return;
  printf("active job    %s\n", st.active_job().empty() ? "(none)" : st.active_job().c_str());
  printf("construction  %s\n", st.construction_grid().c_str());
  if (st.has_material()) {
    const v1::MaterialStatus& m = st.material();
    std::string have;
    for (const char* type : {"CUBE", "CYLINDER"}) {
      auto it = m.available().find(type);
      have += (have.empty() ? "" : ", ") + std::to_string(it == m.available().end() ? 0 : it->second) +
              " " + type;
    }
    printf("material      %s, %d free places, supply %s%s%s\n", have.c_str(), m.free_places(),
           m.supply() == v1::MaterialStatus::OPERATOR ? "operator (rtctl restock)" : "automatic",
           m.waiting_for().empty() ? "" : "; ", m.waiting_for().c_str());
  }
  int areas[5] = {0, 0, 0, 0, 0};
  for (const auto& b : st.map().blocks()) ++areas[b.area()];
  printf("map           %d blocks: %d material, %d unloading, %d carried, %d placed "
         "(%lld frames, %lld rejected%s%s)\n",
         st.map().blocks_size(), areas[v1::MapBlock::MATERIAL], areas[v1::MapBlock::UNLOADING],
         areas[v1::MapBlock::CARRIED], areas[v1::MapBlock::CONSTRUCTION],
         static_cast<long long>(st.map().frames()),
         static_cast<long long>(st.map().frames_rejected()),
         st.map().last_rejection().empty() ? "" : ": ", st.map().last_rejection().c_str());
}

Result StatusCommand(const Client& client, bool robots_only) {
  v1::TeamStatus st;
  if (Result r = client.Call(&v1::RobotGateway::Stub::GetStatus, {}, &st, "status")) return r;
  if (!PrintedAsJson(client, st)) PrintStatus(st, robots_only);
  return std::nullopt;
}

Result Estop(const Client& client, const EstopFlags& f) {
  v1::TeamStatus st;
  Result failed;
  if (f.clear) {
    failed = client.Call(&v1::RobotGateway::Stub::ClearEmergencyStop, {}, &st,
                         "clear emergency stop");
  } else {
    v1::EmergencyStopRequest request;
    request.set_reason(f.reason);
    failed = client.Call(&v1::RobotGateway::Stub::EmergencyStop, request, &st, "emergency stop");
  }
  if (failed) return failed;
  if (!PrintedAsJson(client, st)) {
    printf(st.emergency_stopped() ? "emergency stop latched\n" : "emergency stop cleared\n");
  }
  return std::nullopt;
}

Result Reset(const Client& client, const ResetFlags& f) {
  v1::ResetWorkspaceRequest request;
  request.set_seed(f.seed);
  if (f.cubes >= 0) (*request.mutable_material())["CUBE"] = f.cubes;
  if (f.cylinders >= 0) (*request.mutable_material())["CYLINDER"] = f.cylinders;
  v1::TeamStatus st;
  if (Result r = client.Call(&v1::RobotGateway::Stub::ResetWorkspace, request, &st, "reset")) {
    return r;
  }
  if (!PrintedAsJson(client, st)) PrintStatus(st, false);
  return std::nullopt;
}

Result Restock(const Client& client, const RestockFlags& f) {
  if (f.cubes == kNotGiven && f.cylinders == kNotGiven) {
    return Failure{kUsage, "restock: give --cubes N and/or --cylinders N"};
  }
  v1::RestockRequest request;
  if (f.cubes != kNotGiven) (*request.mutable_material())["CUBE"] = f.cubes;
  if (f.cylinders != kNotGiven) (*request.mutable_material())["CYLINDER"] = f.cylinders;
  v1::TeamStatus st;
  if (Result r = client.Call(&v1::RobotGateway::Stub::Restock, request, &st, "restock")) return r;
  if (!PrintedAsJson(client, st)) PrintStatus(st, false);
  return std::nullopt;
}

Result Fault(const Client& client, const FaultFlags& f) {
  v1::InjectFaultRequest request;
  request.set_robot(f.robot.rfind("robots/", 0) == 0 ? f.robot : "robots/" + f.robot);
  request.set_when(f.next_task ? v1::InjectFaultRequest::NEXT_TASK
                               : v1::InjectFaultRequest::NOW);
  v1::TeamStatus st;
  if (Result r = client.Call(&v1::RobotGateway::Stub::InjectFault, request, &st,
                             "fault " + f.robot)) {
    return r;
  }
  printf("fault injected into %s (%s)\n", request.robot().c_str(),
         f.next_task ? "at its next task" : "now");
  return std::nullopt;
}

}  // namespace

void AddGatewayCommands(CLI::App& app, Runner& run) {
  BuildFlags& f = run.KeepFlags<BuildFlags>();
  auto* build = app.add_subcommand("build", "Build a structure with the robot team (plans it first)");
  build->add_option("grid", f.grid, "The structure (text form)");
  build->add_option("--model", f.model, "Model version to plan with (default: serving)");
  build->add_option("--as", f.person, "Plan as this person would");
  build->add_option("--beam", f.beam, "Plan by beam search of this width")->check(CLI::Range(1, 64));
  build->add_option("--request-id", f.request_id, "Makes a retried build idempotent");
  build->add_option("--watch", f.watch, "Follow an existing job instead");
  build->add_flag("--wait", f.wait,
                  "Follow the build to its end; exit 0 only if the construction equals the structure");
  run.Bind(build, [&run, &f] { return Build(run.client, f); });

  ExecuteFlags& execute_flags = run.KeepFlags<ExecuteFlags>();
  auto* execute =
      app.add_subcommand("execute", "Execute a given plan (JSON, as `rtctl --json plan` prints)");
  execute->add_option("plan", execute_flags.plan_file, "Plan JSON file")
      ->required()
      ->check(CLI::ExistingFile);
  execute->add_flag("--wait", execute_flags.wait, "Follow the job to its end");
  run.Bind(execute, [&run, &execute_flags] { return Execute(run.client, execute_flags); });

  std::string& job_id = run.KeepFlags<std::string>();
  for (auto [verb_name, verb, help] :
       {std::tuple{"cancel", JobVerb::kCancel, "Cancel a job (answers at once)"},
        std::tuple{"pause", JobVerb::kPause, "Pause a running job"},
        std::tuple{"resume", JobVerb::kResume, "Resume a paused job"},
        std::tuple{"job", JobVerb::kGet, "Show a gateway job"}}) {
    auto* cmd = app.add_subcommand(verb_name, help);
    cmd->add_option("job", job_id, "jobs/{id} or {id}")->required();
    run.Bind(cmd, [&run, &job_id, verb = verb] { return JobCommand(run.client, job_id, verb); });
  }

  EstopFlags& estop_flags = run.KeepFlags<EstopFlags>();
  auto* estop =
      app.add_subcommand("estop", "Emergency stop: every robot stops, jobs abort; latches");
  estop->add_option("--reason", estop_flags.reason, "Logged with the stop");
  estop->add_flag("--clear", estop_flags.clear, "Clear a latched stop instead");
  run.Bind(estop, [&run, &estop_flags] { return Estop(run.client, estop_flags); });

  run.Bind(app.add_subcommand("status", "Robots, the workspace map and the construction state"),
           [&run] { return StatusCommand(run.client, false); });
  run.Bind(app.add_subcommand("robots", "The robots: pose, state, task, battery"),
           [&run] { return StatusCommand(run.client, true); });

  ResetFlags& reset_flags = run.KeepFlags<ResetFlags>();
  auto* reset =
      app.add_subcommand("reset", "Clear the construction area back into the material area");
  reset->add_option("--seed", reset_flags.seed, "Seed of the new material layout");
  reset->add_option("--cubes", reset_flags.cubes, "Cubes in the material area");
  reset->add_option("--cylinders", reset_flags.cylinders, "Cylinders in the material area");
  run.Bind(reset, [&run, &reset_flags] { return Reset(run.client, reset_flags); });

  RestockFlags& restock_flags = run.KeepFlags<RestockFlags>();
  auto* restock = app.add_subcommand(
      "restock", "Put blocks into the material area's free places (an operator restocking)");
  restock->add_option("--cubes", restock_flags.cubes, "Cubes to add");
  restock->add_option("--cylinders", restock_flags.cylinders, "Cylinders to add");
  run.Bind(restock, [&run, &restock_flags] { return Restock(run.client, restock_flags); });

  FaultFlags& fault_flags = run.KeepFlags<FaultFlags>();
  auto* fault = app.add_subcommand("fault", "Make a mobile robot fail (drills and tests)");
  fault->add_option("robot", fault_flags.robot, "mobile-1 or mobile-2")->required();
  fault->add_flag("--next-task", fault_flags.next_task,
                  "Half-way through its next task instead of now");
  run.Bind(fault, [&run, &fault_flags] { return Fault(run.client, fault_flags); });

}

}  // namespace robotteam::rtctl
