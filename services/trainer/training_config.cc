#include "services/trainer/training_config.h"

#include <cmath>
#include <sstream>
#include <string>
#include <thread>

#include "core/training/search.h"
#include "services/common/model_artifact.h"

namespace robotteam::trainer {
namespace {

template <typename T>
Status Negative(const std::string& field, T value) {
  std::ostringstream text;
  text << field << ": " << value << " is negative";
  return Status::InvalidArgument(text.str());
}

// `base` with the non-zero fields of `over` laid over it (repeated fields replace).
v1::TrainingConfig Overlay(v1::TrainingConfig base, const v1::TrainingConfig& over) {
  base.clear_search();
  const v1::ModelArchitecture& a = over.architecture();
  v1::ModelArchitecture* out = base.mutable_architecture();
  if (a.conv_channels_size() > 0) *out->mutable_conv_channels() = a.conv_channels();
  if (a.dense_units_size() > 0) *out->mutable_dense_units() = a.dense_units();
  if (a.dropout() != 0) out->set_dropout(a.dropout());
  if (a.input_encoding() != v1::INPUT_ENCODING_UNSPECIFIED) out->set_input_encoding(a.input_encoding());
  if (a.demonstrator_embedding_dim() != 0) {
    out->set_demonstrator_embedding_dim(a.demonstrator_embedding_dim());
  }
  if (a.head() != v1::MODEL_HEAD_UNSPECIFIED) out->set_head(a.head());
  if (a.global_context()) out->set_global_context(true);
  if (a.cell_features()) out->set_cell_features(true);
  if (over.epochs() != 0) base.set_epochs(over.epochs());
  if (over.batch_size() != 0) base.set_batch_size(over.batch_size());
  if (over.learning_rate() != 0) base.set_learning_rate(over.learning_rate());
  if (over.optimizer() != v1::OPTIMIZER_UNSPECIFIED) base.set_optimizer(over.optimizer());
  if (over.momentum() != 0) base.set_momentum(over.momentum());
  if (over.weight_decay() != 0) base.set_weight_decay(over.weight_decay());
  if (over.validation_fraction() != 0) base.set_validation_fraction(over.validation_fraction());
  if (over.early_stopping_patience() != 0) {
    base.set_early_stopping_patience(over.early_stopping_patience());
  }
  if (over.self_training_rounds() != 0) base.set_self_training_rounds(over.self_training_rounds());
  if (over.self_training_top_k() != 0) base.set_self_training_top_k(over.self_training_top_k());
  if (over.seed() != 0) base.set_seed(over.seed());
  if (over.split_seed() != 0) base.set_split_seed(over.split_seed());
  if (over.threads() != 0) base.set_threads(over.threads());
  if (over.masked_loss()) base.set_masked_loss(true);
  return base;
}

StatusOr<training::TrainingOptions> Parse(const v1::TrainingConfig& c, const std::string& at) {
  training::TrainingOptions o;
  const v1::ModelArchitecture& a = c.architecture();
  StatusOr<training::InputEncoding> encoding =
      artifact::InputEncodingFromProto(a.input_encoding(), at + ".architecture.input_encoding");
  if (!encoding.ok()) return encoding.status();
  o.input_encoding = *encoding;
  if (a.demonstrator_embedding_dim() < 0 || a.demonstrator_embedding_dim() > 256) {
    return Status::InvalidArgument(at + ".architecture.demonstrator_embedding_dim: " +
                                   std::to_string(a.demonstrator_embedding_dim()) +
                                   " is outside 0..256");
  }
  o.embedding_dim = a.demonstrator_embedding_dim();
  if (a.demonstrators_size() != 0) {
    return Status::InvalidArgument(at + ".architecture.demonstrators: set by the trainer (the "
                                   "training data's demonstrators), not by the config");
  }
  if (a.conv_channels_size() > 0) o.conv_channels.assign(a.conv_channels().begin(), a.conv_channels().end());
  if (a.dense_units_size() > 0) o.dense_units.assign(a.dense_units().begin(), a.dense_units().end());
  for (size_t i = 0; i < o.conv_channels.size(); ++i) {
    if (o.conv_channels[i] <= 0 || o.conv_channels[i] > 1024) {
      return Status::InvalidArgument(at + ".architecture.conv_channels[" + std::to_string(i) +
                                     "]: " + std::to_string(o.conv_channels[i]) +
                                     " is outside 1..1024");
    }
  }
  for (size_t i = 0; i < o.dense_units.size(); ++i) {
    if (o.dense_units[i] <= 0 || o.dense_units[i] > 8192) {
      return Status::InvalidArgument(at + ".architecture.dense_units[" + std::to_string(i) +
                                     "]: " + std::to_string(o.dense_units[i]) +
                                     " is outside 1..8192");
    }
  }
  // Written as !(in range) so that NaN is refused too (found by tests/fuzz/trainer_config).
  if (!(a.dropout() >= 0 && a.dropout() < 1)) {
    return Status::InvalidArgument(at + ".architecture.dropout: " + std::to_string(a.dropout()) +
                                   " is not in [0, 1)");
  }
  o.dropout = a.dropout();
  StatusOr<nn::Head> head = artifact::HeadFromProto(a.head(), at + ".architecture.head");
  if (!head.ok()) return head.status();
  o.head = *head;
  o.global_context = a.global_context();
  o.cell_features = a.cell_features();
  if (c.epochs() < 0) return Negative(at + ".epochs", c.epochs());
  if (c.epochs() > 10000) return Status::InvalidArgument(at + ".epochs: over 10000");
  if (c.epochs() > 0) o.epochs = c.epochs();
  if (c.batch_size() < 0) return Negative(at + ".batch_size", c.batch_size());
  if (c.batch_size() > 65536) return Status::InvalidArgument(at + ".batch_size: over 65536");
  if (c.batch_size() > 0) o.batch_size = c.batch_size();
  if (c.learning_rate() < 0) return Negative(at + ".learning_rate", c.learning_rate());
  if (!std::isfinite(c.learning_rate())) {
    return Status::InvalidArgument(at + ".learning_rate: " + std::to_string(c.learning_rate()) +
                                   " is not finite");
  }
  if (c.learning_rate() > 0) o.learning_rate = c.learning_rate();
  o.optimizer = c.optimizer() == v1::SGD_MOMENTUM ? training::OptimizerKind::kSgdMomentum
                                                  : training::OptimizerKind::kAdam;
  if (!(c.momentum() >= 0 && c.momentum() < 1)) {
    return Status::InvalidArgument(at + ".momentum: " + std::to_string(c.momentum()) +
                                   " is not in [0, 1)");
  }
  if (c.momentum() > 0) o.momentum = c.momentum();
  if (c.weight_decay() < 0) return Negative(at + ".weight_decay", c.weight_decay());
  if (!std::isfinite(c.weight_decay())) {
    return Status::InvalidArgument(at + ".weight_decay: " + std::to_string(c.weight_decay()) +
                                   " is not finite");
  }
  o.weight_decay = c.weight_decay();
  if (!(c.validation_fraction() >= 0 && c.validation_fraction() < 1)) {
    return Status::InvalidArgument(at + ".validation_fraction: " +
                                   std::to_string(c.validation_fraction()) + " is not in [0, 1)");
  }
  if (c.validation_fraction() > 0) o.validation_fraction = c.validation_fraction();
  if (c.early_stopping_patience() < 0) {
    return Negative(at + ".early_stopping_patience", c.early_stopping_patience());
  }
  o.early_stopping_patience = c.early_stopping_patience();
  if (c.self_training_rounds() < 0) return Negative(at + ".self_training_rounds", c.self_training_rounds());
  if (c.self_training_rounds() > 100) {
    return Status::InvalidArgument(at + ".self_training_rounds: over 100");
  }
  o.self_training_rounds = c.self_training_rounds();
  if (c.self_training_top_k() < 0) return Negative(at + ".self_training_top_k", c.self_training_top_k());
  if (c.self_training_top_k() > 0) o.self_training_top_k = c.self_training_top_k();
  o.seed = c.seed();
  o.split_seed = c.split_seed();
  o.masked_loss = c.masked_loss();
  if (c.threads() < 0) return Negative(at + ".threads", c.threads());
  o.threads = c.threads() > 0
                  ? c.threads()
                  : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  return o;
}

}  // namespace

StatusOr<training::TrainingOptions> OptionsFromConfig(const v1::TrainingConfig& config) {
  return Parse(config, "config");
}

v1::TrainingConfig ConfigFromOptions(const training::TrainingOptions& o) {
  v1::TrainingConfig c;
  v1::ModelArchitecture* a = c.mutable_architecture();
  for (int ch : o.conv_channels) a->add_conv_channels(ch);
  for (int u : o.dense_units) a->add_dense_units(u);
  a->set_dropout(o.dropout);
  a->set_input_encoding(artifact::InputEncodingToProto(o.input_encoding));
  a->set_demonstrator_embedding_dim(o.embedding_dim);
  a->set_head(artifact::HeadToProto(o.head));
  a->set_global_context(o.global_context);
  a->set_cell_features(o.cell_features);
  c.set_epochs(o.epochs);
  c.set_batch_size(o.batch_size);
  c.set_learning_rate(o.learning_rate);
  c.set_optimizer(o.optimizer == training::OptimizerKind::kAdam ? v1::ADAM : v1::SGD_MOMENTUM);
  c.set_momentum(o.momentum);
  c.set_weight_decay(o.weight_decay);
  c.set_validation_fraction(o.validation_fraction);
  c.set_early_stopping_patience(o.early_stopping_patience);
  c.set_self_training_rounds(o.self_training_rounds);
  c.set_self_training_top_k(o.self_training_top_k);
  c.set_seed(o.seed);
  c.set_split_seed(o.split_seed);
  c.set_threads(o.threads);
  c.set_masked_loss(o.masked_loss);
  return c;
}

StatusOr<CandidateSet> Candidates(const v1::TrainingConfig& config) {
  CandidateSet out;
  if (!(config.search_budget_seconds() >= 0)) {
    return Negative("config.search_budget_seconds", config.search_budget_seconds());
  }
  out.budget_seconds = config.search_budget_seconds();
  if (config.learned_strategies() != 0 &&
      (config.learned_strategies() < 2 || config.learned_strategies() > 16)) {
    return Status::InvalidArgument("config.learned_strategies: " +
                                   std::to_string(config.learned_strategies()) +
                                   " is not 0 or in 2..16");
  }
  out.learned_strategies = config.learned_strategies();
  const v1::ModelArchitecture& a = config.architecture();
  out.is_default = config.search_size() == 0 && a.conv_channels_size() == 0 &&
                   a.dense_units_size() == 0 && a.head() == v1::MODEL_HEAD_UNSPECIFIED;
  if (out.is_default) {
    // Checked first, so that an error names the user's field rather than a candidate.
    StatusOr<training::TrainingOptions> asked = Parse(config, "config");
    if (!asked.ok()) return asked.status();
    if (out.budget_seconds == 0) out.budget_seconds = kDefaultSearchBudgetSeconds;
    for (const training::TrainingOptions& d :
         training::DefaultCandidates(asked->input_encoding, asked->embedding_dim)) {
      v1::TrainingConfig base = ConfigFromOptions(d);
      base.set_threads(0);  // all cores unless the config says otherwise
      StatusOr<training::TrainingOptions> o = Parse(Overlay(base, config), "config");
      if (!o.ok()) return o.status();
      out.candidates.push_back(*o);
    }
    return out;
  }
  if (config.search_size() == 0) {
    StatusOr<training::TrainingOptions> o = Parse(config, "config");
    if (!o.ok()) return o.status();
    out.candidates.push_back(*o);
    return out;
  }
  for (int i = 0; i < config.search_size(); ++i) {
    if (config.search(i).search_size() > 0) {
      return Status::InvalidArgument("config.search[" + std::to_string(i) +
                                     "].search: a candidate may not have a search of its own");
    }
    StatusOr<training::TrainingOptions> o =
        Parse(Overlay(config, config.search(i)), "config.search[" + std::to_string(i) + "]");
    if (!o.ok()) return o.status();
    out.candidates.push_back(*o);
  }
  return out;
}

}  // namespace robotteam::trainer
