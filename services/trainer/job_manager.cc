#include "services/trainer/job_manager.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <optional>
#include <random>
#include <set>

#include "core/generate.h"
#include "core/training/evaluation.h"
#include "core/training/holdout.h"
#include "core/training/model_policy.h"
#include "core/training/learned_strategies.h"
#include "core/training/strategy_mixture.h"
#include "core/training/search.h"
#include "core/training/training.h"
#include "services/common/convert.h"
#include "services/common/metrics.h"
#include "services/common/model_artifact.h"
#include "services/trainer/training_config.h"

namespace robotteam::trainer {
namespace {

namespace fs = std::filesystem;
constexpr std::string_view kCollection = "trainingJobs";
constexpr size_t kMaxRequestIdLength = 128;

int64_t NowMillis() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}
void Stamp(google::protobuf::Timestamp* ts) { convert::MillisToTimestamp(NowMillis(), ts); }

bool Ended(v1::TrainingJob::State s) {
  return s == v1::TrainingJob::SUCCEEDED || s == v1::TrainingJob::FAILED ||
         s == v1::TrainingJob::CANCELLED;
}

std::string WorkspaceOf(const v1::DemonstrationFilter& filter) {
  return filter.workspace().empty() ? "workspaces/default" : filter.workspace();
}

}  // namespace

JobManager::JobManager(JobManagerOptions options, const server::StoreClient& store)
    : options_(std::move(options)),
      store_(store),
      jobs_({.dir = fs::path(options_.data_dir) / "jobs",
             .collection = std::string(kCollection),
             .log_extension = ".progress"}) {}

JobManager::~JobManager() { Shutdown(); }

Status JobManager::Start() {
  RT_RETURN_IF_ERROR(jobs_.Open());
  std::lock_guard lock(mu_);
  for (const std::string& name :
       jobs_.Select([](const v1::TrainingJob& j) { return j.state() == v1::TrainingJob::RUNNING; })) {
    jobs_.Update(name, [](v1::TrainingJob& job) {
      const auto& p = job.progress();
      job.set_state(v1::TrainingJob::FAILED);
      job.set_error("interrupted: the trainer stopped unexpectedly while the job ran (round " +
                    std::to_string(p.round()) + ", epoch " + std::to_string(p.epoch()) + " of " +
                    std::to_string(p.epochs()) + "); create it again to retrain");
      Stamp(job.mutable_end_time());
      spdlog::warn("{}: {}", job.name(), job.error());
    });
  }
  // A job's log is its archived file, or else its last record alone.
  for (const std::string& name : jobs_.Select([](const v1::TrainingJob&) { return true; })) {
    const v1::TrainingJob job = jobs_.Get(name).value();
    if (job.has_progress()) (void)jobs_.Append(name, job.progress());  // refused when archived
    if (Ended(job.state())) jobs_.Close(name);
  }
  for (const std::string& name :
       jobs_.Select([](const v1::TrainingJob& j) { return j.state() == v1::TrainingJob::QUEUED; })) {
    queue_.push_back(name);
  }
  DropOldEndedJobs();  // a lowered --max-ended-jobs applies at once
  spdlog::info("training jobs: {} found in {}/jobs, {} queued", jobs_.size(), options_.data_dir,
               queue_.size());
  worker_ = std::thread([this] { WorkerLoop(); });
  return Status::Ok();
}

void JobManager::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) return;
    shutdown_ = true;
  }
  jobs_.Shutdown();
  changed_.notify_all();
  if (worker_.joinable()) worker_.join();
}

