#include "services/predictor/predictor_service.h"

#include <algorithm>
#include <map>
#include <numeric>

#include "core/planning/planner.h"
#include "services/common/convert.h"

namespace robotteam::predictor {
namespace {

using server::ToGrpc;
constexpr int kDefaultTopK = 5;
constexpr int kDefaultBeamWidth = 8;

// The action ids of `actions` (wire form), each checked against the workspace's bounds and
// block names; the rules of placement are checked by whoever applies them.
StatusOr<std::vector<int>> ActionIds(const WorkspaceSpec& spec,
                                     const google::protobuf::RepeatedPtrField<v1::Action>& actions) {
  std::vector<int> ids;
  for (int i = 0; i < actions.size(); ++i) {
    const std::string step = "step " + std::to_string(i + 1);
    StatusOr<Action> a = convert::ActionFromProto(spec, actions[i]);
    if (!a.ok()) return a.status().WithContext(step);
    if (!spec.Contains(a->cell)) {
      return Status::InvalidArgument(step + ": " + DescribeCell(a->cell) +
                                     " is outside the " + spec.ToString() + " workspace");
    }
    ids.push_back(spec.ActionId(*a));
  }
  return ids;
}

StatusOr<Structure> Target(const WorkspaceSpec& spec, const std::string& grid) {
  if (grid.empty()) return Status::InvalidArgument("grid: required (the structure's text form)");
  StatusOr<Structure> s = Structure::ParseValid(spec, grid);
  if (!s.ok()) return s.status().WithContext("grid");
  return s;
}

// Where the request's build stands, and how it got there.
struct Progress {
  State state;
  std::vector<int> history;  // empty when given as a built grid
};

// The request's actions so far applied in order, or its built grid. A history-aware model
// needs the order, so it refuses a built grid rather than guess one.
StatusOr<Progress> CurrentState(const ServedModel& model, const Structure& target,
                                const v1::PredictNextRequest& r) {
  const WorkspaceSpec& spec = model.loaded.spec;
  if (r.actions_so_far_size() > 0 && !r.built_grid().empty()) {
    return Status::InvalidArgument("give actions_so_far or built_grid, not both");
  }
  if (!r.built_grid().empty()) {
    if (model.loaded.input.uses_history()) {
      return Status::InvalidArgument("built_grid: " + model.name +
                                     " is history-aware; give the order as actions_so_far");
    }
    StatusOr<Structure> built = Structure::Parse(spec, r.built_grid());
    if (!built.ok()) return built.status().WithContext("built_grid");
    StatusOr<State> state = planning::StateFromBuilt(target, *built);
    if (!state.ok()) return state.status();
    return Progress{.state = std::move(*state)};
  }
  StatusOr<std::vector<int>> ids = ActionIds(spec, r.actions_so_far());
  if (!ids.ok()) return ids.status().WithContext("actions_so_far");
  State state(target);
  for (size_t i = 0; i < ids->size(); ++i) {
    Status s = state.Apply(spec.ActionAt((*ids)[i]));
    if (!s.ok()) return s.WithContext("actions_so_far: step " + std::to_string(i + 1));
  }
  return Progress{.state = std::move(state), .history = std::move(*ids)};
}

void FillModel(const ServedModel& m, v1::ServingModel* out) {
  out->set_model(m.name);
  artifact::ArchitectureToProto(m.loaded.model.architecture(), m.loaded.input,
                                out->mutable_architecture());
  convert::SpecToProto(m.loaded.spec, out->mutable_workspace());
  convert::MillisToTimestamp(m.load_time_ms, out->mutable_load_time());
}

}  // namespace

PredictorService::PredictorService(ModelSource& models, const server::Authorizer& auth,
                                   PredictorLimits limits)
    : models_(models), auth_(auth), limits_(limits) {}

Status PredictorService::Predict(const std::vector<const v1::PredictNextRequest*>& requests,
                                 std::vector<v1::PredictNextResponse*>& responses) {
  struct Item {
    std::shared_ptr<const ServedModel> model;
    Progress progress;
    std::string person;  // the demonstrator named, or empty
    int top_k;
    bool raw;
  };
  std::vector<Item> items;
  items.reserve(requests.size());
  for (size_t i = 0; i < requests.size(); ++i) {
    const v1::PredictNextRequest& r = *requests[i];
    const std::string where =
        requests.size() > 1 ? "requests[" + std::to_string(i) + "]" : std::string();
    auto named = [&](const Status& s) { return where.empty() ? s : s.WithContext(where); };
    StatusOr<std::shared_ptr<const ServedModel>> model = models_.Resolve(r.selector().model());
    if (!model.ok()) return named(model.status());
    const WorkspaceSpec& spec = (*model)->loaded.spec;
    StatusOr<Structure> target = Target(spec, r.grid());
    if (!target.ok()) return named(target.status());
    StatusOr<Progress> progress = CurrentState(**model, *target, r);
    if (!progress.ok()) return named(progress.status());
    if (r.top_k() < 0) {
      return named(Status::InvalidArgument("top_k: " + std::to_string(r.top_k()) + " is negative"));
    }
    const int top_k = std::min(r.top_k() == 0 ? kDefaultTopK : r.top_k(), spec.action_count());
    items.push_back({std::move(*model), std::move(*progress), r.selector().demonstrator(), top_k,
                     r.raw_distribution()});
  }

  // One forward pass per model over all of its states.
  std::map<const ServedModel*, std::vector<size_t>> by_model;
  for (size_t i = 0; i < items.size(); ++i) by_model[items[i].model.get()].push_back(i);
  for (const auto& [model, indices] : by_model) {
    const WorkspaceSpec& spec = model->loaded.spec;
    const int out = spec.action_count();
    const int n = static_cast<int>(indices.size());
    std::vector<training::PolicyQuery> queries(indices.size());
    for (int k = 0; k < n; ++k) {
      const Item& item = items[indices[k]];
      queries[k] = {.state = &item.progress.state,
                    .context = {.history = item.progress.history, .person = item.person},
                    .masked = !item.raw};
    }
    std::vector<float> probs(static_cast<size_t>(n) * out);
    model->policy.Distributions(queries, probs.data());
    std::vector<int> order(out);
    for (int k = 0; k < n; ++k) {
      const Item& item = items[indices[k]];
      const State& state = item.progress.state;
      const float* p = probs.data() + static_cast<size_t>(k) * out;
      order.clear();
      for (int a = 0; a < out; ++a) {
        if (item.raw || state.CanApply(a)) order.push_back(a);
      }
      const int keep = std::min<int>(item.top_k, static_cast<int>(order.size()));
      std::partial_sort(order.begin(), order.begin() + keep, order.end(),
                        [&](int x, int y) { return p[x] > p[y] || (p[x] == p[y] && x < y); });
      v1::PredictNextResponse* response = responses[indices[k]];
      response->set_model(model->name);
      for (int j = 0; j < keep; ++j) {
        v1::ScoredAction* scored = response->add_actions();
        convert::ActionToProto(spec, spec.ActionAt(order[j]), scored->mutable_action());
        scored->set_action_id(order[j]);
        scored->set_probability(p[order[j]]);
        scored->set_valid(state.CanApply(order[j]));
      }
    }
  }
  return Status::Ok();
}

grpc::ServerUnaryReactor* PredictorService::PredictNext(grpc::CallbackServerContext* ctx,
                                                        const v1::PredictNextRequest* request,
                                                        v1::PredictNextResponse* out) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  reactor->Finish(AnswerPredictNext(*ctx, *request, out));
  return reactor;
}

