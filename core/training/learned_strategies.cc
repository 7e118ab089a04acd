#include "core/training/learned_strategies.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <string>

#include "core/generate.h"
#include "core/replay.h"
#include "core/training/ordering_rules.h"

namespace robotteam::training {
namespace {

// Each demonstration's action ids, replayed; errors name the demonstration.
StatusOr<std::vector<std::vector<int>>> ActionIds(const std::vector<Demonstration>& demos) {
  std::vector<std::vector<int>> ids(demos.size());
  for (size_t d = 0; d < demos.size(); ++d) {
    Status replayed = ReplayDemonstration(
        demos[d], [&](const State&, int action, int) { ids[d].push_back(action); });
    if (!replayed.ok()) return replayed.WithContext("demonstration " + std::to_string(d));
  }
  return ids;
}

constexpr int kClusterRestarts = 8;

double SquaredDistance(const std::vector<double>& a, const std::vector<double>& b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += (a[i] - b[i]) * (a[i] - b[i]);
  return sum;
}

}  // namespace

void StrategyPolicy::Distribution(const State& state, const PolicyContext& context, bool masked,
                                  float* probs) const {
  network_.Distribution(state, {.history = context.history, .person = person_}, masked, probs);
}

void StrategyPolicy::Distributions(std::span<const PolicyQuery> queries, float* probs) const {
  std::vector<PolicyQuery> asked(queries.begin(), queries.end());
  for (PolicyQuery& q : asked) q.context.person = person_;
  network_.Distributions(asked, probs);
}

std::vector<StrategyPolicy> LearnedStrategies::Policies() const {
  std::vector<StrategyPolicy> policies;
  for (size_t k = 0; k < persons.size(); ++k) {
    const TrainingOutcome& n = networks[networks.size() == 1 ? 0 : k];
    policies.emplace_back(n.model, n.input, persons[k]);
  }
  return policies;
}

std::vector<StrategyPolicy> StrategyNetworks::Policies() const {
  std::vector<StrategyPolicy> policies;
  for (const Strategy& s : strategies) {
    const TrainedNetwork& n = networks[static_cast<size_t>(s.network)];
    policies.emplace_back(n.model, n.input, s.person);
  }
  return policies;
}

Status StrategyNetworks::Validate() const {
  for (size_t i = 0; i < strategies.size(); ++i) {
    const std::string where = "strategies[" + std::to_string(i) + "]";
    const Strategy& s = strategies[i];
    if (s.network < 0 || static_cast<size_t>(s.network) >= networks.size()) {
      return Status::InvalidArgument(where + ": network " + std::to_string(s.network) + " of " +
                                     std::to_string(networks.size()));
    }
    const ModelInput& input = networks[static_cast<size_t>(s.network)].input;
    if (s.person.empty() ? input.uses_person()
                         : std::find(input.demonstrators.begin(), input.demonstrators.end(),
                                     s.person) == input.demonstrators.end()) {
      return Status::InvalidArgument(
          where + ": person \"" + s.person + "\" is not a row of network " +
          std::to_string(s.network) + "'s embedding" +
          (s.person.empty() ? " (a network with an embedding is asked as one of its rows)" : ""));
    }
  }
  return Status::Ok();
}

StrategyNetworks LearnedStrategies::TakeNetworks() && {
  StrategyNetworks out;
  for (TrainingOutcome& n : networks) {
    out.networks.push_back({.model = std::move(n.model), .input = std::move(n.input)});
  }
  for (size_t k = 0; k < persons.size(); ++k) {
    out.strategies.push_back(
        {.network = networks.size() == 1 ? 0 : static_cast<int>(k), .person = persons[k]});
  }
  networks.clear();
  return out;
}

StatusOr<std::vector<int>> ClusterByRules(const std::vector<Demonstration>& demonstrations, int k,
                                          uint64_t seed) {
  if (k < 1) return Status::InvalidArgument("strategies: " + std::to_string(k) + " is not positive");
  if (demonstrations.size() < static_cast<size_t>(k)) {
    return Status::InvalidArgument(std::to_string(demonstrations.size()) +
                                   " demonstrations are too few for " + std::to_string(k) +
                                   " strategies");
  }
  RT_ASSIGN_OR_RETURN(std::vector<std::vector<int>> ids, ActionIds(demonstrations));
  const std::vector<OrderingRule> rules = AllOrderingRules();
  // Each demonstration as the share of its steps each rule would have taken.
  std::vector<std::vector<double>> points(demonstrations.size(),
                                          std::vector<double>(rules.size(), 0.0));
  std::vector<int> valid;
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    State state(demonstrations[d].structure);
    const WorkspaceSpec& spec = state.target().spec();
    int last_cell = -1;
    for (int a : ids[d]) {
      valid.clear();
      state.AppendValidActionIds(&valid);
      for (size_t r = 0; r < rules.size(); ++r) {
        points[d][r] += Choose(rules[r], spec, valid, last_cell) == a ? 1 : 0;
      }
      state.ApplyUnchecked(a);
      last_cell = a % spec.cell_count();
    }
    for (double& v : points[d]) v /= std::max<size_t>(1, ids[d].size());
  }
  // Less the mean of the demonstrations of the same structure (of all of them for a structure
  // demonstrated once): how well a rule explains a build depends on the structure more than on
  // the person, and clusters of structures are not strategies.
  std::map<std::string, std::vector<size_t>> by_structure;
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    by_structure[demonstrations[d].structure.ToText()].push_back(d);
  }
  std::vector<double> overall(rules.size(), 0.0);
  for (const std::vector<double>& p : points) {
    for (size_t r = 0; r < rules.size(); ++r) overall[r] += p[r] / static_cast<double>(points.size());
  }
  std::vector<std::vector<double>> centred = points;
  for (const auto& [text, members] : by_structure) {
    std::vector<double> mean = overall;
    if (members.size() >= 2) {
      std::fill(mean.begin(), mean.end(), 0.0);
      for (size_t d : members) {
        for (size_t r = 0; r < rules.size(); ++r) {
          mean[r] += points[d][r] / static_cast<double>(members.size());
        }
      }
    }
    for (size_t d : members) {
      for (size_t r = 0; r < rules.size(); ++r) centred[d][r] -= mean[r];
    }
  }
  points = std::move(centred);
  // k-means++ seeding, then Lloyd's iterations until nothing moves; the best of a few restarts
  // by the within-cluster sum of squares, since one seeding may settle in a poor split.
  std::mt19937_64 rng(seed ^ 0x5bd1e9955bd1e995ULL);
  std::vector<int> best_cluster;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int restart = 0; restart < kClusterRestarts; ++restart) {
    std::vector<std::vector<double>> centres;
    centres.push_back(
        points[static_cast<size_t>(UniformInt(rng, static_cast<int>(points.size())))]);
    std::vector<double> nearest(points.size(), std::numeric_limits<double>::infinity());
    while (centres.size() < static_cast<size_t>(k)) {
      double total = 0;
      for (size_t d = 0; d < points.size(); ++d) {
        nearest[d] = std::min(nearest[d], SquaredDistance(points[d], centres.back()));
        total += nearest[d];
      }
      size_t pick = 0;
      if (total > 0) {
        double u = UniformDouble(rng) * total;
        for (pick = 0; pick + 1 < points.size(); ++pick) {
          u -= nearest[pick];
          if (u <= 0) break;
        }
      } else {
        pick = static_cast<size_t>(UniformInt(rng, static_cast<int>(points.size())));
      }
      centres.push_back(points[pick]);
    }
    std::vector<int> cluster(points.size(), -1);
    for (int round = 0; round < 50; ++round) {
      bool moved = false;
      for (size_t d = 0; d < points.size(); ++d) {
        int best = 0;
        for (int c = 1; c < k; ++c) {
          if (SquaredDistance(points[d], centres[static_cast<size_t>(c)]) <
              SquaredDistance(points[d], centres[static_cast<size_t>(best)])) {
            best = c;
          }
        }
        moved |= cluster[d] != best;
        cluster[d] = best;
      }
      if (!moved) break;
      for (int c = 0; c < k; ++c) {
        std::vector<double> mean(rules.size(), 0.0);
        int members = 0;
        for (size_t d = 0; d < points.size(); ++d) {
          if (cluster[d] != c) continue;
          for (size_t r = 0; r < rules.size(); ++r) mean[r] += points[d][r];
          ++members;
        }
        if (members == 0) continue;  // AssignDemonstrations refills it after the first M-step
        for (double& v : mean) v /= members;
        centres[static_cast<size_t>(c)] = std::move(mean);
      }
    }
    double cost = 0;
    for (size_t d = 0; d < points.size(); ++d) {
      cost += SquaredDistance(points[d], centres[static_cast<size_t>(cluster[d])]);
    }
    if (cost < best_cost) {
      best_cost = cost;
      best_cluster = std::move(cluster);
    }
  }
  return best_cluster;
}

