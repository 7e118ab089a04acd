#include "core/nn/model.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <set>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/generate.h"
#include "core/state.h"

namespace robotteam::nn {
namespace {

using ::testing::HasSubstr;

// `count` (state, action) pairs, each from its own random structure at a random step of a random
// valid order, so no two states are alike: a data set that can be fitted exactly.
struct Data {
  std::vector<float> inputs;
  std::vector<int> targets;
  std::vector<uint8_t> masks;
};
Data RandomPairs(const WorkspaceSpec& spec, int count, uint64_t seed, int extra_channels = 0) {
  std::mt19937_64 rng(seed);
  Data d;
  const int per = (spec.type_count() + extra_channels) * spec.cell_count();
  std::set<std::vector<float>> seen;
  while (static_cast<int>(d.targets.size()) < count) {
    Structure s = RandomValidStructure(spec, rng, 0.6);
    std::vector<Action> order = RandomValidOrder(s, rng);
    State state(s);
    const int step = UniformInt(rng, static_cast<int>(order.size()));
    for (int i = 0; i < step; ++i) state.ApplyUnchecked(spec.ActionId(order[i]));
    std::vector<float> x(per, 0.0f);
    state.Encode(x.data());
    for (int i = spec.action_count(); i < per; ++i) x[i] = (i % 3) * 0.5f;  // "history"
    if (!seen.insert(x).second) continue;
    d.inputs.insert(d.inputs.end(), x.begin(), x.end());
    d.targets.push_back(spec.ActionId(order[step]));
    std::vector<uint8_t> m = state.ValidActionMask();
    d.masks.insert(d.masks.end(), m.begin(), m.end());
  }
  return d;
}

template <typename T>
std::vector<T> ToScalar(const std::vector<float>& v) {
  return std::vector<T>(v.begin(), v.end());
}

double Top1(const Model& m, const Data& d) {
  const int n = static_cast<int>(d.targets.size());
  std::vector<float> logits(static_cast<size_t>(n) * m.output_size());
  m.Forward(d.inputs.data(), n, logits.data());
  int right = 0;
  for (int i = 0; i < n; ++i) {
    const float* row = logits.data() + static_cast<size_t>(i) * m.output_size();
    right += std::max_element(row, row + m.output_size()) - row == d.targets[i];
  }
  return static_cast<double>(right) / n;
}

TEST(NnModelTest, ThePaperNetHasTheExpectedTensorsAndCosts) {
  const Architecture arch = Architecture::ForWorkspace(WorkspaceSpec::Default());
  EXPECT_EQ(arch.ToString(), "input 2x3x3x5, conv 32-64, dense 256, dropout 0, outputs 90");
  StatusOr<Model> m = Model::Create(arch, 1);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  std::vector<NamedTensor> p = m->Parameters();
  ASSERT_EQ(p.size(), 8u);
  EXPECT_EQ(p[0].name, "conv0/kernel");
  EXPECT_EQ(p[0].shape, (std::vector<int64_t>{3, 3, 3, 2, 32}));
  EXPECT_EQ(p[2].shape, (std::vector<int64_t>{3, 3, 3, 32, 64}));
  EXPECT_EQ(p[4].name, "dense0/kernel");
  EXPECT_EQ(p[4].shape, (std::vector<int64_t>{45 * 64, 256}));
  EXPECT_EQ(p[6].name, "logits/kernel");
  EXPECT_EQ(p[7].shape, (std::vector<int64_t>{90}));
  EXPECT_EQ(m->parameter_count(), 817786);
  EXPECT_NEAR(m->ForwardFlops(), 6.6528e6, 1e3);
  EXPECT_EQ(m->input_size(), 90);
  // Three block types: 135 actions.
  StatusOr<Model> m3 = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::PaperThreeTypes()), 1);
  ASSERT_TRUE(m3.ok());
  EXPECT_EQ(m3->output_size(), 135);
}

