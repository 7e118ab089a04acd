#include "core/synth/reference.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/synth/dataset.h"

namespace robotteam::synth {
namespace {

const WorkspaceSpec& Spec() { return WorkspaceSpec::Default(); }

Demonstration Demo(const GeneratedStructure& g, const Demonstrator& p, std::mt19937_64& rng) {
  Demonstration d;
  d.structure = g.structure;
  d.demonstrator = p.name();
  d.source = DemoSource::kSynthetic;
  d.actions = p.Demonstrate(g.structure, g.patterned, rng);
  return d;
}

// A data set of patterned structures only, small enough for a unit test.
SynthDataset Patterned(int structures, int people, uint64_t seed) {
  SynthConfig c;
  c.structures = 0;
  c.test_structures = structures;
  c.demonstrators = people;
  c.demos_per_structure = 4;
  c.patternless_fraction = 0.0;
  c.seed = seed;
  return GenerateDataset(Spec(), c);
}

CeilingOptions Quick() {
  CeilingOptions o;
  o.exact_state_limit = 20000;
  o.samples_per_structure = 2000;
  return o;
}

TEST(SynthReferenceTest, RowMajorRuleScoresOneOnARowByRowPersonWithoutDeviation) {
  std::mt19937_64 rng(1);
  const Demonstrator person("p01", Strategy::kRowByRow, 0.0);
  std::vector<Demonstration> demos;
  for (GeneratedStructure g : GenerateStructures(Spec(), 60, 0.2, rng)) {
    g.patterned = true;  // a rate of 0 everywhere
    demos.push_back(Demo(g, person, rng));
  }
  EXPECT_DOUBLE_EQ(ExpectedTop1(RowMajorRule, demos), 1.0);
}

TEST(SynthReferenceTest, UniformValidScoresTheMeanOfOneOverTheValidCount) {
  const SynthDataset data = Patterned(10, 10, 3);
  double sum = 0;
  int states = 0;
  for (const Demonstration& d : data.test) {
    State state(d.structure);
    for (const Action& a : d.actions) {
      sum += 1.0 / static_cast<double>(state.ValidActionIds().size());
      ++states;
      ASSERT_TRUE(state.Apply(a).ok());
    }
  }
  EXPECT_NEAR(ExpectedTop1(UniformValid, data.test), sum / states, 1e-12);
}

TEST(SynthReferenceTest, ExpectedTop1SplitsTiesEvenly) {
  const SynthDataset data = Patterned(3, 5, 4);
  const Predictor all_equal = [](const State& s, std::span<const int>, double* probs) {
    std::fill(probs, probs + s.spec().action_count(), 2.0);
  };
  EXPECT_NEAR(ExpectedTop1(all_equal, data.test), 1.0 / Spec().action_count(), 1e-12);
  EXPECT_EQ(ExpectedTop1(all_equal, {}), 0.0);
}

TEST(SynthReferenceTest, CeilingsAreOrderedAndAboveTheTrivialRulesOnPatternedData) {
  const SynthDataset data = Patterned(30, 20, 5);
  const StatusOr<Ceilings> c =
      ComputeCeilings(data.test_structures, data.people, data.test, Quick());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->demonstrations, 120);
  EXPECT_GT(c->states, 1000);
  const double uniform = ExpectedTop1(UniformValid, data.test);
  const double row_major = ExpectedTop1(RowMajorRule, data.test);
  EXPECT_LT(uniform, c->state_only.expected);
  EXPECT_LT(row_major, c->state_only.expected);
  EXPECT_LE(c->state_only.expected, c->state_and_history.expected);
  EXPECT_LE(c->state_and_history.expected, c->known_person.expected);
  EXPECT_LE(c->known_person.expected, 1.0);
  // The realised figures estimate the same ceilings.
  for (const Top1Figure& f : {c->state_only, c->state_and_history, c->known_person}) {
    EXPECT_NEAR(f.realised, f.expected, 0.05);
  }
}

// Brute force for (a): every build order of a tiny structure, for every person, accumulating at
// each state prior * P(path) * P(next | state, history, person).
std::map<std::string, std::vector<double>> EnumerateStateOnly(
    const GeneratedStructure& g, const std::vector<Demonstrator>& people) {
  std::map<std::string, std::vector<double>> acc;
  const size_t A = static_cast<size_t>(Spec().action_count());
  for (const Demonstrator& p : people) {
    const double prior = 1.0 / static_cast<double>(people.size());
    std::vector<int> history;
    std::function<void(const State&, double)> walk = [&](const State& state, double prob) {
      if (state.IsComplete()) return;
      std::vector<double> dist(A);
      p.NextActionDistribution(state, history, g.patterned, dist.data());
      std::vector<double>& row = acc.try_emplace(state.built().ToText(), A, 0.0).first->second;
      for (size_t a = 0; a < A; ++a) row[a] += prior * prob * dist[a];
      for (int id : state.ValidActionIds()) {
        State next = state;
        next.ApplyUnchecked(id);
        history.push_back(id);
        walk(next, prob * dist[static_cast<size_t>(id)]);
        history.pop_back();
      }
    };
    walk(State(g.structure), 1.0);
  }
  return acc;
}

TEST(SynthReferenceTest, StateOnlyExactRecursionMatchesBruteForceEnumeration) {
  std::mt19937_64 rng(6);
  const std::vector<Demonstrator> people = MakePopulation(10, rng);  // every strategy once
  const std::vector<GeneratedStructure> structures = {
      {*Structure::ParseValid(Spec(), "xo.x./o..../.....|x..o./...../....."), "patternless", false},
      {*Structure::ParseValid(Spec(), "xxo../.o.../.....|o..../...../....."), "wall", true},
  };
  std::vector<Demonstration> demos;
  for (const GeneratedStructure& g : structures) {
    for (const Demonstrator& p : people) demos.push_back(Demo(g, p, rng));
  }
  double expected = 0;
  int states = 0;
  const size_t A = static_cast<size_t>(Spec().action_count());
  for (const GeneratedStructure& g : structures) {
    const auto acc = EnumerateStateOnly(g, people);
    for (const Demonstration& d : demos) {
      if (!(d.structure == g.structure)) continue;
      const Demonstrator& truth = *std::find_if(
          people.begin(), people.end(), [&](auto& p) { return p.name() == d.demonstrator; });
      State state(d.structure);
      std::vector<int> history;
      for (const Action& a : d.actions) {
        const std::vector<double>& row = acc.at(state.built().ToText());
        const double best = *std::max_element(row.begin(), row.end());
        std::vector<double> dist(A);
        truth.NextActionDistribution(state, history, g.patterned, dist.data());
        double sum = 0;
        int ties = 0;
        for (size_t i = 0; i < A; ++i) {
          if (row[i] >= best * (1 - 1e-9)) sum += dist[i], ++ties;
        }
        expected += sum / ties;
        ++states;
        const int id = Spec().ActionId(a);
        state.ApplyUnchecked(id);
        history.push_back(id);
      }
    }
  }
  const StatusOr<Ceilings> c = ComputeCeilings(structures, people, demos);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->exact_structures, 2);
  EXPECT_EQ(c->states, states);
  EXPECT_NEAR(c->state_only.expected, expected / states, 1e-12);
}

