// The "crowd": a second population of synthetic people, built differently from Demonstrator's
// (one deterministic order each and uniform slips at a fixed rate), so that a model tuned on one
// population can be checked on the other.
//
//   std::mt19937_64 rng(1);
//   std::vector<synth::CrowdPerson> crowd = synth::MakeCrowd(50, rng);   // c01..c50
//   std::vector<Action> order = crowd[6].Demonstrate(structure, /*patterned=*/true, rng);
//
// A crowd person is a PersonPolicy (person_policy.h) with a hidden state z = (strategy, mode):
//
// Strategies (CrowdStrategy) are soft: each scores every valid action with a cost, and the person
// picks by a softmax, P(a) proportional to exp(-cost(a) / temperature), so low temperatures are
// nearly deterministic and high ones spread over the cheap actions. Costs use the target, the
// action's cell (level l, row r, col c) and block type, and the cell of the last action placed.
//
// Switching: a person has one or two strategies. With two, they start with the first and swap
// to the other with probability switch_rate after every action (a latent strategy that changes
// mid-build, unseen in the data).
//
// Slips are local and come in bursts: the mode is "focused" or "distracted". In mode m the
// person slips with probability slip[m] (focused small, distracted large); a slip picks a valid
// action with probability proportional to exp(-distance / slip_reach), the (level, row, col)
// Manhattan distance from the last placed cell (uniform when nothing is placed yet). After every
// action the mode turns distracted with probability to_distracted, or back to focused with
// probability to_focused, so slips are correlated in time.
//
// On patternless structures the temperature doubles and each slip probability rises by
// kPatternlessExtraSlip (capped at 1).
//
// Randomness: UniformInt/UniformDouble of core/generate.h (a seed gives the same people and data
// with any standard library). Immutable values; const methods are safe from any thread.
#pragma once

#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/synth/person_policy.h"

namespace robotteam::synth {

enum class CrowdStrategy {
  kCentreOut,     // 4l + the distance of (r, c) from the target's centre of mass in plan: each
                  // level grown around the structure's middle
  kPerimeterFirst,// 4l + 3 if every 4-neighbour of the cell on its level is in the target
                  // (interior), + 0.5 x the distance from the last cell: a level's outline first,
                  // walked along, then its inside
  kMirrorPairs,   // 4l + 2 unless the cell mirrors the last one across the middle column on the
                  // same level, + 0.5 min(c, C-1-c) + 0.25 r: symmetric pairs, outside columns
                  // first
  kTypeThenNear,  // 4 x block type + 2l + 0.5 x the distance from the last cell: one block type
                  // after the other, each by proximity
};
inline constexpr int kCrowdStrategyCount = 4;

// "centre_out", "perimeter_first", "mirror_pairs", "type_then_near".
std::string_view CrowdStrategyName(CrowdStrategy s);
std::optional<CrowdStrategy> ParseCrowdStrategy(std::string_view name);

struct CrowdTraits {
  std::vector<CrowdStrategy> strategies;  // one or two; the first is where a build starts
  double switch_rate = 0;      // with two strategies: P(swap) after an action
  double temperature = 0.5;    // > 0
  double slip_focused = 0.03;  // P(slip) while focused
  double slip_distracted = 0.4;
  double to_distracted = 0.05;  // P(focused -> distracted) after an action
  double to_focused = 0.3;      // P(distracted -> focused)
  double slip_reach = 1.0;      // > 0, in cells
};

class CrowdPerson : public PersonPolicy {
 public:
  static constexpr double kPatternlessExtraSlip = 0.15;

  // Strategies beyond two are dropped, an empty list becomes {kCentreOut}; rates are clamped to
  // [0, 1], temperature and slip_reach to at least 0.05 (NaN: the defaults).
  CrowdPerson(std::string name, CrowdTraits traits);

  const CrowdTraits& traits() const { return traits_; }

  // z = strategy index * 2 + mode (0 focused, 1 distracted).
  const std::string& name() const override { return name_; }
  int latent_count() const override { return 2 * static_cast<int>(traits_.strategies.size()); }
  double InitialLatent(int z) const override { return z == 0 ? 1.0 : 0.0; }
  double LatentTransition(int from, int to) const override;
  bool UsesHistory() const override { return true; }
  void LatentActionProbs(const Structure& target, std::span<const int> valid, int last_action_id,
                         bool patterned, int z, double* out) const override;
  int SampleAmong(const Structure& target, std::span<const int> valid, int last_action_id,
                  bool patterned, int z, std::mt19937_64& rng) const override;

 private:
  std::string name_;
  CrowdTraits traits_;
};

// `count` people "c01", "c02", ... (zero-padded as MakePopulation pads). Each draws, in this
// order: a strategy uniformly; whether they switch (probability 1/2) and if so a second, different
// strategy uniformly and switch_rate in [0.02, 0.08); temperature in [0.3, 1.0); slip_focused in
// [0.01, 0.06); slip_distracted in [0.3, 0.6); to_distracted in [0.02, 0.08); to_focused in
// [0.2, 0.5); slip_reach in [0.7, 1.5) (all uniform). count <= 0 gives an empty list.
std::vector<CrowdPerson> MakeCrowd(int count, std::mt19937_64& rng);

}  // namespace robotteam::synth
