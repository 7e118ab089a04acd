// The paper's experiment on human-like synthetic data: 300 training structures, 50 unseen test
// structures, 50 people; Algorithm 2 with the paper's network; the paper's table beside ours,
// with the trivial rules and the ceilings of what any predictor could reach on the same data.
//
//   build/core/training/paper_experiment [--seed 1] [--epochs 30] [--threads 2]
//       [--self-training-rounds 0] [--validation 0.1] [--dropout 0]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>

#include "core/replay.h"
#include "core/synth/dataset.h"
#include "core/synth/reference.h"
#include "core/training/evaluation.h"
#include "core/training/training.h"

namespace robotteam {
namespace {

int Run(int argc, char** argv) {
  synth::SynthConfig config;
  training::TrainingOptions options;
  options.threads = 2;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const char* value = argv[i + 1];
    if (flag == "--seed") {
      config.seed = options.seed = std::strtoull(value, nullptr, 10);
    } else if (flag == "--epochs") {
      options.epochs = std::atoi(value);
    } else if (flag == "--threads") {
      options.threads = std::atoi(value);
    } else if (flag == "--self-training-rounds") {
      options.self_training_rounds = std::atoi(value);
    } else if (flag == "--validation") {
      options.validation_fraction = std::atof(value);
    } else if (flag == "--dropout") {
      options.dropout = static_cast<float>(std::atof(value));
    } else {
      fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  const WorkspaceSpec& spec = WorkspaceSpec::Default();
  synth::SynthDataset data = synth::GenerateDataset(spec, config);

  std::vector<training::TrainingExample> examples;
  std::map<std::string, int64_t> group_of;
  for (const Demonstration& d : data.train) {
    const int64_t group = group_of.emplace(d.structure.ToText(), group_of.size()).first->second;
    StatusOr<std::vector<StateActionPair>> pairs = Replay(d);
    for (auto& p : *pairs) examples.push_back({std::move(p.state), p.action, group});
  }
  // Self-training structures: the unseen test structures' shapes are not used; fresh ones are.
  std::vector<Structure> unlabelled;
  if (options.self_training_rounds > 0) {
    synth::SynthConfig extra = config;
    extra.seed = config.seed + 1000;
    for (const auto& g : synth::GenerateDataset(spec, extra).train_structures) {
      unlabelled.push_back(g.structure);
    }
  }

  const auto start = std::chrono::steady_clock::now();
  auto trained = training::Train(spec, examples, unlabelled, options,
                                 [](const training::EpochReport& r) {
                                   fprintf(stderr,
                                           "round %d epoch %2d/%d loss %.3f train %.3f val %.3f "
                                           "%.0f samples/s\n",
                                           r.round, r.epoch, r.epochs, r.train_loss,
                                           r.train_top1, r.validation_top1, r.samples_per_second);
                                   return true;
                                 });
  if (!trained.ok()) {
    fprintf(stderr, "%s\n", trained.status().ToString().c_str());
    return 1;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  training::NetworkPolicy net(trained->model);
  auto train_eval = *training::Evaluate(net, data.train);
  auto test_eval = *training::Evaluate(net, data.test);
  auto row_major = *training::Evaluate(training::RowMajorPolicy(), data.test);
  auto uniform = *training::Evaluate(training::UniformValidPolicy(), data.test);
  auto ceilings = synth::ComputeCeilings(data.test_structures, data.people, data.test);

  printf("data: %zu training demonstrations (%zu pairs) of %d structures, %zu test "
         "demonstrations of %d unseen structures, %d people, seed %llu\n",
         data.train.size(), examples.size(), config.structures, data.test.size(),
         config.test_structures, config.demonstrators,
         static_cast<unsigned long long>(config.seed));
  printf("training: %d epochs, batch %d, %d threads, %.1f s, best validation top-1 %.3f\n\n",
         options.epochs, options.batch_size, options.threads, seconds,
         trained->best_validation_top1);
  printf("%-34s %8s %8s %8s %8s %8s\n", "top-k state accuracy (%)", "top-1", "top-2", "top-3",
         "top-4", "top-5");
  printf("%-34s %8.1f %8.1f %8.1f %8.1f %8.1f\n", "paper, train", 88.6, 92.9, 95.3, 97.5, 98.6);
  printf("%-34s %8.1f %8.1f %8.1f %8.1f %8.1f\n", "paper, test", 75.6, 83.1, 87.4, 90.4, 92.1);
  auto row = [](const char* name, const training::EvaluationResult& r) {
    printf("%-34s", name);
    for (double a : r.top_k) printf(" %8.1f", 100 * a);
    printf("\n");
  };
  row("ours, train (masked)", train_eval);
  row("ours, test (masked)", test_eval);
  row("row-major rule, test", row_major);
  row("uniform over valid, test", uniform);
  if (ceilings.ok()) {
    printf("%-34s %8.1f\n", "ceiling (a) state only, test", 100 * ceilings->state_only.expected);
    printf("%-34s %8.1f\n", "ceiling (b) state + history, test",
           100 * ceilings->state_and_history.expected);
    printf("%-34s %8.1f\n", "ceiling (c) knowing the person", 100 * ceilings->known_person.expected);
  } else {
    printf("ceilings: %s\n", ceilings.status().ToString().c_str());
  }
  printf("\n%-34s %8s %8s\n", "unseen structures", "paper", "ours");
  printf("%-34s %8d %8d\n", "whole sequence right", 34, test_eval.structures_all_correct);
  printf("%-34s %8d %8d\n", "over 75 % of states right", 45, test_eval.structures_over_75);
  printf("%-34s %8s %8d\n", "greedy roll-out complete, masked", "-", test_eval.rollout_complete_masked);
  printf("%-34s %8s %8d\n", "greedy roll-out complete, unmasked", "-",
         test_eval.rollout_complete_unmasked);
  printf("%-34s %8s %8.3f\n", "mean NLL (nats per state)", "-", test_eval.nll);
  return 0;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
