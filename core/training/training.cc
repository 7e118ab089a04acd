#include "core/training/training.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <span>
#include <string>

#include "core/generate.h"
#include "core/nn/optimizer.h"
#include "core/state.h"

namespace robotteam::training {
namespace {

using Clock = std::chrono::steady_clock;

Status CheckOptions(const TrainingOptions& o) {
  auto positive = [](const char* name, double v) {
    char text[96];
    snprintf(text, sizeof text, "%s: %g is not positive", name, v);
    return v > 0 ? Status::Ok() : Status::InvalidArgument(text);
  };
  RT_RETURN_IF_ERROR(positive("epochs", o.epochs));
  RT_RETURN_IF_ERROR(positive("batch_size", o.batch_size));
  RT_RETURN_IF_ERROR(positive("learning_rate", o.learning_rate));
  RT_RETURN_IF_ERROR(positive("threads", o.threads));
  RT_RETURN_IF_ERROR(positive("self_training_top_k", o.self_training_top_k));
  if (o.embedding_dim < 0 || o.embedding_dim > 256) {
    return Status::InvalidArgument("embedding_dim: " + std::to_string(o.embedding_dim) +
                                   " is not in 0..256");
  }
  if (!(o.unknown_person_rate >= 0 && o.unknown_person_rate <= 1)) {
    return Status::InvalidArgument("unknown_person_rate: " +
                                   std::to_string(o.unknown_person_rate) + " is not in [0, 1]");
  }
  if (o.validation_fraction < 0 || o.validation_fraction >= 1) {
    return Status::InvalidArgument("validation_fraction: " + std::to_string(o.validation_fraction) +
                                   " is not in [0, 1)");
  }
  if (o.self_training_rounds < 0 || o.early_stopping_patience < 0 || o.weight_decay < 0) {
    return Status::InvalidArgument(
        "self_training_rounds, early_stopping_patience, weight_decay: must not be negative");
  }
  return Status::Ok();
}

// The examples as the network sees them: inputs, targets, embedding rows and valid actions.
struct Batch {
  std::vector<float> inputs;
  std::vector<int> targets;
  std::vector<int> persons;
  std::vector<uint8_t> masks;
};

// Every example as the network sees it, encoded once, so that an epoch copies rows instead of
// recomputing them (the cell features' sweeps cost more than a per-cell model's training step).
// Kept only while it fits in kMaxBytes; past that, batches encode their examples as they go.
class EncodedExamples {
 public:
  static constexpr size_t kMaxBytes = size_t{512} << 20;

  EncodedExamples(const WorkspaceSpec& spec, const ModelInput& input)
      : spec_(spec), input_(input), in_(static_cast<size_t>(input.input_size(spec))),
        actions_(static_cast<size_t>(spec.action_count())) {}

  // Encodes data[size() ..] (examples appended since the last call).
  void Extend(const std::vector<TrainingExample>& data) {
    if (!enabled_) return;
    if (data.size() * (in_ * sizeof(float) + actions_) > kMaxBytes) {
      enabled_ = false;
      inputs_ = {};
      masks_ = {};
      return;
    }
    const size_t from = inputs_.size() / in_;
    inputs_.resize(data.size() * in_);
    masks_.resize(data.size() * actions_);
    for (size_t i = from; i < data.size(); ++i) {
      input_.Encode(spec_, data[i].state, data[i].history, inputs_.data() + i * in_);
      FillValidActionMask(spec_, data[i].state, masks_.data() + i * actions_);
    }
  }

  // Writes example i's input and valid-action mask.
  void Fill(const std::vector<TrainingExample>& data, size_t i, float* input,
            uint8_t* mask) const {
    if (enabled_) {
      std::copy_n(inputs_.data() + i * in_, in_, input);
      std::copy_n(masks_.data() + i * actions_, actions_, mask);
      return;
    }
    input_.Encode(spec_, data[i].state, data[i].history, input);
    FillValidActionMask(spec_, data[i].state, mask);
  }