TEST(NnModelTest, InvalidArchitecturesAreRejectedNamingTheField) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.conv_channels = {32, 0};
  EXPECT_THAT(Model::Create(a, 1).status().message(), HasSubstr("conv_channels[1]: 0"));
  a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.dropout = 1.0f;
  EXPECT_EQ(Model::Create(a, 1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(Model::Create(a, 1).status().message(), HasSubstr("dropout"));
  a = Architecture{};
  EXPECT_THAT(Model::Create(a, 1).status().message(), HasSubstr("input_channels: 0"));
  a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.dense_units = {65536, 65536};
  EXPECT_THAT(Model::Create(a, 1).status().message(), HasSubstr("parameters"));
}

TEST(NnModelTest, HeInitializationHasTheRightSpread) {
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 7);
  ASSERT_TRUE(m.ok());
  for (const NamedTensor& t : m->Parameters()) {
    double sum = 0, sq = 0;
    for (float v : t.values) {
      sum += v;
      sq += double{v} * v;
    }
    const double n = static_cast<double>(t.values.size());
    if (t.shape.size() == 1) {  // bias
      EXPECT_EQ(sq, 0.0) << t.name;
      continue;
    }
    const int64_t fan_in = t.shape.size() == 5 ? 27 * t.shape[3] : t.shape[0];
    const double want = std::sqrt(2.0 / static_cast<double>(fan_in));
    const double mean = sum / n, stddev = std::sqrt(sq / n - mean * mean);
    EXPECT_NEAR(stddev / want, 1.0, 0.05) << t.name;
    EXPECT_NEAR(mean / want, 0.0, 0.05) << t.name;
  }
}

// The largest relative difference between the analytic gradient of the mean loss and central
// differences, over every weight.
double WorstGradientError(BasicModel<double>& m, const std::vector<double>& x,
                          const std::vector<int>& targets, const uint8_t* masks,
                          const int* persons) {
  const int n = static_cast<int>(targets.size());
  std::mt19937_64 rng(1);
  m.ComputeGradients(x.data(), targets.data(), n, rng, masks, persons);
  const std::vector<double> analytic(m.flat_gradients().begin(), m.flat_gradients().end());
  std::span<double> w = m.mutable_flat_parameters();
  const double h = 1e-6;
  double worst = 0;
  for (size_t i = 0; i < w.size(); ++i) {
    const double saved = w[i];
    w[i] = saved + h;
    const double plus = m.Loss(x.data(), targets.data(), n, masks, persons);
    w[i] = saved - h;
    const double minus = m.Loss(x.data(), targets.data(), n, masks, persons);
    w[i] = saved;
    const double numeric = (plus - minus) / (2 * h);
    const double denom = std::max({std::abs(numeric), std::abs(analytic[i]), 1e-4});
    worst = std::max(worst, std::abs(numeric - analytic[i]) / denom);
  }
  return worst;
}

// The whole network in double: conv 2->3->4 over 3x3x5, dense 5, 90 logits, every weight
// checked against central differences of the mean loss.
TEST(NnModelTest, WholeNetGradientMatchesFiniteDifferences) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.conv_channels = {3, 4};
  a.dense_units = {5};
  StatusOr<BasicModel<double>> m = BasicModel<double>::Create(a, 3);
  ASSERT_TRUE(m.ok());
  // Non-zero biases: with the initial zeros, a cell whose neighbourhood is empty has a
  // pre-activation of exactly 0, a ReLU kink where central differences see half a slope.
  std::vector<NamedTensor> p = m->Parameters();
  std::mt19937_64 init(4);
  for (NamedTensor& t : p) {
    if (t.shape.size() != 1) continue;
    for (float& v : t.values) v = static_cast<float>(UniformDouble(init) * 0.4 - 0.2);
  }
  ASSERT_TRUE(m->SetParameters(p).ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 3, 11);
  const std::vector<double> x = ToScalar<double>(d.inputs);
  for (const uint8_t* masks : {static_cast<const uint8_t*>(nullptr), d.masks.data()}) {
    EXPECT_LT(WorstGradientError(*m, x, d.targets, masks, nullptr), 1e-4)
        << (masks ? "masked" : "unmasked");
  }
}

