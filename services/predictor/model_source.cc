#include "services/predictor/model_source.h"

#include <spdlog/spdlog.h>

#include <cmath>

#include "core/planning/planner.h"

namespace robotteam::predictor {
namespace {

int64_t NowMillis() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string Normalise(const std::string& name) {
  if (!name.empty() && name.find('/') == std::string::npos) return "models/" + name;
  return name;
}

// A model must plan a test structure (level 0 full) and give finite probabilities that sum
// to 1 over the valid actions before it serves.
Status SelfCheck(const ServedModel& m) {
  const WorkspaceSpec& spec = m.loaded.spec;
  Structure test(spec);
  for (int cell = 0; cell < spec.cells_per_level(); ++cell) test.SetIndex(cell, 0);
  State state(test);
  std::vector<float> probs(spec.action_count());
  m.policy.Distribution(state, {}, /*masked=*/true, probs.data());
  double sum = 0;
  for (float p : probs) {
    if (!std::isfinite(p) || p < 0) return Status::FailedPrecondition("self-check: a probability is not finite");
    sum += p;
  }
  if (std::abs(sum - 1) > 1e-3) {
    return Status::FailedPrecondition("self-check: probabilities sum to " + std::to_string(sum));
  }
  StatusOr<planning::PlanResult> plan = planning::Plan(m.policy, test, {});
  if (!plan.ok()) return plan.status().WithContext("self-check");
  for (double p : plan->probabilities) {
    if (!std::isfinite(p)) return Status::FailedPrecondition("self-check: a plan step's probability is not finite");
  }
  return Status::Ok();
}

}  // namespace

ServedModel::ServedModel(std::string name_in, artifact::LoadedModel loaded_in)
    : name(std::move(name_in)),
      loaded(std::move(loaded_in)),
      policy(loaded.Policy()),
      load_time_ms(NowMillis()) {}

ModelSource::ModelSource(const server::StoreClient& store, ModelSourceOptions options)
    : store_(store), options_(std::move(options)) {}

ModelSource::~ModelSource() { Shutdown(); }

void ModelSource::OnServingChanged(std::function<void(const ServedModel&)> callback) {
  on_change_ = std::move(callback);
}

void ModelSource::Start() {
  loader_ = std::thread([this] { LoaderLoop(); });
}

void ModelSource::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) return;
    shutdown_ = true;
    if (watch_) watch_->TryCancel();
  }
  shutdown_cv_.notify_all();
  if (loader_.joinable()) loader_.join();
}

std::shared_ptr<const ServedModel> ModelSource::Serving() const {
  std::lock_guard lock(mu_);
  return serving_;
}

StatusOr<std::shared_ptr<const ServedModel>> ModelSource::Load(const std::string& name) const {
  StatusOr<server::StoreClient::DownloadedModel> downloaded = store_.DownloadModel(name);
  if (!downloaded.ok()) return downloaded.status();
  StatusOr<artifact::LoadedModel> loaded = artifact::ParseModelArtifact(downloaded->artifact);
  if (!loaded.ok()) return loaded.status().WithContext(downloaded->model.name());
  StatusOr<WorkspaceSpec> spec = store_.GetWorkspaceSpec(options_.workspace);
  if (!spec.ok()) return spec.status();
  if (!(loaded->spec == *spec)) {
    return Status::FailedPrecondition(downloaded->model.name() + ": made for the " +
                                      loaded->spec.ToString() + " workspace, not " +
                                      options_.workspace + "'s " + spec->ToString());
  }
  loaded->model.set_threads(options_.inference_threads);
  for (training::TrainedNetwork& member : loaded->ensemble) {
    member.model.set_threads(options_.inference_threads);
  }
  auto model = std::make_shared<const ServedModel>(downloaded->model.name(), std::move(*loaded));
  RT_RETURN_IF_ERROR(SelfCheck(*model).WithContext(model->name));
  return std::shared_ptr<const ServedModel>(std::move(model));
}

StatusOr<std::shared_ptr<const ServedModel>> ModelSource::Resolve(const std::string& raw) {
  const std::string name = Normalise(raw);
  {
    std::lock_guard lock(mu_);
    if (name.empty()) {
      if (!serving_) return Status::Unavailable("no model is loaded yet");
      return serving_;
    }
    if (serving_ && serving_->name == name) return serving_;
    for (auto it = cache_.begin(); it != cache_.end(); ++it) {
      if ((*it)->name == name) {
        cache_.splice(cache_.begin(), cache_, it);
        return cache_.front();
      }
    }
  }
  StatusOr<std::shared_ptr<const ServedModel>> model = Load(name);
  if (!model.ok()) return model.status();
  std::lock_guard lock(mu_);
  cache_.push_front(*model);
  while (static_cast<int>(cache_.size()) > options_.cache_size) cache_.pop_back();
  return *model;
}

bool ModelSource::LoadAndServe(const std::string& name) {
  StatusOr<std::shared_ptr<const ServedModel>> model = Load(name);
  if (!model.ok()) {
    spdlog::error("model {} refused: {}{}", name, model.status().ToString(),
                  Serving() ? "; the previous model keeps serving" : "");
    return false;
  }
  {
    std::lock_guard lock(mu_);
    serving_ = *model;
  }
  spdlog::info("serving {} ({})", (*model)->name, (*model)->loaded.model.architecture().ToString());
  if (on_change_) on_change_(**model);
  return true;
}

bool ModelSource::SleepUnlessShutdown(std::chrono::milliseconds d) {
  std::unique_lock lock(mu_);
  return !shutdown_cv_.wait_for(lock, d, [&] { return shutdown_; });
}

void ModelSource::LoaderLoop() {
  std::chrono::milliseconds backoff = options_.retry_min;
  auto next_backoff = [&] { backoff = std::min(backoff * 2, options_.retry_max); };
  if (pinned()) {
    const std::string name = Normalise(options_.pinned);
    while (!LoadAndServe(name)) {
      if (!SleepUnlessShutdown(backoff)) return;
      next_backoff();
    }
    return;
  }
  std::string current;
  while (true) {
    grpc::ClientContext ctx;
    {
      std::lock_guard lock(mu_);
      if (shutdown_) return;
      watch_ = &ctx;
    }
    // A long-lived stream, renewed every 10 minutes so that it too has a deadline.
    store_.Prepare(&ctx, std::chrono::minutes(10));
    v1::WatchProductionModelRequest request;
    request.set_workspace(options_.workspace);
    auto reader = store_.stub().WatchProductionModel(&ctx, request);
    v1::Model model;
    while (reader->Read(&model)) {
      backoff = options_.retry_min;
      if (model.name() == current) continue;
      if (LoadAndServe(model.name())) current = model.name();
    }
    grpc::Status s = reader->Finish();
    {
      std::lock_guard lock(mu_);
      watch_ = nullptr;
      if (shutdown_) return;
    }
    if (s.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) {
      spdlog::warn("watching the production model: {} (retrying in {} ms)", s.error_message(),
                   backoff.count());
      if (!SleepUnlessShutdown(backoff)) return;
      next_backoff();
    }
  }
}

}  // namespace robotteam::predictor
