// The paper's experiment on human-like synthetic data: 300 training structures, 50 unseen test
// structures, 50 people; Algorithm 2 with the paper's network; the paper's table beside ours,
// with the trivial rules and the ceilings of what any predictor could reach on the same data.
// With --kinds, one model per kind on the same data: the paper's state-only input, the state
// plus the build's history, and the history plus a per-demonstrator embedding.
//
//   build/core/training/paper_experiment [--seed 1] [--population classic|crowd]
//       [--per-structure 3] [--candidates default|flags] [--budget 0] [--epochs 30]
//       [--threads 2] [--self-training-rounds 0] [--validation 0.1] [--dropout 0]
//       [--weight-decay 0] [--patience 0] [--conv 32,64] [--dense 256] [--head dense|per-cell]
//       [--context 0|1] [--cell-features 0|1] [--learning-rate 1e-3] [--batch 64]
//       [--embedding-dim 8] [--kinds state,history,person] [--masked-loss 1]
//       [--learned-strategies 0] [--em-iterations 4] [--em-epochs 6] [--strategy-embedding 0]
// --learned-strategies K (history kind): K networks specialised by EM over the training
// demonstrations (learned_strategies.h) become strategies of the strategy mixture, which is
// fitted and judged on the validation structures as the trainer does; the mixture of the rules
// alone is reported beside it. --strategy-embedding N: the K strategies are one network with a
// strategy embedding of N values instead of K networks.
// --candidates default trains the trainer's default search for each kind (search.h) with
// --epochs, --seed and --threads laid over it; flags (the default) trains the one network the
// other flags describe, which are the paper's unless given.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "core/nn/kernels.h"
#include "core/replay.h"
#include "core/synth/dataset.h"
#include "core/synth/reference.h"
#include "core/training/evaluation.h"
#include "core/training/learned_strategies.h"
#include "core/training/search.h"
#include "core/training/model_policy.h"
#include "core/training/strategy_mixture.h"
#include "core/training/training.h"

