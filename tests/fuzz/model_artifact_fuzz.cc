// Fuzzes the model artifact loader (services/common/model_artifact.h). The first byte chooses
// what the rest is: raw artifact bytes (checksum and all), or a ModelPayload that is wrapped in
// an artifact with the right checksum, so that mutations reach the workspace, architecture and
// tensor checks behind the SHA-256. Properties: bad bytes are refused with DATA_LOSS,
// FAILED_PRECONDITION or INVALID_ARGUMENT, never a crash, a huge allocation or an internal
// error; a model loaded fits its workspace and serialises back to an artifact that loads.
#include "core/sha256.h"
#include "services/common/model_artifact.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_proto.h"

using namespace robotteam;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::QuietProtobuf();
  if (size == 0) return 0;
  std::string bytes(fuzz::AsText(data + 1, size - 1));
  if (data[0] & 1) {
    v1::ModelArtifact artifact;
    artifact.set_format_version(data[0] & 2 ? artifact::kFormatVersion : 1 + (data[0] >> 2));
    artifact.set_payload_sha256(Sha256Hex(bytes));
    artifact.set_payload(std::move(bytes));
    bytes = artifact.SerializeAsString();
  }
  StatusOr<artifact::LoadedModel> loaded = artifact::ParseModelArtifact(bytes);
  if (!loaded.ok()) {
    const StatusCode code = loaded.status().code();
    FUZZ_CHECK(code == StatusCode::kDataLoss || code == StatusCode::kFailedPrecondition ||
               code == StatusCode::kInvalidArgument);
    FUZZ_CHECK(loaded.status().message().starts_with("artifact: "));
    return 0;
  }
  // The network takes the block types plus the input's extra (history) channels of every cell.
  FUZZ_CHECK(loaded->model.input_size() ==
             (loaded->spec.type_count() + loaded->input.extra_channels()) * loaded->spec.cell_count());
  FUZZ_CHECK(loaded->sha256 == Sha256Hex(bytes));
  StatusOr<std::string> again =
      artifact::SerializeModelArtifact(loaded->model, loaded->spec, loaded->metadata, loaded->input,
                                       loaded->ensemble, loaded->mixture);
  FUZZ_CHECK(again.ok());
  StatusOr<artifact::LoadedModel> reloaded = artifact::ParseModelArtifact(*again);
  FUZZ_CHECK(reloaded.ok());
  FUZZ_CHECK(reloaded->spec == loaded->spec);
  return 0;
}
