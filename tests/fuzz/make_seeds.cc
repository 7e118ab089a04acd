// Writes the binary protobuf seeds of the fuzz corpus (tests/fuzz/corpus/<target>/), a few valid
// and a few broken inputs per target, so that the committed corpus is reproducible rather than
// hand-made hex. Usage: fuzz_make_seeds DIR (DIR = tests/fuzz/corpus). The text targets'
// seeds (structure_text, jsonl) are plain files written by hand.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/nn/model.h"
#include "core/sha256.h"
#include "robotteam/v1/demostore.pb.h"
#include "robotteam/v1/gateway.pb.h"
#include "robotteam/v1/model.pb.h"
#include "robotteam/v1/predictor.pb.h"
#include "services/common/convert.h"
#include "services/common/model_artifact.h"

using namespace robotteam;
namespace fs = std::filesystem;

namespace {

fs::path root;

// One seed: an optional selector byte (the targets that take several messages read it first)
// and the serialised message.
void Write(const std::string& target, const std::string& name, const std::string& bytes,
           int selector = -1) {
  fs::create_directories(root / target);
  std::ofstream out(root / target / name, std::ios::binary);
  if (selector >= 0) out.put(static_cast<char>(selector));
  out << bytes;
}

void SetAction(v1::Action* a, int level, int row, int col, const char* block) {
  a->set_level(level);
  a->set_row(row);
  a->set_col(col);
  a->set_block(block);
}

// A three-block build of the default workspace: CUBE, CYLINDER beside it, CUBE on the first.
constexpr const char* kGrid = "xo.../...../.....|x..../...../.....";
void AddOrder(google::protobuf::RepeatedPtrField<v1::Action>* actions) {
  SetAction(actions->Add(), 0, 0, 0, "CUBE");
  SetAction(actions->Add(), 0, 0, 1, "CYLINDER");
  SetAction(actions->Add(), 1, 0, 0, "CUBE");
}

void ModelArtifactSeeds() {
  nn::Architecture arch = nn::Architecture::ForWorkspace(WorkspaceSpec::Default());
  arch.conv_channels = {2};  // small, so that the seed stays a few kilobytes
  arch.dense_units = {4};
  nn::Model model = nn::Model::Create(arch, 1).value();
  v1::ModelPayload metadata;
  metadata.set_training_job("trainingJobs/1");
  const std::string bytes =
      artifact::SerializeModelArtifact(model, WorkspaceSpec::Default(), metadata).value();
  Write("model_artifact", "valid_artifact", bytes, 0);
  Write("model_artifact", "truncated_artifact", bytes.substr(0, bytes.size() / 2), 0);
  v1::ModelArtifact artifact;
  artifact.ParseFromString(bytes);
  v1::ModelArtifact damaged = artifact;
  damaged.set_payload_sha256(std::string(64, '0'));
  Write("model_artifact", "checksum_mismatch", damaged.SerializeAsString(), 0);
  v1::ModelArtifact newer = artifact;
  newer.set_format_version(9);
  Write("model_artifact", "newer_format", newer.SerializeAsString(), 0);
  // Payloads (selector 3: wrapped with the right checksum by the target).
  Write("model_artifact", "valid_payload", artifact.payload(), 3);
  v1::ModelPayload payload;
  payload.ParseFromString(artifact.payload());
  v1::ModelPayload bad_tensor = payload;
  bad_tensor.mutable_tensors(0)->mutable_values()->RemoveLast();
  Write("model_artifact", "payload_short_tensor", bad_tensor.SerializeAsString(), 3);
  v1::ModelPayload bad_workspace = payload;
  bad_workspace.mutable_workspace()->set_rows(0);
  Write("model_artifact", "payload_bad_workspace", bad_workspace.SerializeAsString(), 3);
  v1::ModelPayload bad_arch = payload;
  bad_arch.mutable_architecture()->set_dropout(1.5);
  Write("model_artifact", "payload_bad_architecture", bad_arch.SerializeAsString(), 3);
}

void DemostoreSeeds() {
  v1::SubmitDemonstrationRequest submit;
  v1::Demonstration* d = submit.mutable_demonstration();
  d->set_workspace("workspaces/default");
  d->set_grid(kGrid);
  d->set_demonstrator("p01");
  d->set_source(v1::SIMULATOR);
  AddOrder(d->mutable_actions());
  submit.set_client_request_id("req-1");
  Write("demostore_request", "submit_valid", submit.SerializeAsString(), 0);
  v1::SubmitDemonstrationRequest unknown_block = submit;
  unknown_block.mutable_demonstration()->mutable_actions(1)->set_block("SPHERE");
  Write("demostore_request", "submit_unknown_block", unknown_block.SerializeAsString(), 0);
  v1::SubmitDemonstrationRequest unsupported = submit;
  auto* actions = unsupported.mutable_demonstration()->mutable_actions();
  actions->SwapElements(0, 2);  // the top cube first: nothing beneath it
  Write("demostore_request", "submit_unsupported_step", unsupported.SerializeAsString(), 0);
  v1::SubmitDemonstrationRequest bad_name = submit;
  bad_name.mutable_demonstration()->set_workspace("spaces/x");
  Write("demostore_request", "submit_bad_workspace_name", bad_name.SerializeAsString(), 0);

  v1::CreateWorkspaceRequest create;
  create.set_workspace_id("paper3");
  convert::SpecToProto(WorkspaceSpec::PaperThreeTypes(), create.mutable_spec());
  Write("demostore_request", "create_workspace_valid", create.SerializeAsString(), 1);
  v1::CreateWorkspaceRequest no_rows = create;
  no_rows.mutable_spec()->set_rows(0);
  Write("demostore_request", "create_workspace_no_rows", no_rows.SerializeAsString(), 1);
  v1::CreateWorkspaceRequest same_symbol = create;
  same_symbol.mutable_spec()->mutable_block_types(1)->set_symbol("x");
  Write("demostore_request", "create_workspace_symbol_twice", same_symbol.SerializeAsString(), 1);
}

void TrainerSeeds() {
  v1::TrainingConfig empty;
  Write("trainer_config", "defaults", empty.SerializeAsString());
  v1::TrainingConfig full;
  full.mutable_architecture()->add_conv_channels(16);
  full.mutable_architecture()->add_dense_units(64);
  full.mutable_architecture()->set_dropout(0.25f);
  full.set_epochs(3);
  full.set_batch_size(32);
  full.set_learning_rate(0.01);
  full.set_optimizer(v1::SGD_MOMENTUM);
  full.set_momentum(0.5);
  full.set_weight_decay(1e-4);
  full.set_validation_fraction(0.2);
  full.set_early_stopping_patience(2);
  full.set_self_training_rounds(1);
  full.set_self_training_top_k(2);
  full.set_seed(7);
  full.set_threads(2);
  Write("trainer_config", "full", full.SerializeAsString());
  v1::TrainingConfig search = full;
  search.add_search()->set_learning_rate(0.1);
  search.add_search()->mutable_architecture()->add_dense_units(128);
  Write("trainer_config", "search", search.SerializeAsString());
  v1::TrainingConfig negative = full;
  negative.set_epochs(-1);
  Write("trainer_config", "negative_epochs", negative.SerializeAsString());
  v1::TrainingConfig history;
  history.mutable_architecture()->set_input_encoding(v1::STATE_AND_HISTORY);
  Write("trainer_config", "history_encoding", history.SerializeAsString());
  v1::TrainingConfig people = full;
  people.mutable_architecture()->add_demonstrators("p01");  // set by the trainer, not a config
  Write("trainer_config", "demonstrators_given", people.SerializeAsString());
  v1::TrainingConfig nested = search;
  nested.mutable_search(0)->add_search()->set_epochs(1);
  Write("trainer_config", "nested_search", nested.SerializeAsString());
}

void PredictorSeeds() {
  v1::PredictNextRequest next;
  next.set_grid(kGrid);
  SetAction(next.add_actions_so_far(), 0, 0, 0, "CUBE");
  next.set_top_k(3);
  Write("predictor_request", "predict_actions", next.SerializeAsString(), 0);
  v1::PredictNextRequest built;
  built.set_grid(kGrid);
  built.set_built_grid("xo.../...../.....");
  Write("predictor_request", "predict_built_grid", built.SerializeAsString(), 0);
  v1::PredictNextRequest floating;
  floating.set_grid(kGrid);
  floating.set_built_grid("...../...../.....|x..../...../.....");
  Write("predictor_request", "predict_built_floating", floating.SerializeAsString(), 0);
  v1::PredictNextRequest outside = next;
  SetAction(outside.add_actions_so_far(), 5, 0, 0, "CUBE");
  Write("predictor_request", "predict_outside", outside.SerializeAsString(), 0);

  v1::ScorePlanRequest score;
  score.set_grid(kGrid);
  AddOrder(score.mutable_actions());
  Write("predictor_request", "score_valid", score.SerializeAsString(), 1);
  v1::ScorePlanRequest incomplete = score;
  incomplete.mutable_actions()->RemoveLast();
  Write("predictor_request", "score_incomplete", incomplete.SerializeAsString(), 1);

  v1::PlanRequest plan;
  plan.set_grid(kGrid);
  Write("predictor_request", "plan_greedy", plan.SerializeAsString(), 2);
  plan.set_strategy(v1::BEAM);
  plan.set_beam_width(3);
  Write("predictor_request", "plan_beam", plan.SerializeAsString(), 2);
  v1::PlanRequest invalid;
  invalid.set_grid("...../...../.....|x..../...../.....");
  Write("predictor_request", "plan_invalid_grid", invalid.SerializeAsString(), 2);
}

void GatewaySeeds() {
  v1::ExecutePlanRequest request;
  v1::Plan* plan = request.mutable_plan();
  plan->set_grid(kGrid);
  for (const char* block : {"CUBE", "CYLINDER", "CUBE"}) plan->add_steps()->mutable_action()->set_block(block);
  SetAction(plan->mutable_steps(1)->mutable_action(), 0, 0, 1, "CYLINDER");
  SetAction(plan->mutable_steps(2)->mutable_action(), 1, 0, 0, "CUBE");
  request.set_client_request_id("plan-1");
  Write("gateway_plan", "valid", request.SerializeAsString());
  v1::ExecutePlanRequest no_grid = request;
  no_grid.mutable_plan()->clear_grid();
  Write("gateway_plan", "valid_without_grid", no_grid.SerializeAsString());
  v1::ExecutePlanRequest other_grid = request;
  other_grid.mutable_plan()->set_grid("xx");
  Write("gateway_plan", "grid_mismatch", other_grid.SerializeAsString());
  v1::ExecutePlanRequest twice = request;
  *twice.mutable_plan()->add_steps() = twice.plan().steps(0);
  Write("gateway_plan", "cell_twice", twice.SerializeAsString());
  v1::ExecutePlanRequest floating = request;
  floating.mutable_plan()->mutable_steps()->SwapElements(0, 2);
  Write("gateway_plan", "floating_step", floating.SerializeAsString());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_make_seeds DIR\n");
    return 2;
  }
  root = argv[1];
  ModelArtifactSeeds();
  DemostoreSeeds();
  TrainerSeeds();
  PredictorSeeds();
  GatewaySeeds();
  return 0;
}