grpc::Status PredictorService::AnswerPredictNext(const grpc::ServerContextBase& context,
                                                 const v1::PredictNextRequest& request,
                                                 v1::PredictNextResponse* out) {
  RT_AUTHORIZE(auth_, &context, v1::Predictor, "PredictNext");
  std::vector<const v1::PredictNextRequest*> requests{&request};
  std::vector<v1::PredictNextResponse*> responses{out};
  return ToGrpc(Predict(requests, responses));
}

grpc::Status PredictorService::BatchPredictNext(grpc::ServerContext* ctx,
                                                const v1::BatchPredictNextRequest* request,
                                                v1::BatchPredictNextResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Predictor, "BatchPredictNext");
  if (request->requests_size() > limits_.max_batch) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "requests: " + std::to_string(request->requests_size()) +
                            " states, over the limit of " + std::to_string(limits_.max_batch) +
                            " (max_batch)");
  }
  std::vector<const v1::PredictNextRequest*> requests;
  std::vector<v1::PredictNextResponse*> responses;
  for (const auto& r : request->requests()) {
    requests.push_back(&r);
    responses.push_back(out->add_responses());
  }
  return ToGrpc(Predict(requests, responses));
}

grpc::Status PredictorService::Plan(grpc::ServerContext* ctx, const v1::PlanRequest* request,
                                    v1::PlanResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Predictor, "Plan");
  RT_ASSIGN_OR_RETURN_GRPC(model, models_.Resolve(request->selector().model()));
  const WorkspaceSpec& spec = model->loaded.spec;
  RT_ASSIGN_OR_RETURN_GRPC(target, Target(spec, request->grid()));
  planning::PlanOptions options;
  options.person = request->selector().demonstrator();
  options.merge_equal_states = !model->loaded.input.uses_history();
  if (request->strategy() == v1::BEAM) {
    options.beam_width = request->beam_width() == 0 ? kDefaultBeamWidth : request->beam_width();
    if (options.beam_width < 1 || options.beam_width > limits_.max_beam_width) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          "beam_width: " + std::to_string(request->beam_width()) +
                              " is outside 1.." + std::to_string(limits_.max_beam_width));
    }
  }
  // The call's deadline, on the steady clock the planner checks.
  const auto remaining = ctx->deadline() - std::chrono::system_clock::now();
  if (remaining < std::chrono::hours(24 * 365)) {
    options.deadline = std::chrono::steady_clock::now() + remaining;
  }
  RT_ASSIGN_OR_RETURN_GRPC(plan, planning::Plan(model->policy, target, options));
  v1::Plan* p = out->mutable_plan();
  p->set_grid(target.ToText());
  p->set_model(model->name);
  p->set_log_likelihood(plan.log_likelihood);
  for (size_t i = 0; i < plan.actions.size(); ++i) {
    v1::PlanStep* step = p->add_steps();
    convert::ActionToProto(spec, spec.ActionAt(plan.actions[i]), step->mutable_action());
    step->set_probability(plan.probabilities[i]);
  }
  return grpc::Status::OK;
}