StatusOr<std::vector<std::vector<double>>> SequenceLogLikelihoods(
    std::span<const NextActionPolicy* const> policies,
    const std::vector<Demonstration>& demonstrations) {
  RT_ASSIGN_OR_RETURN(std::vector<std::vector<int>> ids, ActionIds(demonstrations));
  std::vector<std::vector<double>> ll(demonstrations.size(),
                                      std::vector<double>(policies.size(), 0.0));
  // One batch per demonstration: its states share its target's workspace.
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    if (ids[d].empty()) continue;
    std::vector<State> states;
    states.reserve(ids[d].size());
    states.emplace_back(demonstrations[d].structure);
    for (size_t t = 0; t + 1 < ids[d].size(); ++t) {
      states.push_back(states.back());
      states.back().ApplyUnchecked(ids[d][t]);
    }
    std::vector<PolicyQuery> queries;
    for (size_t t = 0; t < states.size(); ++t) {
      queries.push_back(
          {.state = &states[t],
           .context = {.history = std::span(ids[d]).subspan(0, t),
                       .person = demonstrations[d].demonstrator},
           .masked = true});
    }
    const size_t n = static_cast<size_t>(states[0].target().spec().action_count());
    std::vector<float> probs(queries.size() * n);
    for (size_t p = 0; p < policies.size(); ++p) {
      policies[p]->Distributions(queries, probs.data());
      double sum = 0;
      for (size_t t = 0; t < queries.size(); ++t) {
        sum += std::log(std::max(1e-6, static_cast<double>(probs[t * n + ids[d][t]])));
      }
      ll[d][p] = sum;
    }
  }
  return ll;
}