// The embedding's gradient (the first layer's input gradient summed over cells per row),
// with and without convolutions, and with rows shared between samples.
TEST(NnModelTest, EmbeddingGradientMatchesFiniteDifferences) {
  for (bool with_convs : {true, false}) {
    Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
    a.conv_channels = with_convs ? std::vector<int>{3} : std::vector<int>{};
    a.dense_units = {5};
    a.embedding_rows = 3;
    a.embedding_dim = 2;
    StatusOr<BasicModel<double>> m = BasicModel<double>::Create(a, 5);
    ASSERT_TRUE(m.ok());
    std::vector<NamedTensor> p = m->Parameters();
    ASSERT_EQ(p.back().name, "embedding");
    EXPECT_EQ(p.back().shape, (std::vector<int64_t>{3, 2}));
    std::mt19937_64 init(6);
    for (NamedTensor& t : p) {
      if (t.shape.size() != 1 && t.name != "embedding") continue;
      for (float& v : t.values) v = static_cast<float>(UniformDouble(init) * 0.4 - 0.2);
    }
    ASSERT_TRUE(m->SetParameters(p).ok());
    const Data d = RandomPairs(WorkspaceSpec::Default(), 4, 12);
    const std::vector<double> x = ToScalar<double>(d.inputs);
    const int persons[] = {2, 0, 2, 1};
    EXPECT_LT(WorstGradientError(*m, x, d.targets, nullptr, persons), 1e-4)
        << (with_convs ? "with convolutions" : "dense only");
  }
}

// The per-cell head and the global context, alone and together, with dropout off, in double:
// every weight (the embedding's too) against central differences, masked and not.
TEST(NnModelTest, PerCellHeadAndContextGradientsMatchFiniteDifferences) {
  struct Case {
    Head head;
    bool context;
    std::vector<int> dense;
  };
  for (const Case& c : {Case{Head::kPerCell, false, {}}, Case{Head::kPerCell, true, {4}},
                        Case{Head::kDense, true, {5}}, Case{Head::kPerCell, true, {}}}) {
    Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default(), /*extra=*/1);
    a.conv_channels = {3, 2};
    a.dense_units = c.dense;
    a.head = c.head;
    a.global_context = c.context;
    a.embedding_rows = 2;
    a.embedding_dim = 2;
    StatusOr<BasicModel<double>> m = BasicModel<double>::Create(a, 8);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    std::vector<NamedTensor> p = m->Parameters();
    std::mt19937_64 init(9);
    for (NamedTensor& t : p) {
      if (t.shape.size() != 1 && t.name != "embedding") continue;
      for (float& v : t.values) v = static_cast<float>(UniformDouble(init) * 0.4 - 0.2);
    }
    ASSERT_TRUE(m->SetParameters(p).ok());
    const Data d = RandomPairs(WorkspaceSpec::Default(), 3, 13, /*extra_channels=*/1);
    const std::vector<double> x = ToScalar<double>(d.inputs);
    const int persons[] = {1, 0, 1};
    for (const uint8_t* masks : {static_cast<const uint8_t*>(nullptr), d.masks.data()}) {
      EXPECT_LT(WorstGradientError(*m, x, d.targets, masks, persons), 1e-4)
          << a.ToString() << (masks ? ", masked" : ", unmasked");
    }
  }
}

