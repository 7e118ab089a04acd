#include "core/training/search.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

namespace robotteam::training {
namespace {

using Clock = std::chrono::steady_clock;

// Training FLOPs of one epoch over `examples` pairs, as the candidate's network would run them.
double EpochFlops(const WorkspaceSpec& spec, const TrainingOptions& o, size_t examples) {
  ModelInput input{.encoding = o.input_encoding,
                   .embedding_dim = o.embedding_dim,
                   // The estimate needs some embedding rows; their count barely matters.
                   .demonstrators = o.embedding_dim > 0 ? std::vector<std::string>{"someone"}
                                                        : std::vector<std::string>{},
                   .cell_features = o.cell_features};
  StatusOr<nn::Model> m = nn::Model::Create(input.ArchitectureFor(spec, NetworkShape(o)), 0);
  return m.ok() ? m->TrainingFlops() * static_cast<double>(examples) : 0.0;
}

}  // namespace

std::vector<TrainingOptions> DefaultCandidates(InputEncoding encoding, int embedding_dim) {
  // Measured on both synthetic populations, structures held out whole (docs/results.md): a
  // per-cell head over three convolutions with global context and the cell features, trained
  // on the valid actions only, carries over to unseen structures far better than the paper's
  // dense head; a wider, shallower variant with dropout is about as good and wins on some data.
  TrainingOptions best;
  best.conv_channels = {32, 32, 32};
  best.dense_units = {32};
  best.head = nn::Head::kPerCell;
  best.global_context = true;
  best.cell_features = true;
  best.masked_loss = true;
  best.learning_rate = 3e-3;
  best.epochs = 12;
  best.early_stopping_patience = 4;
  best.input_encoding = encoding;
  best.embedding_dim = embedding_dim;
  TrainingOptions wide = best;
  wide.conv_channels = {64, 64};
  wide.dense_units = {64};
  wide.dropout = 0.3f;
  wide.learning_rate = 1e-3;
  // Each twice: the search (with its ensemble) trains them with four seeds and serves the mean
  // of all four, 1-2 points above the best of them alone on unseen structures.
  return {best, wide, best, wide};
}

TrainingOptions PaperOptions(InputEncoding encoding, int embedding_dim) {
  TrainingOptions o;  // TrainingOptions' defaults are the paper's
  o.input_encoding = encoding;
  o.embedding_dim = embedding_dim;
  return o;
}

StatusOr<SearchOutcome> Search(const WorkspaceSpec& spec,
                               const std::vector<TrainingExample>& examples,
                               const std::vector<Structure>& unlabelled,
                               const std::vector<TrainingOptions>& candidates,
                               const SearchOptions& options, const SearchProgress& progress) {
  if (candidates.empty()) return Status::InvalidArgument("no candidates to search");
  if (!(options.budget_seconds >= 0)) {
    char text[64];
    snprintf(text, sizeof text, "budget_seconds: %g is negative", options.budget_seconds);
    return Status::InvalidArgument(text);
  }
  std::vector<SearchRow> rows;
  std::vector<TrainingOutcome> trained_candidates;
  std::vector<size_t> trained_index;  // each trained candidate's index
  size_t best = 0;                    // into trained_candidates
  double seconds_so_far = 0, flops_so_far = 0;
  for (size_t c = 0; c < candidates.size(); ++c) {
    TrainingOptions o = candidates[c];
    if (options.ensemble) {
      o.split_seed = candidates[0].split_seed != 0 ? candidates[0].split_seed : candidates[0].seed;
      o.seed += c;
    }
    SearchRow row{.options = o};
    const double flops = EpochFlops(spec, o, examples.size()) * o.epochs *
                         (o.self_training_rounds + 1);
    if (c > 0 && options.budget_seconds > 0 && flops_so_far > 0) {
      const double estimate = flops * seconds_so_far / flops_so_far;
      if (seconds_so_far + estimate > options.budget_seconds) {
        row.seconds = estimate;
        rows.push_back(row);
        continue;
      }
    }
    const auto start = Clock::now();
    StatusOr<TrainingOutcome> trained =
        Train(spec, examples, unlabelled, o, [&](const EpochReport& r) {
          return !progress || progress(static_cast<int>(c), r);
        });
    if (!trained.ok()) {
      return candidates.size() > 1 ? trained.status().WithContext("candidate " + std::to_string(c))
                                   : trained.status();
    }
    row.trained = true;
    row.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    row.validation_top1 = trained->best_validation_top1;
    row.epochs_run = static_cast<int>(trained->history.size());
    seconds_so_far += row.seconds;
    // Early stopping ran fewer epochs than planned: count what ran.
    flops_so_far += flops * row.epochs_run / std::max(1, o.epochs * (o.self_training_rounds + 1));
    rows.push_back(row);
    if (trained_candidates.empty() ||
        trained->best_validation_top1 > trained_candidates[best].best_validation_top1) {
      best = trained_candidates.size();
    }
    trained_candidates.push_back(std::move(*trained));
    trained_index.push_back(c);
  }
  const size_t best_candidate = trained_index[best];
  double validation_top1 = trained_candidates[best].best_validation_top1;
  double ensemble_validation_top1 = 0;
  std::vector<TrainingOutcome> ensemble;
  const bool validated = !trained_candidates[best].validation_groups.empty();
  if (options.ensemble && validated && trained_candidates.size() > 1) {
    std::vector<const TrainingOutcome*> members;
    for (const TrainingOutcome& t : trained_candidates) members.push_back(&t);
    StatusOr<double> mean = EnsembleValidationTop1(spec, examples, members);
    if (!mean.ok()) return mean.status().WithContext("the ensemble");
    ensemble_validation_top1 = *mean;
    if (*mean >= validation_top1) {
      validation_top1 = *mean;
      for (size_t t = 0; t < trained_candidates.size(); ++t) {
        rows[trained_index[t]].chosen = true;
        if (t != best) ensemble.push_back(std::move(trained_candidates[t]));
      }
    }
  }
  rows[best_candidate].chosen = true;
  return SearchOutcome{.best = std::move(trained_candidates[best]),
                       .best_index = static_cast<int>(best_candidate),
                       .ensemble = std::move(ensemble),
                       .validation_top1 = validation_top1,
                       .ensemble_validation_top1 = ensemble_validation_top1,
                       .rows = std::move(rows)};
}

}  // namespace robotteam::training
