// Fuzzes the check a plan passes before the robot team executes it (convert::CheckPlan, which
// TeamControl::ExecutePlan calls; its step conversion also guards a Build's plan from the
// predictor) with an ExecutePlanRequest built from the fuzzer's bytes. Properties: refusals are
// client errors; an accepted plan places each block exactly once and replays into the structure
// it claims.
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
  StatusOr<convert::CheckedPlan> plan = convert::CheckPlan(spec, request.plan());
  if (!plan.ok()) return fuzz::CheckRefusal(plan.status()), 0;
  // Accepted: the plan is a complete, valid build of its structure, one placement per block.
  FUZZ_CHECK(static_cast<int>(plan->actions.size()) == plan->structure.block_count());
  State state(plan->structure);
  for (const Action& a : plan->actions) FUZZ_CHECK(state.Apply(a).ok());
  FUZZ_CHECK(state.IsComplete());
  return 0;
}
