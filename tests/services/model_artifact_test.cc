// The model artifact: round trip, and every kind of bad bytes refused with a clear error.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "core/generate.h"
#include "core/sha256.h"
#include "core/state.h"
#include "core/training/evaluation.h"
#include "robotteam/v1/model.pb.h"
#include "services/common/convert.h"
#include "services/common/model_artifact.h"

namespace robotteam::artifact {
namespace {

using ::testing::HasSubstr;

nn::Model SmallModel(const WorkspaceSpec& spec, uint64_t seed = 3) {
  nn::Architecture arch = nn::Architecture::ForWorkspace(spec);
  arch.conv_channels = {4, 6};
  arch.dense_units = {16};
  return *nn::Model::Create(arch, seed);
}

std::string Bytes(const nn::Model& model, const WorkspaceSpec& spec) {
  v1::ModelPayload metadata;
  metadata.set_training_job("trainingJobs/7");
  metadata.mutable_metrics()->add_top_k_accuracy(0.5);
  return *SerializeModelArtifact(model, spec, metadata);
}

// A small model's artifact with its payload changed by `edit` and its checksum made to match,
// as a damaged-but-consistent or a newer build's file would be.
template <typename Edit>
std::string TamperedArtifact(const Edit& edit) {
  std::string bytes = Bytes(SmallModel(WorkspaceSpec::Default()), WorkspaceSpec::Default());
  v1::ModelArtifact artifact;
  EXPECT_TRUE(artifact.ParseFromString(bytes));
  v1::ModelPayload payload;
  EXPECT_TRUE(payload.ParseFromString(artifact.payload()));
  edit(payload);
  artifact.set_payload(payload.SerializeAsString());
  artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
  return artifact.SerializeAsString();
}

TEST(ModelArtifactTest, RoundTripPredictsTheSame) {
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    nn::Model model = SmallModel(*spec);
    StatusOr<LoadedModel> loaded = ParseModelArtifact(Bytes(model, *spec));
    ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
    EXPECT_EQ(loaded->spec, *spec);
    EXPECT_EQ(loaded->metadata.training_job(), "trainingJobs/7");
    EXPECT_EQ(loaded->metadata.tensors_size(), 0);
    EXPECT_EQ(loaded->model.architecture(), model.architecture());
    std::mt19937_64 rng(1);
    State state(RandomValidStructure(*spec, rng, 0.5));
    std::vector<float> x(model.input_size()), a(model.output_size()), b(model.output_size());
    state.Encode(x.data());
    model.Probabilities(x.data(), nullptr, a.data());
    loaded->model.Probabilities(x.data(), nullptr, b.data());
    EXPECT_EQ(a, b);
  }
}

TEST(ModelArtifactTest, FlippedByteIsDataLoss) {
  std::string bytes = Bytes(SmallModel(WorkspaceSpec::Default()), WorkspaceSpec::Default());
  bytes[bytes.size() / 2] ^= 0x5a;
  StatusOr<LoadedModel> loaded = ParseModelArtifact(bytes);
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
}

TEST(ModelArtifactTest, TruncatedIsDataLoss) {
  std::string bytes = Bytes(SmallModel(WorkspaceSpec::Default()), WorkspaceSpec::Default());
  for (size_t keep : {size_t{0}, size_t{3}, bytes.size() / 3, bytes.size() - 1}) {
    StatusOr<LoadedModel> loaded = ParseModelArtifact(std::string_view(bytes).substr(0, keep));
    EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss) << keep;
  }
}

TEST(ModelArtifactTest, GarbageIsNotAnArtifact) {
  StatusOr<LoadedModel> loaded = ParseModelArtifact("this is not a model");
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
  EXPECT_THAT(loaded.status().message(), HasSubstr("artifact:"));
}

