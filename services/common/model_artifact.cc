#include "services/common/model_artifact.h"

#include "core/sha256.h"
#include "services/common/convert.h"

namespace robotteam::artifact {

void ArchitectureToProto(const nn::Architecture& arch, const training::ModelInput& input,
                         v1::ModelArchitecture* proto) {
  proto->clear_conv_channels();
  for (int c : arch.conv_channels) proto->add_conv_channels(c);
  proto->clear_dense_units();
  for (int d : arch.dense_units) proto->add_dense_units(d);
  proto->set_dropout(arch.dropout);
  proto->set_input_encoding(InputEncodingToProto(input.encoding));
  proto->set_demonstrator_embedding_dim(input.embedding_dim);
  proto->clear_demonstrators();
  for (const std::string& d : input.demonstrators) proto->add_demonstrators(d);
  proto->set_head(HeadToProto(arch.head));
  proto->set_global_context(arch.global_context);
  proto->set_cell_features(input.cell_features);
}

v1::ModelHead HeadToProto(nn::Head head) {
  return head == nn::Head::kPerCell ? v1::HEAD_PER_CELL : v1::HEAD_DENSE;
}

StatusOr<nn::Head> HeadFromProto(int value, const std::string& field) {
  switch (value) {
    case v1::MODEL_HEAD_UNSPECIFIED:
    case v1::HEAD_DENSE:
      return nn::Head::kDense;
    case v1::HEAD_PER_CELL:
      return nn::Head::kPerCell;
    default:
      return Status::InvalidArgument(field + ": " + std::to_string(value) +
                                     " is not a known kind of network head (this build knows "
                                     "HEAD_DENSE and HEAD_PER_CELL)");
  }
}

StatusOr<training::InputEncoding> InputEncodingFromProto(int value, const std::string& field) {
  switch (value) {
    case v1::INPUT_ENCODING_UNSPECIFIED:
    case v1::STATE_ONLY:
      return training::InputEncoding::kStateOnly;
    case v1::STATE_AND_HISTORY:
      return training::InputEncoding::kStateAndHistory;
    default:
      return Status::InvalidArgument(field + ": " + std::to_string(value) +
                                     " is not a known encoding");
  }
}

v1::InputEncoding InputEncodingToProto(training::InputEncoding encoding) {
  return encoding == training::InputEncoding::kStateAndHistory ? v1::STATE_AND_HISTORY
                                                                : v1::STATE_ONLY;
}

StatusOr<Network> ArchitectureFromProto(const v1::ModelArchitecture& proto,
                                        const WorkspaceSpec& spec) {
  training::ModelInput input;
  StatusOr<training::InputEncoding> encoding =
      InputEncodingFromProto(proto.input_encoding(), "architecture.input_encoding");
  if (!encoding.ok()) return encoding.status();
  input.encoding = *encoding;
  if (proto.demonstrator_embedding_dim() < 0) {
    return Status::InvalidArgument("architecture.demonstrator_embedding_dim: " +
                                   std::to_string(proto.demonstrator_embedding_dim()) +
                                   " is negative");
  }
  input.embedding_dim = proto.demonstrator_embedding_dim();
  if (input.uses_person()) {
    input.demonstrators.assign(proto.demonstrators().begin(), proto.demonstrators().end());
  }
  input.cell_features = proto.cell_features();
  nn::Architecture shape;
  shape.conv_channels.assign(proto.conv_channels().begin(), proto.conv_channels().end());
  shape.dense_units.assign(proto.dense_units().begin(), proto.dense_units().end());
  StatusOr<nn::Head> head = HeadFromProto(proto.head(), "architecture.head");
  if (!head.ok()) return head.status();
  shape.head = *head;
  shape.global_context = proto.global_context();
  shape.dropout = proto.dropout();
  nn::Architecture arch = input.ArchitectureFor(spec, shape);
  return Network{.arch = std::move(arch), .input = std::move(input)};
}

namespace {

// INVALID_ARGUMENT unless `model` takes `input` in `spec` and scores its actions.
Status CheckFits(const nn::Model& model, const WorkspaceSpec& spec,
                 const training::ModelInput& input) {
  const nn::Architecture& arch = model.architecture();
  Status takes = input.CheckArchitecture(spec, arch);
  if (!takes.ok() || arch.outputs != spec.action_count() || arch.levels != spec.levels() ||
      arch.rows != spec.rows() || arch.cols != spec.cols()) {
    return Status::InvalidArgument("the model (" + arch.ToString() + ") does not fit the " +
                                   spec.ToString() + " workspace" +
                                   (takes.ok() ? "" : ": " + takes.message()));
  }
  return Status::Ok();
}

void TensorsToProto(const nn::Model& model, google::protobuf::RepeatedPtrField<v1::Tensor>* out) {
  out->Clear();
  for (const nn::NamedTensor& t : model.Parameters()) {
    v1::Tensor* tensor = out->Add();
    tensor->set_name(t.name);
    for (int64_t d : t.shape) tensor->add_shape(static_cast<int32_t>(d));
    tensor->mutable_values()->Add(t.values.begin(), t.values.end());
  }
}

// One network from its wire form. Errors name the field without the "artifact: " prefix.
StatusOr<training::TrainedNetwork> NetworkFromProto(
    const v1::ModelArchitecture& architecture,
    const google::protobuf::RepeatedPtrField<v1::Tensor>& tensors, const WorkspaceSpec& spec) {
  RT_ASSIGN_OR_RETURN(Network network, ArchitectureFromProto(architecture, spec));
  if (Status valid = network.arch.Validate(); !valid.ok()) return valid.WithContext("architecture");
  // The values are counted before the network is built: a payload of a few bytes can declare an
  // architecture of 2^28 parameters, and building and initialising that first took minutes and
  // gigabytes before the missing tensors were noticed (found by tests/fuzz/model_artifact).
  int64_t values = 0;
  for (const v1::Tensor& t : tensors) values += t.values_size();
  if (const int64_t params = network.arch.ParameterCount(); values != params) {
    return Status::InvalidArgument("tensors hold " + std::to_string(values) +
                                   " values, the architecture has " + std::to_string(params) +
                                   " parameters");
  }
  StatusOr<nn::Model> model = nn::Model::Create(network.arch, 0);
  if (!model.ok()) return model.status().WithContext("architecture");
  std::vector<nn::NamedTensor> named;
  named.reserve(static_cast<size_t>(tensors.size()));
  for (const v1::Tensor& t : tensors) {
    named.push_back({t.name(), std::vector<int64_t>(t.shape().begin(), t.shape().end()),
                     std::vector<float>(t.values().begin(), t.values().end())});
  }
  RT_RETURN_IF_ERROR(model->SetParameters(named));
  return training::TrainedNetwork{.model = std::move(*model), .input = std::move(network.input)};
}

// The mixture's wire form, both ways; errors name the field under "strategy_mixture".
void MixtureToProto(const training::StrategyMixture& m, v1::StrategyMixture* out) {
  for (const training::OrderingRule& r : m.rules) out->add_rules(r.Name());
  out->set_slip(m.slip);
  out->set_switch_rate(m.switch_rate);
  out->set_network_prior(m.network_prior);
  out->set_learned_prior(m.learned_prior);
}

constexpr char kOwnNetwork[] = "network";
constexpr char kEmbeddingRow[] = "embedding_row";

void LearnedToProto(const training::StrategyNetworks& learned, v1::StrategyMixture* out) {
  for (const training::TrainedNetwork& n : learned.networks) {
    v1::EnsembleMember* member = out->add_learned_networks();
    ArchitectureToProto(n.model.architecture(), n.input, member->mutable_architecture());
    TensorsToProto(n.model, member->mutable_tensors());
  }
  for (const training::StrategyNetworks::Strategy& s : learned.strategies) {
    v1::LearnedStrategy* strategy = out->add_learned();
    strategy->set_kind(s.person.empty() ? kOwnNetwork : kEmbeddingRow);
    strategy->set_network(s.network);
    strategy->set_person(s.person);
  }
}

// Errors name the field under "strategy_mixture".
StatusOr<training::StrategyNetworks> LearnedFromProto(const v1::StrategyMixture& proto,
                                                      const WorkspaceSpec& spec) {
  training::StrategyNetworks learned;
  for (int i = 0; i < proto.learned_networks_size(); ++i) {
    const std::string where = "strategy_mixture.learned_networks[" + std::to_string(i) + "]";
    const v1::EnsembleMember& member = proto.learned_networks(i);
    StatusOr<training::TrainedNetwork> network =
        NetworkFromProto(member.architecture(), member.tensors(), spec);
    if (!network.ok()) return network.status().WithContext(where);
    if (!network->input.uses_history()) {
      return Status::InvalidArgument(where + ": the network does not read the history");
    }
    learned.networks.push_back(std::move(*network));
  }
  for (int i = 0; i < proto.learned_size(); ++i) {
    const v1::LearnedStrategy& s = proto.learned(i);
    const std::string where = "strategy_mixture.learned[" + std::to_string(i) + "]";
    if (s.kind() != kOwnNetwork && s.kind() != kEmbeddingRow) {
      return Status::InvalidArgument(where + ".kind: \"" + s.kind() +
                                     "\" is not a known kind of learned strategy (network, "
                                     "embedding_row)");
    }
    if ((s.kind() == kOwnNetwork) != s.person().empty()) {
      return Status::InvalidArgument(where + ": a strategy of kind " + s.kind() +
                                     (s.person().empty() ? " names no person" : " names a person"));
    }
    learned.strategies.push_back({.network = s.network(), .person = s.person()});
  }
  RT_RETURN_IF_ERROR(learned.Validate().WithContext("strategy_mixture.learned"));
  return learned;
}

StatusOr<training::StrategyMixture> MixtureFromProto(const v1::StrategyMixture& proto,
                                                     const training::ModelInput& input) {
  training::StrategyMixture m{.slip = proto.slip(), .switch_rate = proto.switch_rate(),
                              .network_prior = proto.network_prior(),
                              .learned_prior = proto.learned_prior()};
  for (int i = 0; i < proto.rules_size(); ++i) {
    StatusOr<training::OrderingRule> rule = training::OrderingRule::Parse(proto.rules(i));
    if (!rule.ok()) return rule.status().WithContext("strategy_mixture.rules[" + std::to_string(i) + "]");
    m.rules.push_back(*rule);
  }
  RT_RETURN_IF_ERROR(m.Validate().WithContext("strategy_mixture"));
  if (!input.uses_history()) {
    return Status::InvalidArgument("strategy_mixture: the model does not read the history");
  }
  return m;
}

}  // namespace

training::ModelPolicy LoadedModel::Policy() const {
  std::vector<training::NetworkPolicy> members;
  members.emplace_back(model, input);
  for (const training::TrainedNetwork& n : ensemble) members.emplace_back(n.model, n.input);
  return training::ModelPolicy(std::move(members), mixture, learned.Policies());
}


StatusOr<std::string> SerializeModelArtifact(const nn::Model& model, const WorkspaceSpec& spec,
                                             v1::ModelPayload metadata,
                                             const training::ModelInput& input,
                                             std::span<const training::TrainedNetwork> ensemble,
                                             const std::optional<training::StrategyMixture>& mixture,
                                             const training::StrategyNetworks& learned) {
  RT_RETURN_IF_ERROR(CheckFits(model, spec, input));
  ArchitectureToProto(model.architecture(), input, metadata.mutable_architecture());
  convert::SpecToProto(spec, metadata.mutable_workspace());
  TensorsToProto(model, metadata.mutable_tensors());
  metadata.clear_ensemble();
  for (size_t i = 0; i < ensemble.size(); ++i) {
    const std::string where = "ensemble[" + std::to_string(i) + "]";
    if (!(ensemble[i].input == input)) {
      return Status::InvalidArgument(where + ": its input differs from the first network's");
    }
    RT_RETURN_IF_ERROR(CheckFits(ensemble[i].model, spec, input).WithContext(where));
    v1::EnsembleMember* member = metadata.add_ensemble();
    ArchitectureToProto(ensemble[i].model.architecture(), input, member->mutable_architecture());
    TensorsToProto(ensemble[i].model, member->mutable_tensors());
  }
  metadata.clear_strategy_mixture();
  if (mixture) {
    v1::StrategyMixture* out = metadata.mutable_strategy_mixture();
    MixtureToProto(*mixture, out);
    RT_RETURN_IF_ERROR(MixtureFromProto(*out, input).status());
    RT_RETURN_IF_ERROR(learned.Validate().WithContext("strategy_mixture.learned"));
    for (size_t i = 0; i < learned.networks.size(); ++i) {
      const training::TrainedNetwork& n = learned.networks[i];
      RT_RETURN_IF_ERROR(CheckFits(n.model, spec, n.input)
                             .WithContext("strategy_mixture.learned_networks[" +
                                          std::to_string(i) + "]"));
    }
    LearnedToProto(learned, out);
  } else if (!learned.empty()) {
    return Status::InvalidArgument("strategy_mixture.learned: learned strategies without a mixture");
  }
  v1::ModelArtifact artifact;
  artifact.set_format_version(kFormatVersion);
  if (!metadata.SerializeToString(artifact.mutable_payload())) {
    return Status::Internal("artifact: cannot serialise the payload");
  }
  artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
  std::string bytes;
  if (!artifact.SerializeToString(&bytes)) return Status::Internal("artifact: cannot serialise");
  return bytes;
}

StatusOr<LoadedModel> ParseModelArtifact(std::string_view bytes) {
  v1::ModelArtifact artifact;
  if (bytes.empty() || !artifact.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    return Status::DataLoss("artifact: not a model artifact (unparsable)");
  }
  if (artifact.format_version() == 0) {
    return Status::DataLoss("artifact: not a model artifact (no format version)");
  }
  if (artifact.format_version() > kFormatVersion) {
    return Status::FailedPrecondition("artifact: format version " +
                                      std::to_string(artifact.format_version()) +
                                      " is newer than this build reads (" +
                                      std::to_string(kFormatVersion) + ")");
  }
  if (Sha256Hex(artifact.payload()) != artifact.payload_sha256()) {
    return Status::DataLoss("artifact: payload checksum mismatch (the file is damaged)");
  }
  v1::ModelPayload payload;
  if (!payload.ParseFromString(artifact.payload())) {
    return Status::DataLoss("artifact: payload unparsable");
  }
  StatusOr<WorkspaceSpec> spec = convert::SpecFromProto(payload.workspace());
  if (!spec.ok()) return spec.status().WithContext("artifact: workspace");
  StatusOr<training::TrainedNetwork> first =
      NetworkFromProto(payload.architecture(), payload.tensors(), *spec);
  if (!first.ok()) return first.status().WithContext("artifact");
  std::vector<training::TrainedNetwork> ensemble;
  for (int i = 0; i < payload.ensemble_size(); ++i) {
    const std::string where = "artifact: ensemble[" + std::to_string(i) + "]";
    const v1::EnsembleMember& member = payload.ensemble(i);
    StatusOr<training::TrainedNetwork> network =
        NetworkFromProto(member.architecture(), member.tensors(), *spec);
    if (!network.ok()) return network.status().WithContext(where);
    if (!(network->input == first->input)) {
      return Status::InvalidArgument(where + ": its input differs from the first network's");
    }
    ensemble.push_back(std::move(*network));
  }
  std::optional<training::StrategyMixture> mixture;
  training::StrategyNetworks learned;
  if (payload.has_strategy_mixture()) {
    StatusOr<training::StrategyMixture> m =
        MixtureFromProto(payload.strategy_mixture(), first->input);
    if (!m.ok()) return m.status().WithContext("artifact");
    mixture = std::move(*m);
    StatusOr<training::StrategyNetworks> l = LearnedFromProto(payload.strategy_mixture(), *spec);
    if (!l.ok()) return l.status().WithContext("artifact");
    learned = std::move(*l);
    payload.mutable_strategy_mixture()->clear_learned_networks();
  }
  payload.clear_tensors();
  payload.clear_ensemble();
  return LoadedModel{.model = std::move(first->model), .input = std::move(first->input),
                     .ensemble = std::move(ensemble), .mixture = std::move(mixture),
                     .learned = std::move(learned),
                     .spec = *spec,
                     .metadata = std::move(payload), .sha256 = Sha256Hex(bytes)};
}

}  // namespace robotteam::artifact
