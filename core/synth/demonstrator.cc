#include "core/synth/demonstrator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "core/generate.h"

namespace robotteam::synth {
namespace {

constexpr std::array<Strategy, kStrategyCount> kAll = {
    Strategy::kRowByRow,    Strategy::kColumnByColumn, Strategy::kOutsideIn,
    Strategy::kInsideOut,   Strategy::kTypeFirst,      Strategy::kLeftToRight,
    Strategy::kRightToLeft, Strategy::kBackToFront,    Strategy::kTallestFirst,
    Strategy::kNearestNext,
};

// Each component of a key is below 128 (extents are at most 16); the cell index (below 4096) and
// the block (below 8) come last and make every key unique.
int64_t Compose(std::initializer_list<int> parts) {
  int64_t k = 0;
  for (int p : parts) k = k * 128 + p;
  return k;
}

int Ring(const WorkspaceSpec& spec, int r, int c) {
  return std::min({r, spec.rows() - 1 - r, c, spec.cols() - 1 - c});
}

// Position of (r, c) on its ring, clockwise from the ring's top-left corner.
int RingPosition(const WorkspaceSpec& spec, int r, int c) {
  const int k = Ring(spec, r, c);
  const int top = k, bottom = spec.rows() - 1 - k, left = k, right = spec.cols() - 1 - k;
  const int w = right - left, h = bottom - top;
  if (r == top) return c - left;
  if (c == right) return w + (r - top);
  if (r == bottom) return w + h + (right - c);
  return 2 * w + h + (bottom - r);
}

int ColumnHeight(const Structure& target, int r, int c) {
  int h = 0;
  while (h < target.spec().levels() && target.BlockAt(Cell{h, r, c}).has_value()) ++h;
  return h;
}

int64_t PreferenceKey(Strategy strategy, const Structure& target, int cell_index, int block,
                      int last_cell_index) {
  const WorkspaceSpec& spec = target.spec();
  const Cell cell = spec.CellAt(cell_index);
  const int l = cell.level, r = cell.row, c = cell.col;
  const int R = spec.rows(), C = spec.cols();
  int64_t k = 0;
  switch (strategy) {
    case Strategy::kRowByRow: k = Compose({l, r, c}); break;
    case Strategy::kColumnByColumn: k = Compose({l, c, r}); break;
    case Strategy::kOutsideIn:
      k = Compose({l, Ring(spec, r, c), RingPosition(spec, r, c)});
      break;
    case Strategy::kInsideOut:
      k = Compose({l, 64 - Ring(spec, r, c), RingPosition(spec, r, c)});
      break;
    case Strategy::kTypeFirst: k = Compose({block, l, r, c}); break;
    case Strategy::kLeftToRight: k = Compose({c, l, r}); break;
    case Strategy::kRightToLeft: k = Compose({C - 1 - c, l, r}); break;
    case Strategy::kBackToFront: k = Compose({l, R - 1 - r, c}); break;
    case Strategy::kTallestFirst:
      k = Compose({spec.levels() - ColumnHeight(target, r, c), r, c, l});
      break;
    case Strategy::kNearestNext: {
      int d = 0;
      if (last_cell_index >= 0) {
        const Cell last = spec.CellAt(last_cell_index);
        d = std::abs(r - last.row) + std::abs(c - last.col);
      }
      k = Compose({l, d, r, c});
      break;
    }
  }
  return (k * 4096 + cell_index) * 8 + block;
}

}  // namespace

std::string_view StrategyName(Strategy s) {
  switch (s) {
    case Strategy::kRowByRow: return "row_by_row";
    case Strategy::kColumnByColumn: return "column_by_column";
    case Strategy::kOutsideIn: return "outside_in";
    case Strategy::kInsideOut: return "inside_out";
    case Strategy::kTypeFirst: return "type_first";
    case Strategy::kLeftToRight: return "left_to_right";
    case Strategy::kRightToLeft: return "right_to_left";
    case Strategy::kBackToFront: return "back_to_front";
    case Strategy::kTallestFirst: return "tallest_first";
    case Strategy::kNearestNext: return "nearest_next";
  }
  return "row_by_row";
}

std::optional<Strategy> ParseStrategy(std::string_view name) {
  for (Strategy s : kAll) {
    if (StrategyName(s) == name) return s;
  }
  return std::nullopt;
}

std::span<const Strategy> AllStrategies() { return kAll; }

Demonstrator::Demonstrator(std::string name, Strategy strategy, double deviation_rate)
    : name_(std::move(name)), strategy_(strategy) {
  if (!(deviation_rate >= 0.0)) deviation_rate = 0.0;  // also NaN
  deviation_rate_ = std::min(deviation_rate, 1.0);
}

double Demonstrator::EffectiveDeviation(bool patterned) const {
  if (patterned) return deviation_rate_;
  return std::min(1.0, deviation_rate_ + kPatternlessExtraDeviation);
}

int Demonstrator::PreferredAmong(const Structure& target, std::span<const int> valid_action_ids,
                                 int last_action_id) const {
  const int cc = target.spec().cell_count();
  const int last_cell = last_action_id >= 0 ? last_action_id % cc : -1;
  int best = -1;
  int64_t best_key = std::numeric_limits<int64_t>::max();
  for (int id : valid_action_ids) {
    const int64_t k = PreferenceKey(strategy_, target, id % cc, id / cc, last_cell);
    if (k < best_key) {
      best_key = k;
      best = id;
    }
  }
  return best;
}

int Demonstrator::PreferredAction(const State& state, std::span<const int> history) const {
  const std::vector<int> valid = state.ValidActionIds();
  return PreferredAmong(state.target(), valid, history.empty() ? -1 : history.back());
}

void Demonstrator::NextActionDistribution(const State& state, std::span<const int> history,
                                          bool patterned, double* probs) const {
  const int n_actions = state.spec().action_count();
  std::fill(probs, probs + n_actions, 0.0);
  const std::vector<int> valid = state.ValidActionIds();
  if (valid.empty()) return;
  const double e = EffectiveDeviation(patterned);
  const double each = e / static_cast<double>(valid.size());
  for (int id : valid) probs[id] = each;
  probs[PreferredAmong(state.target(), valid, history.empty() ? -1 : history.back())] += 1.0 - e;
}

void Demonstrator::LatentActionProbs(const Structure& target, std::span<const int> valid,
                                     int last_action_id, bool patterned, int /*z*/,
                                     double* out) const {
  if (valid.empty()) return;
  const double e = EffectiveDeviation(patterned);
  const double each = e / static_cast<double>(valid.size());
  const int pref = PreferredAmong(target, valid, last_action_id);
  for (size_t j = 0; j < valid.size(); ++j) out[j] = each + (valid[j] == pref ? 1.0 - e : 0.0);
}

int Demonstrator::SampleAmong(const Structure& target, std::span<const int> valid,
                              int last_action_id, bool patterned, int /*z*/,
                              std::mt19937_64& rng) const {
  const int pref = PreferredAmong(target, valid, last_action_id);
  if (UniformDouble(rng) < EffectiveDeviation(patterned)) {
    return UniformInt(rng, static_cast<int>(valid.size()));
  }
  return static_cast<int>(std::find(valid.begin(), valid.end(), pref) - valid.begin());
}

int Demonstrator::SampleNext(const State& state, std::span<const int> history, bool patterned,
                             std::mt19937_64& rng) const {
  const std::vector<int> valid = state.ValidActionIds();
  if (valid.empty()) return -1;
  if (UniformDouble(rng) < EffectiveDeviation(patterned)) {
    return valid[static_cast<size_t>(UniformInt(rng, static_cast<int>(valid.size())))];
  }
  return PreferredAmong(state.target(), valid, history.empty() ? -1 : history.back());
}

std::vector<Action> Demonstrator::Demonstrate(const Structure& structure, bool patterned,
                                              std::mt19937_64& rng) const {
  State state(structure);
  std::vector<int> history;
  history.reserve(static_cast<size_t>(structure.block_count()));
  while (!state.IsComplete()) {
    const int id = SampleNext(state, history, patterned, rng);
    if (id < 0) break;  // only for an invalid structure
    state.ApplyUnchecked(id);
    history.push_back(id);
  }
  std::vector<Action> actions;
  actions.reserve(history.size());
  for (int id : history) actions.push_back(structure.spec().ActionAt(id));
  return actions;
}

std::vector<Demonstrator> MakePopulation(int count, std::mt19937_64& rng) {
  std::vector<Demonstrator> people;
  if (count <= 0) return people;
  std::vector<Strategy> strategies;
  strategies.reserve(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) {
    strategies.push_back(kAll[static_cast<size_t>(i % kStrategyCount)]);
  }
  for (int i = count - 1; i > 0; --i) {
    std::swap(strategies[static_cast<size_t>(i)],
              strategies[static_cast<size_t>(UniformInt(rng, i + 1))]);
  }
  const int width = std::max(2, static_cast<int>(std::to_string(count).size()));
  people.reserve(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) {
    const std::string digits = std::to_string(i + 1);
    const int pad = std::max(0, width - static_cast<int>(digits.size()));
    const std::string name = "p" + std::string(static_cast<size_t>(pad), '0') + digits;
    const double d = kMinDeviation + (kMaxDeviation - kMinDeviation) * UniformDouble(rng);
    people.emplace_back(name, strategies[static_cast<size_t>(i)], d);
  }
  return people;
}

}  // namespace robotteam::synth
