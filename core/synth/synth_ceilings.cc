// synth_ceilings: the trivial rules' top-1 and the Bayes ceilings (a)(b)(c) on a synthetic data
// set's held-out demonstrations (reference.h), for docs/results.md and for checking that the
// Monte Carlo part of (a) has converged (run it with two --mc-seed values).
//
//   synth_ceilings                       # the default SynthConfig (seed 1), its 50 test structures
//   synth_ceilings --seed 2 --samples 40000 --mc-seed 7 --exact-limit 0
//   synth_ceilings --population crowd     # the second population (crowd.h)
//   synth_ceilings --write-dir /tmp/data # also writes train.jsonl and test.jsonl there
#include <chrono>
#include <optional>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include "core/synth/dataset.h"
#include "core/synth/reference.h"

namespace {

using namespace robotteam;        // NOLINT(google-build-using-namespace): a small tool
using namespace robotteam::synth;  // NOLINT(google-build-using-namespace)

void Usage() {
  std::printf(
      "usage: synth_ceilings [options]\n"
      "  --seed N                 data set seed (SynthConfig::seed, default 1)\n"
      "  --population NAME        classic (default) or crowd\n"
      "  --structures N           training structures (300)\n"
      "  --test-structures N      held-out structures (50)\n"
      "  --demonstrators N        people (50)\n"
      "  --demos-per-structure N  (3)\n"
      "  --patternless F          patternless fraction (0.2)\n"
      "  --samples N              Monte Carlo demonstrations per structure for (a) (20000)\n"
      "  --exact-limit N          (a) exact up to N partial builds x latent values (200000,\n"
      "                           crowd 20000); 0: Monte Carlo\n"
      "  --mc-seed N              seed of the Monte Carlo draws (1)\n"
      "  --set test|train         which demonstrations to score (test)\n"
      "  --write-dir DIR          also write DIR/train.jsonl and DIR/test.jsonl\n");
}

void Print(const char* title, const Ceilings& c, double row_major, double uniform) {
  std::printf("%s: %d demonstrations, %d states\n", title, c.demonstrations, c.states);
  std::printf("  %-38s %7.2f %%\n", "row-major rule top-1", 100 * row_major);
  std::printf("  %-38s %7.2f %%\n", "uniform-valid rule top-1 (expected)", 100 * uniform);
  std::printf("  %-38s %7s   %7s\n", "ceiling", "expected", "realised");
  std::printf("  %-38s %7.2f %%  %7.2f %%\n", "(a) state only", 100 * c.state_only.expected,
              100 * c.state_only.realised);
  std::printf("  %-38s %7.2f %%  %7.2f %%\n", "(b) state + history",
              100 * c.state_and_history.expected, 100 * c.state_and_history.realised);
  std::printf("  %-38s %7.2f %%  %7.2f %%\n", "(c) knowing the person",
              100 * c.known_person.expected, 100 * c.known_person.realised);
  std::printf("  (a) structures exact %d, Monte Carlo %d; data states no sample reached %d\n",
              c.exact_structures, c.sampled_structures, c.unvisited_states);
}

}  // namespace

int main(int argc, char** argv) {
  SynthConfig config;
  CeilingOptions options;
  std::optional<int64_t> exact_limit;
  std::string set = "test", write_dir;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      Usage();
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "synth_ceilings: %s needs a value (--help)\n", flag.c_str());
      return 2;
    }
    const char* v = argv[++i];
    if (flag == "--seed") config.seed = std::strtoull(v, nullptr, 10);
    else if (flag == "--structures") config.structures = std::atoi(v);
    else if (flag == "--test-structures") config.test_structures = std::atoi(v);
    else if (flag == "--demonstrators") config.demonstrators = std::atoi(v);
    else if (flag == "--demos-per-structure") config.demos_per_structure = std::atoi(v);
    else if (flag == "--patternless") config.patternless_fraction = std::atof(v);
    else if (flag == "--samples") options.samples_per_structure = std::atoi(v);
    else if (flag == "--exact-limit") exact_limit = std::atoll(v);
    else if (flag == "--population") {
      const std::optional<Population> p = ParsePopulation(v);
      if (!p) {
        std::fprintf(stderr, "synth_ceilings: --population must be classic or crowd, not %s\n", v);
        return 2;
      }
      config.population = *p;
    }
    else if (flag == "--mc-seed") options.seed = std::strtoull(v, nullptr, 10);
    else if (flag == "--set") set = v;
    else if (flag == "--write-dir") write_dir = v;
    else {
      std::fprintf(stderr, "synth_ceilings: unknown option %s (--help)\n", flag.c_str());
      return 2;
    }
  }
  if (set != "test" && set != "train") {
    std::fprintf(stderr, "synth_ceilings: --set must be test or train\n");
    return 2;
  }

  {
    const CeilingOptions defaults = CeilingOptionsFor(config.population);
    options.exact_state_limit = exact_limit.value_or(defaults.exact_state_limit);
  }
  const auto start = std::chrono::steady_clock::now();
  const SynthDataset data = GenerateDataset(WorkspaceSpec::Default(), config);
  if (!write_dir.empty()) {
    for (const auto& [name, demos] : {std::pair{"train.jsonl", &data.train},
                                      std::pair{"test.jsonl", &data.test}}) {
      const Status s = WriteJsonl(*demos, write_dir + "/" + name);
      if (!s.ok()) {
        std::fprintf(stderr, "synth_ceilings: %s\n", s.ToString().c_str());
        return 1;
      }
    }
  }
  const std::vector<Demonstration>& demos = set == "test" ? data.test : data.train;
  const std::vector<GeneratedStructure>& structures =
      set == "test" ? data.test_structures : data.train_structures;
  const std::vector<const PersonPolicy*> people = data.persons();
  std::printf("data set: seed %llu, population %s, %zu train / %zu test structures, %zu people; "
              "scoring %s\n",
              static_cast<unsigned long long>(config.seed),
              std::string(PopulationName(config.population)).c_str(),
              data.train_structures.size(), data.test_structures.size(), people.size(),
              set.c_str());
  std::printf("(a): exact limit %lld partial builds, otherwise %d Monte Carlo demonstrations per "
              "structure, mc-seed %llu\n",
              static_cast<long long>(options.exact_state_limit), options.samples_per_structure,
              static_cast<unsigned long long>(options.seed));

  std::unordered_set<std::string> patterned_grids;
  for (const GeneratedStructure& g : structures) {
    if (g.patterned) patterned_grids.insert(g.structure.ToText());
  }
  std::vector<Demonstration> patterned;
  for (const Demonstration& d : demos) {
    if (patterned_grids.count(d.structure.ToText()) > 0) patterned.push_back(d);
  }
  const std::vector<std::pair<const char*, const std::vector<Demonstration>*>> subsets = {
      {"all", &demos}, {"patterned only", &patterned}};
  for (const auto& [title, subset] : subsets) {
    const StatusOr<Ceilings> c = ComputeCeilings(structures, people, *subset, options);
    if (!c.ok()) {
      std::fprintf(stderr, "synth_ceilings: %s\n", c.status().ToString().c_str());
      return 1;
    }
    Print(title, *c, ExpectedTop1(RowMajorRule, *subset), ExpectedTop1(UniformValid, *subset));
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%.1f s\n", seconds);
  return 0;
}