TEST(ModelArtifactTest, NewerFormatIsRefused) {
  v1::ModelArtifact artifact;
  artifact.ParseFromString(Bytes(SmallModel(WorkspaceSpec::Default()), WorkspaceSpec::Default()));
  artifact.set_format_version(9);
  StatusOr<LoadedModel> loaded = ParseModelArtifact(artifact.SerializeAsString());
  EXPECT_EQ(loaded.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(loaded.status().message(), HasSubstr("format version 9 is newer than this build reads (1)"));
}

TEST(ModelArtifactTest, MismatchedTensorShapeIsNamed) {
  StatusOr<LoadedModel> loaded = ParseModelArtifact(TamperedArtifact([](v1::ModelPayload& p) {
    p.mutable_architecture()->set_dense_units(0, 17);  // the tensors say 16
  }));
  EXPECT_EQ(loaded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(), HasSubstr("artifact: tensor"));
}

// A per-cell network with global context, history and cell-feature input round-trips and
// predicts the same after loading; the predictor encodes its input from the artifact alone.
TEST(ModelArtifactTest, PerCellNetworkWithCellFeaturesRoundTrips) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  training::ModelInput input{.encoding = training::InputEncoding::kStateAndHistory,
                             .cell_features = true};
  nn::Architecture shape;
  shape.conv_channels = {4, 4};
  shape.dense_units = {8};
  shape.head = nn::Head::kPerCell;
  shape.global_context = true;
  nn::Model model = *nn::Model::Create(input.ArchitectureFor(spec, shape), 5);
  StatusOr<std::string> bytes = SerializeModelArtifact(model, spec, {}, input);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  StatusOr<LoadedModel> loaded = ParseModelArtifact(*bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->input, input);
  EXPECT_EQ(loaded->model.architecture(), model.architecture());
  EXPECT_EQ(loaded->metadata.architecture().head(), v1::HEAD_PER_CELL);
  std::mt19937_64 rng(2);
  State state(RandomValidStructure(spec, rng, 0.5));
  const std::vector<int> history;
  std::vector<float> x(model.input_size()), a(90), b(90);
  loaded->input.Encode(state, history, x.data());
  model.Probabilities(x.data(), nullptr, a.data());
  loaded->model.Probabilities(x.data(), nullptr, b.data());
  EXPECT_EQ(a, b);
}

// An ensemble's networks round-trip, and the loaded model serves the mean of their
// distributions, alone and in a batch; an artifact without an ensemble is its one network.
TEST(ModelArtifactTest, AnEnsembleRoundTripsAndServesTheMeanOfItsNetworks) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  nn::Model first = SmallModel(spec, 3);
  std::vector<training::TrainedNetwork> ensemble;
  ensemble.push_back({.model = SmallModel(spec, 4), .input = {}});
  ensemble.push_back({.model = SmallModel(spec, 5), .input = {}});
  StatusOr<std::string> bytes = SerializeModelArtifact(first, spec, {}, {}, ensemble);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  StatusOr<LoadedModel> loaded = ParseModelArtifact(*bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_EQ(loaded->ensemble.size(), 2u);
  EXPECT_EQ(loaded->metadata.ensemble_size(), 0);  // the tensors are in the networks now
  std::mt19937_64 rng(1);
  State state(RandomValidStructure(spec, rng, 0.5));
  std::vector<float> x(first.input_size()), want(90, 0.0f), one(90);
  std::vector<uint8_t> valid = state.ValidActionMask();
  state.Encode(x.data());
  for (const nn::Model* m : {&first, &ensemble[0].model, &ensemble[1].model}) {
    m->Probabilities(x.data(), valid.data(), one.data());
    for (int a = 0; a < 90; ++a) want[a] += one[a] / 3;
  }
  const training::ModelPolicy policy = loaded->Policy();
  ASSERT_EQ(policy.networks().members().size(), 3u);
  EXPECT_EQ(policy.mixture(), nullptr);
  std::vector<float> got(90), batch(180);
  policy.Distribution(state, {}, /*masked=*/true, got.data());
  const training::PolicyQuery query{.state = &state};
  const std::vector<training::PolicyQuery> queries{query, query};
  policy.Distributions(queries, batch.data());
  for (int a = 0; a < 90; ++a) {
    EXPECT_NEAR(got[a], want[a], 1e-5) << a;
    EXPECT_NEAR(batch[a], want[a], 1e-5) << a;
    EXPECT_NEAR(batch[90 + a], want[a], 1e-5) << a;
  }
  StatusOr<LoadedModel> single = ParseModelArtifact(Bytes(first, spec));
  ASSERT_TRUE(single.ok());
  EXPECT_TRUE(single->ensemble.empty());
  EXPECT_EQ(single->Policy().networks().members().size(), 1u);
}

