// The Trainer service through real gRPC channels, against a real store on a SQLite file.
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <thread>

#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/common/files.h"
#include "services/common/model_artifact.h"
#include "services/common/store_client.h"
#include "services/trainer/job_manager.h"
#include "services/trainer/trainer_service.h"
#include "tests/services/service_fixtures.h"
#include "tests/services/trainer_fixture.h"

namespace robotteam {
namespace {

using ::testing::HasSubstr;
namespace v1 = robotteam::v1;

using testing::TinyConfig;
using testing::TrainerServer;

class TrainerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    data_ = store_.SubmitSynthetic(
        {.structures = 12, .test_structures = 4, .demonstrators = 4, .demos_per_structure = 2});
  }
  testing::StoreServer store_;
  testing::TempDir dir_;
  synth::SynthDataset data_;
};

TEST_F(TrainerTest, JobTrainsPublishesAndPromotesWithProgressToTheEnd) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig();
  job.set_test_fraction(0.25);
  job.set_promote(true);
  for (const auto& s : data_.test_structures) job.add_self_training_grids(s.structure.ToText());
  job.mutable_config()->set_self_training_rounds(1);
  v1::TrainingJob created;
  ASSERT_TRUE(trainer.Create(job, &created).ok());
  EXPECT_EQ(created.state(), v1::TrainingJob::QUEUED);

  std::vector<v1::TrainingProgress> records = trainer.Follow(created.name());
  ASSERT_FALSE(records.empty());
  EXPECT_EQ(records.back().phase(), v1::TrainingProgress::DONE);
  int epochs = 0, self_training_epochs = 0;
  for (const auto& r : records) {
    if (r.phase() == v1::TrainingProgress::TRAINING) ++epochs;
    if (r.phase() == v1::TrainingProgress::SELF_TRAINING) ++self_training_epochs;
  }
  EXPECT_EQ(epochs, 3);
  EXPECT_EQ(self_training_epochs, 3);

  v1::TrainingJob done = trainer.Get(created.name());
  ASSERT_EQ(done.state(), v1::TrainingJob::SUCCEEDED) << done.error();
  // The ended job's records have moved to their file, every one of them.
  auto kept = server::ReadRecords<v1::TrainingProgress>(dir_.File("jobs/1.progress"));
  ASSERT_TRUE(kept.ok()) << kept.status().ToString();
  ASSERT_EQ(kept->size(), records.size());
  for (size_t i = 0; i < records.size(); ++i) {
    EXPECT_EQ((*kept)[i].SerializeAsString(), records[i].SerializeAsString()) << i;
  }
  EXPECT_EQ(done.test_structures_size(), 3);  // a quarter of 12
  EXPECT_EQ(done.metrics().top_k_accuracy_size(), 5);
  EXPECT_GT(done.metrics().states(), 0);
  EXPECT_TRUE(done.metrics().reference().contains("row_major_top1"));

  // In the registry, with its metrics, in production; the artifact loads.
  server::StoreClient client({.address = store_.address(), .max_message_bytes = 64 << 20});
  auto downloaded = client.DownloadModel("models/production");
  ASSERT_TRUE(downloaded.ok()) << downloaded.status().ToString();
  EXPECT_EQ(downloaded->model.name(), done.model());
  EXPECT_EQ(downloaded->model.training_job(), created.name());
  EXPECT_EQ(downloaded->model.metrics().states(), done.metrics().states());
  auto loaded = artifact::ParseModelArtifact(downloaded->artifact);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(loaded->metadata.config().epochs(), 3);
  EXPECT_EQ(loaded->metadata.training_job(), created.name());
}

