// Reference predictors and Bayes ceilings for synthetic demonstrations: what a model's top-1 should
// be judged against (docs/design.md, "What accuracy means here").
//
//   synth::SynthDataset data = synth::GenerateDataset(WorkspaceSpec::Default(), {});
//   double row_major = synth::ExpectedTop1(synth::RowMajorRule, data.test);
//   double uniform = synth::ExpectedTop1(synth::UniformValid, data.test);
//   StatusOr<synth::Ceilings> c =
//       synth::ComputeCeilings(data.test_structures, data.people, data.test);
//   if (!c.ok()) return c.status();
//   c->state_only.expected;          // (a) best top-1 from the state alone
//   c->state_and_history.expected;   // (b) ... from the state and the order so far
//   c->known_person.expected;        // (c) ... knowing the person too
//
// Top-1 here is teacher-forced, as the paper's state accuracy: the states come from the
// demonstrations, and at each state the prediction is the action with the highest score. Ties
// are broken uniformly at random and counted in expectation (a state whose demonstrated action is
// one of k tied best actions scores 1/k). Scores within 1e-9 (relative) of the best count as tied.
//
// The ceilings. The demonstrations are assumed to come from the known population (`people`, any
// PersonPolicy: synth/demonstrator.h's or synth/crowd.h's): a person drawn from a prior (uniform
// by default, as GenerateDataset draws them) builds the structure with their policy. A person
// may have a latent state that changes mid-build (person_policy.h); no ceiling knows it. For
// each state of the data, each ceiling predictor predicts the most probable next action given
// what it may know:
//   (c) known_person: the person and the history, not the person's latent. Its prediction is
//       the argmax of P(next | history, person), the latent filtered forward over the history
//       (for a person without a latent, the preferred action); its score at a state is that
//       distribution's largest probability.
//   (b) state_and_history: the history (hence the state) but not the person. Bayes-optimal:
//       the posterior over people given the actions so far (prior times the product of their
//       filtered probabilities of each action), mixing their filtered policies; exact.
//   (a) state_only: the state (and the structure) alone. Bayes-optimal: the posterior over
//       people and histories that lead to the state. Computed per structure exactly, by a
//       forward recursion over every partial build and latent value (the policies depend on the
//       history only through its last action and the latent), when the structure's partial
//       builds (the product over its (row, col) columns of height + 1) times the largest
//       latent_count of the people is at most exact_state_limit; otherwise estimated by
//       Monte Carlo: samples_per_structure demonstrations of the structure (split evenly over
//       the people, each weighted by its person's prior share, the latent drawn along), adding at
//       every data state a sample passes through the exact policy distribution there given the
//       sample's latent (a Rao-Blackwellised estimate of P(next action, state)); the prediction
//       is its argmax. A data state no sample reached (counted in unvisited_states) falls back
//       to the prior mixture of the people's policies at their initial latent, with the last
//       action for history-dependent people averaged over the built blocks that have nothing
//       above them. Monte Carlo noise can only make a prediction worse
//       in expectation, so the estimate errs low (on the default data set, 20000 samples per
//       structure for all 50 test structures come out 0.3-0.5 points under the exact value and
//       two seeds agree within 0.1 points); it is deterministic for options.seed.
// Each ceiling is reported two ways: `expected`, the mean over the data's states of the
// probability that the true person (given the true history) takes the predicted action, and
// `realised`, the fraction of states where the demonstrated action is the predicted one. Both
// estimate the same ceiling; `expected` has less noise. On expected values, (b) <= (c) at every
// state; (a) <= (b) holds in expectation over the data, so on data of a few hundred states or
// more it holds with a wide margin.
//
// Cost: (b) and (c) take people x latents x states x actions. (a)'s recursion takes about people x
// partial builds x latents x columns steps and partial builds x latents x (columns + 1) x 12
// bytes (under 40 MB at the default limit); its Monte Carlo about samples x blocks steps per
// structure. On the default classic data set's 50 test structures (49 exact, 1 sampled) the
// whole call takes a few seconds; the crowd's policies cost more per step, hence a lower limit
// (CeilingOptionsFor).
//
// Stateless functions; safe from any thread.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "core/demonstration.h"
#include "core/state.h"
#include "core/status.h"
#include "core/synth/dataset.h"
#include "core/synth/demonstrator.h"
#include "core/synth/person_policy.h"
#include "core/synth/structures.h"

