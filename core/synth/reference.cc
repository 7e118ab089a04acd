#include "core/synth/reference.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <unordered_map>
#include <utility>

#include "core/generate.h"
#include "core/replay.h"

namespace robotteam::synth {
namespace {

constexpr double kTieRelative = 1e-9;

// The best-scoring actions of p[0 .. n-1] (ties within kTieRelative of the best). NaN scores
// never win; empty only when every score is NaN.
void BestActions(const double* p, int n, std::vector<int>* out) {
  out->clear();
  double best = -INFINITY;
  bool any = false;
  for (int i = 0; i < n; ++i) {
    if (std::isnan(p[i])) continue;
    if (!any || p[i] > best) best = p[i];
    any = true;
  }
  if (!any) return;
  const double threshold = best - kTieRelative * std::abs(best);
  for (int i = 0; i < n; ++i) {
    if (p[i] >= threshold) out->push_back(i);
  }
}

// Ties broken uniformly at random, in expectation: the share of `ties` that `action` is, and the
// mean of `truth` over `ties`.
double HitShare(const std::vector<int>& ties, int action) {
  if (ties.empty()) return 0.0;
  const bool hit = std::find(ties.begin(), ties.end(), action) != ties.end();
  return hit ? 1.0 / static_cast<double>(ties.size()) : 0.0;
}
double MeanOver(const std::vector<int>& ties, const double* truth) {
  if (ties.empty()) return 0.0;
  double s = 0;
  for (int a : ties) s += truth[a];
  return s / static_cast<double>(ties.size());
}

// One demonstration checked and resolved against the structures and the people.
struct Resolved {
  int structure = 0;  // index into the structures
  int person = 0;     // index into the people
  bool patterned = false;
  std::vector<int> ids;  // action ids in order
};

std::string Label(size_t index, const Demonstration& d) {
  std::string label = "demonstration " + std::to_string(index);
  if (!d.structure_id.empty()) label += " (" + d.structure_id + ")";
  return label;
}

StatusOr<std::vector<Resolved>> Resolve(std::span<const GeneratedStructure> structures,
                                        std::span<const PersonPolicy* const> people,
                                        std::span<const Demonstration> demos) {
  std::unordered_multimap<std::string, int> by_text;
  for (size_t i = 0; i < structures.size(); ++i) {
    by_text.emplace(structures[i].structure.ToText(), static_cast<int>(i));
  }
  std::unordered_map<std::string, int> by_name;
  for (size_t i = 0; i < people.size(); ++i) {
    by_name.emplace(people[i]->name(), static_cast<int>(i));
  }

  std::vector<Resolved> out;
  out.reserve(demos.size());
  for (size_t i = 0; i < demos.size(); ++i) {
    const Demonstration& d = demos[i];
    const Status valid = ValidateDemonstration(d);
    if (!valid.ok()) return Status::InvalidArgument(Label(i, d) + ": " + valid.message());
    Resolved r;
    r.structure = -1;
    const auto range = by_text.equal_range(d.structure.ToText());
    for (auto it = range.first; it != range.second; ++it) {
      if (structures[static_cast<size_t>(it->second)].structure == d.structure) {
        r.structure = it->second;
        break;
      }
    }
    if (r.structure < 0) {
      return Status::InvalidArgument(Label(i, d) + ": its structure " + d.structure.ToText() +
                                     " is not among the given structures");
    }
    const auto person = by_name.find(d.demonstrator);
    if (person == by_name.end()) {
      return Status::InvalidArgument(Label(i, d) + ": demonstrator \"" + d.demonstrator +
                                     "\" is not among the given people");
    }
    r.person = person->second;
    r.patterned = structures[static_cast<size_t>(r.structure)].patterned;
    for (const Action& a : d.actions) r.ids.push_back(d.structure.spec().ActionId(a));
    out.push_back(std::move(r));
  }
  return out;
}

StatusOr<std::vector<double>> NormalisedPrior(size_t n, const std::vector<double>& given) {
  if (given.empty()) return std::vector<double>(n, n == 0 ? 0.0 : 1.0 / static_cast<double>(n));
  if (given.size() != n) {
    return Status::InvalidArgument("person_prior has " + std::to_string(given.size()) +
                                   " weights for " + std::to_string(n) + " people");
  }
  double sum = 0;
  for (size_t i = 0; i < n; ++i) {
    if (!(given[i] >= 0.0) || !std::isfinite(given[i])) {
      return Status::InvalidArgument("person_prior[" + std::to_string(i) +
                                     "] must be a finite non-negative weight");
    }
    sum += given[i];
  }
  if (!(sum > 0.0)) return Status::InvalidArgument("person_prior must not be all zero");
  std::vector<double> prior(given);
  for (double& w : prior) w /= sum;
  return prior;
}

// A structure seen as its (row, col) columns, each a stack from level 0: a partial build is
// the number of blocks built in each column.
struct Columns {
  int count = 0;
  std::vector<int> height;               // target height of each column
  std::vector<std::vector<int>> action;  // action[i][l]: the action id of column i's level l
  std::vector<int> column_of;            // (row*cols + col) -> column index, -1 if empty
  int column_of_action(const WorkspaceSpec& spec, int id) const {
    return column_of[static_cast<size_t>((id % spec.cell_count()) % spec.cells_per_level())];
  }
};

Columns ColumnsOf(const Structure& target) {
  const WorkspaceSpec& spec = target.spec();
  Columns m;
  m.column_of.assign(static_cast<size_t>(spec.cells_per_level()), -1);
  for (int r = 0; r < spec.rows(); ++r) {
    for (int c = 0; c < spec.cols(); ++c) {
      std::vector<int> ids;
      for (int l = 0; l < spec.levels(); ++l) {
        const std::optional<int> b = target.BlockAt(Cell{l, r, c});
        if (!b) break;
        ids.push_back(spec.ActionId(Action{Cell{l, r, c}, *b}));
      }
      if (ids.empty()) continue;
      m.column_of[static_cast<size_t>(r * spec.cols() + c)] = m.count++;
      m.height.push_back(static_cast<int>(ids.size()));
      m.action.push_back(std::move(ids));
    }
  }
  return m;
}

// The valid actions of the partial build `h` and their columns.
void ValidOf(const Columns& m, const std::vector<int>& h, std::vector<int>* valid,
             std::vector<int>* column) {
  valid->clear();
  column->clear();
  for (int i = 0; i < m.count; ++i) {
    const int hi = h[static_cast<size_t>(i)];
    if (hi < m.height[static_cast<size_t>(i)]) {
      valid->push_back(m.action[static_cast<size_t>(i)][static_cast<size_t>(hi)]);
      column->push_back(i);
    }
  }
}

// Adds scale * P(. | valid, last, latent z, person) to row[action ids]; `buffer` is scratch.
void AddPolicy(const PersonPolicy& person, const Structure& target, bool patterned,
               const std::vector<int>& valid, int last, int z, double scale, double* row,
               std::vector<double>* buffer) {
  if (valid.empty()) return;
  buffer->resize(valid.size());
  person.LatentActionProbs(target, valid, last, patterned, z, buffer->data());
  for (size_t j = 0; j < valid.size(); ++j) row[valid[j]] += scale * (*buffer)[j];
}

// Each person's latent transition matrix, [from * n + to].
std::vector<double> TransitionsOf(const PersonPolicy& person) {
  const int n = person.latent_count();
  std::vector<double> t(static_cast<size_t>(n * n));
  for (int from = 0; from < n; ++from) {
    for (int to = 0; to < n; ++to) {
      t[static_cast<size_t>(from * n + to)] = person.LatentTransition(from, to);
    }
  }
  return t;
}

// (a) for one structure: fills `best` (one tie set per data state) from the posterior over
// people and histories given the state.
struct StateOnlyGroup {
  std::vector<std::vector<int>> best;  // per data state
  std::vector<int> occurrence_state;   // per occurrence (demo step), the data state
  bool exact = false;
  int unvisited = 0;                   // occurrences scored with the fallback
};

StateOnlyGroup StateOnlyForStructure(const GeneratedStructure& g,
                                     std::span<const PersonPolicy* const> people,
                                     const std::vector<double>& prior,
                                     const std::vector<const Resolved*>& demos,
                                     const CeilingOptions& options, uint64_t stream) {
  const Structure& target = g.structure;
  const WorkspaceSpec& spec = target.spec();
  const int A = spec.action_count();
  const Columns m = ColumnsOf(target);
  const size_t K = static_cast<size_t>(m.count);

  // The data states, deduplicated, keyed by the per-column heights.
  StateOnlyGroup out;
  std::unordered_map<std::string, int> state_index;
  std::vector<std::vector<int>> state_heights;
  int max_depth = 0;
  for (const Resolved* r : demos) {
    std::vector<int> h(K, 0);
    std::string key(K, '\0');
    for (size_t t = 0; t < r->ids.size(); ++t) {
      auto [it, inserted] = state_index.emplace(key, static_cast<int>(state_heights.size()));
      if (inserted) state_heights.push_back(h);
      out.occurrence_state.push_back(it->second);
      max_depth = std::max(max_depth, static_cast<int>(t));
      const int i = m.column_of_action(spec, r->ids[t]);
      ++h[static_cast<size_t>(i)];
      ++key[static_cast<size_t>(i)];
    }
  }
  const size_t n_states = state_heights.size();
  std::vector<double> acc(n_states * static_cast<size_t>(A), 0.0);

  // Partial builds: the mixed-radix numbers with digit i in 0..height[i]. The recursion keeps a
  // mass per partial build and latent value, so the limit counts both.
  int latents = 1;
  for (size_t p = 0; p < people.size(); ++p) {
    if (prior[p] > 0.0) latents = std::max(latents, people[p]->latent_count());
  }
  const int64_t limit = options.exact_state_limit / latents;
  int64_t ideals = 1;
  std::vector<int64_t> stride(K);
  out.exact = true;
  for (size_t i = 0; i < K; ++i) {
    stride[i] = ideals;
    if (ideals > limit / (m.height[i] + 1)) {
      out.exact = false;
      break;
    }
    ideals *= m.height[i] + 1;
  }

  std::vector<int> valid, column;
  if (out.exact) {
    std::vector<int> state_of(static_cast<size_t>(ideals), -1);
    for (size_t s = 0; s < n_states; ++s) {
      int64_t idx = 0;
      for (size_t i = 0; i < K; ++i) idx += state_heights[s][i] * stride[i];
      state_of[static_cast<size_t>(idx)] = static_cast<int>(s);
    }
    // Per person, the probability of each (partial build, last action's column, latent value),
    // pushed forward in index order (placing a block only raises the index).
    std::vector<double> mass, probs;
    for (size_t p = 0; p < people.size(); ++p) {
      if (prior[p] <= 0.0) continue;
      const PersonPolicy& person = *people[p];
      const size_t Z = static_cast<size_t>(person.latent_count());
      const std::vector<double> transition = TransitionsOf(person);
      const size_t slots = person.UsesHistory() ? K + 1 : 1;  // slot 0: no last action
      mass.assign(static_cast<size_t>(ideals) * slots * Z, 0.0);
      for (size_t z = 0; z < Z; ++z) mass[z] = person.InitialLatent(static_cast<int>(z));
      std::vector<int> h(K, 0);
      for (int64_t idx = 0; idx < ideals; ++idx) {
        ValidOf(m, h, &valid, &column);
        probs.resize(valid.size());
        const int s_index = state_of[static_cast<size_t>(idx)];
        for (size_t slot = 0; slot < slots && !valid.empty(); ++slot) {
          const int built = slot == 0 ? 0 : h[slot - 1];  // the last action's column's height
          const int last =
              built == 0 ? -1 : m.action[slot - 1][static_cast<size_t>(built - 1)];
          for (size_t z = 0; z < Z; ++z) {
            const double w = mass[(static_cast<size_t>(idx) * slots + slot) * Z + z];
            if (w == 0.0) continue;
            person.LatentActionProbs(target, valid, last, g.patterned, static_cast<int>(z),
                                     probs.data());
            for (size_t j = 0; j < valid.size(); ++j) {
              const double prob = probs[j];
              if (s_index >= 0) {
                acc[static_cast<size_t>(s_index) * static_cast<size_t>(A) +
                    static_cast<size_t>(valid[j])] += prior[p] * w * prob;
              }
              const size_t next =
                  static_cast<size_t>(idx + stride[static_cast<size_t>(column[j])]);
              const size_t next_slot = slots > 1 ? static_cast<size_t>(column[j]) + 1 : 0;
              double* to = &mass[(next * slots + next_slot) * Z];
              if (Z == 1) {
                to[0] += w * prob;
              } else {
                for (size_t z2 = 0; z2 < Z; ++z2) {
                  const double t = transition[z * Z + z2];
                  if (t != 0.0) to[z2] += w * prob * t;
                }
              }
            }
          }
        }
        for (size_t i = 0; i < K; ++i) {  // the next partial build in index order
          if (++h[i] <= m.height[i]) break;
          h[i] = 0;
        }
      }
    }
  } else {
    std::mt19937_64 rng(options.seed * 0x9E3779B97F4A7C15ULL + stream);
    int active = 0;
    for (double w : prior) active += w > 0.0 ? 1 : 0;
    const int samples = std::max(0, options.samples_per_structure);
    const int per_person = active == 0 ? 0 : std::max(1, (samples + active - 1) / active);
    std::vector<double> buffer;
    for (size_t p = 0; p < people.size() && per_person > 0; ++p) {
      if (prior[p] <= 0.0) continue;
      const PersonPolicy& person = *people[p];
      const double weight = prior[p] / per_person;
      for (int sample = 0; sample < per_person; ++sample) {
        std::vector<int> h(K, 0);
        std::string key(K, '\0');
        int last = -1;
        // The latent is drawn along the sample; adding its exact policy at each data state keeps
        // the estimate of P(next action, state) unbiased.
        int z = person.SampleInitialLatent(rng);
        for (int placed = 0; placed <= max_depth; ++placed) {
          ValidOf(m, h, &valid, &column);
          const auto it = state_index.find(key);
          if (it != state_index.end()) {
            AddPolicy(person, target, g.patterned, valid, last, z, weight,
                      &acc[static_cast<size_t>(it->second) * static_cast<size_t>(A)], &buffer);
          }
          const size_t j =
              static_cast<size_t>(person.SampleAmong(target, valid, last, g.patterned, z, rng));
          const size_t i = static_cast<size_t>(column[j]);
          ++h[i];
          ++key[i];
          last = valid[j];
          z = person.SampleTransition(z, rng);
        }
      }
    }
  }

  // Fallback for data states nothing reached: the prior mixture (over people and their initial
  // latent values), averaging the last action.
  std::vector<bool> fallback(n_states, false);
  std::vector<double> buffer;
  for (size_t s = 0; s < n_states; ++s) {
    double* row = &acc[s * static_cast<size_t>(A)];
    double sum = 0;
    for (int a = 0; a < A; ++a) sum += row[a];
    if (sum > 0.0) continue;
    fallback[s] = true;
    const std::vector<int>& h = state_heights[s];
    ValidOf(m, h, &valid, &column);
    std::vector<int> tops;
    for (size_t i = 0; i < K; ++i) {
      if (h[i] > 0) tops.push_back(m.action[i][static_cast<size_t>(h[i] - 1)]);
    }
    for (size_t p = 0; p < people.size(); ++p) {
      if (prior[p] <= 0.0) continue;
      const PersonPolicy& person = *people[p];
      for (int z = 0; z < person.latent_count(); ++z) {
        const double pz = prior[p] * person.InitialLatent(z);
        if (pz <= 0.0) continue;
        if (!person.UsesHistory() || tops.empty()) {
          AddPolicy(person, target, g.patterned, valid, -1, z, pz, row, &buffer);
        } else {
          for (int last : tops) {
            AddPolicy(person, target, g.patterned, valid, last, z,
                      pz / static_cast<double>(tops.size()), row, &buffer);
          }
        }
      }
    }
  }
  out.best.resize(n_states);
  for (size_t s = 0; s < n_states; ++s) {
    BestActions(&acc[s * static_cast<size_t>(A)], A, &out.best[s]);
  }
  for (int s : out.occurrence_state) out.unvisited += fallback[static_cast<size_t>(s)] ? 1 : 0;
  return out;
}

}  // namespace

void RowMajorRule(const State& state, std::span<const int> /*history*/, double* probs) {
  const WorkspaceSpec& spec = state.spec();
  std::fill(probs, probs + spec.action_count(), 0.0);
  const int cc = spec.cell_count();
  for (int ci = 0; ci < cc; ++ci) {
    for (int t = 0; t < spec.type_count(); ++t) {
      if (state.CanApply(t * cc + ci)) {
        probs[t * cc + ci] = 1.0;
        return;
      }
    }
  }
}

void UniformValid(const State& state, std::span<const int> /*history*/, double* probs) {
  std::fill(probs, probs + state.spec().action_count(), 0.0);
  const std::vector<int> valid = state.ValidActionIds();
  for (int id : valid) probs[id] = 1.0 / static_cast<double>(valid.size());
}

double ExpectedTop1(const Predictor& predictor, std::span<const Demonstration> demos) {
  double hits = 0;
  int64_t states = 0;
  std::vector<double> probs;
  std::vector<int> history, best;
  for (const Demonstration& d : demos) {
    const WorkspaceSpec& spec = d.structure.spec();
    probs.assign(static_cast<size_t>(spec.action_count()), 0.0);
    history.clear();
    State state(d.structure);
    for (const Action& a : d.actions) {
      if (!state.Check(a).ok()) break;
      const int id = spec.ActionId(a);
      predictor(state, history, probs.data());
      BestActions(probs.data(), spec.action_count(), &best);
      hits += HitShare(best, id);
      ++states;
      state.ApplyUnchecked(id);
      history.push_back(id);
    }
  }
  return states == 0 ? 0.0 : hits / static_cast<double>(states);
}

StatusOr<Ceilings> ComputeCeilings(std::span<const GeneratedStructure> structures,
                                   std::span<const Demonstrator> people,
                                   std::span<const Demonstration> demos,
                                   const CeilingOptions& options) {
  std::vector<const PersonPolicy*> persons;
  persons.reserve(people.size());
  for (const Demonstrator& p : people) persons.push_back(&p);
  return ComputeCeilings(structures, persons, demos, options);
}

StatusOr<Ceilings> ComputeCeilings(std::span<const GeneratedStructure> structures,
                                   std::span<const PersonPolicy* const> people,
                                   std::span<const Demonstration> demos,
                                   const CeilingOptions& options) {
  StatusOr<std::vector<double>> prior_or = NormalisedPrior(people.size(), options.person_prior);
  if (!prior_or.ok()) return prior_or.status();
  const std::vector<double>& prior = *prior_or;
  StatusOr<std::vector<Resolved>> resolved_or = Resolve(structures, people, demos);
  if (!resolved_or.ok()) return resolved_or.status();
  const std::vector<Resolved>& resolved = *resolved_or;

  Ceilings out;
  out.demonstrations = static_cast<int>(demos.size());

  // (a), structure by structure: a tie set per step of each demonstration.
  std::vector<std::vector<const Resolved*>> by_structure(structures.size());
  std::vector<std::vector<int>> by_structure_index(structures.size());
  for (size_t i = 0; i < resolved.size(); ++i) {
    by_structure[static_cast<size_t>(resolved[i].structure)].push_back(&resolved[i]);
    by_structure_index[static_cast<size_t>(resolved[i].structure)].push_back(static_cast<int>(i));
  }
  std::vector<std::vector<std::vector<int>>> state_only_best(resolved.size());
  for (size_t s = 0; s < structures.size(); ++s) {
    if (by_structure[s].empty()) continue;
    StateOnlyGroup g =
        StateOnlyForStructure(structures[s], people, prior, by_structure[s], options, s + 1);
    (g.exact ? out.exact_structures : out.sampled_structures) += 1;
    out.unvisited_states += g.unvisited;
    size_t occurrence = 0;
    for (int demo : by_structure_index[s]) {
      auto& steps = state_only_best[static_cast<size_t>(demo)];
      for (size_t t = 0; t < resolved[static_cast<size_t>(demo)].ids.size(); ++t) {
        steps.push_back(g.best[static_cast<size_t>(g.occurrence_state[occurrence++])]);
      }
    }
  }

  // (b) and (c), and the scoring of all three, demonstration by demonstration.
  const size_t P = people.size();
  std::vector<double> dist, mix, posterior;
  std::vector<int> best, valid;
  std::vector<LatentFilter> filters;
  double a_exp = 0, a_real = 0, b_exp = 0, b_real = 0, c_exp = 0, c_real = 0;
  int64_t states = 0;
  for (size_t k = 0; k < resolved.size(); ++k) {
    const Resolved& r = resolved[k];
    const Demonstration& d = demos[k];
    const size_t A = static_cast<size_t>(d.structure.spec().action_count());
    dist.assign(P * A, 0.0);
    mix.assign(A, 0.0);
    posterior = prior;
    filters.clear();
    for (size_t p = 0; p < P; ++p) filters.emplace_back(*people[p]);
    State state(d.structure);
    for (size_t t = 0; t < r.ids.size(); ++t) {
      const int last = t == 0 ? -1 : r.ids[t - 1];
      const int actual = r.ids[t];
      valid.clear();
      state.AppendValidActionIds(&valid);
      // Each person's P(next | history, person): their latent filtered over the history.
      for (size_t p = 0; p < P; ++p) {
        filters[p].Predict(d.structure, valid, last, r.patterned, &dist[p * A]);
      }
      const int actual_index =
          static_cast<int>(std::lower_bound(valid.begin(), valid.end(), actual) - valid.begin());
      for (size_t p = 0; p < P; ++p) filters[p].Observe(actual_index);
      const double* truth = &dist[static_cast<size_t>(r.person) * A];

      BestActions(truth, static_cast<int>(A), &best);  // (c)
      c_exp += MeanOver(best, truth);
      c_real += HitShare(best, actual);

      std::fill(mix.begin(), mix.end(), 0.0);  // (b)
      for (size_t p = 0; p < P; ++p) {
        if (posterior[p] == 0.0) continue;
        for (size_t a = 0; a < A; ++a) mix[a] += posterior[p] * dist[p * A + a];
      }
      BestActions(mix.data(), static_cast<int>(A), &best);
      b_exp += MeanOver(best, truth);
      b_real += HitShare(best, actual);

      const std::vector<int>& a_best = state_only_best[k][t];  // (a)
      a_exp += MeanOver(a_best, truth);
      a_real += HitShare(a_best, actual);

      double sum = 0;  // the posterior after this step
      for (size_t p = 0; p < P; ++p) {
        posterior[p] *= dist[p * A + static_cast<size_t>(actual)];
        sum += posterior[p];
      }
      if (sum > 0.0) {
        for (double& w : posterior) w /= sum;
      } else {
        posterior = prior;
      }
      state.ApplyUnchecked(actual);
      ++states;
    }
  }
  out.states = static_cast<int>(states);
  if (states > 0) {
    const double n = static_cast<double>(states);
    out.state_only = {a_exp / n, a_real / n};
    out.state_and_history = {b_exp / n, b_real / n};
    out.known_person = {c_exp / n, c_real / n};
  }
  return out;
}

CeilingOptions CeilingOptionsFor(Population population) {
  CeilingOptions options;
  if (population == Population::kCrowd) options.exact_state_limit = kCrowdExactStateLimit;
  return options;
}

std::vector<double> PriorFromDemonstrations(std::span<const Demonstrator> people,
                                            std::span<const Demonstration> demos,
                                            double pseudo_count) {
  std::vector<const PersonPolicy*> persons;
  for (const Demonstrator& p : people) persons.push_back(&p);
  return PriorFromDemonstrations(std::span<const PersonPolicy* const>(persons), demos,
                                 pseudo_count);
}

std::vector<double> PriorFromDemonstrations(std::span<const PersonPolicy* const> people,
                                            std::span<const Demonstration> demos,
                                            double pseudo_count) {
  std::unordered_map<std::string, size_t> by_name;
  for (size_t i = 0; i < people.size(); ++i) by_name.emplace(people[i]->name(), i);
  std::vector<double> prior(people.size(), std::max(0.0, pseudo_count));
  for (const Demonstration& d : demos) {
    const auto it = by_name.find(d.demonstrator);
    if (it != by_name.end()) prior[it->second] += 1.0;
  }
  return prior;
}

}  // namespace robotteam::synth