 private:
  const WorkspaceSpec& spec_;
  const ModelInput& input_;
  size_t in_, actions_;
  bool enabled_ = true;
  std::vector<float> inputs_;
  std::vector<uint8_t> masks_;
};

void FillBatch(const WorkspaceSpec& spec, const ModelInput& input,
               const std::vector<TrainingExample>& data, const EncodedExamples& encoded,
               const std::vector<int>& rows, std::span<const size_t> indices, Batch& b) {
  const size_t in = static_cast<size_t>(input.input_size(spec));
  const size_t actions = static_cast<size_t>(spec.action_count());
  b.inputs.resize(indices.size() * in);
  b.targets.resize(indices.size());
  b.persons.resize(indices.size());
  b.masks.resize(indices.size() * actions);
  for (size_t i = 0; i < indices.size(); ++i) {
    encoded.Fill(data, indices[i], b.inputs.data() + i * in, b.masks.data() + i * actions);
    b.targets[i] = data[indices[i]].action;
    b.persons[i] = rows[indices[i]];
  }
}

// Loss (masked when trained so) and top-1 among the valid actions of the network on
// examples[indices] (inference, no dropout).
std::pair<double, double> Score(const WorkspaceSpec& spec, const ModelInput& input,
                                const nn::Model& model, const std::vector<TrainingExample>& data,
                                const EncodedExamples& encoded, const std::vector<int>& rows,
                                const std::vector<size_t>& indices, bool masked_loss) {
  if (indices.empty()) return {0, 0};
  constexpr size_t kChunk = 256;
  const int out = model.output_size();
  std::vector<float> logits(kChunk * out), probs(kChunk * out);
  Batch b;
  double loss_sum = 0;
  int64_t correct = 0;
  for (size_t start = 0; start < indices.size(); start += kChunk) {
    const size_t count = std::min(kChunk, indices.size() - start);
    FillBatch(spec, input, data, encoded, rows, std::span(indices).subspan(start, count), b);
    const int n = static_cast<int>(count);
    const std::vector<int>& targets = b.targets;
    // One forward pass gives both figures.
    model.Forward(b.inputs.data(), n, logits.data(), b.persons.data());
    loss_sum += nn::SoftmaxCrossEntropyForward(logits.data(), n, out, targets.data(),
                                               masked_loss ? b.masks.data() : nullptr,
                                               probs.data());
    for (int i = 0; i < n; ++i) {
      const float* row = logits.data() + static_cast<size_t>(i) * out;
      const uint8_t* valid = b.masks.data() + static_cast<size_t>(i) * out;
      int best = -1;
      for (int a = 0; a < out; ++a) {
        if (valid[a] && (best < 0 || row[a] > row[best])) best = a;
      }
      correct += best == targets[i] ? 1 : 0;
    }
  }
  const double n = static_cast<double>(indices.size());
  return {loss_sum / n, static_cast<double>(correct) / n};
}

// Step 2 of Algorithm 2 for one structure: sample among the top-k raw actions; stop at the
// first invalid one; return the valid pairs.
// The roll-out is the unknown person's, with its own history.
std::vector<TrainingExample> SelfTrainingRollout(const nn::Model& model, const ModelInput& input,
                                                 const Structure& target, int top_k,
                                                 int64_t group, std::mt19937_64& rng) {
  std::vector<TrainingExample> pairs;
  State state(target);
  const int n = target.spec().action_count();
  std::vector<float> x(model.input_size()), probs(n);
  std::vector<int> order(n), history;
  while (!state.IsComplete()) {
    input.Encode(state, history, x.data());
    model.Probabilities(x.data(), nullptr, probs.data(), /*person=*/0);
    for (int i = 0; i < n; ++i) order[i] = i;
    const int k = std::min(top_k, n);
    std::partial_sort(order.begin(), order.begin() + k, order.end(),
                      [&](int a, int b) { return probs[a] > probs[b] || (probs[a] == probs[b] && a < b); });
    double mass = 0;
    for (int i = 0; i < k; ++i) mass += probs[order[i]];
    double u = UniformDouble(rng) * mass;
    int action = order[k - 1];
    for (int i = 0; i < k; ++i) {
      u -= probs[order[i]];
      if (u <= 0) {
        action = order[i];
        break;
      }
    }
    if (!state.CanApply(action)) break;
    pairs.push_back({.state = state.Encoding(), .action = action, .group = group,
                     .history = history});
    state.ApplyUnchecked(action);
    history.push_back(action);
  }
  return pairs;
}

}  // namespace

nn::Architecture NetworkShape(const TrainingOptions& options) {
  nn::Architecture shape;
  shape.conv_channels = options.conv_channels;
  shape.dense_units = options.dense_units;
  shape.head = options.head;
  shape.global_context = options.global_context;
  shape.dropout = options.dropout;
  return shape;
}

StatusOr<TrainingOutcome> Train(const WorkspaceSpec& spec,
                                const std::vector<TrainingExample>& examples,
                                const std::vector<Structure>& unlabelled,
                                const TrainingOptions& options, const ProgressCallback& progress) {
  RT_RETURN_IF_ERROR(CheckOptions(options));
  if (examples.empty()) return Status::InvalidArgument("no training examples");
  for (size_t i = 0; i < examples.size(); ++i) {
    const TrainingExample& e = examples[i];
    if (static_cast<int>(e.state.size()) != spec.action_count() || e.action < 0 ||
        e.action >= spec.action_count()) {
      return Status::InvalidArgument("example " + std::to_string(i) +
                                     ": state or action does not fit the " + spec.ToString() +
                                     " workspace");
    }
    for (size_t h = 0; h < e.history.size(); ++h) {
      if (e.history[h] < 0 || e.history[h] >= spec.action_count()) {
        return Status::InvalidArgument("example " + std::to_string(i) + ": history[" +
                                       std::to_string(h) + "]: " + std::to_string(e.history[h]) +
                                       " is not an action id of the " + spec.ToString() +
                                       " workspace");
      }
    }
  }
  for (size_t i = 0; i < unlabelled.size(); ++i) {
    if (!(unlabelled[i].spec() == spec)) {
      return Status::InvalidArgument("unlabelled structure " + std::to_string(i) +
                                     ": another workspace");
    }
    Status valid = unlabelled[i].Validate();
    if (!valid.ok()) return valid.WithContext("unlabelled structure " + std::to_string(i));
  }

  ModelInput input{.encoding = options.input_encoding,
                   .embedding_dim = options.embedding_dim,
                   .cell_features = options.cell_features};
  if (input.uses_person()) {
    std::set<std::string> people;
    for (const auto& e : examples) {
      if (!e.person.empty()) people.insert(e.person);
    }
    input.demonstrators.assign(people.begin(), people.end());
  }
  const nn::Architecture arch = input.ArchitectureFor(spec, NetworkShape(options));
  StatusOr<nn::Model> created = nn::Model::Create(arch, options.seed);
  if (!created.ok()) return created.status();
  TrainingOutcome outcome{.model = std::move(*created), .input = input};
  nn::Model& model = outcome.model;
  if (!options.initial_parameters.empty()) {
    if (options.initial_parameters.size() != model.flat_parameters().size()) {
      return Status::InvalidArgument(
          "initial_parameters: " + std::to_string(options.initial_parameters.size()) +
          " values, the network " + arch.ToString() + " has " +
          std::to_string(model.flat_parameters().size()));
    }
    std::copy(options.initial_parameters.begin(), options.initial_parameters.end(),
              model.mutable_flat_parameters().begin());
  }
  model.set_threads(options.threads);
  std::unique_ptr<nn::Optimizer> optimizer;
  if (options.optimizer == OptimizerKind::kAdam) {
    optimizer = std::make_unique<nn::Adam>(nn::AdamOptions{
        .learning_rate = options.learning_rate, .weight_decay = options.weight_decay});
  } else {
    optimizer = std::make_unique<nn::Sgd>(nn::SgdOptions{.learning_rate = options.learning_rate,
                                                         .momentum = options.momentum,
                                                         .weight_decay = options.weight_decay});
  }
  std::mt19937_64 rng(options.seed ^ 0x9e3779b97f4a7c15ULL);

  // Hold out whole structures.
  std::vector<TrainingExample> data = examples;
  std::vector<int> rows(data.size());  // each example's embedding row
  for (size_t i = 0; i < data.size(); ++i) rows[i] = input.PersonRow(data[i].person);
  std::set<int64_t> group_set;
  for (const auto& e : data) group_set.insert(e.group);
  std::vector<int64_t> groups(group_set.begin(), group_set.end());
  std::vector<size_t> group_order(groups.size());
  for (size_t i = 0; i < groups.size(); ++i) group_order[i] = i;
  if (options.split_seed == 0 || options.split_seed == options.seed) {
    Shuffle(group_order, rng);
  } else {
    // The same draws from rng as with the split seed, so the rest of training is the seed's.
    std::vector<size_t> unused = group_order;
    Shuffle(unused, rng);
    std::mt19937_64 split_rng(options.split_seed ^ 0x9e3779b97f4a7c15ULL);
    Shuffle(group_order, split_rng);
  }
  size_t held_out = static_cast<size_t>(std::llround(options.validation_fraction * groups.size()));
  if (options.validation_fraction > 0 && held_out == 0 && groups.size() >= 2) held_out = 1;
  std::set<int64_t> validation;
  for (size_t i = 0; i < held_out; ++i) validation.insert(groups[group_order[i]]);
  outcome.validation_groups.assign(validation.begin(), validation.end());
  std::vector<size_t> train_idx, val_idx;
  for (size_t i = 0; i < data.size(); ++i) {
    (validation.count(data[i].group) ? val_idx : train_idx).push_back(i);
  }
  if (train_idx.empty()) return Status::InvalidArgument("every example was held out for validation");

  const int batch = options.batch_size;
  Batch b;
  EncodedExamples encoded(spec, input);
  encoded.Extend(data);
  const int total_epochs = options.epochs * (options.self_training_rounds + 1);
  int epochs_done = 0;
  const auto start = Clock::now();
  int64_t samples_done = 0;

  for (int round = 0; round <= options.self_training_rounds; ++round) {
    if (round > 0) {
      for (size_t s = 0; s < unlabelled.size(); ++s) {
        // Negative groups: self-training pairs never go to validation.
        auto pairs = SelfTrainingRollout(model, input, unlabelled[s],
                                         options.self_training_top_k,
                                         -static_cast<int64_t>(s) - 1, rng);
        outcome.self_training_pairs += static_cast<int64_t>(pairs.size());
        for (auto& p : pairs) {
          train_idx.push_back(data.size());
          data.push_back(std::move(p));
          rows.push_back(0);
        }
      }
      encoded.Extend(data);
    }
    double best = -1;
    std::vector<float> best_params(model.flat_parameters().begin(), model.flat_parameters().end());
    int since_best = 0;
    for (int epoch = 1; epoch <= options.epochs; ++epoch) {
      Shuffle(train_idx, rng);
      double loss_sum = 0;
      for (size_t begin = 0; begin < train_idx.size(); begin += batch) {
        const size_t count = std::min<size_t>(batch, train_idx.size() - begin);
        FillBatch(spec, input, data, encoded, rows, std::span(train_idx).subspan(begin, count), b);
        if (input.uses_person()) {
          for (int& row : b.persons) {
            if (UniformDouble(rng) < options.unknown_person_rate) row = 0;
          }
        }
        const int n = static_cast<int>(count);
        loss_sum += model.TrainStep(b.inputs.data(), b.targets.data(), n, *optimizer, rng,
                                    options.masked_loss ? b.masks.data() : nullptr,
                                    b.persons.data()) *
                    n;
      }
      samples_done += static_cast<int64_t>(train_idx.size());
      ++epochs_done;
      EpochReport report;
      report.round = round;
      report.epoch = epoch;
      report.epochs = options.epochs;
      report.examples = static_cast<int64_t>(train_idx.size());
      report.train_loss = loss_sum / static_cast<double>(train_idx.size());
      // Training accuracy on (at most) 2,000 of the training examples, in inference mode.
      std::vector<size_t> sample(train_idx.begin(),
                                 train_idx.begin() + std::min<size_t>(2000, train_idx.size()));
      report.train_top1 =
          Score(spec, input, model, data, encoded, rows, sample, options.masked_loss).second;
      std::tie(report.validation_loss, report.validation_top1) =
          Score(spec, input, model, data, encoded, rows, val_idx, options.masked_loss);
      const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
      report.samples_per_second = elapsed > 0 ? static_cast<double>(samples_done) / elapsed : 0;
      report.eta_seconds = elapsed / epochs_done * (total_epochs - epochs_done);
      outcome.history.push_back(report);
      if (progress && !progress(report)) return Status::Cancelled("training cancelled");

      const double score = val_idx.empty() ? static_cast<double>(epoch) : report.validation_top1;
      if (score > best) {
        best = score;
        since_best = 0;
        std::copy(model.flat_parameters().begin(), model.flat_parameters().end(),
                  best_params.begin());
      } else if (options.early_stopping_patience > 0 &&
                 ++since_best >= options.early_stopping_patience) {
        epochs_done += options.epochs - epoch;  // skipped, for the ETA
        break;
      }
    }
    std::copy(best_params.begin(), best_params.end(), model.mutable_flat_parameters().begin());
    outcome.best_validation_top1 = val_idx.empty() ? 0 : best;
  }
  return outcome;
}

StatusOr<double> EnsembleValidationTop1(const WorkspaceSpec& spec,
                                        const std::vector<TrainingExample>& examples,
                                        std::span<const TrainingOutcome* const> members) {
  if (members.empty()) return Status::InvalidArgument("an ensemble needs at least one member");
  const std::vector<int64_t>& groups = members[0]->validation_groups;
  for (size_t m = 1; m < members.size(); ++m) {
    if (members[m]->validation_groups != groups) {
      return Status::InvalidArgument("ensemble member " + std::to_string(m) +
                                     " was validated on other structures than member 0");
    }
  }
  const std::set<int64_t> validation(groups.begin(), groups.end());
  std::vector<TrainingExample> held_out;
  for (const TrainingExample& e : examples) {
    if (validation.count(e.group)) held_out.push_back(e);
  }
  if (held_out.empty()) return Status::InvalidArgument("no structure was held out for validation");
  const size_t n = held_out.size();
  const int out = spec.action_count();
  std::vector<float> mean(n * static_cast<size_t>(out), 0.0f);
  std::vector<uint8_t> masks(n * static_cast<size_t>(out));
  for (const TrainingOutcome* member : members) {
    const ModelInput& input = member->input;
    std::vector<int> rows(n);
    for (size_t i = 0; i < n; ++i) rows[i] = input.PersonRow(held_out[i].person);
    EncodedExamples encoded(spec, input);
    encoded.Extend(held_out);
    constexpr size_t kChunk = 256;
    std::vector<size_t> indices;
    std::vector<float> probs(kChunk * static_cast<size_t>(out));
    Batch b;
    for (size_t start = 0; start < n; start += kChunk) {
      const size_t count = std::min(kChunk, n - start);
      indices.resize(count);
      for (size_t i = 0; i < count; ++i) indices[i] = start + i;
      FillBatch(spec, input, held_out, encoded, rows, indices, b);
      member->model.Probabilities(b.inputs.data(), static_cast<int>(count), b.masks.data(),
                                  probs.data(), b.persons.data());
      const size_t offset = start * static_cast<size_t>(out);
      for (size_t j = 0; j < count * static_cast<size_t>(out); ++j) mean[offset + j] += probs[j];
      std::copy(b.masks.begin(), b.masks.end(), masks.begin() + static_cast<std::ptrdiff_t>(offset));
    }
  }
  int64_t correct = 0;
  for (size_t i = 0; i < n; ++i) {
    const float* p = mean.data() + i * static_cast<size_t>(out);
    const uint8_t* valid = masks.data() + i * static_cast<size_t>(out);
    int best = -1;
    for (int a = 0; a < out; ++a) {
      if (valid[a] && (best < 0 || p[a] > p[best])) best = a;
    }
    correct += best == held_out[i].action ? 1 : 0;
  }
  return static_cast<double>(correct) / static_cast<double>(n);
}

}  // namespace robotteam::training
