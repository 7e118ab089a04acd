#include "core/synth/crowd.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include "core/generate.h"

namespace robotteam::synth {
namespace {

constexpr std::array<CrowdStrategy, kCrowdStrategyCount> kAllCrowd = {
    CrowdStrategy::kCentreOut, CrowdStrategy::kPerimeterFirst, CrowdStrategy::kMirrorPairs,
    CrowdStrategy::kTypeThenNear};

double Clamp01(double v, double fallback) {
  if (std::isnan(v)) return fallback;
  return std::clamp(v, 0.0, 1.0);
}

double AtLeast(double v, double low, double fallback) {
  if (std::isnan(v)) return fallback;
  return std::max(v, low);
}

bool Filled(const Structure& target, int l, int r, int c) {
  const WorkspaceSpec& spec = target.spec();
  if (r < 0 || c < 0 || r >= spec.rows() || c >= spec.cols()) return false;
  return target.BlockAt(Cell{l, r, c}).has_value();
}

// What the costs need of the target, computed once per call.
struct Plan {
  double centre_row = 0, centre_col = 0;
};

Plan PlanOf(const Structure& target) {
  const WorkspaceSpec& spec = target.spec();
  Plan p;
  double n = 0;
  for (int r = 0; r < spec.rows(); ++r) {
    for (int c = 0; c < spec.cols(); ++c) {
      if (!Filled(target, 0, r, c)) continue;
      p.centre_row += r;
      p.centre_col += c;
      n += 1;
    }
  }
  if (n > 0) {
    p.centre_row /= n;
    p.centre_col /= n;
  }
  return p;
}

double Cost(CrowdStrategy s, const Structure& target, const Plan& plan, const Cell& cell,
            int block, const Cell* last) {
  const int l = cell.level, r = cell.row, c = cell.col;
  const int C = target.spec().cols();
  const double near = last == nullptr ? 0.0 : std::abs(r - last->row) + std::abs(c - last->col);
  switch (s) {
    case CrowdStrategy::kCentreOut:
      return 4.0 * l + std::hypot(r - plan.centre_row, c - plan.centre_col) + 0.3 * r + 0.15 * c;
    case CrowdStrategy::kPerimeterFirst: {
      const bool interior = Filled(target, l, r - 1, c) && Filled(target, l, r + 1, c) &&
                            Filled(target, l, r, c - 1) && Filled(target, l, r, c + 1);
      return 4.0 * l + (interior ? 3.0 : 0.0) + 0.5 * near + 0.2 * c;
    }
    case CrowdStrategy::kMirrorPairs: {
      const bool mirror = last != nullptr && last->level == l && last->row == r &&
                          last->col == C - 1 - c && last->col != c;
      return 4.0 * l + (mirror ? 0.0 : 2.0) + 0.5 * std::min(c, C - 1 - c) + 0.25 * r + 0.1 * c;
    }
    case CrowdStrategy::kTypeThenNear:
      return 4.0 * block + 2.0 * l + 0.5 * near + 0.2 * r + 0.1 * c;
  }
  return 0.0;
}

}  // namespace

std::string_view CrowdStrategyName(CrowdStrategy s) {
  switch (s) {
    case CrowdStrategy::kCentreOut: return "centre_out";
    case CrowdStrategy::kPerimeterFirst: return "perimeter_first";
    case CrowdStrategy::kMirrorPairs: return "mirror_pairs";
    case CrowdStrategy::kTypeThenNear: return "type_then_near";
  }
  return "centre_out";
}

std::optional<CrowdStrategy> ParseCrowdStrategy(std::string_view name) {
  for (CrowdStrategy s : kAllCrowd) {
    if (CrowdStrategyName(s) == name) return s;
  }
  return std::nullopt;
}

CrowdPerson::CrowdPerson(std::string name, CrowdTraits traits)
    : name_(std::move(name)), traits_(std::move(traits)) {
  const CrowdTraits d;
  if (traits_.strategies.empty()) traits_.strategies.push_back(CrowdStrategy::kCentreOut);
  if (traits_.strategies.size() > 2) traits_.strategies.resize(2);
  traits_.switch_rate = Clamp01(traits_.switch_rate, d.switch_rate);
  traits_.slip_focused = Clamp01(traits_.slip_focused, d.slip_focused);
  traits_.slip_distracted = Clamp01(traits_.slip_distracted, d.slip_distracted);
  traits_.to_distracted = Clamp01(traits_.to_distracted, d.to_distracted);
  traits_.to_focused = Clamp01(traits_.to_focused, d.to_focused);
  traits_.temperature = AtLeast(traits_.temperature, 0.05, d.temperature);
  traits_.slip_reach = AtLeast(traits_.slip_reach, 0.05, d.slip_reach);
}

double CrowdPerson::LatentTransition(int from, int to) const {
  const int from_s = from / 2, from_m = from % 2, to_s = to / 2, to_m = to % 2;
  double ps = 1.0;
  if (traits_.strategies.size() > 1) {
    ps = from_s == to_s ? 1.0 - traits_.switch_rate : traits_.switch_rate;
  } else if (from_s != to_s) {
    return 0.0;
  }
  const double leave = from_m == 0 ? traits_.to_distracted : traits_.to_focused;
  const double pm = from_m == to_m ? 1.0 - leave : leave;
  return ps * pm;
}

void CrowdPerson::LatentActionProbs(const Structure& target, std::span<const int> valid,
                                    int last_action_id, bool patterned, int z,
                                    double* out) const {
  if (valid.empty()) return;
  const WorkspaceSpec& spec = target.spec();
  const int cc = spec.cell_count();
  const CrowdStrategy strategy = traits_.strategies[static_cast<size_t>(z / 2)];
  const double slip = std::min(
      1.0, (z % 2 == 0 ? traits_.slip_focused : traits_.slip_distracted) +
               (patterned ? 0.0 : kPatternlessExtraSlip));
  const double temperature = traits_.temperature * (patterned ? 1.0 : 2.0);
  const Plan plan = PlanOf(target);
  std::optional<Cell> last;
  if (last_action_id >= 0) last = spec.CellAt(last_action_id % cc);

  // The softmax of -cost / temperature, shifted by the lowest cost so exp never underflows to 0
  // everywhere; then the local slip distribution.
  const size_t n = valid.size();
  double lowest = INFINITY;
  for (size_t j = 0; j < n; ++j) {
    const int id = valid[j];
    out[j] = Cost(strategy, target, plan, spec.CellAt(id % cc), id / cc, last ? &*last : nullptr);
    lowest = std::min(lowest, out[j]);
  }
  double soft_sum = 0, slip_sum = 0;
  std::array<double, 256> slip_weight{};
  std::vector<double> slip_big;
  double* sw = slip_weight.data();
  if (n > slip_weight.size()) {
    slip_big.resize(n);
    sw = slip_big.data();
  }
  for (size_t j = 0; j < n; ++j) {
    out[j] = std::exp(-(out[j] - lowest) / temperature);
    soft_sum += out[j];
    double w = 1.0;
    if (last) {
      const Cell cell = spec.CellAt(valid[j] % cc);
      const int d = std::abs(cell.level - last->level) + std::abs(cell.row - last->row) +
                    std::abs(cell.col - last->col);
      w = std::exp(-d / traits_.slip_reach);
    }
    sw[j] = w;
    slip_sum += w;
  }
  for (size_t j = 0; j < n; ++j) {
    out[j] = (1.0 - slip) * out[j] / soft_sum + slip * sw[j] / slip_sum;
  }
}

int CrowdPerson::SampleAmong(const Structure& target, std::span<const int> valid,
                             int last_action_id, bool patterned, int z,
                             std::mt19937_64& rng) const {
  std::vector<double> p(valid.size());
  LatentActionProbs(target, valid, last_action_id, patterned, z, p.data());
  const double u = UniformDouble(rng);
  double cumulative = 0;
  for (size_t j = 0; j + 1 < p.size(); ++j) {
    cumulative += p[j];
    if (u < cumulative) return static_cast<int>(j);
  }
  return static_cast<int>(p.size()) - 1;
}

std::vector<CrowdPerson> MakeCrowd(int count, std::mt19937_64& rng) {
  std::vector<CrowdPerson> crowd;
  if (count <= 0) return crowd;
  const int width = std::max(2, static_cast<int>(std::to_string(count).size()));
  auto between = [&](double lo, double hi) { return lo + (hi - lo) * UniformDouble(rng); };
  crowd.reserve(static_cast<size_t>(count));
  for (int i = 0; i < count; ++i) {
    CrowdTraits t;
    const int first = UniformInt(rng, kCrowdStrategyCount);
    t.strategies.push_back(kAllCrowd[static_cast<size_t>(first)]);
    if (UniformDouble(rng) < 0.5) {
      const int other = (first + 1 + UniformInt(rng, kCrowdStrategyCount - 1)) % kCrowdStrategyCount;
      t.strategies.push_back(kAllCrowd[static_cast<size_t>(other)]);
      t.switch_rate = between(0.02, 0.08);
    }
    t.temperature = between(0.1, 0.35);
    t.slip_focused = between(0.01, 0.05);
    t.slip_distracted = between(0.25, 0.5);
    t.to_distracted = between(0.02, 0.08);
    t.to_focused = between(0.2, 0.5);
    t.slip_reach = between(0.7, 1.5);
    const std::string digits = std::to_string(i + 1);
    const int pad = std::max(0, width - static_cast<int>(digits.size()));
    crowd.emplace_back("c" + std::string(static_cast<size_t>(pad), '0') + digits, std::move(t));
  }
  return crowd;
}

}  // namespace robotteam::synth
