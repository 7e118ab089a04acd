// `rtctl eval` end to end: a model trained here is uploaded to a real store, and rtctl downloads
// and evaluates it on a JSONL file, printing its fixed JSON keys (docs/design.md).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "core/generate.h"
#include "core/jsonl.h"
#include "core/replay.h"
#include "core/sha256.h"
#include "core/training/evaluation.h"
#include "core/training/training.h"
#include "robotteam/v1/demostore.grpc.pb.h"
#include "services/common/model_artifact.h"
#include "services/common/server.h"
#include "services/demostore/demostore_service.h"
#include "tests/services/grpc_test_util.h"

namespace robotteam {
namespace {

namespace v1 = robotteam::v1;

// Runs a command; returns its exit code and standard output.
std::pair<int, std::string> RunCommand(const std::string& command) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, pipe)) out.append(buf, n);
  int status = pclose(pipe);
  return {WEXITSTATUS(status), out};
}

Demonstration RowMajor(const Structure& s) {
  Demonstration d;
  d.structure = s;
  d.demonstrator = "p01";
  d.source = DemoSource::kSynthetic;
  bool complete = false;
  for (int id : training::GreedyRollout(training::OrderingRulePolicy(training::OrderingRule::RowMajor()), s, true, &complete)) {
    d.actions.push_back(s.spec().ActionAt(id));
  }
  return d;
}

TEST(RtctlEvalTest, EvaluatesPromotesAndListsAStoredModel) {
  testing::TempDir dir;
  auto store = storage::Store::Open(dir.File("store.db"));
  ASSERT_TRUE(store.ok());
  server::ServiceHost host("demostore", {});
  demostore::DemostoreService service(**store, host.authorizer());
  host.AddService(&service, v1::DemonstrationStore::service_full_name());
  host.OnShutdown([&] { service.Shutdown(); });
  ASSERT_TRUE(host.Start().ok());

  // Train a small model on row-major demonstrations.
  std::mt19937_64 rng(3);
  std::vector<training::TrainingExample> examples;
  for (int i = 0; i < 40; ++i) {
    auto pairs = Replay(RowMajor(RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3)));
    for (auto& p : *pairs) examples.push_back({p.state, p.action, i});
  }
  training::TrainingOptions options;
  options.conv_channels = {4, 4};
  options.dense_units = {16};
  options.epochs = 5;
  auto trained = training::Train(WorkspaceSpec::Default(), examples, {}, options, nullptr);
  ASSERT_TRUE(trained.ok());
  std::string bytes = *artifact::SerializeModelArtifact(trained->model, WorkspaceSpec::Default(), {});

  auto stub = v1::DemonstrationStore::NewStub(
      grpc::CreateChannel(host.address(), grpc::InsecureChannelCredentials()));
  {
    grpc::ClientContext ctx;
    v1::Model model;
    auto writer = stub->UploadModel(&ctx, &model);
    v1::UploadModelRequest first;
    first.mutable_model()->set_artifact_sha256(Sha256Hex(bytes));
    writer->Write(first);
    v1::UploadModelRequest chunk;
    chunk.set_chunk(bytes);
    writer->Write(chunk);
    writer->WritesDone();
    ASSERT_TRUE(writer->Finish().ok());
    ASSERT_EQ(model.name(), "models/1");
  }

  const std::string file = dir.File("test.jsonl");
  {
    std::ofstream out(file);
    JsonlWriter writer(out);
    for (int i = 0; i < 10; ++i) {
      ASSERT_TRUE(writer.Write(RowMajor(RandomValidStructure(WorkspaceSpec::Default(), rng, 0.3))).ok());
    }
  }
  const std::string rtctl = std::string(RTCTL_BINARY) + " --store " + host.address();
  auto [code, out] = RunCommand(rtctl + " --json eval --model 1 --reference " + file);
  ASSERT_EQ(code, 0) << out;
  nlohmann::json j = nlohmann::json::parse(out);
  EXPECT_EQ(j["top_k_accuracy"].size(), 5u);
  EXPECT_EQ(j["structures"], 10);
  EXPECT_EQ(j["rollout_complete_masked"], 10);
  for (const char* key : {"states", "structures_all_correct", "structures_over_75",
                          "rollout_complete_unmasked", "nll"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_DOUBLE_EQ(j["reference"]["row_major_top1"].get<double>(), 1.0);

  auto [promote_code, promote_out] = RunCommand(rtctl + " models promote 1");
  EXPECT_EQ(promote_code, 0) << promote_out;
  EXPECT_EQ(promote_out, "models/1 is production\n");
  auto [list_code, list_out] = RunCommand(rtctl + " --json models list");
  ASSERT_EQ(list_code, 0) << list_out;
  nlohmann::json listed = nlohmann::json::parse(list_out);
  ASSERT_EQ(listed["models"].size(), 1u);
  EXPECT_EQ(listed["models"][0]["production"], true);

  auto [missing_code, missing_out] = RunCommand(rtctl + " eval --model 9 " + file + " 2>&1");
  EXPECT_EQ(missing_code, 5) << missing_out;
  EXPECT_THAT(missing_out, ::testing::HasSubstr("model version 9 not found"));
  host.Shutdown();
}

}  // namespace
}  // namespace robotteam