TEST(ModelArtifactTest, AnEnsembleMemberOfAnotherInputIsRefusedNamingIt) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const training::ModelInput ab{.embedding_dim = 2, .demonstrators = {"a", "b"}};
  const training::ModelInput cd{.embedding_dim = 2, .demonstrators = {"c", "d"}};
  const nn::Architecture arch = ab.ArchitectureFor(spec, SmallModel(spec).architecture());
  std::vector<training::TrainedNetwork> ensemble;
  ensemble.push_back({.model = *nn::Model::Create(arch, 1), .input = cd});
  const nn::Model first = *nn::Model::Create(arch, 2);
  EXPECT_THAT(SerializeModelArtifact(first, spec, {}, ab, ensemble).status().message(),
              HasSubstr("ensemble[0]: its input differs from the first network's"));

  // The same written into a file by hand: refused on loading, naming the member.
  ensemble[0].input = ab;
  StatusOr<std::string> bytes = SerializeModelArtifact(first, spec, {}, ab, ensemble);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  auto edited = [&](const auto& edit) {
    v1::ModelArtifact artifact;
    EXPECT_TRUE(artifact.ParseFromString(*bytes));
    v1::ModelPayload payload;
    EXPECT_TRUE(payload.ParseFromString(artifact.payload()));
    edit(*payload.mutable_ensemble(0));
    artifact.set_payload(payload.SerializeAsString());
    artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
    return ParseModelArtifact(artifact.SerializeAsString());
  };
  StatusOr<LoadedModel> loaded = edited([](v1::EnsembleMember& m) {
    m.mutable_architecture()->set_demonstrators(0, "c");
  });
  EXPECT_EQ(loaded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              HasSubstr("artifact: ensemble[0]: its input differs from the first network's"));
  loaded = edited([](v1::EnsembleMember& m) { m.clear_tensors(); });
  EXPECT_THAT(loaded.status().message(),
              HasSubstr("artifact: ensemble[0]: tensors hold 0 values, the architecture has"));
  EXPECT_TRUE(edited([](v1::EnsembleMember&) {}).ok());
}

// The served policy gives the same masked distributions as `direct` at every step of the
// network's greedy roll-out of `target`, each with the order so far as its history.
void ExpectSameAlongRollout(const training::NextActionPolicy& served,
                            const training::NextActionPolicy& direct,
                            const training::NextActionPolicy& network, const Structure& target) {
  bool complete = false;
  const std::vector<int> order = training::GreedyRollout(network, target, true, &complete);
  State state(target);
  std::vector<float> a(90), b(90);
  for (size_t t = 0; t < order.size(); ++t) {
    const training::PolicyContext context{.history = std::span(order).subspan(0, t)};
    served.Distribution(state, context, true, a.data());
    direct.Distribution(state, context, true, b.data());
    for (int i = 0; i < 90; ++i) EXPECT_NEAR(a[i], b[i], 1e-6);
    state.ApplyUnchecked(order[t]);
  }
}

// A history-aware model's strategy mixture round-trips and is what the loaded model serves; one
// around a state-only model, or out of range, is refused naming the field.
TEST(ModelArtifactTest, AStrategyMixtureRoundTripsAndIsServed) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const training::ModelInput history{.encoding = training::InputEncoding::kStateAndHistory};
  const nn::Model model =
      *nn::Model::Create(history.ArchitectureFor(spec, SmallModel(spec).architecture()), 3);
  const training::StrategyMixture mixture{.rules = training::AllOrderingRules(),
                                          .slip = 0.2, .switch_rate = 0.03,
                                          .network_prior = 0.6};
  StatusOr<std::string> bytes = SerializeModelArtifact(model, spec, {}, history, {}, mixture);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  StatusOr<LoadedModel> loaded = ParseModelArtifact(*bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_TRUE(loaded->mixture.has_value());
  EXPECT_EQ(loaded->mixture->rules, mixture.rules);
  EXPECT_DOUBLE_EQ(loaded->mixture->slip, 0.2);
  EXPECT_DOUBLE_EQ(loaded->mixture->switch_rate, 0.03);
  EXPECT_DOUBLE_EQ(loaded->mixture->network_prior, 0.6);
  const training::ModelPolicy policy = loaded->Policy();
  ASSERT_NE(policy.mixture(), nullptr);
  // What it serves is the mixture's, around the loaded network.
  std::mt19937_64 rng(3);
  const Structure target = RandomValidStructure(spec, rng, 0.6);
  const training::NetworkPolicy network(model, history);
  const training::StrategyMixturePolicy direct(&network, mixture);
  ExpectSameAlongRollout(policy, direct, network, target);

  EXPECT_THAT(SerializeModelArtifact(SmallModel(spec), spec, {}, {}, {}, mixture).status().message(),
              HasSubstr("strategy_mixture: the model does not read the history"));
  training::StrategyMixture bad = mixture;
  bad.network_prior = 2;
  EXPECT_THAT(SerializeModelArtifact(model, spec, {}, history, {}, bad).status().message(),
              HasSubstr("strategy_mixture: network_prior: 2 is not in range"));
  // Written by hand with a rule this build does not know: refused on loading, naming it.
  v1::ModelArtifact artifact;
  ASSERT_TRUE(artifact.ParseFromString(*bytes));
  v1::ModelPayload payload;
  ASSERT_TRUE(payload.ParseFromString(artifact.payload()));
  payload.mutable_strategy_mixture()->set_rules(3, "spiral");
  artifact.set_payload(payload.SerializeAsString());
  artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
  StatusOr<LoadedModel> refused = ParseModelArtifact(artifact.SerializeAsString());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(), HasSubstr("artifact: strategy_mixture.rules[3]: "));
}

