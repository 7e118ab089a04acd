// Evaluation figures (core/training/evaluation.h) on the wire (robotteam.v1.EvaluationMetrics),
// so that rtctl, the trainer and the registry report them alike.
#pragma once

#include "core/training/evaluation.h"
#include "robotteam/v1/model.pb.h"

namespace robotteam::artifact {

void MetricsToProto(const training::EvaluationResult& result, v1::EvaluationMetrics* proto);

}  // namespace robotteam::artifact