// A config that names no network searches the default candidates (explicit epochs and seed
// laid over each), keeps the best, fits the simple rules and says what the user should know.
TEST_F(TrainerTest, ADefaultConfigSearchesTheDefaultCandidatesAndFitsTheRules) {
  TrainerServer trainer(store_.address(), dir_.path());
  for (double budget : {0.0, 1e-6}) {
    v1::TrainingJob job;
    job.mutable_config()->set_epochs(2);
    job.mutable_config()->set_seed(7);
    job.mutable_config()->set_threads(1);
    job.mutable_config()->set_search_budget_seconds(budget);
    job.set_test_fraction(0.25);
    v1::TrainingJob created;
    ASSERT_TRUE(trainer.Create(job, &created).ok());
    trainer.Follow(created.name());
    v1::TrainingJob done = trainer.Get(created.name());
    ASSERT_EQ(done.state(), v1::TrainingJob::SUCCEEDED) << done.error();
    EXPECT_FALSE(done.metrics().best_rule().empty());
    EXPECT_TRUE(done.metrics().reference().contains("best_rule_top1"));
    EXPECT_TRUE(done.metrics().reference().contains("best_rule_demonstrations_all_correct"));
    EXPECT_GT(done.metrics().demonstrations(), 0);

    server::StoreClient client({.address = store_.address(), .max_message_bytes = 64 << 20});
    auto downloaded = client.DownloadModel(done.model());
    ASSERT_TRUE(downloaded.ok()) << downloaded.status().ToString();
    auto loaded = artifact::ParseModelArtifact(downloaded->artifact);
    ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
    ASSERT_EQ(loaded->metadata.search_size(), 4);
    for (int c = 0; c < 4; ++c) {
      const v1::SearchResult& row = loaded->metadata.search(c);
      EXPECT_EQ(row.config().epochs(), 2);
      EXPECT_EQ(row.config().architecture().head(), v1::HEAD_PER_CELL);
      // Each candidate its own seed, every one held out on the first one's structures.
      EXPECT_EQ(row.config().seed(), 7u + static_cast<uint64_t>(c));
      EXPECT_EQ(row.config().split_seed(), 7u);
    }
    // Served: the best network alone, or the ensemble of every trained one, as the notes say.
    int chosen = 0;
    for (const v1::SearchResult& row : loaded->metadata.search()) chosen += row.chosen() ? 1 : 0;
    bool ensemble_note = false;
    for (const std::string& n : done.notes()) {
      ensemble_note = ensemble_note || n.find("the model is an ensemble: the mean of") == 0;
    }
    EXPECT_EQ(chosen, 1 + static_cast<int>(loaded->ensemble.size()));
    EXPECT_EQ(ensemble_note, !loaded->ensemble.empty());
    EXPECT_EQ(loaded->model.architecture().head, nn::Head::kPerCell);
    EXPECT_EQ(loaded->metadata.metrics().best_rule(), done.metrics().best_rule());
    bool skipped_note = false;
    for (const std::string& n : done.notes()) {
      skipped_note = skipped_note || n.find("candidate 1 (") != std::string::npos;
    }
    if (budget > 0) {
      // The first candidate always runs; the second would pass the budget.
      EXPECT_TRUE(loaded->metadata.search(0).chosen());
      EXPECT_EQ(loaded->metadata.search(1).epochs_run(), 0);
      EXPECT_TRUE(skipped_note) << "notes: " << done.notes_size();
      EXPECT_TRUE(loaded->ensemble.empty());
    } else {
      EXPECT_GT(loaded->metadata.search(1).epochs_run(), 0);
      EXPECT_FALSE(skipped_note);
    }
  }
}

