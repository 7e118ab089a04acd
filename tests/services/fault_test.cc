// Issue 9, item 5: faults across services, with the real service binaries as child processes
// where a process must die (the store restarted during training, the predictor during builds,
// SIGTERM during each long operation, a full disk under the store), and in-process services where
// the test must see inside (a client that disconnects mid-stream).
#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/mount.h>
#include <sched.h>

#include <atomic>
#include <filesystem>
#include <mutex>
#include <set>
#include <thread>

#include "core/synth/dataset.h"
#include "robotteam/v1/gateway.grpc.pb.h"
#include "robotteam/v1/trainer.grpc.pb.h"
#include "services/gateway/gateway_service.h"
#include "services/gateway/team_control.h"
#include "tests/services/service_fixtures.h"
#include "tests/services/trainer_fixture.h"
#include "storage/sqlite_store.h"
#include "tests/util/service_process.h"
#include "tests/util/store_util.h"

namespace robotteam {
namespace {

using ::testing::AnyOf;
using ::testing::HasSubstr;
namespace v1 = robotteam::v1;
using testing::OwnChannel;
using testing::ServiceProcess;
using Clock = std::chrono::steady_clock;

template <typename F>
bool Eventually(F condition, std::chrono::milliseconds timeout = std::chrono::seconds(5)) {
  const auto give_up = Clock::now() + timeout;
  while (Clock::now() < give_up) {
    if (condition()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return condition();
}

void Deadline(grpc::ClientContext* ctx, std::chrono::milliseconds d = std::chrono::seconds(10)) {
  ctx->set_deadline(std::chrono::system_clock::now() + d);
}

v1::SubmitDemonstrationRequest RandomSubmit(std::mt19937_64& rng, const std::string& request_id) {
  return testing::RandomSubmission(rng, 0.5, "fault", request_id);
}

// Submits a small synthetic data set to the store at `address`.
void SubmitData(const std::string& address, int structures) {
  synth::SynthDataset data = synth::GenerateDataset(
      WorkspaceSpec::Default(),
      {.structures = structures, .test_structures = 0, .demonstrators = 4, .demos_per_structure = 2});
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(address));
  for (const Demonstration& d : data.train) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::SubmitDemonstrationRequest request;
    convert::DemonstrationToProto(d, request.mutable_demonstration());
    v1::Demonstration out;
    ASSERT_TRUE(stub->SubmitDemonstration(&ctx, request, &out).ok());
  }
}

// The store's models, by listing them (all workspaces use "default" here).
std::vector<v1::Model> Models(const std::string& address) {
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(address));
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::ListModelsRequest request;
  request.set_workspace("workspaces/default");
  request.set_page_size(1000);
  v1::ListModelsResponse out;
  grpc::Status s = stub->ListModels(&ctx, request, &out);
  EXPECT_TRUE(s.ok()) << s.error_message();
  return {out.models().begin(), out.models().end()};
}

void ExpectIntact(const std::string& db) {
  auto store = storage::SqliteStore::Open(db);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  Status integrity = (*store)->IntegrityCheck();
  EXPECT_TRUE(integrity.ok()) << integrity.ToString();
}

class FaultTest : public ::testing::Test {
 protected:
  ServiceProcess Store(const std::string& db, std::vector<std::string> extra = {}) {
    return ServiceProcess(DEMOSTORE_BINARY, StoreArgs(db, extra), dir_.File("store.log"));
  }
  // A trainer on `store` that retries an unreachable store for `store_retry_seconds`.
  ServiceProcess Trainer(const std::string& store, int store_retry_seconds) {
    return ServiceProcess(TRAINER_BINARY,
                          {"--store", store, "--data-dir", dir_.File("trainer"), "--store-retry",
                           std::to_string(store_retry_seconds)},
                          dir_.File("trainer.log"));
  }
  static std::vector<std::string> StoreArgs(const std::string& db,
                                            const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"--db", db, "--shutdown-grace", "5"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  v1::TrainingJob GetJob(v1::Trainer::Stub& stub, const std::string& name) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::GetTrainingJobRequest request;
    request.set_name(name);
    v1::TrainingJob job;
    grpc::Status s = stub.GetTrainingJob(&ctx, request, &job);
    EXPECT_TRUE(s.ok()) << s.error_message();
    return job;
  }
  static bool Ended(const v1::TrainingJob& job) {
    return job.state() == v1::TrainingJob::SUCCEEDED || job.state() == v1::TrainingJob::FAILED ||
           job.state() == v1::TrainingJob::CANCELLED;
  }
  // Creates a job long enough to be caught in TRAINING and waits until it trains.
  std::string StartTraining(v1::Trainer::Stub& stub, int epochs) {
    v1::CreateTrainingJobRequest request;
    *request.mutable_job()->mutable_config() = testing::TinyConfig(epochs);
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::TrainingJob job;
    grpc::Status s = stub.CreateTrainingJob(&ctx, request, &job);
    EXPECT_TRUE(s.ok()) << s.error_message();
    EXPECT_TRUE(Eventually(
        [&] {
          v1::TrainingJob j = GetJob(stub, job.name());
          return j.progress().phase() == v1::TrainingProgress::TRAINING && j.progress().epoch() >= 2;
        },
        std::chrono::seconds(20)))
        << GetJob(stub, job.name()).DebugString();
    return job.name();
  }