namespace robotteam {
namespace {

std::vector<int> Ints(const char* text) {
  std::vector<int> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(std::atoi(item.c_str()));
  return out;
}

struct Kind {
  std::string name;  // "state", "history", "person"
  training::InputEncoding encoding;
  bool person;
};

std::optional<Kind> KindNamed(const std::string& name) {
  if (name == "state") return Kind{name, training::InputEncoding::kStateOnly, false};
  if (name == "history") return Kind{name, training::InputEncoding::kStateAndHistory, false};
  if (name == "person") return Kind{name, training::InputEncoding::kStateAndHistory, true};
  return std::nullopt;
}

void Row(const std::string& name, const training::EvaluationResult& r) {
  printf("%-40s", name.c_str());
  for (double a : r.top_k) printf(" %7.1f", 100 * a);
  printf("\n");
}

int Run(int argc, char** argv) {
  if (Status s = nn::ConfigureKernels(); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 2;
  }
  synth::SynthConfig config;
  training::TrainingOptions options;
  options.threads = 2;
  int embedding_dim = 8;
  std::vector<Kind> kinds = {*KindNamed("state")};
  bool use_defaults = false;  // --candidates default: the trainer's default search
  bool epochs_given = false;
  double budget = 0;
  training::StrategyLearningOptions learning{.strategies = 0};
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const char* value = argv[i + 1];
    if (flag == "--seed") {
      config.seed = options.seed = std::strtoull(value, nullptr, 10);
    } else if (flag == "--epochs") {
      options.epochs = std::atoi(value);
      epochs_given = true;
    } else if (flag == "--candidates") {
      if (std::strcmp(value, "default") != 0 && std::strcmp(value, "flags") != 0) {
        fprintf(stderr, "--candidates: %s is not default or flags\n", value);
        return 2;
      }
      use_defaults = std::strcmp(value, "default") == 0;
    } else if (flag == "--budget") {
      budget = std::atof(value);
    } else if (flag == "--threads") {
      options.threads = std::atoi(value);
    } else if (flag == "--self-training-rounds") {
      options.self_training_rounds = std::atoi(value);
    } else if (flag == "--validation") {
      options.validation_fraction = std::atof(value);
    } else if (flag == "--dropout") {
      options.dropout = static_cast<float>(std::atof(value));
    } else if (flag == "--weight-decay") {
      options.weight_decay = std::atof(value);
    } else if (flag == "--patience") {
      options.early_stopping_patience = std::atoi(value);
    } else if (flag == "--conv") {
      options.conv_channels = Ints(value);
    } else if (flag == "--dense") {
      options.dense_units = Ints(value);
    } else if (flag == "--population") {
      std::optional<synth::Population> p = synth::ParsePopulation(value);
      if (!p) {
        fprintf(stderr, "--population: %s is not classic or crowd\n", value);
        return 2;
      }
      config.population = *p;
    } else if (flag == "--per-structure") {
      config.demos_per_structure = std::atoi(value);
    } else if (flag == "--head") {
      if (std::strcmp(value, "per-cell") != 0 && std::strcmp(value, "dense") != 0) {
        fprintf(stderr, "--head: %s is not dense or per-cell\n", value);
        return 2;
      }
      options.head = std::strcmp(value, "per-cell") == 0 ? nn::Head::kPerCell : nn::Head::kDense;
    } else if (flag == "--context") {
      options.global_context = std::atoi(value) != 0;
    } else if (flag == "--cell-features") {
      options.cell_features = std::atoi(value) != 0;
    } else if (flag == "--learning-rate") {
      options.learning_rate = std::atof(value);
    } else if (flag == "--batch") {
      options.batch_size = std::atoi(value);
    } else if (flag == "--masked-loss") {
      options.masked_loss = std::atoi(value) != 0;
    } else if (flag == "--learned-strategies") {
      learning.strategies = std::atoi(value);
    } else if (flag == "--em-iterations") {
      learning.iterations = std::atoi(value);
    } else if (flag == "--strategy-embedding") {
      learning.embedding_dim = std::atoi(value);
    } else if (flag == "--em-epochs") {
      learning.epochs = std::atoi(value);
    } else if (flag == "--embedding-dim") {
      embedding_dim = std::atoi(value);
    } else if (flag == "--kinds") {
      kinds.clear();
      std::stringstream in(value);
      std::string name;
      while (std::getline(in, name, ',')) {
        std::optional<Kind> k = KindNamed(name);
        if (!k) {
          fprintf(stderr, "--kinds: %s is not state, history or person\n", name.c_str());
          return 2;
        }
        kinds.push_back(*k);
      }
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
    std::vector<int> history;
    for (auto& p : *pairs) {
      examples.push_back({.state = std::move(p.state), .action = p.action, .group = group,
                          .history = history, .person = d.demonstrator});
      history.push_back(p.action);
    }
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
  printf("data: %zu training demonstrations (%zu pairs) of %d structures, %zu test "
         "demonstrations of %d unseen structures, %d people of the %s population, seed %llu\n",
         data.train.size(), examples.size(), config.structures, data.test.size(),
         config.test_structures, config.demonstrators,
         std::string(synth::PopulationName(config.population)).c_str(),
         static_cast<unsigned long long>(config.seed));

  StatusOr<training::FittedRule> fitted = training::FitOrderingRule(data.train);
  if (!fitted.ok()) {
    fprintf(stderr, "%s\n", fitted.status().ToString().c_str());
    return 1;
  }
  struct Trained {
    std::string name;
    training::EvaluationResult train, test;
  };
  std::vector<Trained> results;
  std::optional<training::Baselines> baselines;
  for (const Kind& kind : kinds) {
    training::TrainingOptions o = options;
    o.input_encoding = kind.encoding;
    o.embedding_dim = kind.person ? embedding_dim : 0;
    std::vector<training::TrainingOptions> candidates = {o};
    if (use_defaults) {
      candidates = training::DefaultCandidates(o.input_encoding, o.embedding_dim);
      for (training::TrainingOptions& c : candidates) {
        c.seed = o.seed;
        c.threads = o.threads;
        c.self_training_rounds = o.self_training_rounds;
        if (epochs_given) c.epochs = o.epochs;
      }
    }
    const auto start = std::chrono::steady_clock::now();
    auto found = training::Search(
        spec, examples, unlabelled, candidates,
        {.budget_seconds = budget, .ensemble = use_defaults},
        [&](int c, const training::EpochReport& r) {
          fprintf(stderr,
                  "%s candidate %d: round %d epoch %2d/%d loss %.3f train %.3f val %.3f %.0f "
                  "samples/s\n",
                  kind.name.c_str(), c, r.round, r.epoch, r.epochs, r.train_loss, r.train_top1,
                  r.validation_top1, r.samples_per_second);
          return true;
        });
    if (!found.ok()) {
      fprintf(stderr, "%s\n", found.status().ToString().c_str());
      return 1;
    }
    for (size_t c = 0; c < found->rows.size(); ++c) {
      const training::SearchRow& r = found->rows[c];
      printf("%s candidate %zu: %s, %s %.0f s, validation top-1 %.3f%s\n", kind.name.c_str(), c,
             training::NetworkShape(candidates[c]).LayersToString().c_str(),
             r.trained ? "trained" : "skipped, estimated", r.seconds, r.validation_top1,
             r.chosen ? " (chosen)" : "");
    }
    const training::TrainingOutcome* trained = &found->best;
    o = found->rows[static_cast<size_t>(found->best_index)].options;
    std::vector<training::NetworkPolicy> networks;
    networks.emplace_back(trained->model, trained->input);
    for (const training::TrainingOutcome& m : found->ensemble) networks.emplace_back(m.model, m.input);
    if (found->ensemble_validation_top1 > 0) {
      printf("%s ensemble of every trained candidate: validation top-1 %.3f (%s)\n",
             kind.name.c_str(), found->ensemble_validation_top1,
             found->ensemble.empty() ? "not served: the best alone validates better" : "served");
    }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    printf("%s model: %s; %zu epochs, batch %d, %d threads, %.1f s, best validation top-1 "
           "%.3f\n",
           kind.name.c_str(), trained->model.architecture().ToString().c_str(),
           trained->history.size(), o.batch_size, o.threads, seconds,
           trained->best_validation_top1);
    // As the trainer does: a model that reads the history gets the strategy mixture when it
    // beats the networks on the validation structures.
    std::optional<training::StrategyMixture> mixture;
    std::optional<training::LearnedStrategies> strategies;
    std::vector<training::StrategyPolicy> learned;
    if (trained->input.uses_history() && !trained->validation_groups.empty()) {
      std::vector<Demonstration> validation, rest;
      for (const Demonstration& d : data.train) {
        (std::binary_search(trained->validation_groups.begin(),
                            trained->validation_groups.end(), group_of.at(d.structure.ToText()))
             ? validation
             : rest)
            .push_back(d);
      }
      const training::EnsemblePolicy ensemble(networks);
      std::vector<const training::NextActionPolicy*> pointers;
      if (learning.strategies > 0 && !kind.person) {
        const auto em_start = std::chrono::steady_clock::now();
        learning.seed = o.seed;
        auto found_strategies = training::LearnStrategies(
            spec, rest, o, trained->model.flat_parameters(), learning,
            [&](int s, const training::EpochReport& r) {
              fprintf(stderr, "%s strategy %d: epoch %d/%d loss %.3f train %.3f val %.3f\n",
                      kind.name.c_str(), s, r.epoch, r.epochs, r.train_loss, r.train_top1,
                      r.validation_top1);
              return true;
            });
        if (!found_strategies.ok()) {
          fprintf(stderr, "%s\n", found_strategies.status().ToString().c_str());
          return 1;
        }
        strategies = std::move(*found_strategies);
        std::vector<int> sizes(static_cast<size_t>(learning.strategies), 0);
        for (int c : strategies->assignment) ++sizes[static_cast<size_t>(c)];
        printf("%s learned strategies: %d networks by EM over %zu demonstrations in %.0f s; "
               "cluster sizes",
               kind.name.c_str(), learning.strategies, rest.size(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - em_start).count());
        for (int n : sizes) printf(" %d", n);
        printf("; per E-step, log-likelihood per state and demonstrations moved:");
        for (size_t i = 0; i < strategies->moved.size(); ++i) {
          printf(" %.3f/%d", strategies->mean_log_likelihood[i], strategies->moved[i]);
        }
        printf("\n");
        learned = strategies->Policies();
        for (const training::StrategyPolicy& p : learned) pointers.push_back(&p);
        for (size_t s = 0; s < learned.size(); ++s) {
          StatusOr<training::EvaluationResult> alone = training::Evaluate(learned[s], validation);
          if (alone.ok()) {
            printf("%s learned strategy %zu alone: validation top-1 %.3f\n", kind.name.c_str(),
                   s, alone->top_k[0]);
          }
        }
      }
      auto fit = training::FitStrategyMixture(ensemble, validation, pointers);
      if (!fit.ok()) {
        fprintf(stderr, "%s\n", fit.status().ToString().c_str());
        return 1;
      }
      printf("%s strategy mixture: validation top-1 %.3f against %.3f for the networks (%s), "
             "slip %.2f, switch %.2f, network prior %.1f, learned prior %.1f, %zu rules; "
             "without the learned strategies %.3f\n",
             kind.name.c_str(), fit->top1, fit->network_top1,
             fit->better ? "served" : "not served", fit->mixture.slip, fit->mixture.switch_rate,
             fit->mixture.network_prior, fit->mixture.learned_prior, fit->mixture.rules.size(),
             fit->without_learned_top1);
      StatusOr<training::EvaluationResult> alone = training::Evaluate(ensemble, data.test);
      if (alone.ok()) {
        printf("%s networks alone, unseen: top-1 %.1f nll %.3f, demonstrations all right %d\n",
               kind.name.c_str(), 100 * alone->top_k[0], alone->nll,
               alone->demonstrations_all_correct);
      }
      if (!pointers.empty()) {
        // The rules' mixture alone, fitted the same way, for comparison on unseen structures.
        auto rules_only = training::FitStrategyMixture(ensemble, validation);
        if (rules_only.ok()) {
          const training::StrategyMixturePolicy policy(&ensemble, rules_only->mixture);
          StatusOr<training::EvaluationResult> r = training::Evaluate(policy, data.test);
          if (r.ok()) {
            printf("%s mixture of the rules alone (validation %.3f, %s), unseen: top-1 %.1f nll "
                   "%.3f, demonstrations all right %d\n",
                   kind.name.c_str(), rules_only->top1,
                   rules_only->better ? "would be served" : "would not be served",
                   100 * r->top_k[0], r->nll, r->demonstrations_all_correct);
          }
        }
        // And the learned mixture on unseen structures whether or not it is served.
        const training::StrategyMixturePolicy policy(&ensemble, fit->mixture, pointers);
        StatusOr<training::EvaluationResult> r = training::Evaluate(policy, data.test);
        if (r.ok()) {
          printf("%s mixture with the learned strategies, unseen: top-1 %.1f nll %.3f, "
                 "demonstrations all right %d\n",
                 kind.name.c_str(), 100 * r->top_k[0], r->nll, r->demonstrations_all_correct);
        }
      }
      if (fit->better) mixture = fit->mixture;
      if (!mixture || mixture->learned_prior == 0) learned.clear();
    }
    const training::ModelPolicy net(std::move(networks), mixture, std::move(learned));
    StatusOr<training::EvaluationResult> on_train = training::Evaluate(net, data.train);
    StatusOr<training::EvaluationWithBaselines> on_test =
        training::EvaluateWithBaselines(net, data.test, fitted->rule);
    if (!on_train.ok() || !on_test.ok()) {
      fprintf(stderr, "evaluation: %s\n",
              (on_train.ok() ? on_test.status() : on_train.status()).ToString().c_str());
      return 1;
    }
    results.push_back({kind.name, *on_train, on_test->model});
    baselines = on_test->baselines;
  }
  if (!baselines) return 0;
  const training::EvaluationResult& row_major = baselines->row_major;
  const training::EvaluationResult& uniform = baselines->uniform_valid;
  const training::EvaluationResult& best_rule = baselines->best_rule_result;
  auto ceilings = synth::ComputeCeilings(data.test_structures, data.persons(), data.test,
                                         synth::CeilingOptionsFor(config.population));

  printf("\n%-40s %7s %7s %7s %7s %7s\n", "top-k state accuracy (%)", "top-1", "top-2",
         "top-3", "top-4", "top-5");
  printf("%-40s %7.1f %7.1f %7.1f %7.1f %7.1f\n", "paper, train", 88.6, 92.9, 95.3, 97.5, 98.6);
  printf("%-40s %7.1f %7.1f %7.1f %7.1f %7.1f\n", "paper, test", 75.6, 83.1, 87.4, 90.4, 92.1);
  for (const Trained& t : results) {
    Row(t.name + " model, train (masked)", t.train);
    Row(t.name + " model, test (masked)", t.test);
  }
  Row("row-major rule, test", row_major);
  Row("best fitted rule, test", best_rule);
  Row("uniform over valid, test", uniform);
  printf("best fitted rule: %s (top-1 %.1f %% on the training demonstrations)\n",
         fitted->rule.Name().c_str(), 100 * fitted->top1);
  if (ceilings.ok()) {
    printf("%-40s %7.1f\n", "ceiling (a) state only, test", 100 * ceilings->state_only.expected);
    printf("%-40s %7.1f\n", "ceiling (b) state + history, test",
           100 * ceilings->state_and_history.expected);
    printf("%-40s %7.1f\n", "ceiling (c) knowing the person, test",
           100 * ceilings->known_person.expected);
  } else {
    printf("ceilings: %s\n", ceilings.status().ToString().c_str());
  }
  printf("\n%-36s %7s", "unseen structures", "paper");
  for (const Trained& t : results) printf(" %9s", t.name.c_str());
  printf(" %9s\n", "best rule");
  auto line = [&](const char* name, const char* paper, auto value) {
    printf("%-36s %7s", name, paper);
    for (const Trained& t : results) printf(" %9s", value(t.test).c_str());
    printf(" %9s\n", value(best_rule).c_str());
  };
  auto count = [](int n) { return std::to_string(n); };
  line("whole sequence right", "34", [&](const auto& r) { return count(r.structures_all_correct); });
  line("over 75 % of states right", "45", [&](const auto& r) { return count(r.structures_over_75); });
  line("demonstrations whole sequence right", "-", [&](const auto& r) {
    return count(r.demonstrations_all_correct) + "/" + count(r.demonstrations);
  });
  line("greedy roll-out complete, masked", "-",
       [&](const auto& r) { return count(r.rollout_complete_masked); });
  line("greedy roll-out complete, unmasked", "-",
       [&](const auto& r) { return count(r.rollout_complete_unmasked); });
  line("mean NLL (nats per state)", "-", [](const auto& r) {
    char text[32];
    snprintf(text, sizeof text, "%.3f", r.nll);
    return std::string(text);
  });
  return 0;
}

}  // namespace
}  // namespace robotteam

int main(int argc, char** argv) { return robotteam::Run(argc, argv); }