TEST_F(TrainerTest, BadConfigAndBadSelfTrainingGridAreRefusedNamingTheField) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig();
  job.mutable_config()->set_epochs(-2);
  v1::TrainingJob out;
  grpc::Status s = trainer.Create(job, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config.epochs: -2"));

  *job.mutable_config() = TinyConfig();
  job.mutable_config()->add_search()->mutable_architecture()->set_dropout(1.5);
  s = trainer.Create(job, &out);
  EXPECT_THAT(s.error_message(), HasSubstr("config.search[0].architecture.dropout"));

  *job.mutable_config() = TinyConfig();
  job.mutable_config()->mutable_architecture()->set_head(static_cast<v1::ModelHead>(9));
  s = trainer.Create(job, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(),
              HasSubstr("config.architecture.head: 9 is not a known kind of network head"));

  *job.mutable_config() = TinyConfig();
  job.mutable_config()->set_search_budget_seconds(-1);
  s = trainer.Create(job, &out);
  EXPECT_THAT(s.error_message(), HasSubstr("config.search_budget_seconds: -1 is negative"));

  *job.mutable_config() = TinyConfig();
  job.add_self_training_grids("xxxxx/...../.....");
  job.add_self_training_grids(".x.../...../.....|x..../...../.....");  // floats
  s = trainer.Create(job, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("self_training_grids[1]"));

  job.clear_self_training_grids();
  job.set_test_fraction(1.0);
  s = trainer.Create(job, &out);
  EXPECT_THAT(s.error_message(), HasSubstr("test_fraction"));

  // The embedding's rows come from the data, never from the config.
  job.set_test_fraction(0);
  job.mutable_config()->mutable_architecture()->set_demonstrator_embedding_dim(4);
  job.mutable_config()->mutable_architecture()->add_demonstrators("p01");
  s = trainer.Create(job, &out);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config.architecture.demonstrators: set by the trainer"));
}

// Asked to learn strategies, the trainer tries them in a history model's mixture and says in
// the notes whether they were served, which is what the artifact holds; a count out of range is
// refused naming the field.
TEST_F(TrainerTest, LearnedStrategiesAreTriedAndTheNotesSayWhetherTheyAreServed) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig();
  job.mutable_config()->mutable_architecture()->set_input_encoding(v1::STATE_AND_HISTORY);
  job.mutable_config()->set_learned_strategies(1);
  v1::TrainingJob created;
  grpc::Status s = trainer.Create(job, &created);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("config.learned_strategies: 1 is not 0 or in 2..16"));

  job.mutable_config()->set_learned_strategies(2);
  ASSERT_TRUE(trainer.Create(job, &created).ok());
  trainer.Follow(created.name());
  v1::TrainingJob done = trainer.Get(created.name());
  ASSERT_EQ(done.state(), v1::TrainingJob::SUCCEEDED) << done.error();
  bool tried = false, served = false;
  for (const std::string& n : done.notes()) {
    if (n.find("2 learned strategies: the mixture with them validates at top-1") == 0) {
      tried = true;
      served = n.find("; served") != std::string::npos;
    }
  }
  EXPECT_TRUE(tried);
  server::StoreClient client({.address = store_.address(), .max_message_bytes = 64 << 20});
  auto downloaded = client.DownloadModel(done.model());
  ASSERT_TRUE(downloaded.ok());
  auto loaded = artifact::ParseModelArtifact(downloaded->artifact);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(served, !loaded->learned.empty());
  EXPECT_EQ(loaded->metadata.config().learned_strategies(), 2);
}