  testing::TempDir dir_;
};

// ---- The store restarted during training.

TEST_F(FaultTest, StoreRestartedDuringTrainingTheJobRetriesAndPublishesOnce) {
  const std::string db = dir_.File("store.db");
  ServiceProcess store = Store(db);
  ASSERT_TRUE(store.Start());
  SubmitData(store.address(), 10);
  ServiceProcess trainer = Trainer(store.address(), 30);
  ASSERT_TRUE(trainer.Start());
  auto stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
  const std::string job = StartTraining(*stub, 150);

  store.Signal(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ASSERT_TRUE(store.Start()) << "the store did not restart on port " << store.port();
  ASSERT_TRUE(Eventually([&] { return Ended(GetJob(*stub, job)); }, std::chrono::seconds(40)));
  const v1::TrainingJob ended = GetJob(*stub, job);
  EXPECT_EQ(ended.state(), v1::TrainingJob::SUCCEEDED) << ended.error();
  std::vector<v1::Model> models = Models(store.address());
  ASSERT_EQ(models.size(), 1u);
  EXPECT_EQ(models[0].training_job(), job);
  EXPECT_EQ(models[0].name(), ended.model());
  trainer.Signal(SIGTERM);
  store.Signal(SIGTERM);
  ExpectIntact(db);
}

TEST_F(FaultTest, StoreGoneForGoodFailsTheJobNamingTheStoreAndStoresNothing) {
  const std::string db = dir_.File("store.db");
  ServiceProcess store = Store(db);
  ASSERT_TRUE(store.Start());
  SubmitData(store.address(), 10);
  ServiceProcess trainer = Trainer(store.address(), 2);
  ASSERT_TRUE(trainer.Start());
  auto stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
  const std::string job = StartTraining(*stub, 60);

  store.Signal(SIGKILL);
  ASSERT_TRUE(Eventually([&] { return Ended(GetJob(*stub, job)); }, std::chrono::seconds(40)));
  const v1::TrainingJob ended = GetJob(*stub, job);
  EXPECT_EQ(ended.state(), v1::TrainingJob::FAILED);
  EXPECT_THAT(ended.error(), HasSubstr("UNAVAILABLE"));
  EXPECT_THAT(ended.error(), HasSubstr("demonstration store " + store.address()));
  EXPECT_THAT(ended.error(), HasSubstr("publishing: the store stayed unreachable for 2 s"));
  EXPECT_TRUE(ended.model().empty());

  ASSERT_TRUE(store.Start());
  EXPECT_TRUE(Models(store.address()).empty()) << "a model of the failed job was stored";
  store.Signal(SIGTERM);
  ExpectIntact(db);
}

// ---- The predictor restarted during builds.

class PredictorFaultTest : public FaultTest {
 protected:
  void SetUp() override {
    store_ = std::make_unique<ServiceProcess>(DEMOSTORE_BINARY, StoreArgs(dir_.File("store.db")),
                                              dir_.File("store.log"));
    ASSERT_TRUE(store_->Start());
    data_ = synth::GenerateDataset(WorkspaceSpec::Default(),
                                   {.structures = 12, .test_structures = 4, .demonstrators = 4,
                                    .demos_per_structure = 2});
    server::StoreClient client({.address = store_->address(), .max_message_bytes = 64 << 20});
    model_ = testing::TrainAndUpload(client, data_.train, testing::SmallNetwork(), true);
    ASSERT_FALSE(model_.empty());
    predictor_ = std::make_unique<ServiceProcess>(
        PREDICTOR_BINARY, std::vector<std::string>{"--store", store_->address()},
        dir_.File("predictor.log"));
    ASSERT_TRUE(predictor_->Start());
    ASSERT_TRUE(WaitForModel());
    gateway_ = std::make_unique<ServiceProcess>(
        GATEWAY_BINARY,
        std::vector<std::string>{"--store", store_->address(), "--predictor",
                                 predictor_->address(), "--data-dir", dir_.File("gateway"),
                                 "--camera", "none", "--speed", "30", "--shutdown-grace", "3"},
        dir_.File("gateway.log"));
    ASSERT_TRUE(gateway_->Start());
    gateway_stub_ = v1::RobotGateway::NewStub(OwnChannel(gateway_->address()));
    // A small buildable structure: a row of three cubes.
    grid_ = "xxx../...../.....";
  }

  // Waits until the predictor serves the model (it loads it after it starts).
  bool WaitForModel() {
    auto stub = v1::Predictor::NewStub(OwnChannel(predictor_->address()));
    return Eventually(
        [&] {
          grpc::ClientContext ctx;
          Deadline(&ctx);
          v1::ServingModel out;
          return stub->GetServingModel(&ctx, {}, &out).ok() && out.model() == model_;
        },
        std::chrono::seconds(20));
  }
  grpc::Status Build(v1::Job* job) {
    grpc::ClientContext ctx;
    Deadline(&ctx, std::chrono::seconds(20));
    v1::BuildRequest request;
    request.set_grid(grid_);
    return gateway_stub_->Build(&ctx, request, job);
  }
  v1::TeamStatus TeamState() {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::TeamStatus out;
    EXPECT_TRUE(gateway_stub_->GetStatus(&ctx, {}, &out).ok());
    return out;
  }
  v1::Job GetJob(const std::string& name) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::GetJobRequest request;
    request.set_name(name);
    v1::Job job;
    EXPECT_TRUE(gateway_stub_->GetJob(&ctx, request, &job).ok());
    return job;
  }
  void Reset() {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::TeamStatus out;
    ASSERT_TRUE(gateway_stub_->ResetWorkspace(&ctx, {}, &out).ok());
  }
  static bool JobEnded(const v1::Job& job) {
    return job.state() != v1::Job::RUNNING && job.state() != v1::Job::PAUSED &&
           job.state() != v1::Job::STATE_UNSPECIFIED;
  }

  std::unique_ptr<ServiceProcess> store_, predictor_, gateway_;
  std::unique_ptr<v1::RobotGateway::Stub> gateway_stub_;
  synth::SynthDataset data_;
  std::string model_, grid_;
};

TEST_F(PredictorFaultTest, PredictorDownFailsTheBuildCleanlyAndARestartIsPickedUpWithinTheRetry) {
  // Killed while a build runs: the plan is already in the gateway, so the build goes on.
  v1::Job running;
  ASSERT_TRUE(Build(&running).ok());
  predictor_->Signal(SIGKILL);
  ASSERT_TRUE(Eventually([&] { return JobEnded(GetJob(running.name())); }, std::chrono::seconds(30)));
  EXPECT_EQ(GetJob(running.name()).state(), v1::Job::SUCCEEDED);
  Reset();

  // Down at the next build: it fails naming the predictor, and nothing moves.
  const v1::TeamStatus before = TeamState();
  v1::Job refused;
  grpc::Status s = Build(&refused);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_THAT(s.error_message(), HasSubstr("predictor: Plan at " + predictor_->address()));
  const v1::TeamStatus after = TeamState();
  EXPECT_TRUE(after.active_job().empty());
  EXPECT_EQ(after.construction_grid(), before.construction_grid());
  for (int r = 0; r < after.robots_size(); ++r) {
    EXPECT_EQ(after.robots(r).pose().SerializeAsString(), before.robots(r).pose().SerializeAsString());
  }

  // Back while a build waits for it: the gateway's retry finds it within the deadline. (The
  // build waits on another thread: a child's parent-death signal follows the thread that
  // started it, so the predictor is restarted from this one.)
  v1::Job retried;
  grpc::Status again;
  std::thread build([&] { again = Build(&retried); });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_TRUE(predictor_->Start());
  build.join();
  EXPECT_TRUE(again.ok()) << again.error_message() << "\npredictor log:\n" << predictor_->Log()
                          << "\ngateway log:\n" << gateway_->Log();
  if (again.ok()) {
    EXPECT_TRUE(Eventually([&] { return JobEnded(GetJob(retried.name())); }, std::chrono::seconds(30)));
    EXPECT_EQ(GetJob(retried.name()).state(), v1::Job::SUCCEEDED);
  }
}

// ---- SIGTERM during each long operation.

TEST_F(PredictorFaultTest, SigtermDuringABuildCancelsItEndsItsStreamAndExitsCleanly) {
  v1::Job job;
  ASSERT_TRUE(Build(&job).ok());
  grpc::ClientContext ctx;
  Deadline(&ctx, std::chrono::seconds(20));
  v1::StreamJobEventsRequest request;
  request.set_name(job.name());
  auto reader = gateway_stub_->StreamJobEvents(&ctx, request);
  v1::JobEvent event;
  ASSERT_TRUE(reader->Read(&event));
  gateway_->Send(SIGTERM);
  v1::Job::State last_state = v1::Job::STATE_UNSPECIFIED;
  while (reader->Read(&event)) {
    if (event.kind_case() == v1::JobEvent::kJobState) last_state = event.job_state();
  }
  grpc::Status end = reader->Finish();
  EXPECT_THAT(end.error_code(), AnyOf(grpc::StatusCode::OK, grpc::StatusCode::UNAVAILABLE))
      << end.error_message();
  EXPECT_EQ(last_state, v1::Job::CANCELLED) << "the stream did not see the build marked";
  const int status = gateway_->Wait(std::chrono::seconds(10));
  ASSERT_TRUE(WIFEXITED(status)) << "the gateway did not stop within its grace";
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_THAT(gateway_->Log(), HasSubstr("received SIGTERM"));
}

TEST_F(FaultTest, SigtermDuringTrainingRequeuesTheJobAndARestartFinishesIt) {
  ServiceProcess store = Store(dir_.File("store.db"));
  ASSERT_TRUE(store.Start());
  SubmitData(store.address(), 10);
  std::vector<std::string> args = {"--store", store.address(), "--data-dir", dir_.File("trainer"),
                                   "--shutdown-grace", "5"};
  ServiceProcess trainer(TRAINER_BINARY, args, dir_.File("trainer.log"));
  ASSERT_TRUE(trainer.Start());
  auto stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
  const std::string job = StartTraining(*stub, 150);
  const int status = trainer.Signal(SIGTERM);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_THAT(trainer.Log(), HasSubstr(job + " re-queued"));

  ASSERT_TRUE(trainer.Start());
  stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
  ASSERT_TRUE(Eventually([&] { return Ended(GetJob(*stub, job)); }, std::chrono::seconds(40)));
  EXPECT_EQ(GetJob(*stub, job).state(), v1::TrainingJob::SUCCEEDED);
  EXPECT_EQ(Models(store.address()).size(), 1u);
}

// Submits from `writers` threads until `stop`; records what each acknowledged, and every code a
// failed submit returned.
struct Writers {
  Writers(const std::string& address, int writers, const std::string& tag) {
    auto channel = OwnChannel(address);
    for (int w = 0; w < writers; ++w) {
      threads.emplace_back([this, channel, w, tag] {
        auto stub = v1::DemonstrationStore::NewStub(channel);
        std::mt19937_64 rng(1000 + w);
        for (int i = 0; !stop; ++i) {
          v1::SubmitDemonstrationRequest r =
              RandomSubmit(rng, tag + "-" + std::to_string(w) + "-" + std::to_string(i));
          grpc::ClientContext ctx;
          Deadline(&ctx, std::chrono::seconds(5));
          v1::Demonstration out;
          grpc::Status s = stub->SubmitDemonstration(&ctx, r, &out);
          std::lock_guard lock(mu);
          if (s.ok()) {
            acknowledged[out.name()] = r.client_request_id();
          } else {
            failures[s.error_code()] = s.error_message();
            if (stop_on_failure) return;
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
          }
        }
      });
    }
  }
  void Stop() {
    stop = true;
    for (auto& t : threads) t.join();
    threads.clear();
  }
  ~Writers() { Stop(); }
  size_t Acknowledged() {
    std::lock_guard lock(mu);
    return acknowledged.size();
  }
  std::atomic<bool> stop{false};
  bool stop_on_failure = false;
  std::mutex mu;
  std::map<std::string, std::string> acknowledged;  // name -> client_request_id
  std::map<grpc::StatusCode, std::string> failures;
  std::vector<std::thread> threads;
};

// Every acknowledged demonstration is there once (by name and by idempotency key).
void ExpectAllPresentOnce(const std::string& address, const std::map<std::string, std::string>& acked) {
  testing::StoreCensus census;
  grpc::Status s = testing::TakeCensus(address, &census);
  ASSERT_TRUE(s.ok()) << s.error_message();
  const testing::CensusVerdict verdict = census.Check(acked);
  EXPECT_EQ(verdict.missing, 0) << verdict.first_problem;
  EXPECT_EQ(verdict.not_once, 0) << verdict.first_problem;
}

TEST_F(FaultTest, SigtermDuringWritesDrainsThemAndEveryAcknowledgedWriteIsThere) {
  const std::string db = dir_.File("store.db");
  ServiceProcess store = Store(db);
  ASSERT_TRUE(store.Start());
  Writers writers(store.address(), 4, "term");
  ASSERT_TRUE(Eventually([&] { return writers.Acknowledged() > 50; }));
  const int status = store.Signal(SIGTERM);
  writers.Stop();
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  // Refused once shutdown began, never failed half-way.
  for (const auto& [code, message] : writers.failures) {
    EXPECT_THAT(code, AnyOf(grpc::StatusCode::UNAVAILABLE, grpc::StatusCode::CANCELLED))
        << message;
  }
  ExpectIntact(db);
  ASSERT_TRUE(store.Start());
  ExpectAllPresentOnce(store.address(), writers.acknowledged);
}

// ---- A full disk under the store.

// Fills the store until a write fails; checks the failure, that reads go on, and returns the
// acknowledged writes.
std::map<std::string, std::string> FillUntilFull(const std::string& address, const std::string& db) {
  Writers writers(address, 2, "fill");
  writers.stop_on_failure = true;
  Eventually([&] {
    std::lock_guard lock(writers.mu);
    return !writers.failures.empty();
  }, std::chrono::seconds(30));
  writers.Stop();
  EXPECT_EQ(writers.failures.size(), 1u);
  for (const auto& [code, message] : writers.failures) {
    EXPECT_EQ(code, grpc::StatusCode::RESOURCE_EXHAUSTED) << message;
    EXPECT_THAT(message, HasSubstr("database or disk is full"));
    EXPECT_THAT(message, HasSubstr(db));
  }
  EXPECT_GT(writers.acknowledged.size(), 0u);
  // Reads go on: every acknowledged write can be listed, and a replay streams.
  ExpectAllPresentOnce(address, writers.acknowledged);
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(address));
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::StreamReplayRequest request;
  request.mutable_filter()->set_workspace("workspaces/default");
  auto reader = stub->StreamReplay(&ctx, request);
  v1::StreamReplayResponse message;
  int64_t demonstrations = 0;
  while (reader->Read(&message)) demonstrations += message.chunk().demonstrations_size();
  EXPECT_TRUE(reader->Finish().ok());
  EXPECT_EQ(demonstrations, static_cast<int64_t>(writers.acknowledged.size()));
  return writers.acknowledged;
}

