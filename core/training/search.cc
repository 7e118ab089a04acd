#include "core/training/search.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>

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
  return {best, wide};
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
  int best_index = 0;
  std::optional<TrainingOutcome> best;
  double seconds_so_far = 0, flops_so_far = 0;
  for (size_t c = 0; c < candidates.size(); ++c) {
    const TrainingOptions& o = candidates[c];
    SearchRow row;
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
    if (!best || trained->best_validation_top1 > best->best_validation_top1) {
      best = std::move(*trained);
      best_index = static_cast<int>(c);
    }
  }
  rows[static_cast<size_t>(best_index)].chosen = true;
  return SearchOutcome{.best = std::move(*best), .best_index = best_index, .rows = std::move(rows)};
}

}  // namespace robotteam::training
