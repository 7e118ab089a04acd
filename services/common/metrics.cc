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

}  // namespace robotteam::artifact