// A per-cell head shares its weights over cells: its size does not grow with the workspace,
// its last layer has one column per block type, and an action's logit is its type's column at
// its cell (so the same neighbourhood scores the same wherever it lies, up to the borders).
TEST(NnModelTest, PerCellHeadScoresEachTypeAtEachCell) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  Architecture a = Architecture::ForWorkspace(spec);
  a.conv_channels = {8, 8};
  a.dense_units = {16};
  a.head = Head::kPerCell;
  a.global_context = true;
  ASSERT_TRUE(a.Validate().ok());
  EXPECT_EQ(a.ToString(), "input 2x3x3x5, conv 8-8 + context, per-cell 16, dropout 0, outputs 90");
  StatusOr<Model> m = Model::Create(a, 1);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->parameter_count(), a.ParameterCount());
  const std::vector<NamedTensor> p = m->Parameters();
  EXPECT_EQ(p[2].shape, (std::vector<int64_t>{3, 3, 3, 16, 8}));  // reads 8 channels + 8 means
  EXPECT_EQ(p[p.size() - 2].name, "logits/kernel");
  EXPECT_EQ(p[p.size() - 2].shape, (std::vector<int64_t>{16, 2}));
  // With all convolution weights 0, every cell sees the same (bias-only) features: the logits
  // are then the logits layer's bias per type, the same at every cell.
  std::vector<NamedTensor> q = p;
  for (NamedTensor& t : q) {
    if (t.name == "logits/bias") t.values = {0.5f, -1.5f};
    else if (t.name.starts_with("conv")) std::fill(t.values.begin(), t.values.end(), 0.0f);
  }
  ASSERT_TRUE(m->SetParameters(q).ok());
  std::vector<float> x(m->input_size(), 0.0f), logits(90);
  State(*Structure::ParseValid(spec, "xox../...../.....")).Encode(x.data());
  m->Forward(x.data(), 1, logits.data());
  const int cells = spec.cell_count();
  for (int cell = 0; cell < cells; ++cell) {
    EXPECT_FLOAT_EQ(logits[cell] - logits[cells + cell], 2.0f) << "cell " << cell;
    EXPECT_FLOAT_EQ(logits[cell], logits[0]) << "cell " << cell;
  }
}

TEST(NnModelTest, PerCellHeadNeedsOutputsPerCell) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.head = Head::kPerCell;
  a.outputs = 91;
  EXPECT_THAT(a.Validate().message(),
              HasSubstr("outputs: 91 is not a multiple of the 45 positions"));
}

// Dropout in a per-cell head draws one mask per cell and unit, and training with it on several
// threads gives the same weights as on one (the masks do not depend on the split).
TEST(NnModelTest, PerCellDropoutIsTheSameOnAnyThreadCount) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.conv_channels = {4};
  a.dense_units = {6};
  a.head = Head::kPerCell;
  a.global_context = true;
  a.dropout = 0.3f;
  const Data d = RandomPairs(WorkspaceSpec::Default(), 16, 21);
  std::vector<std::vector<float>> weights;
  for (int threads : {1, 2}) {
    StatusOr<Model> m = Model::Create(a, 5);
    ASSERT_TRUE(m.ok());
    m->set_threads(threads);
    Adam adam({.learning_rate = 1e-2});
    std::mt19937_64 rng(3);
    for (int step = 0; step < 5; ++step) {
      const double loss = m->TrainStep(d.inputs.data(), d.targets.data(), 16, adam, rng,
                                       d.masks.data());
      ASSERT_TRUE(std::isfinite(loss));
    }
    weights.emplace_back(m->flat_parameters().begin(), m->flat_parameters().end());
  }
  ASSERT_EQ(weights[0].size(), weights[1].size());
  for (size_t i = 0; i < weights[0].size(); ++i) {
    ASSERT_NEAR(weights[0][i], weights[1][i], 1e-4) << "weight " << i;
  }
}

// The same state with different targets per person can only be fitted through the embedding.
TEST(NnModelTest, EmbeddingLetsPeopleDifferOnTheSameState) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.conv_channels = {4};
  a.dense_units = {16};
  a.embedding_rows = 3;
  a.embedding_dim = 2;
  StatusOr<Model> m = Model::Create(a, 2);
  ASSERT_TRUE(m.ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 1, 13);
  std::vector<float> inputs;
  for (int i = 0; i < 2; ++i) inputs.insert(inputs.end(), d.inputs.begin(), d.inputs.end());
  const int targets[] = {d.targets[0], (d.targets[0] + 1) % 90};
  const int persons[] = {1, 2};
  Adam adam({.learning_rate = 1e-2});
  std::mt19937_64 rng(1);
  for (int step = 0; step < 200; ++step) m->TrainStep(inputs.data(), targets, 2, adam, rng, nullptr, persons);
  std::vector<float> probs(90);
  for (int i = 0; i < 2; ++i) {
    m->Probabilities(inputs.data(), nullptr, probs.data(), persons[i]);
    EXPECT_EQ(std::max_element(probs.begin(), probs.end()) - probs.begin(), targets[i]) << i;
  }
  // An index outside the table reads row 0, the unknown person, which nobody trained.
  std::vector<float> unknown(90), outside(90);
  m->Probabilities(inputs.data(), nullptr, unknown.data(), 0);
  m->Probabilities(inputs.data(), nullptr, outside.data(), 99);
  EXPECT_EQ(unknown, outside);
}