StatusOr<v1::TrainingJob> JobManager::Create(const v1::TrainingJob& request) {
  if (request.client_request_id().size() > kMaxRequestIdLength) {
    return Status::InvalidArgument("client_request_id: longer than 128 characters");
  }
  if (auto found = jobs_.FindByRequestId(request.client_request_id())) return *found;
  StatusOr<CandidateSet> candidates = Candidates(request.config());
  if (!candidates.ok()) return candidates.status();
  if (request.test_fraction() < 0 || request.test_fraction() >= 1) {
    return Status::InvalidArgument("test_fraction: " + std::to_string(request.test_fraction()) +
                                   " is not in [0, 1)");
  }
  if (request.self_training_grids_size() > options_.max_self_training_grids) {
    return Status::InvalidArgument(
        "self_training_grids: " + std::to_string(request.self_training_grids_size()) +
        " structures, over the limit of " + std::to_string(options_.max_self_training_grids));
  }
  StatusOr<WorkspaceSpec> spec = store_.GetWorkspaceSpec(WorkspaceOf(request.data_filter()));
  if (!spec.ok()) return spec.status().WithContext("data_filter.workspace");
  for (int i = 0; i < request.self_training_grids_size(); ++i) {
    StatusOr<Structure> s = Structure::ParseValid(*spec, request.self_training_grids(i));
    if (!s.ok()) return s.status().WithContext("self_training_grids[" + std::to_string(i) + "]");
  }
  std::lock_guard lock(mu_);
  if (shutdown_) return Status::Unavailable("the trainer is shutting down");
  if (auto found = jobs_.FindByRequestId(request.client_request_id())) {
    return *found;  // a concurrent retry won the race
  }
  if (static_cast<int>(queue_.size()) >= options_.max_queued_jobs) {
    return Status::ResourceExhausted("the job queue is full: " + std::to_string(queue_.size()) +
                                     " jobs queued (max_queued_jobs " +
                                     std::to_string(options_.max_queued_jobs) + ")");
  }
  v1::TrainingJob job;
  job.set_name(convert::MakeName(kCollection, jobs_.NextId()));
  *job.mutable_data_filter() = request.data_filter();
  *job.mutable_config() = request.config();
  *job.mutable_self_training_grids() = request.self_training_grids();
  job.set_test_fraction(request.test_fraction());
  job.set_promote(request.promote());
  job.set_client_request_id(request.client_request_id());
  job.set_state(v1::TrainingJob::QUEUED);
  Stamp(job.mutable_create_time());
  RT_RETURN_IF_ERROR(jobs_.Insert(job));
  queue_.push_back(job.name());
  spdlog::info("{} queued ({} in the queue)", job.name(), queue_.size());
  changed_.notify_all();
  return job;
}

StatusOr<v1::TrainingJob> JobManager::Get(const std::string& name) const {
  return jobs_.Get(name);
}

std::vector<v1::TrainingJob> JobManager::List(int64_t after, int limit, int64_t* next) const {
  return jobs_.List(after, limit, next);
}

StatusOr<v1::TrainingJob> JobManager::Cancel(const std::string& name) {
  std::lock_guard lock(mu_);
  StatusOr<v1::TrainingJob> job = jobs_.Get(name);
  if (!job.ok() || Ended(job->state())) return job;
  if (running_ == name) running_cancelled_ = true;
  jobs_.Update(name, [&](v1::TrainingJob& j) {
    j.set_state(v1::TrainingJob::CANCELLED);
    j.set_error("cancelled by request");
    Stamp(j.mutable_end_time());
    *job = j;
  });
  jobs_.Close(name);  // its stream ends now; a running job's log moves to its file when it stops
  queue_.erase(std::remove(queue_.begin(), queue_.end(), name), queue_.end());
  spdlog::info("{} cancelled", name);
  DropOldEndedJobs();
  return job;
}

StatusOr<bool> JobManager::WaitForProgress(const std::string& name, size_t from,
                                           std::vector<v1::TrainingProgress>* records,
                                           std::chrono::steady_clock::time_point deadline) const {
  return jobs_.Wait(name, from, records, deadline);
}

bool JobManager::StopRequested() const {
  std::lock_guard lock(mu_);
  return shutdown_ || running_cancelled_;
}

void JobManager::AddProgress(const std::string& name, v1::TrainingProgress progress) {
  std::lock_guard lock(mu_);
  if (running_cancelled_) return;  // ended: its record keeps the progress it had
  progress.set_job(name);
  Stamp(progress.mutable_time());
  (void)jobs_.Append(name, progress);
  jobs_.Update(name, [&](v1::TrainingJob& job) { *job.mutable_progress() = std::move(progress); });
}

