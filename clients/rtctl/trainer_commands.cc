// rtctl's commands over the trainer: train (with live progress) and jobs.
#include <nlohmann/json.hpp>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <map>

#include "clients/common/pictures.h"
#include "clients/rtctl/rtctl.h"
#include "core/training/search.h"
#include "services/common/server.h"
#include "services/trainer/training_config.h"

namespace robotteam::rtctl {
namespace {

struct TrainFlags {
  int epochs = 0;
  int batch = 0;
  uint64_t seed = 1;
  int self_training_rounds = 0;
  double test_fraction = 0;
  double learning_rate = 0;
  double dropout = 0;
  int patience = 0;
  double weight_decay = 0;
  bool masked_loss = false;
  bool paper = false;
  std::string network;  // "", "paper" or "per-cell"
  double budget = 0;
  std::string encoding = "state";  // or "history"
  int embedding_dim = 0;
  int learned_strategies = 0;
  std::string unlabelled;
  std::string request_id;
  std::string curve;
  bool wait = false;
  bool promote = false;
  std::vector<std::string> demonstrators;
};

// Self-training structures: one grid per line, or interchange JSONL (each record's "grid").
StatusOr<std::vector<std::string>> ReadGrids(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::InvalidArgument("cannot read " + path);
  std::vector<std::string> grids;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty() || line[0] == '#') continue;
    if (line[0] != '{') {
      grids.push_back(line);
      continue;
    }
    nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded() || !j.contains("grid") || !j["grid"].is_string()) {
      return Status::InvalidArgument(path + ": line " + std::to_string(n) +
                                     ": not JSON with a \"grid\" string");
    }
    grids.push_back(j["grid"].get<std::string>());
  }
  return grids;
}

void PrintJob(const v1::TrainingJob& job) {
  printf("%s  %s", job.name().c_str(), v1::TrainingJob::State_Name(job.state()).c_str());
  if (!job.model().empty()) printf("  model %s", job.model().c_str());
  if (!job.error().empty()) printf("  (%s)", job.error().c_str());
  printf("\n");
  const auto& m = job.metrics();
  if (m.top_k_accuracy_size() == 5) {
    printf("  %s: %lld states of %d structures; top-1..5", job.test_structures_size() > 0
                                                              ? "unseen test structures"
                                                              : "training data",
           static_cast<long long>(m.states()), m.structures());
    for (double a : m.top_k_accuracy()) printf(" %.1f%%", 100 * a);
    printf("; %d all right, %d over 75%%; roll-outs complete %d masked, %d unmasked\n",
           m.structures_all_correct(), m.structures_over_75(), m.rollout_complete_masked(),
           m.rollout_complete_unmasked());
    printf("  demonstrations entirely right: %d of %d\n", m.demonstrations_all_correct(),
           m.demonstrations());
    if (!m.best_rule().empty()) printf("  best fitted rule: %s\n", m.best_rule().c_str());
    const std::map<std::string, double> references(m.reference().begin(), m.reference().end());
    for (const auto& [name, value] : references) {
      if (name.ends_with("_top1")) {
        printf("  %s %.1f%%\n", name.c_str(), 100 * value);
      } else {
        printf("  %s %.0f\n", name.c_str(), value);
      }
    }
  }
  for (const std::string& note : job.notes()) printf("  note: %s\n", note.c_str());
}

