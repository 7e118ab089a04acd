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

// INVALID_ARGUMENT naming the field ("config.epochs: -1 is negative"); UNIMPLEMENTED for inputs
// this build's network cannot take (history channels, demonstrator embeddings).
[[nodiscard]] StatusOr<training::TrainingOptions> OptionsFromConfig(
    const v1::TrainingConfig& config);

// The options as a complete config (every default written out), without a search.
v1::TrainingConfig ConfigFromOptions(const training::TrainingOptions& options);

// The configs to train: the config itself when it has no search, else one per search entry
// (base fields under the entry's), each without a search of its own. Errors name the entry
// ("config.search[2].dropout: 1.5 is not in [0, 1)").
[[nodiscard]] StatusOr<std::vector<training::TrainingOptions>> Candidates(
    const v1::TrainingConfig& config);

}  // namespace robotteam::trainer