std::vector<int> AssignDemonstrations(const std::vector<std::vector<double>>& log_likelihoods,
                                      const std::vector<int>& current,
                                      const std::vector<int>& states) {
  const size_t n = log_likelihoods.size();
  if (n == 0) return {};
  const int k = static_cast<int>(log_likelihoods[0].size());
  std::vector<int> size(static_cast<size_t>(k), 0);
  for (int c : current) {
    if (c >= 0 && c < k) ++size[static_cast<size_t>(c)];
  }
  std::vector<int> assignment(n, 0);
  for (size_t d = 0; d < n; ++d) {
    double best = -std::numeric_limits<double>::infinity();
    for (int c = 0; c < k; ++c) {
      // The cluster's share, smoothed so an empty cluster is not ruled out.
      const double prior = std::log((size[static_cast<size_t>(c)] + 1.0) /
                                    (static_cast<double>(n) + k));
      const double score = log_likelihoods[d][static_cast<size_t>(c)] + prior;
      if (score > best) {
        best = score;
        assignment[d] = c;
      }
    }
  }
  // Refill clusters left (nearly) empty with the demonstrations explained worst per state.
  const int min_size = std::max(1, static_cast<int>(n) / (4 * k));
  std::fill(size.begin(), size.end(), 0);
  for (int c : assignment) ++size[static_cast<size_t>(c)];
  std::vector<size_t> worst(n);
  for (size_t d = 0; d < n; ++d) worst[d] = d;
  auto per_state = [&](size_t d) {
    return log_likelihoods[d][static_cast<size_t>(assignment[d])] /
           std::max(1, states.size() > d ? states[d] : 1);
  };
  std::stable_sort(worst.begin(), worst.end(),
                   [&](size_t a, size_t b) { return per_state(a) < per_state(b); });
  for (int c = 0; c < k; ++c) {
    for (size_t i = 0; i < n && size[static_cast<size_t>(c)] < min_size; ++i) {
      const size_t d = worst[i];
      const int from = assignment[d];
      if (from == c || size[static_cast<size_t>(from)] <= min_size) continue;
      --size[static_cast<size_t>(from)];
      ++size[static_cast<size_t>(c)];
      assignment[d] = c;
    }
  }
  return assignment;
}