// End to end: the trainer trains a history-aware, personalised model from the store; the
// artifact says what it needs (and carries the strategy mixture when the notes say it beat the
// networks); the predictor serves it, refusing a request without the order.
TEST_F(TrainerTest, AHistoryAwarePersonalisedModelIsTrainedAndServed) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig();
  job.mutable_config()->mutable_architecture()->set_input_encoding(v1::STATE_AND_HISTORY);
  job.mutable_config()->mutable_architecture()->set_demonstrator_embedding_dim(3);
  job.set_promote(true);
  v1::TrainingJob created;
  ASSERT_TRUE(trainer.Create(job, &created).ok());
  trainer.Follow(created.name());
  v1::TrainingJob done = trainer.Get(created.name());
  ASSERT_EQ(done.state(), v1::TrainingJob::SUCCEEDED) << done.error();

  server::StoreClient client({.address = store_.address(), .max_message_bytes = 64 << 20});
  auto downloaded = client.DownloadModel(done.model());
  ASSERT_TRUE(downloaded.ok());
  auto loaded = artifact::ParseModelArtifact(downloaded->artifact);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_TRUE(loaded->input.uses_history());
  EXPECT_EQ(loaded->input.embedding_dim, 3);
  EXPECT_EQ(loaded->input.demonstrators.size(), 4u);  // the four synthetic people
  EXPECT_EQ(loaded->metadata.architecture().input_encoding(), v1::STATE_AND_HISTORY);
  EXPECT_EQ(downloaded->model.architecture().demonstrators_size(), 4);
  bool mixture_note = false;
  for (const std::string& n : done.notes()) {
    mixture_note = mixture_note ||
                   n.find("the model follows the order so far through a mixture of 96") == 0;
  }
  EXPECT_EQ(mixture_note, loaded->mixture.has_value());

  testing::PredictorServer predictor(store_.address());
  ASSERT_TRUE(predictor.WaitForModel(done.model()));
  const std::string grid = data_.test_structures[0].structure.ToText();
  const std::string person = loaded->input.demonstrators[1];

  v1::PredictNextRequest request;
  request.set_grid(grid);
  request.set_built_grid(grid);
  {
    grpc::ClientContext ctx;
    v1::PredictNextResponse response;
    grpc::Status s = predictor.stub().PredictNext(&ctx, request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(s.error_message(), HasSubstr("is history-aware; give the order as actions_so_far"));
  }
  v1::PlanRequest plan_request;
  plan_request.set_grid(grid);
  plan_request.mutable_selector()->set_demonstrator(person);
  grpc::ClientContext plan_ctx;
  v1::PlanResponse plan;
  ASSERT_TRUE(predictor.stub().Plan(&plan_ctx, plan_request, &plan).ok());
  EXPECT_EQ(plan.plan().steps_size(), data_.test_structures[0].structure.block_count());

  // The person's plan scored as that person: each step was their first choice.
  v1::ScorePlanRequest score_request;
  score_request.set_grid(grid);
  for (const auto& step : plan.plan().steps()) *score_request.add_actions() = step.action();
  score_request.mutable_selector()->set_demonstrator(person);
  grpc::ClientContext score_ctx;
  v1::ScorePlanResponse score;
  ASSERT_TRUE(predictor.stub().ScorePlan(&score_ctx, score_request, &score).ok());
  EXPECT_DOUBLE_EQ(score.top1_fraction(), 1.0);

  // The order so far is accepted; an unknown person falls back to the unknown row.
  request.clear_built_grid();
  *request.add_actions_so_far() = plan.plan().steps(0).action();
  for (const std::string& who : {person, std::string("nobody")}) {
    request.mutable_selector()->set_demonstrator(who);
    grpc::ClientContext ctx;
    v1::PredictNextResponse response;
    ASSERT_TRUE(predictor.stub().PredictNext(&ctx, request, &response).ok()) << who;
    EXPECT_FALSE(response.actions().empty());
  }
}

TEST_F(TrainerTest, ClientRequestIdMakesARetryIdempotent) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig(1);
  job.set_client_request_id("retry-1");
  v1::TrainingJob first, second;
  ASSERT_TRUE(trainer.Create(job, &first).ok());
  ASSERT_TRUE(trainer.Create(job, &second).ok());
  EXPECT_EQ(first.name(), second.name());
  trainer.Follow(first.name());
  grpc::ClientContext ctx;
  v1::ListTrainingJobsResponse list;
  ASSERT_TRUE(trainer.stub().ListTrainingJobs(&ctx, {}, &list).ok());
  EXPECT_EQ(list.jobs_size(), 1);
}

