// Human-like synthetic demonstrators: each person follows a building strategy of their own and
// deviates from it at a personal rate, more often on patternless structures.
//
//   std::mt19937_64 rng(1);
//   std::vector<synth::Demonstrator> people = synth::MakePopulation(50, rng);   // p01..p50
//   const synth::Demonstrator& p = people[6];                                   // "p07"
//   std::vector<Action> order = p.Demonstrate(structure, /*patterned=*/true, rng);
//
//   // The person's policy, exactly (for Bayes ceilings): P(next action | state, history).
//   std::vector<double> probs(spec.action_count());
//   p.NextActionDistribution(state, history, /*patterned=*/true, probs.data());
//
// The policy. At every step the strategy names one preferred action among the currently valid
// ones (a deterministic order, see Strategy). With probability 1 - e the person takes it; with
// probability e they "deviate": they take a uniformly random valid action, which may be the
// preferred one too. So, with n valid actions,
//   P(preferred) = 1 - e + e/n,   P(any other valid action) = e/n,   P(invalid action) = 0,
// and the chance of actually leaving the strategy at a step is e*(n-1)/n. The effective rate e is
// the person's deviation_rate() d on patterned structures and min(1, d + 0.5) on patternless
// ones (people are more random when the structure has no pattern to follow).
//
// History. Only kNearestNext uses the history, and only its last action; every other strategy's
// preference is a function of the state alone. The distribution reflects this exactly, so a
// ceiling computed from (state, history, person) is exact, and callers that enumerate states
// may pass just the last action as the history (see PreferredAmong).
//
// As a PersonPolicy (person_policy.h) a Demonstrator has one latent value: its policy is the
// plain one above, and the generic ceiling code gives exactly the figures of this policy.
//
// Randomness: UniformInt/UniformDouble of core/generate.h, so a seed gives the same data with any
// standard library. A Demonstrator is an immutable value; const methods are safe from any thread
// (with one rng per thread).
#pragma once

#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/state.h"
#include "core/synth/person_policy.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::synth {

// A building strategy: a deterministic preference among the valid actions. Each is described by
// the sort key of a cell (level, row, col); the valid action with the smallest key is preferred
// (keys are unique: the cell index, then the block type, break any remaining tie). R, C are the
// workspace's rows and cols.
enum class Strategy {
  kRowByRow,        // (level, row, col): bottom level first, row-major within a level
  kColumnByColumn,  // (level, col, row): bottom level first, column by column within a level
  kOutsideIn,       // (level, ring, position): ring = min(row, R-1-row, col, C-1-col), the
                    // outermost ring first, each ring clockwise from its top-left corner
                    // (along row `ring` to the right, down, back along the bottom, up)
  kInsideOut,       // as kOutsideIn with the innermost ring first
  kTypeFirst,       // (block, level, row, col): a block of the first type (CUBE) whenever one
                    // can be placed, then the next type, ...; bottom-up, row-major within a type
  kLeftToRight,     // (col, level, row): vertical slices, column 0 first, each slice built up to
                    // its top before the next
  kRightToLeft,     // (C-1-col, level, row): as kLeftToRight from the last column
  kBackToFront,     // (level, R-1-row, col): row by row from the last row to row 0
  kTallestFirst,    // (-height(row, col), row, col, level): the (row, col) column whose target
                    // is tallest first, finished up to its top before the next
  kNearestNext,     // (level, |row-r'|+|col-c'|, row, col) where (r', c') is the cell of the last
                    // action (none: distance 0): builds each level bottom-up, always next to the
                    // block placed just before; uses the history
};
inline constexpr int kStrategyCount = 10;

// "row_by_row", "column_by_column", "outside_in", "inside_out", "type_first", "left_to_right",
// "right_to_left", "back_to_front", "tallest_first", "nearest_next".
std::string_view StrategyName(Strategy s);
// The inverse of StrategyName; nullopt for an unknown name.
std::optional<Strategy> ParseStrategy(std::string_view name);
// Every strategy, in enum order.
std::span<const Strategy> AllStrategies();

