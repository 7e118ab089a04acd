// Algorithm 2: minibatch training of the network on the replay set, then self-training on
// structures nobody demonstrated.
//
//   TrainingOptions options;                       // the paper's network, 30 epochs, batch 64
//   options.self_training_rounds = 2;
//   StatusOr<TrainingOutcome> out = Train(spec, examples, unlabelled, options,
//       [](const EpochReport& r) { Log(r); return !cancelled; });
//   if (!out.ok()) return out.status();            // CANCELLED when the callback said stop
//   Use(out->model);                               // the best epoch by validation top-1
//
// Step 1: epochs over the replay set in minibatches shuffled by the seed; a validation set of
// whole structures (never states of training structures) is held out; the weights of the epoch
// with the best validation top-1 are kept, and training stops early after `patience` epochs
// without improvement. Step 2, for k' rounds: for each unlabelled structure, roll the network out
// from the empty state, sampling each step among its `self_training_top_k` most probable actions
// of the raw distribution (proportionally to their probabilities); stop at the first invalid
// action; add the valid (state, action) pairs to the training set; then train again.
//
// Model kinds (options.input_encoding, options.embedding_dim; see model_input.h): the paper's
// state-only input; the state plus the build's history (each example carries its own prefix);
// and either with a per-demonstrator embedding, whose rows are the examples' demonstrators in
// sorted order after row 0, the unknown person. Row 0 is trained on everyone: each time an
// example is drawn into a minibatch, it is shown as the unknown person with probability
// unknown_person_rate, so an unknown name gets a population-average prediction.
//
// Deterministic: the same examples, options and seed give the same model (for the same thread
// count). Runs on the calling thread plus options.threads - 1 training threads.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "core/nn/model.h"
#include "core/status.h"
#include "core/training/model_input.h"
#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::training {

// One (state, action) pair of Algorithm 1 with the structure it came from (any id that is equal
// for pairs of the same structure; validation holds out whole groups).
struct TrainingExample {
  std::vector<int8_t> state;  // State::Encoding(), [types][levels][rows][cols]
  int action = 0;
  int64_t group = 0;
  std::vector<int> history;  // the action ids placed before `state`, in order
  std::string person;        // the demonstrator; empty: unknown
};

enum class OptimizerKind { kAdam, kSgdMomentum };

struct TrainingOptions {
  // The network (nn/model.h); the defaults are the paper's.
  std::vector<int> conv_channels{32, 64};
  std::vector<int> dense_units{256};
  nn::Head head = nn::Head::kDense;
  bool global_context = false;
  bool cell_features = false;  // the input's cell-feature channels (model_input.h)
  float dropout = 0;
  int epochs = 30;
  int batch_size = 64;
  double learning_rate = 1e-3;
  OptimizerKind optimizer = OptimizerKind::kAdam;
  double momentum = 0.9;      // SGD only
  double weight_decay = 0;    // decoupled (AdamW) for Adam, L2 for SGD
  double validation_fraction = 0.1;  // of the groups; 0: no validation (the last epoch is kept)
  int early_stopping_patience = 0;   // 0: run every epoch
  int self_training_rounds = 0;      // k'
  int self_training_top_k = 3;
  uint64_t seed = 1;
  // The seed of the validation split alone (0: `seed`), so that models trained with other
  // seeds can be held out on the same structures and compared, or averaged, fairly.
  uint64_t split_seed = 0;
  int threads = 1;
  InputEncoding input_encoding = InputEncoding::kStateOnly;
  int embedding_dim = 0;             // 0: no per-demonstrator embedding
  double unknown_person_rate = 0.2;  // with an embedding: see above
  // The loss over the valid actions only (the masked softmax), as the predictor serves the
  // model: the network then learns to rank the valid actions rather than also which actions
  // are valid, which it would otherwise learn per training structure. The paper trains on all
  // actions (false); its unmasked roll-outs need that.
  bool masked_loss = false;
  // Empty: the network starts from the seed's initialisation. Otherwise its starting weights
  // (nn::Model::flat_parameters of a network of the same shape and input), so that a network
  // can be specialised from one trained on everything (learned_strategies.h).
  std::vector<float> initial_parameters;
};

struct EpochReport {
  int round = 0;  // 0: step 1; 1..k': self-training rounds
  int epoch = 0;  // from 1
  int epochs = 0;
  int64_t examples = 0;
  double train_loss = 0;
  double train_top1 = 0;  // as validation_top1, on up to 2,000 training examples
  double validation_loss = 0;
  double validation_top1 = 0;  // the most probable valid action, as the predictor serves
  double samples_per_second = 0;
  double eta_seconds = 0;  // for the whole run, from the pace so far
};

struct TrainingOutcome {
  nn::Model model;
  std::vector<EpochReport> history;
  double best_validation_top1 = 0;
  int64_t self_training_pairs = 0;  // pairs added by step 2, over all rounds
  std::vector<int64_t> validation_groups;
  ModelInput input;  // what the model is fed (its NetworkPolicy needs it)
};

// The network the options ask for: its layers, head, context and dropout (the input's sizes
// are ModelInput::ArchitectureFor's to fill in).
nn::Architecture NetworkShape(const TrainingOptions& options);

// Returns false to cancel.
using ProgressCallback = std::function<bool(const EpochReport&)>;

// INVALID_ARGUMENT for an empty example set, an example whose state size, action or history
// does not fit `spec` ("example 7: history[2]: 500 is not an action id of ..."), or bad options
// (named: "batch_size: 0 is not positive"); CANCELLED when `progress` returned false (nothing is
// returned then).
StatusOr<TrainingOutcome> Train(const WorkspaceSpec& spec,
                                const std::vector<TrainingExample>& examples,
                                const std::vector<Structure>& unlabelled,
                                const TrainingOptions& options, const ProgressCallback& progress);

// The top-1 among the valid actions of the mean of `members`' distributions (an ensemble's), on
// the examples of the validation structures that the members share (trained with one split
// seed). INVALID_ARGUMENT when there are no members, when their validation structures differ,
// or when none were held out.
StatusOr<double> EnsembleValidationTop1(const WorkspaceSpec& spec,
                                        const std::vector<TrainingExample>& examples,
                                        std::span<const TrainingOutcome* const> members);

}  // namespace robotteam::training
