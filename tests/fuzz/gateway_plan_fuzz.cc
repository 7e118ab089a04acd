// Fuzzes the gateway's plan validation with an ExecutePlanRequest built from the fuzzer's bytes,
// as TeamControl::ExecutePlan checks it before the team moves (services/gateway/team_control.cc):
// each step through convert::ActionFromProto and the workspace bounds, the structure the steps
// build validated as a demonstration (support rule, no cell twice), and a grid given with the
// plan parsed and compared. The same step conversion guards a Build's plan from the predictor.
// Those checks are file-local to the gateway, so this target drives the same conversion and
// core functions in the same order. Properties: refusals are client errors; an accepted plan
// places each block exactly once and replays into the structure it claims.
#include "core/replay.h"
#include "core/state.h"
#include "robotteam/v1/gateway.pb.h"
#include "services/common/convert.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_proto.h"

using namespace robotteam;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::QuietProtobuf();
  v1::ExecutePlanRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const v1::Plan& plan = request.plan();
  if (plan.steps_size() == 0) return 0;
  std::vector<Action> actions;
  for (const v1::PlanStep& step : plan.steps()) {
    StatusOr<Action> a = convert::ActionFromProto(spec, step.action());
    if (!a.ok()) return fuzz::CheckRefusal(a.status()), 0;
    if (!spec.Contains(a->cell)) return 0;
    actions.push_back(*a);
  }
  Structure built(spec);
  for (const Action& a : actions) built.Set(a.cell, a.block);
  Demonstration as_demo{.structure = built, .actions = actions};
  if (Status valid = ValidateDemonstration(as_demo); !valid.ok()) {
    return fuzz::CheckRefusal(valid), 0;
  }
  if (!plan.grid().empty()) {
    StatusOr<Structure> grid = Structure::Parse(spec, plan.grid());
    if (!grid.ok()) return fuzz::CheckRefusal(grid.status()), 0;
    if (!(*grid == built)) return 0;
  }
  // Accepted: the plan is a complete, valid build of `built`, one placement per block.
  FUZZ_CHECK(static_cast<int>(actions.size()) == built.block_count());
  State state(built);
  for (const Action& a : actions) FUZZ_CHECK(state.Apply(a).ok());
  FUZZ_CHECK(state.IsComplete());
  return 0;
}