TEST_F(FaultTest, DatabaseAtMaxDbBytesRefusesWritesNamingTheFileAndReadsGoOn) {
  const std::string db = dir_.File("store.db");
  ServiceProcess store = Store(db, {"--max-db-bytes", "262144"});
  ASSERT_TRUE(store.Start());
  auto acknowledged = FillUntilFull(store.address(), db);
  store.Signal(SIGTERM);
  ExpectIntact(db);
  // With room again, writes go on and nothing was lost.
  ServiceProcess roomier = Store(db);
  ASSERT_TRUE(roomier.Start());
  std::mt19937_64 rng(7);
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(roomier.address()));
  grpc::ClientContext ctx;
  v1::Demonstration out;
  EXPECT_TRUE(stub->SubmitDemonstration(&ctx, RandomSubmit(rng, "after"), &out).ok());
  ExpectAllPresentOnce(roomier.address(), acknowledged);
}

// A real full volume: a 1 MiB tmpfs in a mount namespace of this test process (root only;
// skipped elsewhere). The store's children see it; nothing outside this process does.
TEST_F(FaultTest, FullVolumeRefusesWritesNamingTheFileAndReadsGoOn) {
  const std::string volume = dir_.File("volume");
  std::filesystem::create_directories(volume);
  if (unshare(CLONE_NEWNS) != 0 || mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0 ||
      mount("tmpfs", volume.c_str(), "tmpfs", 0, "size=1m") != 0) {
    GTEST_SKIP() << "cannot mount a small tmpfs here (needs root): " << strerror(errno)
                 << "; DatabaseAtMaxDbBytes covers the same path through SQLite's limit";
  }
  const std::string db = volume + "/store.db";
  {
    ServiceProcess store = Store(db);
    ASSERT_TRUE(store.Start());
    FillUntilFull(store.address(), db);
    store.Signal(SIGTERM);
  }
  // Grow the volume: the file opens, checks intact, and takes writes again.
  ASSERT_EQ(mount("tmpfs", volume.c_str(), "tmpfs", MS_REMOUNT, "size=16m"), 0) << strerror(errno);
  ExpectIntact(db);
  ServiceProcess store = Store(db);
  ASSERT_TRUE(store.Start());
  std::mt19937_64 rng(8);
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  grpc::ClientContext ctx;
  v1::Demonstration out;
  grpc::Status s = stub->SubmitDemonstration(&ctx, RandomSubmit(rng, "after"), &out);
  EXPECT_TRUE(s.ok()) << s.error_message();
  store.Signal(SIGTERM);
  umount2(volume.c_str(), MNT_DETACH);
}