// The number of partial builds of a structure: the product over its columns of height + 1.
int64_t PartialBuilds(const Structure& s) {
  int64_t n = 1;
  for (int r = 0; r < s.spec().rows(); ++r) {
    for (int c = 0; c < s.spec().cols(); ++c) {
      int h = 0;
      while (h < s.spec().levels() && s.BlockAt({h, r, c})) ++h;
      n *= h + 1;
    }
  }
  return n;
}

TEST(SynthReferenceTest, StateOnlyMonteCarloConvergesToTheExactValue) {
  // Twenty structures small enough for a quick exact recursion, with their demonstrations.
  const SynthDataset data = Patterned(40, 20, 7);
  std::vector<GeneratedStructure> structures;
  std::vector<Demonstration> demos;
  for (size_t i = 0; i < data.test_structures.size() && structures.size() < 20; ++i) {
    if (PartialBuilds(data.test_structures[i].structure) > 20000) continue;
    structures.push_back(data.test_structures[i]);
    for (size_t k = 0; k < 4; ++k) demos.push_back(data.test[4 * i + k]);
  }
  ASSERT_EQ(structures.size(), 20u);
  CeilingOptions mc = Quick();
  mc.exact_state_limit = 0;
  mc.samples_per_structure = 10000;
  const StatusOr<Ceilings> e = ComputeCeilings(structures, data.people, demos, Quick());
  const StatusOr<Ceilings> m1 = ComputeCeilings(structures, data.people, demos, mc);
  mc.seed = 2;
  const StatusOr<Ceilings> m2 = ComputeCeilings(structures, data.people, demos, mc);
  ASSERT_TRUE(e.ok() && m1.ok() && m2.ok());
  EXPECT_EQ(e->exact_structures, 20);
  EXPECT_EQ(m1->sampled_structures, 20);
  EXPECT_GT(e->states, 600);
  EXPECT_NEAR(m1->state_only.expected, e->state_only.expected, 0.01);
  EXPECT_NEAR(m2->state_only.expected, e->state_only.expected, 0.01);
  EXPECT_NEAR(m1->state_only.expected, m2->state_only.expected, 0.005);
  std::printf("(a) exact %.4f, Monte Carlo %.4f and %.4f over %d states\n",
              e->state_only.expected, m1->state_only.expected, m2->state_only.expected, e->states);
  // The other two ceilings do not depend on how (a) was computed.
  EXPECT_EQ(m1->state_and_history.expected, e->state_and_history.expected);
  EXPECT_EQ(m1->known_person.expected, e->known_person.expected);
}

