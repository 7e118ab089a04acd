// The model artifact: the file format that carries a trained network between the trainer, the
// store's registry and the predictor (robotteam.v1.ModelArtifact in proto/robotteam/v1/model.proto).
//
//   v1::ModelPayload metadata;                       // config, job, metrics (tensors left empty)
//   StatusOr<std::string> bytes = SerializeModelArtifact(model, spec, metadata);
//   ...
//   StatusOr<LoadedModel> loaded = ParseModelArtifact(*bytes);
//   if (!loaded.ok()) return loaded.status();        // never a crash on bad bytes
//   loaded->model.Probabilities(...);
//
// The payload is kept as bytes inside the artifact and its SHA-256 is checked before it is
// parsed, so a damaged file is refused as such rather than misread.
#pragma once

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/nn/model.h"
#include "core/status.h"
#include "core/training/model_input.h"
#include "core/training/model_policy.h"
#include "core/training/policy.h"
#include "core/training/learned_strategies.h"
#include "core/training/strategy_mixture.h"
#include "core/workspace.h"
#include "robotteam/v1/model.pb.h"

namespace robotteam::artifact {

// The format version this build writes and reads.
inline constexpr uint32_t kFormatVersion = 1;

struct LoadedModel {
  nn::Model model;
  training::ModelInput input;  // what the network is fed (history, embedding rows)
  // Further networks of an ensemble, fed the same way (empty: the one network above). Serve
  // the model through Policy(), which averages them.
  std::vector<training::TrainedNetwork> ensemble;
  // The strategy mixture around the networks, when the model has one (history-aware models).
  std::optional<training::StrategyMixture> mixture;
  // The mixture's learned strategies (learned_strategies.h), when it has them.
  training::StrategyNetworks learned;
  WorkspaceSpec spec;
  v1::ModelPayload metadata;  // everything but the tensors
  std::string sha256;         // of the whole artifact, as the registry records it

  // The model's distribution: the network's, or the mean of every network of the ensemble, with
  // the strategy mixture around them when there is one. The policy reads this LoadedModel,
  // which must outlive it and stay where it is.
  training::ModelPolicy Policy() const;
};

// The network, its input, its workspace and the metadata as artifact bytes. `metadata`'s
// architecture, workspace and tensors are filled from `model`, `input` and `spec` (whatever it
// holds there is replaced), and its ensemble from `ensemble`, further networks whose
// distributions are averaged with the first's, and the strategy mixture. INVALID_ARGUMENT when
// a model does not take its input in the spec (input channels, embedding rows, output size),
// when an ensemble member's input differs from `input` ("ensemble[0]: ..."), or for a mixture
// that is out of range or around a model that does not read the history
// ("strategy_mixture: ...") or whose learned strategies are not (no mixture, a network that
// does not fit, "strategy_mixture.learned[0]: ...").
StatusOr<std::string> SerializeModelArtifact(
    const nn::Model& model, const WorkspaceSpec& spec, v1::ModelPayload metadata,
    const training::ModelInput& input = {},
    std::span<const training::TrainedNetwork> ensemble = {},
    const std::optional<training::StrategyMixture>& mixture = std::nullopt,
    const training::StrategyNetworks& learned = {});

// Errors, each naming what is wrong:
//   DATA_LOSS "artifact: not a model artifact (unparsable)" / "... payload checksum mismatch"
//     / "... payload unparsable" (damage or truncation)
//   FAILED_PRECONDITION "artifact: format version 9 is newer than this build reads (1)"
//   INVALID_ARGUMENT "artifact: workspace: ...", "artifact: architecture: ...",
//     "artifact: architecture.input_encoding: 7 is not a known encoding",
//     "artifact: architecture.head: 7 is not a known kind of network head ...",
//     "artifact: ensemble[0]: ..." (a member's architecture or tensors, or an input that
//     differs from the first network's), "artifact: strategy_mixture: ..." (a rule name, a value
//     out of range, or a model that does not read the history),
//     "artifact: strategy_mixture.learned[0].kind: \"tree\" is not a known kind of learned
//     strategy (network, embedding_row)", "artifact: strategy_mixture.learned_networks[0]: ...",
//     "artifact: the architecture does not fit the workspace (...)", "artifact: tensor ...: ..."
StatusOr<LoadedModel> ParseModelArtifact(std::string_view bytes);

// Conversions between the proto architecture and nn's shape plus the model's input (input
// channels, sizes and outputs come from the workspace and the input encoding).
void ArchitectureToProto(const nn::Architecture& arch, const training::ModelInput& input,
                         v1::ModelArchitecture* proto);
// The wire form of an input encoding and training's, both ways (one place for the mapping).
// UNSPECIFIED reads as STATE_ONLY; an unknown value is INVALID_ARGUMENT
// "<field>: 7 is not a known encoding".
StatusOr<training::InputEncoding> InputEncodingFromProto(int value, const std::string& field);
v1::InputEncoding InputEncodingToProto(training::InputEncoding encoding);
// The same for the network's head: UNSPECIFIED reads as HEAD_DENSE (the paper's, and every model
// trained before heads existed); an unknown value is INVALID_ARGUMENT "<field>: 7 is not a known
// kind of network head ...", so an artifact from a newer build is refused by name.
StatusOr<nn::Head> HeadFromProto(int value, const std::string& field);
v1::ModelHead HeadToProto(nn::Head head);

struct Network {
  nn::Architecture arch;
  training::ModelInput input;
};
// INVALID_ARGUMENT for an unknown input encoding or head, or a negative embedding size, naming
// the field.
StatusOr<Network> ArchitectureFromProto(const v1::ModelArchitecture& proto,
                                        const WorkspaceSpec& spec);

}  // namespace robotteam::artifact