// Follows a job's progress stream to its end, drawing it; returns the records seen.
Result Follow(const Client& client, const std::string& name, int rounds,
              std::vector<v1::TrainingProgress>* records) {
  grpc::ClientContext ctx;
  v1::StreamTrainingProgressRequest request;
  request.set_name(name);
  auto reader =
      client.OpenStream(&v1::Trainer::Stub::StreamTrainingProgress, &ctx, request, 24 * 3600);
  Progress progress("train " + name, 1);
  v1::TrainingProgress p;
  while (reader->Read(&p)) {
    records->push_back(p);
    char text[200];
    double fraction = 0;
    if (p.phase() == v1::TrainingProgress::TRAINING ||
        p.phase() == v1::TrainingProgress::SELF_TRAINING) {
      fraction = (p.round() * p.epochs() + p.epoch()) /
                 static_cast<double>(std::max(1, (rounds + 1) * p.epochs()));
      snprintf(text, sizeof text,
               "round %d epoch %d/%d  loss %.3f  train %.1f%%  val %.1f%%  %.0f samples/s  "
               "ETA %.0fs",
               p.round(), p.epoch(), p.epochs(), p.train_loss(), 100 * p.train_top1(),
               100 * p.validation_top1(), p.samples_per_second(), p.eta_seconds());
    } else {
      fraction = p.phase() == v1::TrainingProgress::DONE ? 1.0
                 : p.phase() == v1::TrainingProgress::LOADING ? 0.0 : 0.99;
      snprintf(text, sizeof text, "%s", v1::TrainingProgress::Phase_Name(p.phase()).c_str());
    }
    progress.Bar(fraction, text);
  }
  progress.Done();
  grpc::Status s = reader->Finish();
  if (!s.ok()) return Fail(s, "progress of " + name);
  return std::nullopt;
}

Result Train(const Client& client, const TrainFlags& f) {
  v1::CreateTrainingJobRequest request;
  v1::TrainingJob* job = request.mutable_job();
  v1::TrainingConfig* config = job->mutable_config();
  config->set_epochs(f.epochs);
  config->set_batch_size(f.batch);
  config->set_seed(f.seed);
  config->set_self_training_rounds(f.self_training_rounds);
  config->set_learning_rate(f.learning_rate);
  config->set_early_stopping_patience(f.patience);
  config->mutable_architecture()->set_dropout(static_cast<float>(f.dropout));
  config->set_weight_decay(f.weight_decay);
  config->set_masked_loss(f.masked_loss);
  config->mutable_architecture()->set_input_encoding(f.encoding == "history" ? v1::STATE_AND_HISTORY
                                                                             : v1::STATE_ONLY);
  config->mutable_architecture()->set_demonstrator_embedding_dim(f.embedding_dim);
  config->set_learned_strategies(f.learned_strategies);
  config->set_search_budget_seconds(f.budget);
  // Naming the network opts out of the default search.
  if (f.paper || f.network == "paper") {
    v1::ModelArchitecture* a = config->mutable_architecture();
    a->set_head(v1::HEAD_DENSE);
    a->add_conv_channels(32);
    a->add_conv_channels(64);
    a->add_dense_units(256);
  } else if (f.network == "per-cell") {
    // The default search's first candidate alone, with the flags given laid over it.
    const training::TrainingOptions candidate = training::DefaultCandidates(
        f.encoding == "history" ? training::InputEncoding::kStateAndHistory
                                : training::InputEncoding::kStateOnly,
        f.embedding_dim)[0];
    v1::TrainingConfig given = *config;
    *config = trainer::ConfigFromOptions(candidate);
    config->set_threads(0);  // all cores, as the search trains it (the options' own is 1)
    given.clear_architecture();
    config->MergeFrom(given);  // proto3 merges only the fields the flags set (non-zero)
    v1::ModelArchitecture* a = config->mutable_architecture();
    if (f.dropout > 0) a->set_dropout(static_cast<float>(f.dropout));
  }
  job->set_test_fraction(f.test_fraction);
  job->set_promote(f.promote);
  job->set_client_request_id(f.request_id);
  for (const auto& d : f.demonstrators) job->mutable_data_filter()->add_demonstrators(d);
  if (!f.unlabelled.empty()) {
    StatusOr<std::vector<std::string>> grids = ReadGrids(f.unlabelled);
    if (!grids.ok()) return Fail(grids.status(), "--unlabelled");
    for (auto& g : *grids) job->add_self_training_grids(g);
  }
  v1::TrainingJob created;
  if (Result r = client.Call(&v1::Trainer::Stub::CreateTrainingJob, request, &created,
                             "create training job", 60)) {
    return r;
  }
  if (!f.wait) {
    if (!PrintedAsJson(client, created)) {
      printf("%s queued (follow it with: rtctl jobs watch %s)\n", created.name().c_str(),
             created.name().c_str());
    }
    return std::nullopt;
  }
  std::vector<v1::TrainingProgress> records;
  if (Result r = Follow(client, created.name(), f.self_training_rounds, &records)) return r;
  v1::GetTrainingJobRequest get;
  get.set_name(created.name());
  v1::TrainingJob done;
  if (Result r = client.Call(&v1::Trainer::Stub::GetTrainingJob, get, &done, created.name())) {
    return r;
  }
  if (!f.curve.empty()) {
    std::vector<pictures::CurvePoint> points;
    for (const auto& p : records) {
      if (p.phase() != v1::TrainingProgress::TRAINING &&
          p.phase() != v1::TrainingProgress::SELF_TRAINING) {
        continue;
      }
      points.push_back({.epoch = static_cast<double>(p.round() * p.epochs() + p.epoch()),
                        .train_loss = p.train_loss(), .validation_loss = p.validation_loss(),
                        .train_top1 = p.train_top1(), .validation_top1 = p.validation_top1()});
    }
    if (Status w = pictures::WriteTrainingCurvePng(points, f.curve); !w.ok()) {
      return Fail(w, "--curve");
    }
    fprintf(stderr, "training curve written to %s\n", f.curve.c_str());
  }
  if (!PrintedAsJson(client, done)) PrintJob(done);
  if (done.state() != v1::TrainingJob::SUCCEEDED) {
    return Failure{kFailed, done.name() + " " + v1::TrainingJob::State_Name(done.state()) +
                                (done.error().empty() ? "" : ": " + done.error())};
  }
  return std::nullopt;
}