TEST(NnModelTest, EmbeddingShapeIsValidatedNamingTheField) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.embedding_rows = 4;
  a.embedding_dim = 0;
  EXPECT_THAT(a.Validate().message(), HasSubstr("embedding_dim: 0 is not in 1..256"));
  a.embedding_rows = 0;
  a.embedding_dim = 8;
  EXPECT_THAT(a.Validate().message(), HasSubstr("embedding_rows: 0 is not in 1..65536"));
  a.embedding_rows = 51;
  EXPECT_TRUE(a.Validate().ok());
  EXPECT_THAT(a.ToString(), HasSubstr("embedding 51x8"));
}

TEST(NnModelTest, OverfitsATinyDataSetToFullTop1) {
  const Data d = RandomPairs(WorkspaceSpec::Default(), 16, 5);
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 2);
  ASSERT_TRUE(m.ok());
  Adam adam({.learning_rate = 1e-3});
  std::mt19937_64 rng(3);
  int steps = 0;
  double loss = 0;
  while (Top1(*m, d) < 1.0 && steps < 300) {
    loss = m->TrainStep(d.inputs.data(), d.targets.data(), 16, adam, rng);
    ++steps;
  }
  EXPECT_EQ(Top1(*m, d), 1.0) << "after " << steps << " steps, loss " << loss;
  EXPECT_LT(steps, 300);
}

std::vector<float> TrainFlat(uint64_t seed, int threads, const Data& d) {
  Architecture a = Architecture::ForWorkspace(WorkspaceSpec::Default());
  a.conv_channels = {8, 16};
  a.dense_units = {32};
  a.dropout = 0.25f;  // so the dropout draws are covered too
  StatusOr<Model> m = Model::Create(a, seed);
  EXPECT_TRUE(m.ok());
  m->set_threads(threads);
  Adam adam;
  std::mt19937_64 rng(seed + 100);
  const int n = static_cast<int>(d.targets.size());
  for (int step = 0; step < 5; ++step) m->TrainStep(d.inputs.data(), d.targets.data(), n, adam, rng);
  return std::vector<float>(m->flat_parameters().begin(), m->flat_parameters().end());
}

TEST(NnModelTest, SameSeedAndThreadCountGiveBitIdenticalWeights) {
  const Data d = RandomPairs(WorkspaceSpec::Default(), 37, 8);  // odd: unequal shards
  for (int threads : {1, 2}) {
    const std::vector<float> a = TrainFlat(1, threads, d);
    // Live allocations of odd sizes move the second run's buffers to other addresses and SIMD
    // alignments: results must not depend on where the heap puts things.
    std::vector<std::vector<char>> shift;
    for (size_t n : {4, 20, 36, 100, 1000, 70000}) shift.emplace_back(n);
    const std::vector<float> b = TrainFlat(1, threads, d);
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)), 0) << threads;
    const std::vector<float> c = TrainFlat(2, threads, d);
    EXPECT_NE(a, c) << threads;
  }
}

// Splitting the batch across threads changes only the rounding of the gradient sum.
TEST(NnModelTest, ThreadedGradientsMatchSingleThreaded) {
  const Data d = RandomPairs(WorkspaceSpec::Default(), 9, 9);
  StatusOr<Model> one = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 4);
  ASSERT_TRUE(one.ok());
  Model two = *one;
  two.set_threads(2);
  std::mt19937_64 r1(0), r2(0);
  const double l1 = one->ComputeGradients(d.inputs.data(), d.targets.data(), 9, r1);
  const double l2 = two.ComputeGradients(d.inputs.data(), d.targets.data(), 9, r2);
  EXPECT_NEAR(l1, l2, 1e-5);
  std::span<const float> g1 = one->flat_gradients(), g2 = two.flat_gradients();
  double scale = 0;
  for (float g : g1) scale = std::max(scale, double{std::abs(g)});
  for (size_t i = 0; i < g1.size(); ++i) ASSERT_NEAR(g1[i], g2[i], 1e-4 * scale) << i;
  // And the training loss is the inference loss (no dropout here).
  EXPECT_NEAR(l1, one->Loss(d.inputs.data(), d.targets.data(), 9), 1e-5);
}