TEST_F(TrainerTest, FullQueueIsResourceExhaustedNamingTheLimit) {
  TrainerServer trainer(store_.address(), dir_.path(), /*max_queued=*/1);
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig(200);  // keeps the worker busy
  v1::TrainingJob running, queued, refused;
  ASSERT_TRUE(trainer.Create(job, &running).ok());
  // Wait until the worker has taken the first job off the queue.
  for (int i = 0; i < 500 && trainer.Get(running.name()).state() == v1::TrainingJob::QUEUED; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(trainer.Create(job, &queued).ok());
  grpc::Status s = trainer.Create(job, &refused);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(s.error_message(), HasSubstr("max_queued_jobs 1"));
  for (const auto* j : {&queued, &running}) {
    grpc::ClientContext ctx;
    v1::CancelTrainingJobRequest request;
    request.set_name(j->name());
    v1::TrainingJob out;
    ASSERT_TRUE(trainer.stub().CancelTrainingJob(&ctx, request, &out).ok());
    EXPECT_EQ(out.state(), v1::TrainingJob::CANCELLED);
  }
}

TEST_F(TrainerTest, CancelAnswersAtOnceAndPublishesNothing) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig(500);
  v1::TrainingJob created;
  ASSERT_TRUE(trainer.Create(job, &created).ok());
  // Wait for the first epoch.
  grpc::ClientContext stream_ctx;
  v1::StreamTrainingProgressRequest request;
  request.set_name(created.name());
  auto reader = trainer.stub().StreamTrainingProgress(&stream_ctx, request);
  v1::TrainingProgress p;
  while (reader->Read(&p) && p.phase() != v1::TrainingProgress::TRAINING) {
  }
  ASSERT_EQ(p.phase(), v1::TrainingProgress::TRAINING);

  grpc::ClientContext ctx;
  v1::CancelTrainingJobRequest cancel;
  cancel.set_name(created.name());
  v1::TrainingJob out;
  ASSERT_TRUE(trainer.stub().CancelTrainingJob(&ctx, cancel, &out).ok());
  EXPECT_EQ(out.state(), v1::TrainingJob::CANCELLED);
  while (reader->Read(&p)) {
  }
  EXPECT_TRUE(reader->Finish().ok());
  // Cancelling again returns the ended job unchanged.
  grpc::ClientContext again;
  ASSERT_TRUE(trainer.stub().CancelTrainingJob(&again, cancel, &out).ok());
  EXPECT_EQ(out.state(), v1::TrainingJob::CANCELLED);
  EXPECT_TRUE(out.model().empty());
  EXPECT_TRUE(store_.store().ListModels("default", {}).value().items.empty());
}

