// Manual (AR tablet) sessions: a person commands the robot team one step at a time (fetch a block
// type, place the waiting block on a cell); each placement is checked against the session's
// structure and recorded, and the one that completes it submits the session to the store as an
// AR_TABLET demonstration. Sessions are written to data_dir/sessions on every change
// (services/common/logged_records.h), so a draft survives a restart: one found ACTIVE becomes a
// DRAFT (its blocks are gone from the restarted simulation); an ended unfinished session stays a
// DRAFT and is never submitted.
//
//   ManualSessions sessions(data_dir, spec, &store);
//   RT_RETURN_IF_ERROR(sessions.Open());
//   StatusOr<Structure> target = sessions.Target(request);     // INVALID_ARGUMENT naming the field
//   StatusOr<v1::ManualSession> s = sessions.Start(*target, request.demonstrator(), team);
//   sessions.Command(command_request, team);                   // runs to its end
//
// Threads: Start, Command, End and active() command or claim the team, so the caller serialises
// them with its other uses of the team (TeamControl's state lock); Get and List may be called
// from any thread.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/robots/team.h"
#include "core/status.h"
#include "core/structure.h"
#include "robotteam/v1/demostore.pb.h"
#include "robotteam/v1/gateway.pb.h"
#include "services/common/logged_records.h"

namespace robotteam::gateway {

// Where finished manual demonstrations go (the store in production).
class DemonstrationSink {
 public:
  virtual ~DemonstrationSink() = default;
  virtual StatusOr<std::string> Submit(const v1::SubmitDemonstrationRequest& request) = 0;
};

class ManualSessions {
 public:
  ManualSessions(const std::string& data_dir, WorkspaceSpec spec, DemonstrationSink* store);

  // Loads the sessions of an earlier run. DATA_LOSS naming a file that cannot be read.
  [[nodiscard]] Status Open();

  // The ACTIVE session commanding the team, if any (empty: none).
  const std::string& active() const { return active_; }

  // The request's structure: INVALID_ARGUMENT "demonstrator: required", "grid: ...".
  [[nodiscard]] StatusOr<Structure> Target(const v1::StartManualSessionRequest& request) const;
  // A new ACTIVE session building `target`; the caller has checked that the team is free.
  v1::ManualSession Start(const Structure& target, const std::string& demonstrator,
                          const robots::TeamExecutor& team);
  // Runs one command on the team to its end. INVALID_ARGUMENT naming the field, NOT_FOUND,
  // FAILED_PRECONDITION for a session that is not active, a latched stop, a placement the
  // structure does not allow or no block waiting to be placed.
  [[nodiscard]] StatusOr<v1::ManualSession> Command(const v1::SendManualCommandRequest& request,
                                                    robots::TeamExecutor& team);
  // Submits a complete session, or keeps an unfinished one as a DRAFT; an ended one is returned
  // unchanged.
  [[nodiscard]] StatusOr<v1::ManualSession> End(const std::string& name);

  [[nodiscard]] StatusOr<v1::ManualSession> Get(const std::string& name) const;
  std::vector<v1::ManualSession> List(int64_t after, int limit, int64_t* next) const;

 private:
  // Submits a complete session as an AR_TABLET demonstration; returns its name.
  StatusOr<std::string> Submit(const v1::ManualSession& session);

  const WorkspaceSpec spec_;
  DemonstrationSink* store_;
  server::LoggedRecords<v1::ManualSession> sessions_;
  std::string active_;
};

}  // namespace robotteam::gateway