TEST(NnModelTest, SetParametersRejectsAWrongShapeNamingTheTensor) {
  const Architecture arch = Architecture::ForWorkspace(WorkspaceSpec::Default());
  StatusOr<Model> m = Model::Create(arch, 1);
  ASSERT_TRUE(m.ok());
  Architecture narrow = arch;
  narrow.conv_channels = {16, 64};
  StatusOr<Model> other = Model::Create(narrow, 1);
  ASSERT_TRUE(other.ok());
  const std::vector<float> before(m->flat_parameters().begin(), m->flat_parameters().end());
  Status s = m->SetParameters(other->Parameters());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("conv0/kernel"));
  EXPECT_THAT(s.message(), HasSubstr("[3,3,3,2,16]"));
  EXPECT_THAT(s.message(), HasSubstr("[3,3,3,2,32]"));
  EXPECT_TRUE(std::equal(before.begin(), before.end(), m->flat_parameters().begin()));

  std::vector<NamedTensor> p = m->Parameters();
  p[3].values.pop_back();
  EXPECT_THAT(m->SetParameters(p).message(), HasSubstr("conv1/bias: 63 values"));
  p = m->Parameters();
  p[5].values[2] = std::nanf("");
  EXPECT_THAT(m->SetParameters(p).message(), HasSubstr("dense0/bias: value 2 is not finite"));
  p = m->Parameters();
  p.pop_back();
  EXPECT_THAT(m->SetParameters(p).message(), HasSubstr("logits/bias"));
  p = m->Parameters();
  p.push_back({"extra/kernel", {1}, {0.0f}});
  EXPECT_THAT(m->SetParameters(p).message(), HasSubstr("unexpected tensor extra/kernel"));
}

TEST(NnModelTest, SetParametersRoundTripsInAnyOrder) {
  const Architecture arch = Architecture::ForWorkspace(WorkspaceSpec::Default());
  StatusOr<Model> a = Model::Create(arch, 1), b = Model::Create(arch, 2);
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<NamedTensor> p = a->Parameters();
  std::reverse(p.begin(), p.end());
  ASSERT_TRUE(b->SetParameters(p).ok());
  EXPECT_TRUE(std::equal(a->flat_parameters().begin(), a->flat_parameters().end(),
                         b->flat_parameters().begin()));
}

TEST(NnModelTest, MaskedProbabilitiesAreZeroOnInvalidActionsAndSumToOne) {
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 6);
  ASSERT_TRUE(m.ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 4, 2);
  std::vector<float> probs(90), all(90);
  for (int s = 0; s < 4; ++s) {
    const float* x = d.inputs.data() + s * 90;
    const uint8_t* mask = d.masks.data() + s * 90;
    m->Probabilities(x, mask, probs.data());
    m->Probabilities(x, nullptr, all.data());
    double sum = 0, sum_all = 0;
    for (int i = 0; i < 90; ++i) {
      if (mask[i]) {
        EXPECT_GT(probs[i], 0.0f) << i;
      } else {
        EXPECT_EQ(probs[i], 0.0f) << i;
      }
      sum += probs[i];
      sum_all += all[i];
    }
    EXPECT_NEAR(sum, 1.0, 1e-5);
    EXPECT_NEAR(sum_all, 1.0, 1e-5);
  }
}

TEST(NnModelTest, ExtraInputChannelsBeyondTheBlockTypesTrain) {
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  const Architecture a = Architecture::ForWorkspace(spec, /*extra_input_channels=*/2);
  EXPECT_EQ(a.input_channels, 4);
  StatusOr<Model> m = Model::Create(a, 1);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->input_size(), 4 * 45);
  const Data d = RandomPairs(spec, 8, 3, 2);
  Sgd sgd;
  std::mt19937_64 rng(1);
  const double first = m->TrainStep(d.inputs.data(), d.targets.data(), 8, sgd, rng);
  double last = first;
  for (int i = 0; i < 20; ++i) last = m->TrainStep(d.inputs.data(), d.targets.data(), 8, sgd, rng);
  EXPECT_LT(last, first);
}