TEST(SynthReferenceTest, OnePersonPopulationCollapsesTheCeilings) {
  std::mt19937_64 rng(8);
  const std::vector<GeneratedStructure> structures = GenerateStructures(Spec(), 10, 0.2, rng);
  for (Strategy s : {Strategy::kOutsideIn, Strategy::kNearestNext}) {
    const std::vector<Demonstrator> people = {Demonstrator("p01", s, 0.1)};
    std::vector<Demonstration> demos;
    for (const GeneratedStructure& g : structures) demos.push_back(Demo(g, people[0], rng));
    const StatusOr<Ceilings> c = ComputeCeilings(structures, people, demos, Quick());
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    // Knowing the history, the only person is known.
    EXPECT_DOUBLE_EQ(c->state_and_history.expected, c->known_person.expected);
    EXPECT_DOUBLE_EQ(c->state_and_history.realised, c->known_person.realised);
    if (s == Strategy::kOutsideIn) {  // and a history-free policy needs only the state
      EXPECT_NEAR(c->state_only.expected, c->known_person.expected, 1e-12);
    } else {
      EXPECT_LT(c->state_only.expected, c->known_person.expected);
    }
  }
}

TEST(SynthReferenceTest, ComputeCeilingsRejectsWhatItCannotScore) {
  const SynthDataset data = Patterned(3, 5, 9);
  std::vector<Demonstration> demos = data.test;
  demos[1].demonstrator = "p99";
  StatusOr<Ceilings> c = ComputeCeilings(data.test_structures, data.people, demos);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(c.status().message().rfind("demonstration 1 (s001): demonstrator \"p99\"", 0), 0u)
      << c.status().message();

  c = ComputeCeilings(std::span(data.test_structures).subspan(1), data.people, data.test);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("is not among the given structures"), std::string::npos);

  demos = data.test;
  demos[2].actions.pop_back();
  c = ComputeCeilings(data.test_structures, data.people, demos);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("incomplete"), std::string::npos);

  CeilingOptions o;
  o.person_prior = {1, 2};
  EXPECT_FALSE(ComputeCeilings(data.test_structures, data.people, data.test, o).ok());
  o.person_prior.assign(data.people.size(), 0.0);
  EXPECT_FALSE(ComputeCeilings(data.test_structures, data.people, data.test, o).ok());
  o.person_prior[0] = -1;
  EXPECT_FALSE(ComputeCeilings(data.test_structures, data.people, data.test, o).ok());
}

TEST(SynthReferenceTest, PriorFromDemonstrationsCountsEachPerson) {
  const SynthDataset data = Patterned(10, 5, 10);
  const std::vector<double> prior = PriorFromDemonstrations(data.people, data.test, 1.0);
  ASSERT_EQ(prior.size(), 5u);
  double sum = 0;
  for (double w : prior) sum += w;
  EXPECT_DOUBLE_EQ(sum, 40 + 5);
  for (size_t i = 0; i < prior.size(); ++i) {
    const auto n = std::count_if(data.test.begin(), data.test.end(), [&](const Demonstration& d) {
      return d.demonstrator == data.people[i].name();
    });
    EXPECT_DOUBLE_EQ(prior[i], static_cast<double>(n) + 1.0);
  }
  CeilingOptions o = Quick();
  o.person_prior = prior;
  const StatusOr<Ceilings> c = ComputeCeilings(data.test_structures, data.people, data.test, o);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_LE(c->state_and_history.expected, c->known_person.expected);
}

TEST(SynthReferenceTest, NoDemonstrationsGiveZeroStates) {
  const SynthDataset data = Patterned(2, 3, 11);
  const StatusOr<Ceilings> c = ComputeCeilings(data.test_structures, data.people, {});
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->states, 0);
  EXPECT_EQ(c->state_only.expected, 0.0);
}

}  // namespace
}  // namespace robotteam::synth
