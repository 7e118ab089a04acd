// The wire training configuration (robotteam.v1.TrainingConfig) as core training options, with
// the documented defaults for fields left zero.
//
//   StatusOr<training::TrainingOptions> options = OptionsFromConfig(job.config());
//   if (!options.ok()) return options.status();   // "config.batch_size: -4 is negative"
//   v1::TrainingConfig effective = ConfigFromOptions(*options);   // what the model records
//
// A config with a search yields one candidate per search entry, each the base config with the
// entry's non-zero fields laid over it.
#pragma once

#include <vector>

#include "core/status.h"
#include "core/training/training.h"
#include "robotteam/v1/model.pb.h"

namespace robotteam::trainer {

// INVALID_ARGUMENT naming the field ("config.epochs: -1 is negative",
// "config.architecture.head: 7 is not a known kind of network head ...").
[[nodiscard]] StatusOr<training::TrainingOptions> OptionsFromConfig(
    const v1::TrainingConfig& config);

// The options as a complete config (every default written out), without a search.
v1::TrainingConfig ConfigFromOptions(const training::TrainingOptions& options);

struct CandidateSet {
  std::vector<training::TrainingOptions> candidates;
  double budget_seconds = 0;  // 0: none
  bool is_default = false;    // the default search (the config named no network)
  int learned_strategies = 0;  // config.learned_strategies: 0, or 2..16
};

// What to train: the default candidates of the config's kind (training/search.h) with the
// config's non-zero fields laid over each, when the config names no network and no search;
// else the config itself when it has no search; else one per search entry (base fields under
// the entry's), each without a search of its own. Errors name the entry
// ("config.search[2].dropout: 1.5 is not in [0, 1)", "config.search_budget_seconds: -1 is
// negative").
[[nodiscard]] StatusOr<CandidateSet> Candidates(const v1::TrainingConfig& config);

// The default search's budget when the config sets none.
inline constexpr double kDefaultSearchBudgetSeconds = 120;

}  // namespace robotteam::trainer