TEST(NnModelTest, ForwardIsConsistentAcrossBatchSizesAndCopies) {
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 9);
  ASSERT_TRUE(m.ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 70, 4);  // more than one inference chunk
  std::vector<float> batched(70 * 90), single(90);
  m->Forward(d.inputs.data(), 70, batched.data());
  const Model copy = *m;
  for (int s : {0, 33, 69}) {
    copy.Forward(d.inputs.data() + s * 90, 1, single.data());
    for (int i = 0; i < 90; ++i) EXPECT_NEAR(single[i], batched[s * 90 + i], 1e-4);
  }
}

TEST(NnModelTest, ConstForwardIsSafeFromManyThreads) {
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 3);
  ASSERT_TRUE(m.ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 20, 6);
  std::vector<float> want(20 * 90);
  for (int s = 0; s < 20; ++s) m->Forward(d.inputs.data() + s * 90, 1, want.data() + s * 90);
  std::vector<std::vector<float>> got(4, std::vector<float>(20 * 90));
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int rep = 0; rep < 10; ++rep) {
        for (int s = 0; s < 20; ++s) {
          m->Forward(d.inputs.data() + s * 90, 1, got[t].data() + s * 90);
        }
      }
    });
  }
  for (std::thread& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(got[t], want) << t;
}

// Large batches spread their chunks over the model's threads; every chunk is computed as on one
// thread, so logits and losses are bit-identical to the one-thread model's, also when several
// callers share the threads (the ones that find them busy compute on their own).
TEST(NnModelTest, ThreadedInferenceIsBitIdenticalToOneThread) {
  StatusOr<Model> one = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 5);
  ASSERT_TRUE(one.ok());
  Model two = *one;
  two.set_threads(2);
  const int n = 200;  // four chunks, the last one short
  const Data d = RandomPairs(WorkspaceSpec::Default(), n, 8);
  std::vector<float> want(n * 90);
  one->Forward(d.inputs.data(), n, want.data());
  const double want_loss = one->Loss(d.inputs.data(), d.targets.data(), n, d.masks.data());
  std::vector<float> got(n * 90);
  two.Forward(d.inputs.data(), n, got.data());
  EXPECT_EQ(got, want);
  EXPECT_EQ(two.Loss(d.inputs.data(), d.targets.data(), n, d.masks.data()), want_loss);

  std::vector<std::vector<float>> each(3, std::vector<float>(n * 90));
  std::vector<double> losses(3);
  std::vector<std::thread> callers;
  for (int t = 0; t < 3; ++t) {
    callers.emplace_back([&, t] {
      for (int rep = 0; rep < 5; ++rep) {
        two.Forward(d.inputs.data(), n, each[t].data());
        losses[t] = two.Loss(d.inputs.data(), d.targets.data(), n, d.masks.data());
      }
    });
  }
  for (std::thread& c : callers) c.join();
  for (int t = 0; t < 3; ++t) {
    EXPECT_EQ(each[t], want) << t;
    EXPECT_EQ(losses[t], want_loss) << t;
  }
}

TEST(NnModelTest, OutOfRangeTargetsAreRefusedWithoutTouchingTheModel) {
  StatusOr<Model> m = Model::Create(Architecture::ForWorkspace(WorkspaceSpec::Default()), 3);
  ASSERT_TRUE(m.ok());
  const Data d = RandomPairs(WorkspaceSpec::Default(), 4, 6);
  std::vector<int> bad = d.targets;
  bad[2] = 90;
  const std::vector<float> before(m->flat_parameters().begin(), m->flat_parameters().end());
  Adam adam;
  std::mt19937_64 rng(1);
  EXPECT_TRUE(std::isnan(m->TrainStep(d.inputs.data(), bad.data(), 4, adam, rng)));
  bad[2] = -1;
  EXPECT_TRUE(std::isnan(m->Loss(d.inputs.data(), bad.data(), 4)));
  EXPECT_TRUE(std::equal(before.begin(), before.end(), m->flat_parameters().begin()));
  EXPECT_EQ(adam.step(), 0);
}

}  // namespace
}  // namespace robotteam::nn
