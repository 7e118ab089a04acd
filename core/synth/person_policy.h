// What the Bayes ceilings (reference.h) and the data sets (dataset.h) need to know of a synthetic
// person, whatever population they come from: a policy over the valid actions, possibly driven by
// a hidden state of the person's own (a latent) that changes between steps.
//
//   const synth::PersonPolicy& p = ...;            // a Demonstrator or a CrowdPerson
//   std::vector<Action> order = p.Demonstrate(structure, /*patterned=*/true, rng);
//   std::vector<double> probs(spec.action_count());
//   synth::PredictNext(p, state, history, /*patterned=*/true, probs.data());
//
// The model is a hidden Markov model. The latent z takes latent_count() values; z starts drawn
// from InitialLatent, and after every action it moves by LatentTransition (a fixed Markov chain,
// independent of the structure). At each step the person draws the next action from
// LatentActionProbs(z), which may read the target, the valid actions and the last action placed
// (nothing else of the history). So P(next | history, person), with the latent unknown, is a
// forward filter over z (PredictNext, LatentFilter); a person with one latent value is a plain
// policy of the state and the last action.
//
// Every draw is over the valid actions only, so a person never takes an invalid action.
// Implementations are immutable values; const methods are safe from any thread (one rng each).
#pragma once

#include <random>
#include <span>
#include <string>
#include <vector>

#include "core/state.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::synth {

class PersonPolicy {
 public:
  virtual ~PersonPolicy() = default;

  virtual const std::string& name() const = 0;
  // At least 1.
  virtual int latent_count() const = 0;
  // P(z at the first step = z); sums to 1 over z.
  virtual double InitialLatent(int z) const = 0;
  // P(z after an action = to | z before it = from); sums to 1 over `to`.
  virtual double LatentTransition(int from, int to) const = 0;
  // Whether LatentActionProbs reads last_action_id.
  virtual bool UsesHistory() const = 0;

  // out[j] = P(next action = valid[j] | latent z), for `valid` exactly the valid action ids of
  // a state of `target` (in any order, non-empty) and `last_action_id` the last action placed
  // (-1: none). Sums to 1 over j.
  virtual void LatentActionProbs(const Structure& target, std::span<const int> valid,
                                 int last_action_id, bool patterned, int z,
                                 double* out) const = 0;
  // One draw from LatentActionProbs: an index into `valid`.
  virtual int SampleAmong(const Structure& target, std::span<const int> valid,
                          int last_action_id, bool patterned, int z,
                          std::mt19937_64& rng) const = 0;
  // One draw of the first latent, and of the latent after an action from `from`. A person with
  // one latent value consumes no randomness here.
  int SampleInitialLatent(std::mt19937_64& rng) const;
  int SampleTransition(int from, std::mt19937_64& rng) const;

  // A complete build order of `structure` from the empty state, the latent drawn as above. For a
  // valid structure it always replays validly and places every block; for an invalid one it stops
  // when no action is valid.
  virtual std::vector<Action> Demonstrate(const Structure& structure, bool patterned,
                                          std::mt19937_64& rng) const;
};

// The forward filter of one person along one build: P(latent | the actions so far, person).
class LatentFilter {
 public:
  explicit LatentFilter(const PersonPolicy& person);
  // probs[0 .. action_count-1] = P(next action | the actions so far, person): the latent
  // posterior's mixture of LatentActionProbs; zero off `valid`. Also remembers the per-latent
  // probabilities for Observe. For one latent value, exactly LatentActionProbs.
  void Predict(const Structure& target, std::span<const int> valid, int last_action_id,
               bool patterned, double* probs);
  // Conditions on the action taken (index into the `valid` of the last Predict) and moves the
  // latent one step. If the action had probability 0 under every latent, restarts from the
  // initial distribution.
  void Observe(int valid_index);
  const std::vector<double>& posterior() const { return posterior_; }

 private:
  const PersonPolicy* person_;
  std::vector<double> posterior_;  // P(z | actions so far)
  std::vector<double> emission_;   // [z][j] of the last Predict
  size_t valid_count_ = 0;
};

// P(next action | state, history, person), the latent filtered over `history` (the action ids
// placed so far, in order, which must replay validly from the empty state of state.target() to
// `state`). Fills probs[0 .. action_count-1]; all zero when no action is valid.
void PredictNext(const PersonPolicy& person, const State& state, std::span<const int> history,
                 bool patterned, double* probs);

}  // namespace robotteam::synth
