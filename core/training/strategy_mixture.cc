#include "core/training/strategy_mixture.h"

#include <algorithm>
#include <cstdio>
#include <atomic>
#include <functional>
#include <string>
#include <unordered_map>

#include "core/replay.h"

namespace robotteam::training {
namespace {

// What the mixture needs of one build, at each of its states 0..T (the empty state, then after
// each action of the history): the valid actions, each rule's choice, the network's masked
// distribution (none without a network; at state T raw when asked) and each learned strategy's.
struct BuildTrace {
  std::vector<std::vector<int>> valid;
  std::vector<std::vector<int>> choice;  // [t][rule]
  std::vector<float> network;            // [t][action]
  std::vector<std::vector<float>> learned;  // [strategy][t][action]
  int actions = 0;
};

// The trace of states from..T (T = history.size()); trace index i is state from + i.
BuildTrace Trace(const NextActionPolicy* network, std::span<const NextActionPolicy* const> learned,
                 const std::vector<OrderingRule>& rules, const Structure& target,
                 std::span<const int> history, std::string_view person, bool last_masked,
                 size_t from) {
  BuildTrace trace;
  trace.actions = target.spec().action_count();
  std::vector<State> states;
  states.reserve(history.size() + 1);
  states.emplace_back(target);
  for (int a : history) {
    states.push_back(states.back());
    states.back().ApplyUnchecked(a);
  }
  const WorkspaceSpec& spec = target.spec();
  for (size_t t = from; t < states.size(); ++t) {
    std::vector<int>& valid = trace.valid.emplace_back();
    states[t].AppendValidActionIds(&valid);
    const int last_cell = t == 0 ? -1 : history[t - 1] % spec.cell_count();
    std::vector<int>& choice = trace.choice.emplace_back();
    for (const OrderingRule& r : rules) choice.push_back(Choose(r, spec, valid, last_cell));
  }
  std::vector<PolicyQuery> queries;
  for (size_t t = from; t < states.size(); ++t) {
    queries.push_back({.state = &states[t],
                       .context = {.history = history.subspan(0, t), .person = person},
                       .masked = t + 1 < states.size() || last_masked});
  }
  const size_t size = queries.size() * static_cast<size_t>(trace.actions);
  if (network) {
    trace.network.resize(size);
    network->Distributions(queries, trace.network.data());
  }
  for (const NextActionPolicy* strategy : learned) {
    std::vector<float>& probs = trace.learned.emplace_back(size);
    strategy->Distributions(queries, probs.data());
  }
  return trace;
}

// The prior over [rules..., the network (when there is one), the learned strategies...]: each
// group's mass as the mixture says, the rules sharing what the others leave, normalised over
// the groups present.
std::vector<double> Prior(const StrategyMixture& m, bool has_network, size_t learned) {
  const size_t rules = m.rules.size();
  std::vector<double> prior(rules + (has_network ? 1 : 0) + learned);
  const double network_mass = has_network ? m.network_prior : 0;
  const double learned_mass = learned > 0 ? m.learned_prior : 0;
  const double rule_mass = std::max(0.0, 1 - network_mass - learned_mass);
  for (size_t r = 0; r < rules; ++r) prior[r] = rule_mass / static_cast<double>(rules);
  if (has_network) prior[rules] = network_mass;
  for (size_t k = 0; k < learned; ++k) {
    prior[prior.size() - learned + k] = learned_mass / static_cast<double>(learned);
  }
  double total = 0;
  for (double p : prior) total += p;
  if (total <= 0) {
    std::fill(prior.begin(), prior.end(), 1.0 / static_cast<double>(prior.size()));
  } else {
    for (double& p : prior) p /= total;
  }
  return prior;
}

// Filters the posterior along the history from state `from` (where it is `posterior`, the prior
// when empty; the trace starts there too) and calls predict(t, probs) with the mixture's
// distribution at each state t, in order, and filtered(t, posterior) after each action, t being
// the number of actions taken.
void Filter(const BuildTrace& trace, std::span<const int> history, const StrategyMixture& m,
            bool has_network, size_t from, std::vector<double> posterior,
            const std::function<void(size_t, const float*)>& predict,
            const std::function<void(size_t, const std::vector<double>&)>& filtered) {
  const size_t rules = m.rules.size();
  const size_t learned = trace.learned.size();
  const std::vector<double> prior = Prior(m, has_network, learned);
  const size_t k = prior.size();
  const size_t first_learned = k - learned;
  if (posterior.size() != k) posterior = prior;
  std::vector<float> probs(static_cast<size_t>(trace.actions));
  const size_t n = static_cast<size_t>(trace.actions);
  for (size_t i = 0; i < trace.valid.size(); ++i) {
    const size_t t = from + i;
    const std::vector<int>& valid = trace.valid[i];
    const double even = valid.empty() ? 0 : m.slip / static_cast<double>(valid.size());
    std::fill(probs.begin(), probs.end(), 0.0f);
    if (!valid.empty()) {
      double spread = 0;
      for (size_t r = 0; r < rules; ++r) {
        spread += posterior[r] * even;
        probs[static_cast<size_t>(trace.choice[i][r])] +=
            static_cast<float>(posterior[r] * (1 - m.slip));
      }
      for (int a : valid) probs[static_cast<size_t>(a)] += static_cast<float>(spread);
      if (has_network) {
        const float* p = trace.network.data() + i * n;
        for (size_t a = 0; a < n; ++a) probs[a] += static_cast<float>(posterior[rules]) * p[a];
      }
      for (size_t s = 0; s < learned; ++s) {
        const float* p = trace.learned[s].data() + i * n;
        const float w = static_cast<float>(posterior[first_learned + s]);
        for (size_t a = 0; a < n; ++a) probs[a] += w * p[a];
      }
    }
    predict(t, probs.data());
    if (t >= history.size()) break;
    const int taken = history[t];
    double total = 0;
    for (size_t r = 0; r < rules; ++r) {
      posterior[r] *= (trace.choice[i][r] == taken ? 1 - m.slip : 0) + even;
      total += posterior[r];
    }
    if (has_network) {
      posterior[rules] *= std::max(1e-6, static_cast<double>(trace.network[i * n + taken]));
      total += posterior[rules];
    }
    for (size_t s = 0; s < learned; ++s) {
      // The same floor as the network's: one action a strategy thought impossible must not
      // rule it out for the rest of the build.
      posterior[first_learned + s] *=
          std::max(1e-6, static_cast<double>(trace.learned[s][i * n + taken]));
      total += posterior[first_learned + s];
    }
    for (size_t j = 0; j < k; ++j) {
      posterior[j] = (1 - m.switch_rate) * (total > 0 ? posterior[j] / total : prior[j]) +
                     m.switch_rate * prior[j];
    }
    if (filtered) filtered(t + 1, posterior);
  }
}

// FNV-1a over 64-bit words.
uint64_t Mix(uint64_t h, uint64_t v) {
  for (int b = 0; b < 8; ++b) {
    h ^= (v >> (8 * b)) & 0xff;
    h *= 0x100000001b3ULL;
  }
  return h;
}

// The posterior after each prefix of the builds this thread asked about lately, keyed by the
// policy, the target and the prefix: a planner, or a client asking again one step later, then
// filters the new step only instead of the whole order (a plan's cost grows with its length,
// not its square). Cleared when full.
std::unordered_map<uint64_t, std::vector<double>>& PrefixPosteriors() {
  thread_local std::unordered_map<uint64_t, std::vector<double>> cache;
  return cache;
}
constexpr size_t kPrefixCacheEntries = 4096;

std::atomic<uint64_t> next_policy_id{1};

int TopAmong(const float* probs, const std::vector<int>& valid) {
  int best = -1;
  for (int a : valid) {
    if (best < 0 || probs[a] > probs[best]) best = a;
  }
  return best;
}

}  // namespace

Status StrategyMixture::Validate() const {
  auto range = [](const char* field, double v, bool ok) {
    char text[96];
    snprintf(text, sizeof text, "%s: %g is not in range", field, v);
    return ok ? Status::Ok() : Status::InvalidArgument(text);
  };
  RT_RETURN_IF_ERROR(range("slip", slip, slip > 0 && slip <= 1));
  RT_RETURN_IF_ERROR(range("switch_rate", switch_rate, switch_rate >= 0 && switch_rate < 1));
  RT_RETURN_IF_ERROR(
      range("network_prior", network_prior, network_prior >= 0 && network_prior <= 1));
  RT_RETURN_IF_ERROR(range("learned_prior", learned_prior,
                           learned_prior >= 0 && network_prior + learned_prior <= 1 + 1e-9));
  if (rules.empty() && network_prior + learned_prior < 1 - 1e-9) {
    return Status::InvalidArgument(
        "rules: none, and the network's and learned strategies' priors leave them weight");
  }
  return Status::Ok();
}

StrategyMixturePolicy::StrategyMixturePolicy(const NextActionPolicy* network,
                                             StrategyMixture mixture,
                                             std::vector<const NextActionPolicy*> learned)
    : network_(network), mixture_(std::move(mixture)), learned_(std::move(learned)),
      id_(next_policy_id.fetch_add(1)) {
  if (!network_) mixture_.network_prior = 0;
  if (learned_.empty()) mixture_.learned_prior = 0;
}

void StrategyMixturePolicy::Distribution(const State& state, const PolicyContext& context,
                                         bool masked, float* probs) const {
  const std::span<const int> history = context.history;
  const Structure& target = state.target();
  std::vector<uint64_t> keys(history.size() + 1);
  keys[0] = Mix(Mix(0xcbf29ce484222325ULL, id_), std::hash<std::string>()(target.ToText()));
  keys[0] = Mix(keys[0], std::hash<std::string_view>()(context.person));
  for (size_t t = 0; t < history.size(); ++t) {
    keys[t + 1] = Mix(keys[t], static_cast<uint64_t>(history[t]));
  }
  auto& cache = PrefixPosteriors();
  size_t from = 0;
  std::vector<double> posterior;
  for (size_t t = history.size(); t > 0; --t) {
    auto found = cache.find(keys[t]);
    if (found != cache.end()) {
      from = t;
      posterior = found->second;
      break;
    }
  }
  const BuildTrace trace =
      Trace(network_, learned_, mixture_.rules, target, history, context.person, masked, from);
  if (cache.size() + history.size() > kPrefixCacheEntries) cache.clear();
  Filter(
      trace, history, mixture_, network_ != nullptr, from, std::move(posterior),
      [&](size_t t, const float* p) {
        if (t == history.size()) std::copy_n(p, trace.actions, probs);
      },
      [&](size_t t, const std::vector<double>& after) { cache[keys[t]] = after; });
}

StatusOr<FittedMixture> FitStrategyMixture(const NextActionPolicy& network,
                                           const std::vector<Demonstration>& demonstrations,
                                           std::span<const NextActionPolicy* const> learned) {
  if (demonstrations.empty()) {
    return Status::InvalidArgument("no demonstrations to fit the strategy mixture on");
  }
  StrategyMixture base{.rules = AllOrderingRules()};
  std::vector<BuildTrace> traces;
  std::vector<std::vector<int>> histories;
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    const Demonstration& demo = demonstrations[d];
    std::vector<int>& ids = histories.emplace_back();
    Status replayed = ReplayDemonstration(demo, [&](const State&, int action, int) {
      ids.push_back(action);
    });
    if (!replayed.ok()) return replayed.WithContext("demonstration " + std::to_string(d));
    traces.push_back(
        Trace(&network, learned, base.rules, demo.structure, ids, demo.demonstrator, true, 0));
  }
  // A mixture without rules filters the same traces: their rule choices are not read.
  auto top1 = [&](const StrategyMixture& m, bool mixture) {
    int64_t hits = 0, states = 0;
    for (size_t d = 0; d < traces.size(); ++d) {
      const std::vector<int>& ids = histories[d];
      auto score = [&](size_t t, const float* p) {
        if (t >= ids.size()) return;
        hits += TopAmong(p, traces[d].valid[t]) == ids[t] ? 1 : 0;
        ++states;
      };
      if (mixture) {
        BuildTrace& trace = traces[d];
        std::vector<std::vector<float>> kept;
        if (m.learned_prior == 0) kept.swap(trace.learned);  // the strategies not there
        Filter(trace, ids, m, true, 0, {}, score, nullptr);
        if (m.learned_prior == 0) kept.swap(trace.learned);
      } else {
        for (size_t t = 0; t < ids.size(); ++t) {
          score(t, traces[d].network.data() + t * static_cast<size_t>(traces[d].actions));
        }
      }
    }
    return states > 0 ? static_cast<double>(hits) / static_cast<double>(states) : 0.0;
  };
  FittedMixture fit{.mixture = base, .network_top1 = top1(base, false)};
  fit.top1 = -1;
  fit.without_learned_top1 = -1;
  // (network prior, learned prior): the first three are the mixture of rules and networks
  // alone; with learned strategies, their share beside the rules, then without the rules.
  std::vector<std::pair<double, double>> priors = {{0.5, 0}, {0.7, 0}, {0.9, 0}};
  if (!learned.empty()) {
    for (auto p : std::initializer_list<std::pair<double, double>>{
             {0.3, 0.4}, {0.2, 0.6}, {0.1, 0.8}, {0.5, 0.5}, {0.3, 0.7}, {0.1, 0.9}}) {
      priors.push_back(p);
    }
  }
  for (double slip : {0.1, 0.25}) {
    for (double switch_rate : {0.01, 0.05}) {
      for (auto [network_prior, learned_prior] : priors) {
        StrategyMixture m = base;
        m.slip = slip;
        m.switch_rate = switch_rate;
        m.network_prior = network_prior;
        m.learned_prior = learned_prior;
        if (network_prior + learned_prior >= 1 - 1e-9) m.rules.clear();
        const double score = top1(m, true);
        if (learned_prior == 0) fit.without_learned_top1 = std::max(fit.without_learned_top1, score);
        if (score > fit.top1) {
          fit.top1 = score;
          fit.mixture = m;
        }
      }
    }
  }
  fit.better = fit.top1 >= fit.network_top1 + kMixtureMargin;
  return fit;
}

}  // namespace robotteam::training