// ---- A client that disconnects mid-stream (in-process, to see the stream counts).

TEST(DisconnectTest, ClientsGoneMidStreamLeaveNoStreamNoJobAndNoHalfBatch) {
  testing::StoreServer store;
  store.SubmitSynthetic({.structures = 80, .test_structures = 0, .demonstrators = 8,
                         .demos_per_structure = 3});
  testing::TempDir dir;
  testing::TrainerServer trainer(store.address(), dir.File("trainer"));
  const server::StreamLimiter& store_streams = store.host().streams();
  const server::StreamLimiter& trainer_streams = trainer.host().streams();
  int64_t demonstrations_before = 0;
  {
    auto stats = store.store().ComputeStatistics({.workspace_id = "default"});
    ASSERT_TRUE(stats.ok());
    demonstrations_before = stats->demonstrations;
  }

  // A replay read one message in, then the client goes away (its channel too).
  {
    auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
    grpc::ClientContext ctx;
    v1::StreamReplayRequest request;
    request.mutable_filter()->set_workspace("workspaces/default");
    request.set_chunk_size(16);
    auto reader = stub->StreamReplay(&ctx, request);
    v1::StreamReplayResponse message;
    ASSERT_TRUE(reader->Read(&message));
    ctx.TryCancel();  // the store may have written it all by now: the slot comes back either way
  }
  // A production-model watch (open until a promotion) whose client goes away.
  {
    auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
    grpc::ClientContext ctx;
    v1::WatchProductionModelRequest request;
    request.set_workspace("workspaces/default");
    auto reader = stub->WatchProductionModel(&ctx, request);
    ASSERT_TRUE(Eventually([&] { return store_streams.open() >= 1; }));
    ctx.TryCancel();
  }
  // A batch half sent, then cancelled: nothing of it is stored.
  {
    auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
    grpc::ClientContext ctx;
    v1::BatchSubmitDemonstrationsResponse response;
    auto writer = stub->BatchSubmitDemonstrations(&ctx, &response);
    std::mt19937_64 rng(3);
    for (int i = 0; i < 5; ++i) {
      v1::BatchSubmitDemonstrationsRequest item;
      *item.mutable_item() = RandomSubmit(rng, "half-" + std::to_string(i));
      ASSERT_TRUE(writer->Write(item));
    }
    ASSERT_TRUE(Eventually([&] { return store_streams.open() >= 1; }));
    ctx.TryCancel();
    EXPECT_FALSE(writer->Finish().ok());
  }
  // A progress stream left mid-job: the job goes on, and is cancelled here.
  v1::TrainingJob created;
  {
    v1::TrainingJob job;
    *job.mutable_config() = testing::TinyConfig(300);
    ASSERT_TRUE(trainer.Create(job, &created).ok());
    auto stub = v1::Trainer::NewStub(OwnChannel(trainer.address()));
    grpc::ClientContext ctx;
    v1::StreamTrainingProgressRequest request;
    request.set_name(created.name());
    auto reader = stub->StreamTrainingProgress(&ctx, request);
    v1::TrainingProgress p;
    ASSERT_TRUE(reader->Read(&p));
    EXPECT_EQ(trainer_streams.open(), 1);
    ctx.TryCancel();
  }
  EXPECT_TRUE(Eventually([&] { return store_streams.open() == 0; })) << store_streams.open();
  EXPECT_TRUE(Eventually([&] { return trainer_streams.open() == 0; })) << trainer_streams.open();
  EXPECT_EQ(trainer.Get(created.name()).state(), v1::TrainingJob::RUNNING)
      << "a progress client going away must not stop the job";
  grpc::ClientContext cancel_ctx;
  v1::CancelTrainingJobRequest cancel;
  cancel.set_name(created.name());
  v1::TrainingJob out;
  EXPECT_TRUE(trainer.stub().CancelTrainingJob(&cancel_ctx, cancel, &out).ok());

  auto stats = store.store().ComputeStatistics({.workspace_id = "default"});
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->demonstrations, demonstrations_before) << "a cancelled batch stored something";
  // Both still serve.
  auto stub = v1::DemonstrationStore::NewStub(OwnChannel(store.address()));
  grpc::ClientContext ctx;
  std::mt19937_64 rng(4);
  v1::Demonstration stored;
  EXPECT_TRUE(stub->SubmitDemonstration(&ctx, RandomSubmit(rng, "after"), &stored).ok());
}

}  // namespace
}  // namespace robotteam