class Demonstrator : public PersonPolicy {
 public:
  // What a person's deviation rate rises by on patternless structures (capped at 1).
  static constexpr double kPatternlessExtraDeviation = 0.5;

  // `deviation_rate` is clamped to [0, 1] (NaN becomes 0).
  Demonstrator(std::string name, Strategy strategy, double deviation_rate);

  const std::string& name() const override { return name_; }
  double deviation_rate() const { return deviation_rate_; }
  Strategy strategy() const { return strategy_; }
  std::string_view StrategyName() const { return synth::StrategyName(strategy_); }
  // Whether the policy depends on the history (only kNearestNext, and only on its last action).
  bool UsesHistory() const override { return strategy_ == Strategy::kNearestNext; }

  // PersonPolicy: one latent value; LatentActionProbs is the policy above, SampleAmong draws as
  // SampleNext does (the same randomness).
  int latent_count() const override { return 1; }
  double InitialLatent(int /*z*/) const override { return 1.0; }
  double LatentTransition(int /*from*/, int /*to*/) const override { return 1.0; }
  void LatentActionProbs(const Structure& target, std::span<const int> valid, int last_action_id,
                         bool patterned, int z, double* out) const override;
  int SampleAmong(const Structure& target, std::span<const int> valid, int last_action_id,
                  bool patterned, int z, std::mt19937_64& rng) const override;

  // The effective rate e of the policy: deviation_rate() when patterned, else
  // min(1, deviation_rate() + kPatternlessExtraDeviation).
  double EffectiveDeviation(bool patterned) const;

  // The strategy's preferred action id among the state's valid actions, or -1 when there is
  // none (the state is complete). `history` holds the action ids placed so far, in order (only
  // its last element is read, and only by kNearestNext).
  int PreferredAction(const State& state, std::span<const int> history) const;
  // The same for callers that track the state themselves: `valid_action_ids` must be exactly
  // the valid actions of a state of `target` (any order), `last_action_id` the last action of
  // its history or -1 for none. Returns -1 when valid_action_ids is empty.
  int PreferredAmong(const Structure& target, std::span<const int> valid_action_ids,
                     int last_action_id) const;

  // Fills probs[0 .. spec.action_count()-1] with P(next action | state, history) under the
  // policy above: zero for invalid actions, summing to 1 over the valid ones (all zero when the
  // state has no valid action). `history` as for PreferredAction; `patterned` selects the rate.
  void NextActionDistribution(const State& state, std::span<const int> history, bool patterned,
                              double* probs) const;

  // One draw from NextActionDistribution (the action id), or -1 when no action is valid.
  // Consumes one UniformDouble and, on a deviation, one UniformInt of `rng`.
  int SampleNext(const State& state, std::span<const int> history, bool patterned,
                 std::mt19937_64& rng) const;

  // A complete build order of `structure`, drawn step by step with SampleNext from the empty
  // state. For a valid structure it always replays validly (ValidateDemonstration) and places
  // every block; for an invalid one it stops when no action is valid.
  std::vector<Action> Demonstrate(const Structure& structure, bool patterned,
                                  std::mt19937_64& rng) const override;

 private:
  std::string name_;
  Strategy strategy_;
  double deviation_rate_;
};

// The lowest and highest deviation rate MakePopulation draws (docs/design.md: 5-20 %).
inline constexpr double kMinDeviation = 0.05;
inline constexpr double kMaxDeviation = 0.20;

// `count` people named "p01", "p02", ... (zero-padded to at least two digits, to the width of
// `count` beyond 99). Strategies are spread evenly: the list of all strategies repeated round
// robin (so each is used floor(count/10) or ceil(count/10) times), then shuffled. Each deviation
// rate is drawn uniformly from [kMinDeviation, kMaxDeviation). The same rng state gives the same
// population. count <= 0 gives an empty list.
std::vector<Demonstrator> MakePopulation(int count, std::mt19937_64& rng);

}  // namespace robotteam::synth
