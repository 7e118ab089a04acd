// Fuzzes the predictor's request validation with requests built from the fuzzer's bytes, on the
// default workspace with the uniform-valid policy standing in for a served model (the checks do
// not depend on the network). The first byte chooses the message:
//   0: PredictNextRequest: the grid, then actions_so_far or built_grid as PredictNext takes them
//      (services/predictor/predictor_service.cc: Target, CurrentState); the state reached then
//      yields a valid-action mask and an encoding;
//   1: ScorePlanRequest: the grid, the actions as convert::ActionFromProto and the workspace
//      bounds check take them, then planning::ScorePlan;
//   2: PlanRequest: the grid, then planning::Plan (greedy, or a beam of at most 4 here).
// The predictor's checks are file-local functions of its handler file, so this target drives
// the same conversion and core functions in the same order. Properties: refusals are client
// errors; a state reached is consistent; a plan returned builds the structure.
#include "core/planning/planner.h"
#include "core/state.h"
#include "robotteam/v1/predictor.pb.h"
#include "services/common/convert.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_proto.h"

using namespace robotteam;

namespace {

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

StatusOr<Structure> Target(const std::string& grid) {
  if (grid.empty()) return Status::InvalidArgument("grid: required");
  return Structure::ParseValid(Spec(), grid);
}

StatusOr<std::vector<int>> ActionIds(const google::protobuf::RepeatedPtrField<v1::Action>& actions) {
  std::vector<int> ids;
  for (const v1::Action& proto : actions) {
    StatusOr<Action> a = convert::ActionFromProto(Spec(), proto);
    if (!a.ok()) return a.status();
    if (!Spec().Contains(a->cell)) return Status::InvalidArgument("outside the workspace");
    ids.push_back(Spec().ActionId(*a));
  }
  return ids;
}

void PredictNext(const v1::PredictNextRequest& r) {
  StatusOr<Structure> target = Target(r.grid());
  if (!target.ok()) return fuzz::CheckRefusal(target.status());
  std::optional<State> state;
  if (!r.built_grid().empty()) {
    StatusOr<Structure> built = Structure::Parse(Spec(), r.built_grid());
    if (!built.ok()) return fuzz::CheckRefusal(built.status());
    StatusOr<State> s = planning::StateFromBuilt(*target, *built);
    if (!s.ok()) return fuzz::CheckRefusal(s.status());
    FUZZ_CHECK(s->built() == *built);
    state = std::move(*s);
  } else {
    StatusOr<std::vector<int>> ids = ActionIds(r.actions_so_far());
    if (!ids.ok()) return fuzz::CheckRefusal(ids.status());
    state.emplace(*target);
    for (int id : *ids) {
      Status s = state->Apply(Spec().ActionAt(id));
      if (!s.ok()) return fuzz::CheckRefusal(s);
    }
    FUZZ_CHECK(state->placed_count() == static_cast<int>(ids->size()));
  }
  const std::vector<int> valid = state->ValidActionIds();
  FUZZ_CHECK(valid.empty() == state->IsComplete());
  for (int id : valid) FUZZ_CHECK(state->CanApply(id));
  std::vector<float> encoding(static_cast<size_t>(Spec().action_count()));
  state->Encode(encoding.data());
}

void ScorePlan(const v1::ScorePlanRequest& r) {
  StatusOr<Structure> target = Target(r.grid());
  if (!target.ok()) return fuzz::CheckRefusal(target.status());
  StatusOr<std::vector<int>> ids = ActionIds(r.actions());
  if (!ids.ok()) return fuzz::CheckRefusal(ids.status());
  StatusOr<planning::PlanScore> score =
      planning::ScorePlan(training::UniformValidPolicy(), *target, *ids);
  if (!score.ok()) return fuzz::CheckRefusal(score.status());
  FUZZ_CHECK(score->steps.size() == ids->size());
  FUZZ_CHECK(static_cast<int>(ids->size()) == target->block_count());
}

void Plan(const v1::PlanRequest& r) {
  StatusOr<Structure> target = Target(r.grid());
  if (!target.ok()) return fuzz::CheckRefusal(target.status());
  planning::PlanOptions options;
  if (r.strategy() == v1::BEAM) options.beam_width = 1 + (static_cast<uint32_t>(r.beam_width()) % 4);
  StatusOr<planning::PlanResult> plan = planning::Plan(training::UniformValidPolicy(), *target, options);
  FUZZ_CHECK(plan.ok());
  State state(*target);
  for (int id : plan->actions) FUZZ_CHECK(state.Apply(Spec().ActionAt(id)).ok());
  FUZZ_CHECK(state.IsComplete());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::QuietProtobuf();
  if (size == 0) return 0;
  const int size_rest = static_cast<int>(size - 1);
  switch (data[0] % 3) {
    case 0: {
      v1::PredictNextRequest r;
      if (r.ParseFromArray(data + 1, size_rest)) PredictNext(r);
      break;
    }
    case 1: {
      v1::ScorePlanRequest r;
      if (r.ParseFromArray(data + 1, size_rest)) ScorePlan(r);
      break;
    }
    default: {
      v1::PlanRequest r;
      if (r.ParseFromArray(data + 1, size_rest)) Plan(r);
      break;
    }
  }
  return 0;
}