void JobManager::WorkerLoop() {
  while (true) {
    std::string name;
    {
      std::unique_lock lock(mu_);
      changed_.wait(lock, [&] { return shutdown_ || !queue_.empty(); });
      if (shutdown_) return;
      name = queue_.front();
      queue_.pop_front();
      StatusOr<v1::TrainingJob> job = jobs_.Get(name);
      if (!job.ok() || job->state() != v1::TrainingJob::QUEUED) continue;
      jobs_.Update(name, [](v1::TrainingJob& j) {
        j.set_state(v1::TrainingJob::RUNNING);
        Stamp(j.mutable_start_time());
      });
      running_ = name;
      running_cancelled_ = false;
    }
    RunJob(name);
    std::lock_guard lock(mu_);
    running_.clear();
    running_cancelled_ = false;
    DropOldEndedJobs();
  }
}

void JobManager::DropOldEndedJobs() {
  const size_t keep = static_cast<size_t>(std::max(options_.max_ended_jobs, 0));
  for (const v1::TrainingJob& job : jobs_.DropOldest(keep, [&](const v1::TrainingJob& j) {
         return Ended(j.state()) && j.name() != running_;
       })) {
    spdlog::info("{} dropped: more than {} ended jobs are kept", job.name(),
                 options_.max_ended_jobs);
  }
}

void JobManager::RunJob(const std::string& name) {
  const v1::TrainingJob job = jobs_.Get(name).value();  // only the worker drops a running job
  spdlog::info("{} started", name);
  Status status = Execute(name, job);

  std::lock_guard lock(mu_);
  if (running_cancelled_) {  // already marked CANCELLED by Cancel
    jobs_.Archive(name);
    return;
  }
  if (shutdown_ && status.code() == StatusCode::kCancelled) {
    // A graceful shutdown: back to the queue, to start over after the restart.
    jobs_.Update(name, [&](v1::TrainingJob& j) {
      spdlog::info("{} re-queued: the trainer is shutting down (it reached round {}, epoch {})",
                   name, j.progress().round(), j.progress().epoch());
      j.set_state(v1::TrainingJob::QUEUED);
      j.clear_start_time();
      j.clear_progress();
    });
    return;
  }
  if (status.ok()) {
    spdlog::info("{} succeeded: {}", name, jobs_.Get(name)->model());  // Execute recorded it
  } else {
    jobs_.Update(name, [&](v1::TrainingJob& j) {
      j.set_state(v1::TrainingJob::FAILED);
      j.set_error(status.ToString());
      Stamp(j.mutable_end_time());
    });
    spdlog::error("{} failed: {}", name, status.ToString());
  }
  jobs_.Archive(name);
}