// Learned strategies (a network of its own, and two rows of a strategy network's embedding)
// round-trip inside the mixture and are served; an artifact without them (every older one)
// still loads; a strategy of an unknown kind, or a row its network does not have, is refused
// naming it.
TEST(ModelArtifactTest, LearnedStrategiesRoundTripAndUnknownKindsAreRefused) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const training::ModelInput history{.encoding = training::InputEncoding::kStateAndHistory};
  const nn::Architecture shape = SmallModel(spec).architecture();
  const nn::Model model = *nn::Model::Create(history.ArchitectureFor(spec, shape), 3);
  training::ModelInput rows = history;
  rows.embedding_dim = 2;
  rows.demonstrators = {"strategy 1", "strategy 2"};
  training::StrategyNetworks learned;
  learned.networks.push_back(
      {.model = *nn::Model::Create(history.ArchitectureFor(spec, shape), 4), .input = history});
  learned.networks.push_back(
      {.model = *nn::Model::Create(rows.ArchitectureFor(spec, shape), 5), .input = rows});
  learned.strategies = {{.network = 0}, {.network = 1, .person = "strategy 1"},
                        {.network = 1, .person = "strategy 2"}};
  const training::StrategyMixture mixture{.slip = 0.2, .switch_rate = 0.03,
                                          .network_prior = 0.4, .learned_prior = 0.6};
  StatusOr<std::string> bytes =
      SerializeModelArtifact(model, spec, {}, history, {}, mixture, learned);
  ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
  StatusOr<LoadedModel> loaded = ParseModelArtifact(*bytes);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_TRUE(loaded->mixture.has_value());
  EXPECT_DOUBLE_EQ(loaded->mixture->learned_prior, 0.6);
  EXPECT_TRUE(loaded->mixture->rules.empty());
  ASSERT_EQ(loaded->learned.networks.size(), 2u);
  ASSERT_EQ(loaded->learned.strategies.size(), 3u);
  EXPECT_EQ(loaded->learned.strategies[2].person, "strategy 2");
  EXPECT_EQ(loaded->metadata.strategy_mixture().learned_networks_size(), 0);  // weights not kept twice
  // What it serves is the mixture of the loaded network and the three strategies.
  const training::ModelPolicy policy = loaded->Policy();
  const training::NetworkPolicy network(model, history);
  const std::vector<training::StrategyPolicy> strategies = learned.Policies();
  const training::StrategyMixturePolicy direct(
      &network, mixture, {&strategies[0], &strategies[1], &strategies[2]});
  std::mt19937_64 rng(5);
  const Structure target = RandomValidStructure(spec, rng, 0.6);
  ExpectSameAlongRollout(policy, direct, network, target);
  // An artifact written before learned strategies: the mixture alone.
  const training::StrategyMixture older{.rules = training::AllOrderingRules()};
  StatusOr<LoadedModel> old = ParseModelArtifact(
      *SerializeModelArtifact(model, spec, {}, history, {}, older));
  ASSERT_TRUE(old.ok()) << old.status().ToString();
  EXPECT_TRUE(old->learned.empty());
  EXPECT_DOUBLE_EQ(old->mixture->learned_prior, 0);

  auto edited = [&](auto edit) {
    v1::ModelArtifact artifact;
    EXPECT_TRUE(artifact.ParseFromString(*bytes));
    v1::ModelPayload payload;
    EXPECT_TRUE(payload.ParseFromString(artifact.payload()));
    edit(*payload.mutable_strategy_mixture());
    artifact.set_payload(payload.SerializeAsString());
    artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
    return ParseModelArtifact(artifact.SerializeAsString());
  };
  StatusOr<LoadedModel> refused =
      edited([](v1::StrategyMixture& m) { m.mutable_learned(1)->set_kind("decision_tree"); });
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(refused.status().message(),
              HasSubstr("artifact: strategy_mixture.learned[1].kind: \"decision_tree\" is not a "
                        "known kind of learned strategy"));
  refused = edited([](v1::StrategyMixture& m) { m.mutable_learned(2)->set_person("strategy 9"); });
  EXPECT_THAT(refused.status().message(),
              HasSubstr("strategy_mixture.learned: strategies[2]: person \"strategy 9\" is not a "
                        "row of network 1's embedding"));
  refused = edited([](v1::StrategyMixture& m) { m.mutable_learned(0)->set_network(7); });
  EXPECT_THAT(refused.status().message(), HasSubstr("strategies[0]: network 7 of 2"));
  refused = edited([](v1::StrategyMixture& m) { m.mutable_learned_networks(0)->clear_tensors(); });
  EXPECT_THAT(refused.status().message(),
              HasSubstr("artifact: strategy_mixture.learned_networks[0]: tensors hold 0 values"));
  EXPECT_THAT(SerializeModelArtifact(model, spec, {}, history, {}, std::nullopt, learned)
                  .status().message(),
              HasSubstr("learned strategies without a mixture"));
}

