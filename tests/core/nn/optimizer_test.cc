#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "core/nn/optimizer.h"

namespace robotteam::nn {
namespace {

TEST(NnOptimizerTest, AdamFirstStepMovesEachWeightByTheLearningRate) {
  // After bias correction the first step is lr * g / (|g| + eps): lr against the gradient's sign.
  BasicAdam<double> adam({.learning_rate = 0.01});
  std::vector<double> p = {1.0, 1.0, 1.0}, g = {0.5, -3.0, 1e-3};
  adam.BeginStep(3);
  adam.Update(p.data(), g.data(), 0, 3);
  EXPECT_NEAR(p[0], 0.99, 1e-9);
  EXPECT_NEAR(p[1], 1.01, 1e-9);
  EXPECT_NEAR(p[2], 0.99, 1e-7);
  EXPECT_EQ(adam.step(), 1);
}

TEST(NnOptimizerTest, AdamDecoupledDecayShrinksWeightsWhileL2DecayIsRescaled) {
  const AdamOptions base{.learning_rate = 0.1, .weight_decay = 0.5};
  std::vector<double> zero = {0.0};
  {
    AdamOptions o = base;
    o.decay_mode = WeightDecay::kDecoupled;
    BasicAdam<double> adam(o);
    std::vector<double> p = {2.0};
    adam.BeginStep(1);
    adam.Update(p.data(), zero.data(), 0, 1);
    EXPECT_NEAR(p[0], 2.0 * (1 - 0.1 * 0.5), 1e-12);  // no gradient: decay alone
  }
  {
    AdamOptions o = base;
    o.decay_mode = WeightDecay::kL2;
    BasicAdam<double> adam(o);
    std::vector<double> p = {2.0};
    adam.BeginStep(1);
    adam.Update(p.data(), zero.data(), 0, 1);
    EXPECT_NEAR(p[0], 2.0 - 0.1, 1e-7);  // the decay is a gradient, normalized to lr
  }
}

TEST(NnOptimizerTest, SgdMomentumMatchesTheHandComputation) {
  BasicSgd<double> sgd({.learning_rate = 0.1, .momentum = 0.9});
  std::vector<double> p = {1.0};
  const std::vector<double> g1 = {1.0}, g2 = {-2.0};
  sgd.BeginStep(1);
  sgd.Update(p.data(), g1.data(), 0, 1);  // u = 1, p = 1 - 0.1
  EXPECT_NEAR(p[0], 0.9, 1e-12);
  sgd.BeginStep(1);
  sgd.Update(p.data(), g2.data(), 0, 1);  // u = 0.9 - 2 = -1.1, p = 0.9 + 0.11
  EXPECT_NEAR(p[0], 1.01, 1e-12);
}

// The model splits the update across threads by range: the split must not matter.
TEST(NnOptimizerTest, UpdatingInRangesEqualsOneUpdate) {
  std::vector<float> p1(100), p2(100), g(100);
  for (int i = 0; i < 100; ++i) {
    p1[i] = p2[i] = 0.01f * i;
    g[i] = std::sin(static_cast<float>(i));
  }
  Adam a1({.weight_decay = 0.01}), a2({.weight_decay = 0.01});
  for (int step = 0; step < 3; ++step) {
    a1.BeginStep(100);
    a1.Update(p1.data(), g.data(), 0, 100);
    a2.BeginStep(100);
    a2.Update(p2.data(), g.data(), 0, 37);
    a2.Update(p2.data(), g.data(), 37, 100);
  }
  EXPECT_EQ(p1, p2);
}

}  // namespace
}  // namespace robotteam::nn