template <typename Call>
auto JobManager::RetryStore(const std::string& name, std::string_view what, const Call& call)
    -> decltype(call()) {
  const auto give_up = std::chrono::steady_clock::now() +
                       std::chrono::milliseconds(
                           static_cast<int64_t>(options_.store_retry_seconds * 1000));
  auto backoff = std::chrono::milliseconds(200);
  while (true) {
    auto result = call();
    if (result.ok() || !server::IsTransient(result.status())) return result;
    const auto now = std::chrono::steady_clock::now();
    if (now >= give_up) {
      return result.status().WithContext(std::string(what) + ": the store stayed unreachable for " +
                                         std::to_string(static_cast<int>(
                                             options_.store_retry_seconds)) +
                                         " s");
    }
    backoff = std::min(backoff, std::chrono::duration_cast<std::chrono::milliseconds>(
                                    give_up - now + std::chrono::milliseconds(1)));
    spdlog::warn("{}: {}: {}; retrying in {} ms", name, what, result.status().ToString(),
                 backoff.count());
    // Sleep in slices, so that a cancel or a shutdown is not held up by the backoff.
    for (auto slept = std::chrono::milliseconds(0); slept < backoff;
         slept += std::chrono::milliseconds(50)) {
      if (StopRequested()) return Status::Cancelled(std::string(what) + ": stopped");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    backoff = std::min(backoff * 2, std::chrono::milliseconds(2000));
  }
}

namespace {

// A training epoch of candidate `c` as a progress record; its ETA counts the candidates after it
// as taking about as long (the budget may skip some).
v1::TrainingProgress ProgressRecord(const training::EpochReport& r, int c,
                                    const std::vector<training::TrainingOptions>& candidates) {
  v1::TrainingProgress p;
  p.set_phase(r.round == 0 ? v1::TrainingProgress::TRAINING : v1::TrainingProgress::SELF_TRAINING);
  p.set_round(r.round);
  p.set_epoch(r.epoch);
  p.set_epochs(r.epochs);
  p.set_train_loss(r.train_loss);
  p.set_train_top1(r.train_top1);
  p.set_validation_loss(r.validation_loss);
  p.set_validation_top1(r.validation_top1);
  p.set_samples_per_second(r.samples_per_second);
  const training::TrainingOptions& o = candidates[static_cast<size_t>(c)];
  const double per_candidate = r.samples_per_second > 0
                                   ? static_cast<double>(r.examples) * r.epochs *
                                         (o.self_training_rounds + 1) / r.samples_per_second
                                   : 0;
  p.set_eta_seconds(r.eta_seconds +
                    static_cast<double>(candidates.size() - 1 - static_cast<size_t>(c)) *
                        per_candidate);
  p.set_pairs(r.examples);
  p.set_candidate(c);
  return p;
}

// The search's rows for the artifact; a note for each candidate the budget skipped, when no
// structure could be held out for validation, and when the model is an ensemble.
std::vector<v1::SearchResult> SearchTable(const CandidateSet& set,
                                          const training::SearchOutcome& found,
                                          std::vector<std::string>* notes) {
  std::vector<v1::SearchResult> table;
  for (size_t c = 0; c < set.candidates.size(); ++c) {
    const training::SearchRow& r = found.rows[c];
    v1::SearchResult row;
    *row.mutable_config() = ConfigFromOptions(r.options);
    row.set_validation_top1(r.validation_top1);
    row.set_epochs_run(r.epochs_run);
    row.set_chosen(r.chosen);
    table.push_back(row);
    if (r.trained) continue;
    char text[200];
    snprintf(text, sizeof text,
             "candidate %zu (%s) was skipped: its estimated %.0f s would take the search past its "
             "%.0f s budget",
             c, training::NetworkShape(set.candidates[c]).LayersToString().c_str(), r.seconds,
             set.budget_seconds);
    notes->push_back(text);
  }
  if (found.best.validation_groups.empty()) {
    notes->push_back("no structure was held out for validation (the data has too few "
                     "structures): the last epoch was kept and no candidate could be compared");
  }
  if (!found.ensemble.empty()) {
    char text[200];
    snprintf(text, sizeof text,
             "the model is an ensemble: the mean of %zu networks, validation top-1 %.1f %% "
             "against %.1f %% for the best of them alone",
             found.ensemble.size() + 1, 100 * found.validation_top1,
             100 * found.best.best_validation_top1);
    notes->push_back(text);
  }
  return table;
}

// The training demonstrations split by the model's validation structures.
struct ValidationSplit {
  std::vector<Demonstration> fit, validation;
};
ValidationSplit SplitByValidation(const std::vector<int64_t>& validation_groups,
                                  const std::vector<Demonstration>& demos,
                                  const std::vector<int64_t>& groups) {
  const std::set<int64_t> validation(validation_groups.begin(), validation_groups.end());
  ValidationSplit split;
  for (size_t i = 0; i < demos.size(); ++i) {
    (validation.count(groups[i]) ? split.validation : split.fit).push_back(demos[i]);
  }
  return split;
}

// The simple rule the model must beat: fitted on the training demonstrations outside the
// model's validation structures and judged, like the model, on those. Adds a note when the
// model does not beat it there.
StatusOr<training::FittedRule> FitRuleToBeat(const ValidationSplit& split,
                                             double model_validation_top1,
                                             std::vector<std::string>* notes) {
  StatusOr<training::FittedRule> rule = training::FitOrderingRule(split.fit);
  if (!rule.ok()) return rule.status().WithContext("fitting the ordering rules");
  if (split.validation.empty()) return rule;
  StatusOr<training::EvaluationResult> on_validation =
      training::Evaluate(training::OrderingRulePolicy(rule->rule), split.validation);
  if (!on_validation.ok()) return on_validation.status().WithContext("validation");
  if (model_validation_top1 <= on_validation->top_k[0]) {
    char text[300];
    snprintf(text, sizeof text,
             "the model does not beat the best fitted ordering rule on validation: top-1 %.1f %% "
             "against %.1f %% for \"%s\"",
             100 * model_validation_top1, 100 * on_validation->top_k[0],
             rule->rule.Name().c_str());
    notes->push_back(text);
  }
  return rule;
}

// For networks that read the history: the strategy mixture around them, with the learned
// strategies when there are any, when it beats them on the validation structures (with a note
// saying so, and one saying whether the learned strategies were kept). `learned` is emptied
// when the served mixture does not use them.
StatusOr<std::optional<training::StrategyMixture>> MixtureIfBetter(
    const std::vector<training::NetworkPolicy>& networks, const ValidationSplit& split,
    training::StrategyNetworks* learned, double* validation_top1,
    std::vector<std::string>* notes) {
  using Found = std::optional<training::StrategyMixture>;
  if (!networks[0].input().uses_history() || split.validation.empty()) {
    *learned = {};
    return Found();
  }
  const training::EnsemblePolicy mean(networks);
  const std::vector<training::StrategyPolicy> strategies = learned->Policies();
  std::vector<const training::NextActionPolicy*> pointers;
  for (const training::StrategyPolicy& s : strategies) pointers.push_back(&s);
  StatusOr<training::FittedMixture> fit =
      training::FitStrategyMixture(mean, split.validation, pointers);
  if (!fit.ok()) return fit.status().WithContext("fitting the strategy mixture");
  const bool uses_learned = fit->better && fit->mixture.learned_prior > 0;
  if (!learned->empty()) {
    char text[400];
    snprintf(text, sizeof text,
             "%zu learned strategies: the mixture with them validates at top-1 %.1f %% against "
             "%.1f %% without them and %.1f %% for the networks alone; %s",
             learned->strategies.size(), 100 * fit->top1, 100 * fit->without_learned_top1,
             100 * fit->network_top1,
             uses_learned ? "served" : "not served (the mixture did not give them weight or "
                                       "did not beat the networks by a point)");
    notes->push_back(text);
  }
  if (!uses_learned) *learned = {};
  if (!fit->better) return Found();
  char text[300];
  snprintf(text, sizeof text,
           "the model follows the order so far through a mixture of %zu ordering rules%s and its "
           "networks: validation top-1 %.1f %% against %.1f %% for the networks alone",
           fit->mixture.rules.size(), uses_learned ? ", its learned strategies" : "",
           100 * fit->top1, 100 * fit->network_top1);
  notes->push_back(text);
  *validation_top1 = fit->top1;
  return Found(fit->mixture);
}

// A job's data: its replayed demonstrations split, by whole structures drawn with `seed`, into
// training (as examples, each with its structure's group) and unseen test structures; and the
// job's unlabelled grids for self-training. Errors name the grid or the malformed name.
struct JobData {
  std::vector<training::TrainingExample> examples;
  std::vector<Demonstration> train_demos, test_demos;
  std::vector<int64_t> train_groups;  // each training demonstration's structure group
  std::vector<Structure> unlabelled;
  std::set<std::string> test_structures;
};

StatusOr<JobData> SplitJobData(const server::ReplaySet& replay, const v1::TrainingJob& job,
                               uint64_t seed) {
  std::vector<std::string> structures;
  for (const auto& d : replay.demonstrations) structures.push_back(d.structure);
  JobData data;
  RT_ASSIGN_OR_RETURN(data.test_structures,
                      training::DrawTestStructures(structures, job.test_fraction(), seed));
  for (const auto& d : replay.demonstrations) {
    if (data.test_structures.count(d.structure)) {
      data.test_demos.push_back(d.demonstration);
      continue;
    }
    data.train_demos.push_back(d.demonstration);
    StatusOr<int64_t> group = convert::ParseName(d.structure, "structures");
    if (!group.ok()) return Status::DataLoss("StreamReplay: " + group.status().message());
    data.train_groups.push_back(*group);
    for (size_t i = 0; i < d.actions.size(); ++i) {
      data.examples.push_back(
          {.state = d.states[i], .action = d.actions[i], .group = *group,
           .history = std::vector<int>(d.actions.begin(), d.actions.begin() + i),
           .person = d.demonstration.demonstrator});
    }
  }
  for (int i = 0; i < job.self_training_grids_size(); ++i) {
    StatusOr<Structure> s = Structure::ParseValid(replay.spec, job.self_training_grids(i));
    if (!s.ok()) return s.status().WithContext("self_training_grids[" + std::to_string(i) + "]");
    data.unlabelled.push_back(std::move(*s));
  }
  return data;
}

// The model's registry entry: its workspace, job, architecture and the evaluation's summary
// (the artifact keeps the per-structure figures too).
v1::Model RegistryEntry(const std::string& name, const v1::TrainingJob& job,
                        const v1::EvaluationMetrics& metrics,
                        const training::TrainingOutcome& best) {
  v1::Model meta;
  meta.set_workspace(WorkspaceOf(job.data_filter()));
  meta.set_training_job(name);
  *meta.mutable_metrics() = metrics;
  meta.mutable_metrics()->clear_per_structure();
  artifact::ArchitectureToProto(best.model.architecture(), best.input,
                                meta.mutable_architecture());
  return meta;
}

}  // namespace

Status JobManager::Execute(const std::string& name, v1::TrainingJob job) {
  auto stop = [&] { return StopRequested(); };
  v1::TrainingProgress loading;
  loading.set_phase(v1::TrainingProgress::LOADING);
  AddProgress(name, loading);

  StatusOr<server::ReplaySet> replay = RetryStore(
      name, "loading", [&] { return store_.ReadReplay(job.data_filter(), stop); });
  if (!replay.ok()) return replay.status();
  if (replay->demonstrations.empty()) {
    return Status::FailedPrecondition("data_filter selects no demonstrations in the store");
  }
  const WorkspaceSpec& spec = replay->spec;
  StatusOr<CandidateSet> candidate_set = Candidates(job.config());
  if (!candidate_set.ok()) return candidate_set.status();
  const std::vector<training::TrainingOptions>& candidates = candidate_set->candidates;

  StatusOr<JobData> data = SplitJobData(*replay, job, candidates[0].seed);
  if (!data.ok()) return data.status();
  for (const auto& s : data->test_structures) job.add_test_structures(s);
  const std::vector<training::TrainingExample>& examples = data->examples;
  const std::vector<Demonstration>& train_demos = data->train_demos;
  const std::vector<Demonstration>& test_demos = data->test_demos;
  spdlog::info("{}: {} demonstrations ({} of them of the {} structures held out for testing), {} "
               "pairs", name, replay->demonstrations.size(), test_demos.size(),
               data->test_structures.size(), examples.size());

  // Train the candidates (within the budget); keep the best by validation top-1.
  StatusOr<training::SearchOutcome> found = training::Search(
      spec, examples, data->unlabelled, candidates,
      {.budget_seconds = candidate_set->budget_seconds, .ensemble = candidate_set->is_default},
      [&](int c, const training::EpochReport& r) {
        AddProgress(name, ProgressRecord(r, c, candidates));
        return !stop();
      });
  if (!found.ok()) return found.status();
  if (stop()) return Status::Cancelled("training cancelled");
  training::TrainingOutcome& best = found->best;
  const int best_index = found->best_index;
  std::vector<std::string> notes;
  const std::vector<v1::SearchResult> search = SearchTable(*candidate_set, *found, &notes);
  std::vector<training::TrainedNetwork> ensemble;
  for (training::TrainingOutcome& m : found->ensemble) {
    ensemble.push_back({.model = std::move(m.model), .input = std::move(m.input)});
  }
  std::vector<training::NetworkPolicy> networks;
  networks.emplace_back(best.model, best.input);
  for (const training::TrainedNetwork& m : ensemble) networks.emplace_back(m.model, m.input);
  const ValidationSplit split =
      SplitByValidation(best.validation_groups, train_demos, data->train_groups);
  double validation_top1 = found->validation_top1;
  training::StrategyNetworks learned;
  if (candidate_set->learned_strategies > 0 && best.input.uses_history() &&
      !best.input.uses_person() && !split.validation.empty()) {
    training::TrainingOptions network = found->rows[static_cast<size_t>(best_index)].options;
    StatusOr<training::LearnedStrategies> em = training::LearnStrategies(
        spec, split.fit, network, best.model.flat_parameters(),
        {.strategies = candidate_set->learned_strategies, .seed = network.seed},
        [&](int, const training::EpochReport&) { return !stop(); });
    if (!em.ok()) return em.status().WithContext("learning strategies");
    learned = std::move(*em).TakeNetworks();
  } else if (candidate_set->learned_strategies > 0) {
    notes.push_back("learned strategies not tried: they need a model that reads the history, "
                    "without a person embedding, and validation structures");
  }
  RT_ASSIGN_OR_RETURN(std::optional<training::StrategyMixture> mixture,
                      MixtureIfBetter(networks, split, &learned, &validation_top1, &notes));
  StatusOr<training::FittedRule> rule = FitRuleToBeat(split, validation_top1, &notes);
  if (!rule.ok()) return rule.status();
  for (const std::string& n : notes) spdlog::warn("{}: {}", name, n);

  v1::TrainingProgress evaluating;
  evaluating.set_phase(v1::TrainingProgress::EVALUATING);
  AddProgress(name, evaluating);
  const std::vector<Demonstration>& eval_set = test_demos.empty() ? train_demos : test_demos;
  const training::ModelPolicy policy(std::move(networks), mixture, learned.Policies());
  StatusOr<training::EvaluationWithBaselines> result =
      training::EvaluateWithBaselines(policy, eval_set, rule->rule);
  if (!result.ok()) return result.status().WithContext("evaluation");
  v1::EvaluationMetrics metrics;
  artifact::EvaluationToProto(*result, &metrics);
  if (stop()) return Status::Cancelled("training cancelled");

  v1::TrainingProgress publishing;
  publishing.set_phase(v1::TrainingProgress::PUBLISHING);
  AddProgress(name, publishing);
  v1::ModelPayload payload;
  v1::TrainingConfig effective =
      ConfigFromOptions(found->rows[static_cast<size_t>(best_index)].options);
  effective.set_learned_strategies(candidate_set->learned_strategies);
  *payload.mutable_config() = effective;
  payload.set_training_job(name);
  Stamp(payload.mutable_create_time());
  *payload.mutable_metrics() = metrics;
  for (auto& row : search) *payload.add_search() = row;
  StatusOr<std::string> bytes =
      artifact::SerializeModelArtifact(best.model, spec, payload, best.input, ensemble, mixture,
                                       learned);
  if (!bytes.ok()) return bytes.status();
  const v1::Model meta = RegistryEntry(name, job, metrics, best);
  const v1::EvaluationMetrics& summary = meta.metrics();
  StatusOr<v1::Model> stored = RetryStore(
      name, "publishing", [&] { return store_.UploadModel(*bytes, meta, job.promote()); });
  if (!stored.ok()) return stored.status();

  v1::TrainingProgress done;
  done.set_phase(v1::TrainingProgress::DONE);
  done.set_pairs(static_cast<int64_t>(examples.size()) + best.self_training_pairs);
  done.set_job(name);
  Stamp(done.mutable_time());
  // The record before its log closes, so a progress stream never sees the job ended without
  // its DONE record, nor ended before the job's result is there.
  std::lock_guard lock(mu_);
  (void)jobs_.Append(name, done);  // refused when Cancel closed the log meanwhile
  jobs_.Update(name, [&](v1::TrainingJob& j) {
    if (!running_cancelled_) j.set_state(v1::TrainingJob::SUCCEEDED);
    j.set_model(stored->name());
    *j.mutable_metrics() = summary;
    *j.mutable_test_structures() = job.test_structures();
    for (const std::string& n : notes) j.add_notes(n);
    *j.mutable_progress() = done;
    Stamp(j.mutable_end_time());
  });
  jobs_.Archive(name);  // nothing more is added: the job has ended
  return Status::Ok();
}

}  // namespace robotteam::trainer
