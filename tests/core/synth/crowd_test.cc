#include "core/synth/crowd.h"

#include <cmath>
#include <functional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/replay.h"
#include "core/synth/dataset.h"
#include "core/synth/reference.h"

namespace robotteam::synth {
namespace {

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

Structure Parse(const char* text) { return *Structure::ParseValid(Spec(), text); }

SynthConfig CrowdConfig(int train, int test, uint64_t seed) {
  SynthConfig c;
  c.structures = train;
  c.test_structures = test;
  c.population = Population::kCrowd;
  c.seed = seed;
  return c;
}

// A person who switches strategies and slips, so every part of the latent is exercised.
CrowdPerson Switcher() {
  CrowdTraits t;
  t.strategies = {CrowdStrategy::kMirrorPairs, CrowdStrategy::kTypeThenNear};
  t.switch_rate = 0.3;
  t.temperature = 0.4;
  t.slip_focused = 0.05;
  t.slip_distracted = 0.6;
  t.to_distracted = 0.2;
  t.to_focused = 0.4;
  t.slip_reach = 1.0;
  return CrowdPerson("c01", t);
}

TEST(SynthCrowdTest, PopulationNamesRoundTrip) {
  EXPECT_EQ(PopulationName(Population::kClassic), "classic");
  EXPECT_EQ(PopulationName(Population::kCrowd), "crowd");
  EXPECT_EQ(ParsePopulation("crowd"), Population::kCrowd);
  EXPECT_EQ(ParsePopulation("classic"), Population::kClassic);
  EXPECT_FALSE(ParsePopulation("Crowd").has_value());
  for (CrowdStrategy s : {CrowdStrategy::kCentreOut, CrowdStrategy::kPerimeterFirst,
                          CrowdStrategy::kMirrorPairs, CrowdStrategy::kTypeThenNear}) {
    EXPECT_EQ(ParseCrowdStrategy(CrowdStrategyName(s)), s);
  }
  EXPECT_FALSE(ParseCrowdStrategy("row_by_row").has_value());
}

TEST(SynthCrowdTest, MakeCrowdIsDeterministicAndWithinItsRanges) {
  std::mt19937_64 a(5), b(5);
  const std::vector<CrowdPerson> x = MakeCrowd(60, a), y = MakeCrowd(60, b);
  ASSERT_EQ(x.size(), 60u);
  int switchers = 0;
  std::set<CrowdStrategy> firsts;
  for (size_t i = 0; i < x.size(); ++i) {
    const CrowdTraits& t = x[i].traits();
    EXPECT_EQ(x[i].name(), y[i].name());
    EXPECT_EQ(t.strategies, y[i].traits().strategies);
    EXPECT_EQ(t.temperature, y[i].traits().temperature);
    EXPECT_EQ(t.slip_reach, y[i].traits().slip_reach);
    firsts.insert(t.strategies[0]);
    if (t.strategies.size() == 2) {
      ++switchers;
      EXPECT_NE(t.strategies[0], t.strategies[1]);
      EXPECT_GE(t.switch_rate, 0.02);
      EXPECT_LT(t.switch_rate, 0.08);
      EXPECT_EQ(x[i].latent_count(), 4);
    } else {
      EXPECT_EQ(x[i].latent_count(), 2);
    }
    EXPECT_GE(t.temperature, 0.1);
    EXPECT_LT(t.temperature, 0.35);
    EXPECT_LT(t.slip_focused, t.slip_distracted);
  }
  EXPECT_EQ(x[0].name(), "c01");
  EXPECT_EQ(x[59].name(), "c60");
  EXPECT_EQ(firsts.size(), 4u);
  EXPECT_GT(switchers, 15);
  EXPECT_LT(switchers, 45);
  EXPECT_TRUE(MakeCrowd(0, a).empty());
}

TEST(SynthCrowdTest, LatentChainAndPoliciesAreDistributions) {
  std::mt19937_64 rng(3);
  const std::vector<CrowdPerson> crowd = MakeCrowd(12, rng);
  const Structure s = Parse("xxoxx/x...x/xxxxx|o...o/...../o...o");
  for (const CrowdPerson& p : crowd) {
    const int n = p.latent_count();
    double initial = 0;
    for (int z = 0; z < n; ++z) {
      initial += p.InitialLatent(z);
      double row = 0;
      for (int to = 0; to < n; ++to) row += p.LatentTransition(z, to);
      EXPECT_NEAR(row, 1.0, 1e-12) << p.name() << " z " << z;
    }
    EXPECT_NEAR(initial, 1.0, 1e-12);
    // Along a demonstration, every latent's policy is a distribution over the valid actions.
    State state(s);
    int last = -1;
    for (const Action& a : p.Demonstrate(s, /*patterned=*/false, rng)) {
      const std::vector<int> valid = state.ValidActionIds();
      std::vector<double> probs(valid.size());
      for (int z = 0; z < n; ++z) {
        p.LatentActionProbs(s, valid, last, false, z, probs.data());
        double sum = 0;
        for (double q : probs) {
          EXPECT_GT(q, 0.0);
          sum += q;
        }
        EXPECT_NEAR(sum, 1.0, 1e-12);
      }
      ASSERT_TRUE(state.Apply(a).ok());
      last = Spec().ActionId(a);
    }
    EXPECT_TRUE(state.IsComplete());
  }
}

TEST(SynthCrowdTest, DataSetIsDeterministicForASeedAndEveryDemonstrationIsValid) {
  const SynthDataset a = GenerateDataset(Spec(), CrowdConfig(40, 10, 9));
  const SynthDataset b = GenerateDataset(Spec(), CrowdConfig(40, 10, 9));
  const SynthDataset other = GenerateDataset(Spec(), CrowdConfig(40, 10, 10));
  EXPECT_TRUE(a.people.empty());
  ASSERT_EQ(a.crowd.size(), 50u);
  EXPECT_EQ(a.persons().size(), 50u);
  ASSERT_EQ(a.train.size(), 120u);
  ASSERT_EQ(a.test.size(), 30u);
  std::set<std::string> names;
  for (const CrowdPerson& p : a.crowd) names.insert(p.name());
  bool differs = false;
  for (size_t i = 0; i < a.train.size(); ++i) {
    const Demonstration& d = a.train[i];
    EXPECT_EQ(d.actions, b.train[i].actions);
    EXPECT_EQ(d.demonstrator, b.train[i].demonstrator);
    differs = differs || d.actions != other.train[i].actions;
    EXPECT_TRUE(ValidateDemonstration(d).ok()) << ValidateDemonstration(d).ToString();
    EXPECT_EQ(static_cast<int>(d.actions.size()), d.structure.block_count());
    EXPECT_EQ(names.count(d.demonstrator), 1u) << d.demonstrator;
  }
  for (const Demonstration& d : a.test) EXPECT_TRUE(ValidateDemonstration(d).ok());
  EXPECT_TRUE(differs);
  // The classic population is untouched by the crowd's existence: the default is classic.
  EXPECT_EQ(SynthConfig{}.population, Population::kClassic);
}

// P(next | history, person) by brute force: the sum over every latent path of the joint
// probability of the history and the next action.
std::vector<double> BruteForceNext(const PersonPolicy& p, const Structure& s,
                                   const std::vector<int>& history, bool patterned) {
  const int n = p.latent_count();
  const int A = Spec().action_count();
  // The valid actions and last action at each step of the history, and after it.
  std::vector<std::vector<int>> valid_at;
  State state(s);
  for (size_t t = 0; t <= history.size(); ++t) {
    valid_at.push_back(state.ValidActionIds());
    if (t < history.size()) state.ApplyUnchecked(history[t]);
  }
  auto emission = [&](size_t t, int z, int action) {
    const std::vector<int>& valid = valid_at[t];
    std::vector<double> probs(valid.size());
    p.LatentActionProbs(s, valid, t == 0 ? -1 : history[t - 1], patterned, z, probs.data());
    for (size_t j = 0; j < valid.size(); ++j) {
      if (valid[j] == action) return probs[j];
    }
    return 0.0;
  };
  std::vector<double> joint(static_cast<size_t>(A), 0.0);
  std::vector<int> path(history.size() + 1, 0);
  std::function<void(size_t, double)> walk = [&](size_t t, double w) {
    for (int z = 0; z < n; ++z) {
      const double wz = w * (t == 0 ? p.InitialLatent(z) : p.LatentTransition(path[t - 1], z));
      if (wz == 0.0) continue;
      path[t] = z;
      if (t == history.size()) {
        for (int a : valid_at[t]) joint[static_cast<size_t>(a)] += wz * emission(t, z, a);
      } else {
        walk(t + 1, wz * emission(t, z, history[t]));
      }
    }
  };
  walk(0, 1.0);
  double sum = 0;
  for (double v : joint) sum += v;
  for (double& v : joint) v /= sum;
  return joint;
}

TEST(SynthCrowdTest, ForwardFilterMatchesBruteForceOverLatentPaths) {
  const CrowdPerson person = Switcher();
  ASSERT_EQ(person.latent_count(), 4);
  // 7 blocks: at most 4^8 latent paths.
  const Structure s = Parse("xo.ox/..x../.....|o...x/...../.....");
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 3; ++trial) {
    for (bool patterned : {true, false}) {
      const std::vector<Action> demo = person.Demonstrate(s, patterned, rng);
      ASSERT_EQ(demo.size(), 7u);
      std::vector<int> history;
      State state(s);
      for (const Action& a : demo) {
        std::vector<double> filtered(static_cast<size_t>(Spec().action_count()));
        PredictNext(person, state, history, patterned, filtered.data());
        const std::vector<double> brute = BruteForceNext(person, s, history, patterned);
        for (size_t i = 0; i < brute.size(); ++i) {
          ASSERT_NEAR(filtered[i], brute[i], 1e-12) << "step " << history.size() << " action "
                                                    << i;
        }
        const int id = Spec().ActionId(a);
        state.ApplyUnchecked(id);
        history.push_back(id);
      }
    }
  }
  // A filtered prediction differs from the initial latent's policy once the history has spoken:
  // the filter is not a no-op.
  State state(s);
  std::vector<int> history;
  for (int i = 0; i < 3; ++i) {
    const int id = state.ValidActionIds().back();
    state.ApplyUnchecked(id);
    history.push_back(id);
  }
  std::vector<double> filtered(static_cast<size_t>(Spec().action_count()));
  PredictNext(person, state, history, true, filtered.data());
  const std::vector<int> valid = state.ValidActionIds();
  std::vector<double> initial(valid.size());
  person.LatentActionProbs(s, valid, history.back(), true, 0, initial.data());
  double gap = 0;
  for (size_t j = 0; j < valid.size(); ++j) {
    gap = std::max(gap, std::abs(initial[j] - filtered[static_cast<size_t>(valid[j])]));
  }
  EXPECT_GT(gap, 1e-3);
}

TEST(SynthCrowdTest, ClassicPersonThroughTheInterfaceIsItsPolicy) {
  std::mt19937_64 rng(2);
  const std::vector<Demonstrator> people = MakePopulation(10, rng);
  const Structure s = Parse("xxoxx/x...x/xxxxx|o...o/...../o...o");
  for (const Demonstrator& p : people) {
    State state(s);
    std::vector<int> history;
    for (const Action& a : p.Demonstrate(s, true, rng)) {
      std::vector<double> direct(static_cast<size_t>(Spec().action_count()));
      std::vector<double> filtered(direct.size());
      p.NextActionDistribution(state, history, true, direct.data());
      PredictNext(p, state, history, true, filtered.data());
      EXPECT_EQ(direct, filtered) << p.name();
      const int id = Spec().ActionId(a);
      state.ApplyUnchecked(id);
      history.push_back(id);
    }
  }
}

TEST(SynthCrowdTest, CeilingsAreConsistentOnCrowdData) {
  const SynthDataset data = GenerateDataset(Spec(), CrowdConfig(0, 25, 4));
  const std::vector<const PersonPolicy*> people = data.persons();
  CeilingOptions options = CeilingOptionsFor(Population::kCrowd);
  options.samples_per_structure = 4000;
  const StatusOr<Ceilings> c = ComputeCeilings(data.test_structures, people, data.test, options);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_GT(c->states, 300);
  EXPECT_LE(c->state_only.expected, c->state_and_history.expected);
  EXPECT_LE(c->state_and_history.expected, c->known_person.expected);
  EXPECT_GT(c->state_only.expected, ExpectedTop1(UniformValid, data.test));
  EXPECT_LT(c->known_person.expected, 1.0);

  // (c)'s expected score is the mean of the largest filtered probability of the true person,
  // and (b) never beats it state by state (checked here through the totals of both).
  double c_sum = 0;
  int states = 0;
  for (const Demonstration& d : data.test) {
    const PersonPolicy* person = nullptr;
    for (const PersonPolicy* p : people) {
      if (p->name() == d.demonstrator) person = p;
    }
    ASSERT_NE(person, nullptr);
    bool patterned = false;
    for (const GeneratedStructure& g : data.test_structures) {
      if (g.structure == d.structure) patterned = g.patterned;
    }
    State state(d.structure);
    std::vector<int> history;
    for (const Action& a : d.actions) {
      std::vector<double> probs(static_cast<size_t>(Spec().action_count()));
      PredictNext(*person, state, history, patterned, probs.data());
      double best = 0;
      for (double q : probs) best = std::max(best, q);
      c_sum += best;
      ++states;
      const int id = Spec().ActionId(a);
      state.ApplyUnchecked(id);
      history.push_back(id);
    }
  }
  EXPECT_EQ(states, c->states);
  EXPECT_NEAR(c->known_person.expected, c_sum / states, 1e-9);
}

TEST(SynthCrowdTest, StateOnlyMonteCarloAgreesWithTheExactRecursion) {
  // Small structures only, so the exact recursion over partial builds and latents is quick.
  SynthConfig config = CrowdConfig(0, 60, 6);
  const SynthDataset data = GenerateDataset(Spec(), config);
  std::vector<GeneratedStructure> small;
  std::vector<Demonstration> demos;
  for (const GeneratedStructure& g : data.test_structures) {
    if (g.structure.block_count() > 9 || small.size() >= 15) continue;
    small.push_back(g);
    for (const Demonstration& d : data.test) {
      if (d.structure == g.structure) demos.push_back(d);
    }
  }
  ASSERT_GE(small.size(), 5u);
  const std::vector<const PersonPolicy*> people = data.persons();
  CeilingOptions exact;
  exact.exact_state_limit = 1 << 20;
  CeilingOptions mc;
  mc.exact_state_limit = 0;
  mc.samples_per_structure = 20000;
  const StatusOr<Ceilings> e = ComputeCeilings(small, people, demos, exact);
  const StatusOr<Ceilings> m = ComputeCeilings(small, people, demos, mc);
  ASSERT_TRUE(e.ok() && m.ok());
  EXPECT_EQ(e->exact_structures, static_cast<int>(small.size()));
  EXPECT_EQ(m->sampled_structures, static_cast<int>(small.size()));
  EXPECT_NEAR(m->state_only.expected, e->state_only.expected, 0.01);
  EXPECT_LE(e->state_only.expected, e->state_and_history.expected + 1e-12);
  EXPECT_EQ(m->state_and_history.expected, e->state_and_history.expected);
  EXPECT_EQ(m->known_person.expected, e->known_person.expected);
}

TEST(SynthCrowdTest, ClassicCeilingsRefuseCrowdDemonstrations) {
  const SynthDataset crowd = GenerateDataset(Spec(), CrowdConfig(0, 2, 1));
  SynthConfig classic_config = CrowdConfig(0, 2, 1);
  classic_config.population = Population::kClassic;
  const SynthDataset classic = GenerateDataset(Spec(), classic_config);
  const StatusOr<Ceilings> c =
      ComputeCeilings(crowd.test_structures, classic.persons(), crowd.test);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(c.status().message().find("is not among the given people"), std::string::npos)
      << c.status().message();
}

}  // namespace
}  // namespace robotteam::synth
