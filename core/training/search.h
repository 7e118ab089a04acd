// The candidate search: several training configurations trained on the same examples, the
// best by validation top-1 kept, within a time budget; and the default candidates of each
// model kind, chosen by measurement on structures held out whole (docs/results.md).
//
//   std::vector<TrainingOptions> candidates = DefaultCandidates(InputEncoding::kStateOnly, 0);
//   StatusOr<SearchOutcome> found = Search(spec, examples, {}, candidates,
//       {.budget_seconds = 120}, [](int candidate, const EpochReport& r) { return true; });
//   if (!found.ok()) return found.status();
//   Use(found->best.model);                     // found->rows says what each candidate did
//   // With {.ensemble = true}, found->ensemble may hold more networks to average with best.
//
// Order and budget: candidates are trained in the order given (the defaults put the one
// measured best first). Before each candidate after the first, its time is estimated from the
// pace of those before it (seconds per training FLOP) and it is skipped when the estimate would
// take the search past the budget; the first always runs. So a budget bounds the search's time
// up to the error of that estimate, and a slow machine trains fewer candidates, never none.
//
// Deterministic for the same candidates (each is Train with its own seed), except which ones a
// budget skips, which depends on the machine's speed; SearchRow says which.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "core/status.h"
#include "core/training/training.h"

namespace robotteam::training {

// The kinds a user asks for: the state alone (the default), the state and the build's history,
// either with a per-demonstrator embedding of `embedding_dim` values (0: none). The candidates
// share the kind; explicit epochs or batch sizes are the caller's to lay over them.
std::vector<TrainingOptions> DefaultCandidates(InputEncoding encoding, int embedding_dim);

// The paper's network (conv 32-64, dense 256 over all actions), trained as the paper says
// (softmax over all actions, 30 epochs of batch 64), for the kind asked.
TrainingOptions PaperOptions(InputEncoding encoding, int embedding_dim);

struct SearchOptions {
  double budget_seconds = 0;  // 0: no budget, every candidate runs
  // Also weigh the mean of every trained candidate's distribution (an ensemble) and serve it
  // when its validation top-1 is at least the best single candidate's. The candidates are then
  // trained with seed + their index, all held out on the first one's validation structures
  // (split_seed), so that they differ and are judged on the same structures.
  bool ensemble = false;
};

struct SearchRow {
  TrainingOptions options;  // the candidate as trained (an ensemble's seeds included)
  bool trained = false;     // false: skipped by the budget
  double validation_top1 = 0;
  int epochs_run = 0;
  double seconds = 0;            // training time (trained) or the estimate that skipped it
  bool chosen = false;           // a network of the served model
};

struct SearchOutcome {
  TrainingOutcome best;  // the best candidate alone, by validation top-1
  int best_index = 0;
  // When the ensemble is served: the other trained candidates, in candidate order (the served
  // model is the mean of best's and their distributions); empty when best alone is served.
  std::vector<TrainingOutcome> ensemble;
  double validation_top1 = 0;   // of the served model
  double ensemble_validation_top1 = 0;  // of the mean of every trained candidate; 0: not weighed
  std::vector<SearchRow> rows;  // one per candidate, in order
};

// Called with the candidate's index and each epoch's report; returns false to cancel.
using SearchProgress = std::function<bool(int candidate, const EpochReport&)>;

// INVALID_ARGUMENT for no candidates or a negative budget; otherwise the errors of Train
// (prefixed "candidate N: " when there are several), CANCELLED when `progress` said stop.
StatusOr<SearchOutcome> Search(const WorkspaceSpec& spec,
                               const std::vector<TrainingExample>& examples,
                               const std::vector<Structure>& unlabelled,
                               const std::vector<TrainingOptions>& candidates,
                               const SearchOptions& options, const SearchProgress& progress);

}  // namespace robotteam::training
