#include "services/common/metrics.h"

namespace robotteam::artifact {

void MetricsToProto(const training::EvaluationResult& r, v1::EvaluationMetrics* proto) {
  proto->set_states(r.states);
  proto->clear_top_k_accuracy();
  for (double a : r.top_k) proto->add_top_k_accuracy(a);
  proto->set_structures(r.structures);
  proto->set_structures_all_correct(r.structures_all_correct);
  proto->set_structures_over_75(r.structures_over_75);
  proto->set_rollout_complete_masked(r.rollout_complete_masked);
  proto->set_rollout_complete_unmasked(r.rollout_complete_unmasked);
  proto->set_nll(r.nll);
  proto->set_demonstrations(r.demonstrations);
  proto->set_demonstrations_all_correct(r.demonstrations_all_correct);
  proto->clear_per_structure();
  for (const auto& s : r.per_structure) {
    auto* out = proto->add_per_structure();
    out->set_grid(s.grid);
    out->set_states(s.states);
    out->set_states_correct(s.states_correct);
    out->set_rollout_complete_masked(s.rollout_complete_masked);
    out->set_rollout_complete_unmasked(s.rollout_complete_unmasked);
  }
}

void EvaluationToProto(const training::EvaluationWithBaselines& e, v1::EvaluationMetrics* proto) {
  MetricsToProto(e.model, proto);
  auto& reference = *proto->mutable_reference();
  const training::Baselines& b = e.baselines;
  reference["row_major_top1"] = b.row_major.top_k[0];
  reference["row_major_demonstrations_all_correct"] = b.row_major.demonstrations_all_correct;
  reference["uniform_valid_top1"] = b.uniform_valid.top_k[0];
  if (b.best_rule) {
    proto->set_best_rule(b.best_rule->Name());
    reference["best_rule_top1"] = b.best_rule_result.top_k[0];
    reference["best_rule_demonstrations_all_correct"] =
        b.best_rule_result.demonstrations_all_correct;
    reference["best_rule_structures_all_correct"] = b.best_rule_result.structures_all_correct;
  }
}

StatusOr<std::optional<training::OrderingRule>> FittedRuleOf(const v1::ModelPayload& payload) {
  const std::string& name = payload.metrics().best_rule();
  if (name.empty()) return std::optional<training::OrderingRule>();
  StatusOr<training::OrderingRule> rule = training::OrderingRule::Parse(name);
  if (!rule.ok()) return Status::DataLoss("artifact: metrics.best_rule: " + rule.status().message());
  return std::optional<training::OrderingRule>(*rule);
}

}  // namespace robotteam::artifact