namespace robotteam::synth {

// A next-action predictor: fills probs[0 .. action_count()-1] with a score per action given the
// state and the history (the action ids placed so far, in order). Only the ordering of the
// scores matters for top-1.
using Predictor =
    std::function<void(const State& state, std::span<const int> history, double* probs)>;

// The bottom-up row-by-row rule: 1 for the valid action that comes first in cell order (level,
// then row, then col; ties by block type order), 0 elsewhere; all 0 when none is valid.
void RowMajorRule(const State& state, std::span<const int> history, double* probs);
// Uniform over the valid actions (1/|valid| each, 0 elsewhere). Its expected top-1 is the mean
// over states of 1/|valid|.
void UniformValid(const State& state, std::span<const int> history, double* probs);

// The teacher-forced top-1 of `predictor` over every state of `demos` (ties as above), in
// [0, 1]; 0 when there are no states. Each demonstration is replayed from the empty state; a
// step whose action is not valid ends that demonstration's replay (ValidateDemonstration-valid
// demonstrations have none).
double ExpectedTop1(const Predictor& predictor, std::span<const Demonstration> demos);

struct Top1Figure {
  double expected = 0;  // mean over states of P(true person's next action == prediction)
  double realised = 0;  // fraction of states where the demonstrated action == prediction
};

struct CeilingOptions {
  // One weight per person of `people` (non-negative, not all zero; normalised here). Empty:
  // uniform over the population.
  std::vector<double> person_prior;
  // (a) is exact for structures with at most this many partial builds times the people's largest
  // latent_count; 0 forces Monte Carlo.
  int64_t exact_state_limit = 200000;
  // (a) Monte Carlo demonstrations per structure otherwise (split evenly over the people).
  int samples_per_structure = 20000;
  uint64_t seed = 1;  // of the Monte Carlo draws
};

struct Ceilings {
  int demonstrations = 0;
  int states = 0;
  Top1Figure state_only;         // (a)
  Top1Figure state_and_history;  // (b)
  Top1Figure known_person;       // (c)
  // How (a) was computed: structures by exact recursion / by Monte Carlo, and data states that no
  // Monte Carlo sample reached (scored with the fallback described above).
  int exact_structures = 0;
  int sampled_structures = 0;
  int unvisited_states = 0;
};

// The three ceilings over every state of `demos`. Requirements, each INVALID_ARGUMENT naming the
// demonstration by its 0-based index in `demos` ("demonstration 3 (s017): ..."): each
// demonstration's structure equals one of `structures` (whose `patterned` selects the people's
// rate) and its demonstrator names one of `people`; each demonstration is valid
// (ValidateDemonstration); options.person_prior is empty or has one non-negative weight per
// person with a positive sum. If a history has probability 0 under every person of the prior
// (possible only with deviation rates of 0), (b)'s posterior restarts from the prior at that
// step.
StatusOr<Ceilings> ComputeCeilings(std::span<const GeneratedStructure> structures,
                                   std::span<const PersonPolicy* const> people,
                                   std::span<const Demonstration> demos,
                                   const CeilingOptions& options = {});
// The same for a classic population (the same figures as its PersonPolicy pointers give).
StatusOr<Ceilings> ComputeCeilings(std::span<const GeneratedStructure> structures,
                                   std::span<const Demonstrator> people,
                                   std::span<const Demonstration> demos,
                                   const CeilingOptions& options = {});

// The default options for data of `population`: CeilingOptions{} for classic; for crowd an
// exact_state_limit of kCrowdExactStateLimit (its policies take a softmax per step, so the exact
// recursion is kept to small structures and the rest is sampled).
inline constexpr int64_t kCrowdExactStateLimit = 20000;
CeilingOptions CeilingOptionsFor(Population population);

// Prior weights proportional to how many of `demos` each person demonstrated, plus
// `pseudo_count` each (people absent from `demos` get only the pseudo count). The alternative to
// the uniform prior; pass it as CeilingOptions::person_prior. All zero when nothing is counted.
std::vector<double> PriorFromDemonstrations(std::span<const Demonstrator> people,
                                            std::span<const Demonstration> demos,
                                            double pseudo_count = 0.0);
std::vector<double> PriorFromDemonstrations(std::span<const PersonPolicy* const> people,
                                            std::span<const Demonstration> demos,
                                            double pseudo_count = 0.0);

}  // namespace robotteam::synth