grpc::Status PredictorService::ScorePlan(grpc::ServerContext* ctx,
                                         const v1::ScorePlanRequest* request,
                                         v1::ScorePlanResponse* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Predictor, "ScorePlan");
  RT_ASSIGN_OR_RETURN_GRPC(model, models_.Resolve(request->selector().model()));
  const WorkspaceSpec& spec = model->loaded.spec;
  RT_ASSIGN_OR_RETURN_GRPC(target, Target(spec, request->grid()));
  StatusOr<std::vector<int>> ids = ActionIds(spec, request->actions());
  if (!ids.ok()) return ToGrpc(ids.status().WithContext("actions"));
  StatusOr<planning::PlanScore> score =
      planning::ScorePlan(model->policy, target, *ids, request->selector().demonstrator());
  if (!score.ok()) return ToGrpc(score.status().WithContext("actions"));
  out->set_log_likelihood(score->log_likelihood);
  out->set_top1_fraction(score->top1_fraction);
  out->set_model(model->name);
  for (const planning::StepScore& s : score->steps) {
    v1::StepScore* step = out->add_steps();
    convert::ActionToProto(spec, spec.ActionAt(s.action), step->mutable_action());
    step->set_probability(s.probability);
    step->set_rank(s.rank);
  }
  return grpc::Status::OK;
}

grpc::Status PredictorService::GetServingModel(grpc::ServerContext* ctx,
                                               const v1::GetServingModelRequest*,
                                               v1::ServingModel* out) {
  RT_AUTHORIZE(auth_, ctx, v1::Predictor, "GetServingModel");
  out->set_pinned(models_.pinned());
  if (std::shared_ptr<const ServedModel> m = models_.Serving()) FillModel(*m, out);
  return grpc::Status::OK;
}

}  // namespace robotteam::predictor