// An artifact of a head this build does not know (a newer build's) is refused naming it.
TEST(ModelArtifactTest, UnknownHeadIsRefusedNamingIt) {
  StatusOr<LoadedModel> loaded = ParseModelArtifact(TamperedArtifact([](v1::ModelPayload& p) {
    p.mutable_architecture()->set_head(static_cast<v1::ModelHead>(7));
  }));
  EXPECT_EQ(loaded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(),
              HasSubstr("architecture.head: 7 is not a known kind of network head"));
}

// A model written before heads existed (no head, no context, no cell features) still loads as
// the paper's dense network.
TEST(ModelArtifactTest, AnArtifactWithoutAHeadLoadsAsTheDenseNetwork) {
  StatusOr<LoadedModel> loaded = ParseModelArtifact(
      TamperedArtifact([](v1::ModelPayload& p) { p.mutable_architecture()->clear_head(); }));
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->model.architecture().head, nn::Head::kDense);
  EXPECT_FALSE(loaded->input.cell_features);
}

// A payload of a few bytes declaring a network of ~2^28 parameters and no tensors: refused by
// counting the values before the network is built (building it first took minutes and
// gigabytes; found by tests/fuzz/model_artifact).
TEST(ModelArtifactTest, HugeArchitectureWithoutTensorsIsRefusedBeforeBuilding) {
  v1::ModelPayload payload;
  payload.mutable_architecture()->add_conv_channels(1024);
  payload.mutable_architecture()->add_conv_channels(1024);
  payload.mutable_architecture()->add_dense_units(4096);
  convert::SpecToProto(WorkspaceSpec::Default(), payload.mutable_workspace());
  v1::ModelArtifact artifact;
  artifact.set_format_version(kFormatVersion);
  artifact.set_payload(payload.SerializeAsString());
  artifact.set_payload_sha256(Sha256Hex(artifact.payload()));
  StatusOr<LoadedModel> loaded = ParseModelArtifact(artifact.SerializeAsString());
  EXPECT_EQ(loaded.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(loaded.status().message(), HasSubstr("artifact: tensors hold 0 values"));
}

// The count the loader checks against is the one the network really has.
TEST(ModelArtifactTest, ParameterCountMatchesTheBuiltNetwork) {
  nn::Model model = SmallModel(WorkspaceSpec::PaperThreeTypes());
  int64_t values = 0;
  for (const nn::NamedTensor& t : model.Parameters()) values += static_cast<int64_t>(t.values.size());
  EXPECT_EQ(model.architecture().ParameterCount(), values);
}

TEST(ModelArtifactTest, ModelThatDoesNotFitTheWorkspaceIsRefused) {
  StatusOr<std::string> bytes = SerializeModelArtifact(SmallModel(WorkspaceSpec::Default()),
                                                       WorkspaceSpec::PaperThreeTypes(), {});
  EXPECT_EQ(bytes.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bytes.status().message(), HasSubstr("does not fit the 3x3x5"));
}

}  // namespace
}  // namespace robotteam::artifact