TEST_F(TrainerTest, UnknownJobIsNotFoundAndBadNameInvalid) {
  TrainerServer trainer(store_.address(), dir_.path());
  grpc::ClientContext ctx;
  v1::GetTrainingJobRequest request;
  request.set_name("trainingJobs/99");
  v1::TrainingJob out;
  EXPECT_EQ(trainer.stub().GetTrainingJob(&ctx, request, &out).error_code(),
            grpc::StatusCode::NOT_FOUND);
  grpc::ClientContext ctx2;
  request.set_name("jobs/1");
  EXPECT_EQ(trainer.stub().GetTrainingJob(&ctx2, request, &out).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(TrainerTest, GracefulShutdownRequeuesTheRunningJobAndARestartFinishesIt) {
  std::string name;
  {
    TrainerServer trainer(store_.address(), dir_.path());
    v1::TrainingJob job;
    *job.mutable_config() = TinyConfig(40);
    v1::TrainingJob created;
    ASSERT_TRUE(trainer.Create(job, &created).ok());
    name = created.name();
    for (int i = 0; i < 1000 && trainer.Get(name).progress().epoch() < 1; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_EQ(trainer.Get(name).state(), v1::TrainingJob::RUNNING);
  }  // SIGTERM-like: the host shuts down, the job manager re-queues
  TrainerServer restarted(store_.address(), dir_.path());
  restarted.Follow(name);
  v1::TrainingJob done = restarted.Get(name);
  EXPECT_EQ(done.state(), v1::TrainingJob::SUCCEEDED) << done.error();
  EXPECT_FALSE(done.model().empty());
}

TEST_F(TrainerTest, AnEndedJobsProgressIsServedFromItsFileAcrossARestart) {
  std::string name;
  {
    TrainerServer trainer(store_.address(), dir_.path());
    v1::TrainingJob job, created;
    *job.mutable_config() = TinyConfig(2);
    ASSERT_TRUE(trainer.Create(job, &created).ok());
    name = created.name();
    trainer.Follow(name);
    ASSERT_EQ(trainer.Get(name).state(), v1::TrainingJob::SUCCEEDED);
  }
  TrainerServer restarted(store_.address(), dir_.path());
  // A stream of an ended job sends its every record, read back from the file: the whole
  // curve (two epochs), ending with DONE.
  std::vector<v1::TrainingProgress> records = restarted.Follow(name);
  ASSERT_GE(records.size(), 3u);
  EXPECT_EQ(records.back().phase(), v1::TrainingProgress::DONE);
  EXPECT_EQ(std::count_if(records.begin(), records.end(),
                          [](const v1::TrainingProgress& p) {
                            return p.phase() == v1::TrainingProgress::TRAINING;
                          }),
            2);

  // A damaged file: the stream fails naming it.
  const std::string file = dir_.File("jobs/1.progress");
  std::filesystem::resize_file(file, std::filesystem::file_size(file) - 3);
  grpc::ClientContext ctx;
  v1::StreamTrainingProgressRequest request;
  request.set_name(name);
  auto reader = restarted.stub().StreamTrainingProgress(&ctx, request);
  v1::TrainingProgress p;
  EXPECT_FALSE(reader->Read(&p));
  grpc::Status s = reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_THAT(s.error_message(), HasSubstr(file));
}

TEST_F(TrainerTest, OnlyTheNewestEndedJobsAreKeptAndTheirFilesGoWithThem) {
  server::StoreClient store({.address = store_.address(), .max_message_bytes = 64 << 20});
  trainer::JobManager jobs({.data_dir = dir_.path(), .max_ended_jobs = 2}, store);
  ASSERT_TRUE(jobs.Start().ok());
  auto run = [&](const std::string& key) {
    v1::TrainingJob request;
    *request.mutable_config() = TinyConfig(1);
    request.set_client_request_id(key);
    StatusOr<v1::TrainingJob> created = jobs.Create(request);
    EXPECT_TRUE(created.ok()) << created.status().ToString();
    std::vector<v1::TrainingProgress> records;
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    for (size_t seen = 0; std::chrono::steady_clock::now() < give_up;) {
      StatusOr<bool> more = jobs.WaitForProgress(created->name(), seen, &records, give_up);
      EXPECT_TRUE(more.ok()) << more.status().ToString();
      seen += records.size();
      if (!more.ok() || !*more) break;
    }
    return created->name();
  };
  const std::string first = run("a"), second = run("b");
  EXPECT_TRUE(std::filesystem::exists(dir_.File("jobs/1.binpb")));
  const std::string third = run("c");
  // The worker drops jobs/1 when it has finished the third job; wait for that.
  for (int i = 0; i < 500 && jobs.Get(first).ok(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(jobs.Get(first).status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("jobs/1.binpb")));
  EXPECT_FALSE(std::filesystem::exists(dir_.File("jobs/1.progress")));
  EXPECT_TRUE(jobs.Get(second).ok());
  EXPECT_EQ(jobs.Get(third)->state(), v1::TrainingJob::SUCCEEDED);
  int64_t next = 0;
  EXPECT_EQ(jobs.List(0, 10, &next).size(), 2u);
  // Its request id is free again: a new job, not the dropped one.
  v1::TrainingJob again;
  *again.mutable_config() = TinyConfig(1);
  again.set_client_request_id("a");
  StatusOr<v1::TrainingJob> created = jobs.Create(again);
  ASSERT_TRUE(created.ok());
  EXPECT_EQ(created->name(), "trainingJobs/4");
  jobs.Shutdown();

  // A restart with a lower limit applies it at once.
  trainer::JobManager fewer({.data_dir = dir_.path(), .max_ended_jobs = 1}, store);
  ASSERT_TRUE(fewer.Start().ok());
  EXPECT_EQ(fewer.Get(second).status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(fewer.Get(third).ok());
}

TEST_F(TrainerTest, AJobFoundRunningAfterACrashIsFailedWithTheReason) {
  std::filesystem::create_directories(dir_.File("jobs"));
  v1::TrainingJob record;
  record.set_name("trainingJobs/4");
  record.set_state(v1::TrainingJob::RUNNING);
  record.mutable_progress()->set_epoch(7);
  record.mutable_progress()->set_epochs(30);
  {
    std::ofstream out(dir_.File("jobs/4.binpb"), std::ios::binary);
    out << record.SerializeAsString();
  }
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job = trainer.Get("trainingJobs/4");
  EXPECT_EQ(job.state(), v1::TrainingJob::FAILED);
  EXPECT_THAT(job.error(), HasSubstr("interrupted"));
  EXPECT_THAT(job.error(), HasSubstr("epoch 7 of 30"));
  // New jobs continue the numbering.
  v1::TrainingJob created, request;
  *request.mutable_config() = TinyConfig(1);
  ASSERT_TRUE(trainer.Create(request, &created).ok());
  EXPECT_EQ(created.name(), "trainingJobs/5");
  trainer.Follow(created.name());
}

TEST_F(TrainerTest, ACorruptJobRecordStopsTheStartNamingTheFile) {
  std::filesystem::create_directories(dir_.File("jobs"));
  std::ofstream(dir_.File("jobs/1.binpb")) << "\xff\xff not a record";
  server::StoreClient store({.address = store_.address()});
  trainer::JobManager jobs({.data_dir = dir_.path()}, store);
  Status s = jobs.Start();
  EXPECT_EQ(s.code(), StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("jobs/1.binpb"));
}

TEST_F(TrainerTest, EvaluateModelOnInlineDemonstrationsAndNamesABadStep) {
  TrainerServer trainer(store_.address(), dir_.path());
  v1::TrainingJob job;
  *job.mutable_config() = TinyConfig(2);
  v1::TrainingJob created;
  ASSERT_TRUE(trainer.Create(job, &created).ok());
  trainer.Follow(created.name());
  const std::string model = trainer.Get(created.name()).model();
  ASSERT_FALSE(model.empty());

  v1::EvaluateModelRequest request;
  request.set_model(model);
  request.set_include_reference(true);
  for (const Demonstration& d : data_.test) {
    v1::Demonstration proto;
    convert::DemonstrationToProto(d, &proto);
    auto* e = request.add_demonstrations();
    e->set_grid(proto.grid());
    *e->mutable_actions() = proto.actions();
  }
  {
    grpc::ClientContext ctx;
    v1::EvaluateModelResponse response;
    ASSERT_TRUE(trainer.stub().EvaluateModel(&ctx, request, &response).ok());
    EXPECT_EQ(response.model(), model);
    EXPECT_EQ(response.metrics().structures(), 4);
    EXPECT_EQ(response.metrics().rollout_complete_masked(), 4);
    EXPECT_TRUE(response.metrics().reference().contains("uniform_valid_top1"));
  }
  // The second demonstration's third action is moved onto a cell nobody needs.
  request.mutable_demonstrations(1)->mutable_actions(2)->set_level(2);
  grpc::ClientContext ctx;
  v1::EvaluateModelResponse response;
  grpc::Status s = trainer.stub().EvaluateModel(&ctx, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("demonstrations[1]"));
  EXPECT_THAT(s.error_message(), HasSubstr("step 3"));
}

}  // namespace
}  // namespace robotteam
