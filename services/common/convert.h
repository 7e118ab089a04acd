// Translation between the wire types (robotteam.v1 protobuf) and the domain (core/), done once
// here so that every service and client agrees on it.
//
//   StatusOr<Demonstration> d = DemonstrationFromProto(spec, request.demonstration());
//   if (!d.ok()) return ToGrpc(d.status());  // "step 3: field \"block\": unknown block \"SPHERE\""
//
// Errors are INVALID_ARGUMENT and say which field and, for actions, which step (from 1).
#pragma once

#include <google/protobuf/timestamp.pb.h>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/workspace.h"
#include "robotteam/v1/common.pb.h"
#include "robotteam/v1/demostore.pb.h"

namespace robotteam::convert {

StatusOr<WorkspaceSpec> SpecFromProto(const v1::WorkspaceSpec& proto);
void SpecToProto(const WorkspaceSpec& spec, v1::WorkspaceSpec* proto);

// The block name must be one of the spec's types; the cell is taken as given (the rules of
// State::Check decide whether it is inside the workspace).
StatusOr<Action> ActionFromProto(const WorkspaceSpec& spec, const v1::Action& proto);
void ActionToProto(const WorkspaceSpec& spec, const Action& action, v1::Action* proto);

// A plan's steps as actions, each inside the workspace; INVALID_ARGUMENT naming the step
// ("plan: step 3: cell (level 4, row 1, col 2) is outside the 3x3x5 workspace").
[[nodiscard]] StatusOr<std::vector<Action>> PlanActions(const WorkspaceSpec& spec,
                                                        const v1::Plan& plan);

// A plan a client gives the robot team to execute, checked before anything moves: its steps
// (PlanActions) and the structure they build, which they must build as a person could (each
// block supported when placed, no cell twice: ValidateDemonstration) and which must equal the
// plan's grid when it has one. INVALID_ARGUMENT: "plan: no steps", "plan: step 3: ...",
// "plan: ..." (the order), "plan.grid: ..." (unparsable, or another structure than the steps').
struct CheckedPlan {
  std::vector<Action> actions;
  Structure structure;
};
[[nodiscard]] StatusOr<CheckedPlan> CheckPlan(const WorkspaceSpec& spec, const v1::Plan& plan);

v1::DemoSource SourceToProto(DemoSource source);
DemoSource SourceFromProto(v1::DemoSource source);

// Reads grid, structure_label, demonstrator, source and actions; does not validate the order
// (ValidateDemonstration does). Errors: "grid: character 7 ...", "step 2: field \"block\": ...",
// "actions: 46 placements, over the limit of 45 (max_actions_per_demonstration: ...)".
StatusOr<Demonstration> DemonstrationFromProto(const WorkspaceSpec& spec,
                                               const v1::Demonstration& proto);
// Fills grid, structure_label, demonstrator, source and actions.
void DemonstrationToProto(const Demonstration& demo, v1::Demonstration* proto);

// "structures/17" -> 17. INVALID_ARGUMENT "name \"x\": expected structures/{id}" otherwise.
StatusOr<int64_t> ParseName(std::string_view name, std::string_view collection);
std::string MakeName(std::string_view collection, int64_t id);
// "workspaces/default" -> "default"; "" -> "default".
StatusOr<std::string> ParseWorkspaceName(std::string_view name);

void MillisToTimestamp(int64_t unix_ms, google::protobuf::Timestamp* ts);
int64_t TimestampToMillis(const google::protobuf::Timestamp& ts);

// Page tokens are the decimal id after which the next page starts. INVALID_ARGUMENT for
// anything else.
StatusOr<int64_t> ParsePageToken(std::string_view token);
std::string MakePageToken(int64_t after_id);  // "" for 0 (the last page)

}  // namespace robotteam::convert