Result ListJobs(const Client& client) {
  v1::ListTrainingJobsRequest request;
  request.set_page_size(100);
  v1::ListTrainingJobsResponse response;
  if (Result r = client.Call(&v1::Trainer::Stub::ListTrainingJobs, request, &response,
                             "list training jobs")) {
    return r;
  }
  if (PrintedAsJson(client, response)) return std::nullopt;
  for (const auto& job : response.jobs()) PrintJob(job);
  return std::nullopt;
}

Result GetJob(const Client& client, const std::string& name, bool cancel) {
  v1::TrainingJob job;
  Result failed;
  if (cancel) {
    v1::CancelTrainingJobRequest request;
    request.set_name(name);
    failed = client.Call(&v1::Trainer::Stub::CancelTrainingJob, request, &job, name);
  } else {
    v1::GetTrainingJobRequest request;
    request.set_name(name);
    failed = client.Call(&v1::Trainer::Stub::GetTrainingJob, request, &job, name);
  }
  if (failed) return failed;
  if (!PrintedAsJson(client, job)) PrintJob(job);
  return std::nullopt;
}

std::string JobName(const std::string& id) {
  return id.rfind("trainingJobs/", 0) == 0 ? id : "trainingJobs/" + id;
}

}  // namespace

void AddTrainerCommands(CLI::App& app, Runner& run) {
  TrainFlags& f = run.KeepFlags<TrainFlags>();
  auto* train = app.add_subcommand("train", "Train a model on what the store holds (Algorithm 2)");
  train->add_option("--epochs", f.epochs,
                    "Epochs per round, for every candidate (default: each candidate's own; 30 "
                    "with --paper)");
  train->add_option("--batch", f.batch, "Minibatch size, for every candidate (default 64)");
  train->add_flag("--paper", f.paper,
                  "The paper's network (conv 32-64, dense 256 over all actions) trained as the "
                  "paper says, instead of searching the default candidates");
  train->add_option("--network", f.network,
                    "Train one network instead of searching the default candidates: paper (the "
                    "same as --paper) or per-cell (the search's first candidate: conv 32-32-32 "
                    "with global context, per-cell 32, cell features, valid actions only)")
      ->check(CLI::IsMember({"paper", "per-cell"}));
  train->add_option("--budget", f.budget,
                    "Seconds the default search may take; a candidate that would pass it is "
                    "skipped (default 120)")
      ->check(CLI::NonNegativeNumber);
  train->add_option("--seed", f.seed, "Seed of every random choice")->capture_default_str();
  train->add_option("--unlabelled", f.unlabelled,
                    "Structures for self-training: one grid per line, or JSONL with \"grid\"")
      ->check(CLI::ExistingFile);
  train->add_option("--self-training-rounds", f.self_training_rounds, "Rounds k' (default 0)");
  train->add_option("--test-fraction", f.test_fraction,
                    "Hold out this fraction of structures as unseen test structures")
      ->check(CLI::Range(0.0, 0.99));
  train->add_option("--learning-rate", f.learning_rate,
                    "Adam's step size (default: each candidate's own; 1e-3 with --paper)");
  train->add_option("--dropout", f.dropout, "Dropout after hidden dense layers")
      ->check(CLI::Range(0.0, 0.99));
  train->add_option("--patience", f.patience, "Stop after this many epochs without improvement");
  train->add_option("--weight-decay", f.weight_decay, "Decoupled weight decay (default 0)");
  train->add_flag("--masked-loss", f.masked_loss,
                  "Train over the valid actions only, as the model is served (generalises far "
                  "better; the paper trains over all actions)");
  train->add_option("--input", f.encoding, "What the network sees: state (the paper's) or history")
      ->check(CLI::IsMember({"state", "history"}))
      ->capture_default_str();
  train->add_option("--person-embedding", f.embedding_dim,
                    "Learn a per-demonstrator embedding of this size (0: none)")
      ->check(CLI::Range(0, 256));
  train->add_option("--learned-strategies", f.learned_strategies,
                    "With --input history: also learn this many strategies from the "
                    "demonstrations (2..16) and serve them only when they validate better "
                    "(0: none)");
  train->add_option("--demonstrator", f.demonstrators, "Train only on these people's data");
  train->add_option("--request-id", f.request_id, "Makes a retried train command idempotent");
  train->add_option("--curve", f.curve, "With --wait: write the training curve to this PNG");
  train->add_flag("--wait", f.wait, "Follow the job to its end; exit non-zero if it failed");
  train->add_flag("--promote", f.promote, "Make the model production when the job succeeds");
  run.Bind(train, [&run, &f] { return Train(run.client, f); });

  std::string& job_name = run.KeepFlags<std::string>();
  auto* jobs = app.add_subcommand("jobs", "Training jobs");
  jobs->require_subcommand(1);
  run.Bind(jobs->add_subcommand("list", "List training jobs, newest first"),
           [&run] { return ListJobs(run.client); });
  auto* get = jobs->add_subcommand("get", "Show a training job");
  get->add_option("job", job_name, "trainingJobs/{id} or {id}")->required();
  run.Bind(get, [&run, &job_name] { return GetJob(run.client, JobName(job_name), false); });
  auto* cancel = jobs->add_subcommand("cancel", "Cancel a training job (answers at once)");
  cancel->add_option("job", job_name, "trainingJobs/{id} or {id}")->required();
  run.Bind(cancel, [&run, &job_name] { return GetJob(run.client, JobName(job_name), true); });
  auto* watch = jobs->add_subcommand("watch", "Follow a training job's progress to its end");
  watch->add_option("job", job_name, "trainingJobs/{id} or {id}")->required();
  run.Bind(watch, [&run, &job_name] {
    std::vector<v1::TrainingProgress> records;
    if (Result r = Follow(run.client, JobName(job_name), 0, &records)) return r;
    return GetJob(run.client, JobName(job_name), false);
  });
}

}  // namespace robotteam::rtctl
