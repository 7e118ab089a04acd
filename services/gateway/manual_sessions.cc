#include "services/gateway/manual_sessions.h"

#include <spdlog/spdlog.h>

#include <filesystem>

#include "core/state.h"
#include "services/common/convert.h"
#include "services/gateway/event_mapping.h"

namespace robotteam::gateway {
namespace {
constexpr std::string_view kSessions = "manualSessions";
}  // namespace

ManualSessions::ManualSessions(const std::string& data_dir, WorkspaceSpec spec,
                               DemonstrationSink* store)
    : spec_(std::move(spec)),
      store_(store),
      sessions_({.dir = std::filesystem::path(data_dir) / "sessions",
                 .collection = std::string(kSessions)}) {}

Status ManualSessions::Open() {
  RT_RETURN_IF_ERROR(sessions_.Open());
  for (const std::string& name : sessions_.Select([](const v1::ManualSession& s) {
         return s.state() == v1::ManualSession::ACTIVE;
       })) {
    // The team restarted with it: the blocks it placed are gone from the simulation.
    sessions_.Update(name, [](v1::ManualSession& s) {
      s.set_state(v1::ManualSession::DRAFT);
      s.set_last_message("the gateway restarted during the session; kept as a draft");
    });
  }
  return Status::Ok();
}

StatusOr<Structure> ManualSessions::Target(const v1::StartManualSessionRequest& request) const {
  if (request.demonstrator().empty()) return Status::InvalidArgument("demonstrator: required");
  StatusOr<Structure> target = Structure::ParseValid(spec_, request.grid());
  if (!target.ok()) return target.status().WithContext("grid");
  return target;
}

v1::ManualSession ManualSessions::Start(const Structure& target, const std::string& demonstrator,
                                        const robots::TeamExecutor& team) {
  v1::ManualSession session;
  session.set_name(convert::MakeName(kSessions, sessions_.NextId()));
  session.set_grid(target.ToText());
  session.set_demonstrator(demonstrator);
  session.set_state(v1::ManualSession::ACTIVE);
  session.set_construction_grid(team.construction().ToText());
  Stamp(session.mutable_create_time());
  (void)sessions_.Insert(session);  // a new id: cannot exist
  active_ = session.name();
  spdlog::info("{}: {} builds {}", session.name(), session.demonstrator(), session.grid());
  return session;
}

StatusOr<std::string> ManualSessions::Submit(const v1::ManualSession& session) {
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

StatusOr<v1::ManualSession> ManualSessions::Command(const v1::SendManualCommandRequest& request,
                                                    robots::TeamExecutor& team) {
  RT_RETURN_IF_ERROR(
      convert::ParseName(request.session(), kSessions).status().WithContext("session"));
  StatusOr<v1::ManualSession> found = sessions_.Get(request.session());
  if (!found.ok()) return found.status();
  v1::ManualSession* session = &*found;  // written back when the command has run
  if (session->state() != v1::ManualSession::ACTIVE || active_ != session->name()) {
    return Status::FailedPrecondition(request.session() + " is " +
                                      v1::ManualSession::State_Name(session->state()) +
                                      ", not active");
  }
  if (team.estop_latched()) {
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
      const robots::TeamStatus st = team.Snapshot();
      while (robot + 1 < robots::kRobotCount &&
             st.robots[static_cast<size_t>(robot)].state == robots::RobotState::kFault) {
        ++robot;
      }
    }
    StatusOr<int> block = team.ManualFetch(robot, *type);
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
    const robots::TeamStatus st = team.Snapshot();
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
    RT_RETURN_IF_ERROR(team.ManualPlace(cell, waiting->id).WithContext("place"));
    state.ApplyUnchecked(spec_.ActionId(action));
    convert::ActionToProto(spec_, action, session->add_actions());
    session->set_last_message("placed " + spec_.Describe(action));
  } else {
    return Status::InvalidArgument("command: give fetch or place");
  }
  session->set_construction_grid(team.construction().ToText());
  if (state.IsComplete()) {
    StatusOr<std::string> stored = Submit(*session);
    if (stored.ok()) {
      session->set_state(v1::ManualSession::SUBMITTED);
      session->set_demonstration(*stored);
      session->set_last_message(session->last_message() + "; the structure is complete and was "
                                "stored as " + *stored);
      active_.clear();
      spdlog::info("{}: complete, stored as {}", session->name(), *stored);
    } else {
      session->set_last_message(session->last_message() +
                                "; the structure is complete but the store refused it (" +
                                stored.status().ToString() +
                                "); EndManualSession retries the submission");
      spdlog::error("{}: {}", session->name(), stored.status().ToString());
    }
  }
  sessions_.Update(session->name(), [&](v1::ManualSession& s) { s = *session; });
  return *session;
}

StatusOr<v1::ManualSession> ManualSessions::End(const std::string& name) {
  StatusOr<v1::ManualSession> session = sessions_.Get(name);
  if (!session.ok() || session->state() != v1::ManualSession::ACTIVE) return session;
  StatusOr<Structure> target = Structure::ParseValid(spec_, session->grid());
  const bool complete = target.ok() && session->actions_size() == target->block_count();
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
  if (active_ == name) active_.clear();
  sessions_.Update(name, [&](v1::ManualSession& s) { s = *session; });
  return session;
}

StatusOr<v1::ManualSession> ManualSessions::Get(const std::string& name) const {
  return sessions_.Get(name);
}

std::vector<v1::ManualSession> ManualSessions::List(int64_t after, int limit,
                                                    int64_t* next) const {
  return sessions_.List(after, limit, next);
}

}  // namespace robotteam::gateway