StatusOr<LearnedStrategies> LearnStrategies(const WorkspaceSpec& spec,
                                            const std::vector<Demonstration>& demonstrations,
                                            const TrainingOptions& network,
                                            std::span<const float> start,
                                            const StrategyLearningOptions& options,
                                            const StrategyProgress& progress) {
  const int k = options.strategies;
  if (k < 2) {
    return Status::InvalidArgument("strategies: " + std::to_string(k) + " is not at least 2");
  }
  if (options.iterations < 0) {
    return Status::InvalidArgument("iterations: " + std::to_string(options.iterations) +
                                   " is negative");
  }
  if (options.epochs <= 0) {
    return Status::InvalidArgument("epochs: " + std::to_string(options.epochs) +
                                   " is not positive");
  }
  if (network.embedding_dim != 0) {
    return Status::InvalidArgument(
        "embedding_dim: " + std::to_string(network.embedding_dim) +
        ": learned strategies are for networks without a person embedding (its rows would "
        "differ between clusters)");
  }
  RT_ASSIGN_OR_RETURN(std::vector<int> assignment,
                      ClusterByRules(demonstrations, k, options.seed));
  RT_ASSIGN_OR_RETURN(std::vector<std::vector<int>> ids, ActionIds(demonstrations));
  // Every demonstration's examples, grouped by structure as Train holds out.
  std::map<std::string, int64_t> group_of;
  std::vector<std::vector<TrainingExample>> examples(demonstrations.size());
  std::vector<int> states(demonstrations.size());
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    const Demonstration& demo = demonstrations[d];
    const int64_t group =
        group_of.emplace(demo.structure.ToText(), static_cast<int64_t>(group_of.size()))
            .first->second;
    State state(demo.structure);
    std::vector<int> history;
    for (int a : ids[d]) {
      examples[d].push_back({.state = state.Encoding(), .action = a, .group = group,
                             .history = history, .person = demo.demonstrator});
      state.ApplyUnchecked(a);
      history.push_back(a);
    }
    states[d] = static_cast<int>(ids[d].size());
  }

  LearnedStrategies learned;
  const bool shared = options.embedding_dim > 0;
  for (int c = 0; c < k; ++c) {
    learned.persons.push_back(shared ? "strategy " + std::to_string(c + 1) : "");
  }
  for (int iteration = 0;; ++iteration) {
    // M-step.
    if (shared) {
      std::vector<TrainingExample> all;
      for (size_t d = 0; d < demonstrations.size(); ++d) {
        for (TrainingExample e : examples[d]) {
          e.person = learned.persons[static_cast<size_t>(assignment[d])];
          all.push_back(std::move(e));
        }
      }
      TrainingOptions o = network;
      o.embedding_dim = options.embedding_dim;
      o.seed = network.seed + 1000 * static_cast<uint64_t>(iteration);
      o.split_seed = 0;
      o.initial_parameters.clear();
      if (!learned.networks.empty()) {
        o.epochs = options.epochs;
        const std::span<const float> last = learned.networks[0].model.flat_parameters();
        o.initial_parameters.assign(last.begin(), last.end());
      }
      StatusOr<TrainingOutcome> trained = Train(
          spec, all, {}, o, [&](const EpochReport& r) { return !progress || progress(0, r); });
      if (!trained.ok()) return trained.status().WithContext("strategy embedding");
      learned.networks.clear();
      learned.networks.push_back(std::move(*trained));
    } else {
      learned.networks.clear();
    }
    for (int c = 0; c < k && !shared; ++c) {
      std::vector<TrainingExample> cluster;
      for (size_t d = 0; d < demonstrations.size(); ++d) {
        if (assignment[d] != c) continue;
        cluster.insert(cluster.end(), examples[d].begin(), examples[d].end());
      }
      if (cluster.empty()) {
        return Status::InvalidArgument("strategy " + std::to_string(c) +
                                       ": no demonstration to learn it from");
      }
      TrainingOptions o = network;
      o.epochs = options.epochs;
      o.seed = network.seed + 1000 * static_cast<uint64_t>(iteration) + static_cast<uint64_t>(c);
      o.split_seed = 0;
      o.initial_parameters.assign(start.begin(), start.end());
      StatusOr<TrainingOutcome> trained = Train(
          spec, cluster, {}, o,
          [&](const EpochReport& r) { return !progress || progress(c, r); });
      if (!trained.ok()) {
        return trained.status().WithContext("strategy " + std::to_string(c));
      }
      learned.networks.push_back(std::move(*trained));
    }
    if (iteration == options.iterations) break;
    // E-step.
    const std::vector<StrategyPolicy> policies = learned.Policies();
    std::vector<const NextActionPolicy*> pointers;
    for (const StrategyPolicy& p : policies) pointers.push_back(&p);
    RT_ASSIGN_OR_RETURN(std::vector<std::vector<double>> ll,
                        SequenceLogLikelihoods(pointers, demonstrations));
    std::vector<int> next = AssignDemonstrations(ll, assignment, states);
    int moved = 0;
    double sum = 0;
    int64_t total_states = 0;
    for (size_t d = 0; d < next.size(); ++d) {
      moved += next[d] != assignment[d] ? 1 : 0;
      sum += ll[d][static_cast<size_t>(next[d])];
      total_states += states[d];
    }
    learned.moved.push_back(moved);
    learned.mean_log_likelihood.push_back(
        total_states > 0 ? sum / static_cast<double>(total_states) : 0.0);
    assignment = std::move(next);
    if (moved == 0) break;  // a fixed point: another M-step would train the same networks
  }
  learned.assignment = std::move(assignment);
  return learned;
}

}  // namespace robotteam::training
