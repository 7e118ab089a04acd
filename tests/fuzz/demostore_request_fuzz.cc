// Fuzzes the demostore's request validation with requests built from the fuzzer's bytes. The
// first byte chooses the message the rest is parsed as:
//   even: SubmitDemonstrationRequest, validated as SubmitDemonstration does before it touches
//         the store (services/demostore/demostore_service.cc): the workspace name, then
//         convert::DemonstrationFromProto on the default workspace, then ValidateDemonstration
//         (what storage::Store checks before inserting);
//   odd:  CreateWorkspaceRequest: convert::SpecFromProto, as CreateWorkspace does.
// Properties: refusals are client errors with a message; what is accepted converts back to a
// message that is accepted again as the same value.
#include "core/replay.h"
#include "services/common/convert.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_proto.h"

using namespace robotteam;

namespace {

void Submit(const uint8_t* data, size_t size) {
  v1::SubmitDemonstrationRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return;
  const v1::Demonstration& in = request.demonstration();
  StatusOr<std::string> workspace = convert::ParseWorkspaceName(in.workspace());
  if (!workspace.ok()) return fuzz::CheckRefusal(workspace.status());
  StatusOr<Demonstration> demo = convert::DemonstrationFromProto(WorkspaceSpec::Default(), in);
  if (!demo.ok()) return fuzz::CheckRefusal(demo.status());
  if (Status valid = ValidateDemonstration(*demo); !valid.ok()) return fuzz::CheckRefusal(valid);
  v1::Demonstration out;
  convert::DemonstrationToProto(*demo, &out);
  StatusOr<Demonstration> back = convert::DemonstrationFromProto(WorkspaceSpec::Default(), out);
  FUZZ_CHECK(back.ok());
  FUZZ_CHECK(*back == *demo);
}

void CreateWorkspace(const uint8_t* data, size_t size) {
  v1::CreateWorkspaceRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return;
  StatusOr<WorkspaceSpec> spec = convert::SpecFromProto(request.spec());
  if (!spec.ok()) return fuzz::CheckRefusal(spec.status());
  FUZZ_CHECK(spec->cell_count() == spec->levels() * spec->rows() * spec->cols());
  v1::WorkspaceSpec out;
  convert::SpecToProto(*spec, &out);
  StatusOr<WorkspaceSpec> back = convert::SpecFromProto(out);
  FUZZ_CHECK(back.ok());
  FUZZ_CHECK(*back == *spec);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::QuietProtobuf();
  if (size == 0) return 0;
  if (data[0] & 1) {
    CreateWorkspace(data + 1, size - 1);
  } else {
    Submit(data + 1, size - 1);
  }
  return 0;
}
