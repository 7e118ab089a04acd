// Simple ordering rules: the baselines a learned model must beat. A rule places, among the
// valid actions, the one whose cell comes first in a fixed order, so it is what a person writes
// in one line ("bottom-up, row by row").
//
//   OrderingRule rule = OrderingRule::RowMajor();           // "lexicographic +level +row +col"
//   OrderingRulePolicy policy(rule);                          // a NextActionPolicy
//   StatusOr<FittedRule> best = FitOrderingRule(training_demonstrations);
//   if (best.ok()) Evaluate(OrderingRulePolicy(best->rule), test_demonstrations);
//   StatusOr<OrderingRule> again = OrderingRule::Parse(best->rule.Name());   // round-trips
//
// The family (AllOrderingRules, 96 rules):
// - lexicographic: the cell's (level, row, col) compared axis by axis in a chosen priority,
//   each axis ascending (+) or descending (-): 6 priorities x 8 directions;
// - nearest last: the cell nearest (in steps along level, row and column) to the last placed
//   block first, ties broken by one of the 48 lexicographic orders; before the first placement
//   it is the lexicographic order alone.
// A cell holds at most one block type of a structure, so cells order actions completely.
//
// Plain values and stateless functions; safe from any thread.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/training/policy.h"

namespace robotteam::training {

struct OrderingRule {
  enum Axis { kLevel = 0, kRow = 1, kCol = 2 };
  std::array<Axis, 3> priority{kLevel, kRow, kCol};  // compared first to last
  std::array<bool, 3> descending{};                  // per axis (indexed by Axis)
  bool nearest_last = false;

  // Bottom-up, row by row: lexicographic +level +row +col.
  static OrderingRule RowMajor() { return {}; }

  // "lexicographic +level +row +col", "nearest last, then -col +level +row".
  std::string Name() const;
  // The inverse of Name. INVALID_ARGUMENT quoting the text and saying what is wrong
  // ("ordering rule \"lexicographic +level +row\": 2 axes, 3 expected").
  static StatusOr<OrderingRule> Parse(std::string_view name);

  friend bool operator==(const OrderingRule&, const OrderingRule&) = default;
};

// The 96 rules above: the lexicographic ones first (RowMajor() first of all), then the nearest
// ones in the same order of tie-breaks.
std::vector<OrderingRule> AllOrderingRules();

// The action id the rule takes among `valid` (valid action ids of one state), given the cell of
// the last placed block (-1: none yet); -1 when `valid` is empty.
int Choose(const OrderingRule& rule, const WorkspaceSpec& spec, const std::vector<int>& valid,
           int last_cell);

// Probability 1 on the rule's choice among the valid actions (masked or not: a rule never
// proposes an invalid action); all 0 when none is valid.
class OrderingRulePolicy final : public NextActionPolicy {
 public:
  explicit OrderingRulePolicy(OrderingRule rule) : rule_(rule) {}
  void Distribution(const State& state, const PolicyContext& context, bool masked,
                    float* probs) const override;
  const OrderingRule& rule() const { return rule_; }

 private:
  OrderingRule rule_;
};

struct FittedRule {
  OrderingRule rule;
  double top1 = 0;  // teacher-forced, on the demonstrations it was fitted on
};

// The rule of the family with the best teacher-forced top-1 on `demonstrations` (the first in
// AllOrderingRules order among equals). INVALID_ARGUMENT for an empty set, or naming the
// demonstration and step that does not replay.
StatusOr<FittedRule> FitOrderingRule(const std::vector<Demonstration>& demonstrations);

}  // namespace robotteam::training
