// Where the predictor's models come from: the store's production model, followed through
// WatchProductionModel and swapped in without downtime, or a version pinned by flag; plus
// versions pinned per request, loaded on demand and cached.
//
//   ModelSource models(store, {.workspace = "workspaces/default"});
//   models.OnServingChanged([&](const ServedModel& m) { host.SetServing(..., true); });
//   models.Start();                                   // returns at once; loads in the background
//   std::shared_ptr<const ServedModel> m = models.Serving();   // null until one has loaded
//
// Swapping: a request takes a shared_ptr to the model it runs on, so requests in flight finish
// on the old model while new ones get the new one. A model serves only after it parsed, matched
// the workspace and passed a self-check (a masked plan of a test structure builds it, every
// probability finite); a corrupt or mismatched one is refused with an error logged and the old
// one keeps serving.
//
// Thread-safe: every method may be called from any thread.
#pragma once

#include <algorithm>
#include <condition_variable>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "core/status.h"
#include "core/training/policy.h"
#include "services/common/model_artifact.h"
#include "services/common/store_client.h"

namespace robotteam::predictor {

// A loaded model and the policy over it; immutable once built.
struct ServedModel {
  ServedModel(std::string name, artifact::LoadedModel loaded);
  ServedModel(const ServedModel&) = delete;
  ServedModel& operator=(const ServedModel&) = delete;

  const std::string name;  // "models/7"
  const artifact::LoadedModel loaded;
  const training::ModelPolicy policy;  // the whole model: its networks and any mixture
  const int64_t load_time_ms;
};

struct ModelSourceOptions {
  std::string workspace = "workspaces/default";
  // "models/7" (or "7") pins the serving model; promotions are then ignored.
  std::string pinned;
  // Models pinned per request kept loaded at most (least recently used dropped first).
  int cache_size = 4;
  // Threads each loaded network may spread a large batch over (BatchPredictNext of more than 64
  // states) when no other request is using them: the machine's cores by default.
  int inference_threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  // Reconnection backoff for the watch stream.
  std::chrono::milliseconds retry_min{200};
  std::chrono::milliseconds retry_max{5000};
};

class ModelSource {
 public:
  ModelSource(const server::StoreClient& store, ModelSourceOptions options);
  ~ModelSource();  // Shutdown()

  // Called (on the loader thread) each time a model starts serving. Before Start.
  void OnServingChanged(std::function<void(const ServedModel&)> callback);
  // Starts the loader thread: loads the pinned version, or follows the production model.
  void Start();
  void Shutdown();

  // The serving model, or null while none has loaded.
  std::shared_ptr<const ServedModel> Serving() const;
  bool pinned() const { return !options_.pinned.empty(); }
  // "" gives the serving model (UNAVAILABLE while none); "models/7" a cached or freshly
  // downloaded version (NOT_FOUND, or the artifact's error if it is refused).
  [[nodiscard]] StatusOr<std::shared_ptr<const ServedModel>> Resolve(const std::string& name);

  // Downloads, checks and returns a model without serving it. The errors say why it was
  // refused: the store's, the artifact's (DATA_LOSS, FAILED_PRECONDITION, INVALID_ARGUMENT),
  // FAILED_PRECONDITION for another workspace or a failed self-check.
  [[nodiscard]] StatusOr<std::shared_ptr<const ServedModel>> Load(const std::string& name) const;

 private:
  void LoaderLoop();
  // Loads `name` and serves it; logs and keeps the old model on failure.
  bool LoadAndServe(const std::string& name);
  bool SleepUnlessShutdown(std::chrono::milliseconds d);

  const server::StoreClient& store_;
  const ModelSourceOptions options_;
  std::function<void(const ServedModel&)> on_change_;
  mutable std::mutex mu_;
  std::condition_variable shutdown_cv_;
  std::shared_ptr<const ServedModel> serving_;
  std::list<std::shared_ptr<const ServedModel>> cache_;  // most recently used first
  grpc::ClientContext* watch_ = nullptr;                 // the open watch, to cancel it
  bool shutdown_ = false;
  std::thread loader_;
};

}  // namespace robotteam::predictor
