#include "core/training/ordering_rules.h"

#include <algorithm>
#include <cstdlib>
#include <sstream>

#include "core/replay.h"

namespace robotteam::training {
namespace {

constexpr std::string_view kAxisNames[] = {"level", "row", "col"};
constexpr std::string_view kLexicographic = "lexicographic";
constexpr std::string_view kNearest = "nearest last, then";

struct CellCoords {
  std::array<int, 3> at;  // level, row, col
};

CellCoords CoordsOf(const WorkspaceSpec& spec, int cell) {
  const int per_level = spec.rows() * spec.cols();
  return {{cell / per_level, cell % per_level / spec.cols(), cell % spec.cols()}};
}

// The rule's sort key of a cell (smaller first), given the last placed cell or -1.
int64_t Key(const OrderingRule& rule, const WorkspaceSpec& spec, int cell, int last_cell) {
  const CellCoords c = CoordsOf(spec, cell);
  const std::array<int, 3> extent{spec.levels(), spec.rows(), spec.cols()};
  int64_t key = 0;
  if (rule.nearest_last && last_cell >= 0) {
    const CellCoords l = CoordsOf(spec, last_cell);
    key = std::abs(c.at[0] - l.at[0]) + std::abs(c.at[1] - l.at[1]) + std::abs(c.at[2] - l.at[2]);
  }
  for (OrderingRule::Axis axis : rule.priority) {
    const int v = rule.descending[axis] ? extent[axis] - 1 - c.at[axis] : c.at[axis];
    key = key * extent[axis] + v;
  }
  return key;
}

// The rule's choice among `valid` (action ids), or -1.

}  // namespace

int Choose(const OrderingRule& rule, const WorkspaceSpec& spec, const std::vector<int>& valid,
           int last_cell) {
  int best = -1;
  int64_t best_key = 0;
  for (int id : valid) {
    const int64_t key = Key(rule, spec, id % spec.cell_count(), last_cell);
    if (best < 0 || key < best_key) {
      best = id;
      best_key = key;
    }
  }
  return best;
}

std::string OrderingRule::Name() const {
  std::string name(nearest_last ? kNearest : kLexicographic);
  for (Axis axis : priority) {
    name += descending[axis] ? " -" : " +";
    name += kAxisNames[axis];
  }
  return name;
}

StatusOr<OrderingRule> OrderingRule::Parse(std::string_view name) {
  auto fail = [&](const std::string& why) {
    return Status::InvalidArgument("ordering rule \"" + std::string(name) + "\": " + why);
  };
  OrderingRule rule;
  std::string_view rest;
  if (name.starts_with(kNearest)) {
    rule.nearest_last = true;
    rest = name.substr(kNearest.size());
  } else if (name.starts_with(kLexicographic)) {
    rest = name.substr(kLexicographic.size());
  } else {
    return fail("starts with neither \"lexicographic\" nor \"nearest last, then\"");
  }
  std::istringstream words{std::string(rest)};
  std::string word;
  std::array<bool, 3> seen{};
  int count = 0;
  while (words >> word) {
    if (count == 3) return fail("more than 3 axes");
    if (word.size() < 2 || (word[0] != '+' && word[0] != '-')) {
      return fail("\"" + word + "\" is not +AXIS or -AXIS");
    }
    const auto it = std::find(std::begin(kAxisNames), std::end(kAxisNames), word.substr(1));
    if (it == std::end(kAxisNames)) {
      return fail("\"" + word.substr(1) + "\" is not level, row or col");
    }
    const Axis axis = static_cast<Axis>(it - std::begin(kAxisNames));
    if (seen[axis]) return fail(word.substr(1) + " is named twice");
    seen[axis] = true;
    rule.priority[count++] = axis;
    rule.descending[axis] = word[0] == '-';
  }
  if (count != 3) return fail(std::to_string(count) + " axes, 3 expected");
  return rule;
}

std::vector<OrderingRule> AllOrderingRules() {
  std::vector<OrderingRule> out;
  for (bool nearest : {false, true}) {
    std::array<OrderingRule::Axis, 3> priority{OrderingRule::kLevel, OrderingRule::kRow,
                                               OrderingRule::kCol};
    do {
      for (int directions = 0; directions < 8; ++directions) {
        OrderingRule rule;
        rule.priority = priority;
        rule.nearest_last = nearest;
        for (int axis = 0; axis < 3; ++axis) rule.descending[axis] = (directions >> axis) & 1;
        out.push_back(rule);
      }
    } while (std::next_permutation(priority.begin(), priority.end()));
  }
  return out;
}

void OrderingRulePolicy::Distribution(const State& state, const PolicyContext& context, bool,
                                      float* probs) const {
  const WorkspaceSpec& spec = state.spec();
  std::fill(probs, probs + spec.action_count(), 0.0f);
  thread_local std::vector<int> valid;
  valid.clear();
  state.AppendValidActionIds(&valid);
  const int last = context.history.empty() ? -1 : context.history.back() % spec.cell_count();
  const int choice = Choose(rule_, spec, valid, last);
  if (choice >= 0) probs[choice] = 1.0f;
}

StatusOr<FittedRule> FitOrderingRule(const std::vector<Demonstration>& demonstrations) {
  if (demonstrations.empty()) {
    return Status::InvalidArgument("no demonstrations to fit an ordering rule on");
  }
  const std::vector<OrderingRule> rules = AllOrderingRules();
  std::vector<int64_t> hits(rules.size(), 0);
  int64_t states = 0;
  std::vector<int> valid;
  for (size_t d = 0; d < demonstrations.size(); ++d) {
    const Demonstration& demo = demonstrations[d];
    const WorkspaceSpec& spec = demo.structure.spec();
    int last = -1;
    Status replayed = ReplayDemonstration(demo, [&](const State& state, int action, int) {
      valid.clear();
      state.AppendValidActionIds(&valid);
      for (size_t r = 0; r < rules.size(); ++r) {
        hits[r] += Choose(rules[r], spec, valid, last) == action ? 1 : 0;
      }
      ++states;
      last = action % spec.cell_count();
    });
    if (!replayed.ok()) return replayed.WithContext("demonstration " + std::to_string(d));
  }
  const size_t best = static_cast<size_t>(std::max_element(hits.begin(), hits.end()) - hits.begin());
  return FittedRule{.rule = rules[best],
                    .top1 = states > 0 ? static_cast<double>(hits[best]) / states : 0.0};
}

}  // namespace robotteam::training
