// Evaluation figures (core/training/evaluation.h) on the wire (robotteam.v1.EvaluationMetrics),
// so that rtctl, the trainer and the registry report them alike.
#pragma once

#include <optional>

#include "core/training/evaluation.h"
#include "robotteam/v1/model.pb.h"

namespace robotteam::artifact {

void MetricsToProto(const training::EvaluationResult& result, v1::EvaluationMetrics* proto);

// The model's figures, then the baselines' in `reference` ("row_major_top1",
// "uniform_valid_top1", and with a fitted rule "best_rule_top1",
// "best_rule_demonstrations_all_correct", "best_rule_structures_all_correct") and the rule's
// name in best_rule.
void EvaluationToProto(const training::EvaluationWithBaselines& evaluation,
                       v1::EvaluationMetrics* proto);

// The ordering rule the trainer fitted for a model (its metrics' best_rule); nullopt for a
// model that has none (one trained before rules were fitted). DATA_LOSS naming the text when
// it is not a rule this build knows.
StatusOr<std::optional<training::OrderingRule>> FittedRuleOf(const v1::ModelPayload& payload);

}  // namespace robotteam::artifact
