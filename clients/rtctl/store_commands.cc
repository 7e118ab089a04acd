// rtctl's commands over the demonstration store (and local work on its data): health, import,
// export, stats, structures, demos, synth, models, eval.
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>

#include "clients/rtctl/rtctl.h"
#include "core/jsonl.h"
#include "core/synth/dataset.h"
#include "core/synth/reference.h"
#include "core/training/evaluation.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/convert.h"
#include "services/common/metrics.h"
#include "services/common/model_artifact.h"
#include "services/common/server.h"
#include "services/common/store_client.h"

namespace robotteam::rtctl {
namespace {

struct HealthFlags {
  std::vector<std::string> services;  // empty: all
};

struct ImportFlags {
  std::string path;
  std::string workspace = "workspaces/default";
  bool each_item = false;
};

// --demonstrator, --structure, --workspace: which demonstrations a command reads.
struct FilterFlags {
  std::string workspace;
  std::vector<std::string> demonstrators;
  std::vector<std::string> structures;

  v1::DemonstrationFilter Filter() const {
    v1::DemonstrationFilter filter;
    filter.set_workspace(workspace);
    for (const auto& d : demonstrators) filter.add_demonstrators(d);
    for (const auto& s : structures) filter.add_structures(s);
    return filter;
  }
};

struct ExportFlags {
  FilterFlags filter;
  std::string out;  // empty: standard output
};

struct StatsFlags {
  FilterFlags filter;
  bool per_structure = false;
};

struct ListFlags {
  FilterFlags filter;  // demos list
  std::string workspace;  // structures list
  int page_size = 50;
};

struct SynthFlags {
  std::string out;
  std::string test_out;
  synth::SynthConfig config;
  std::string population = "classic";
};

struct EvalFlags {
  std::string model;
  std::string file;
  bool reference = false;
  uint64_t ceilings_seed = 0;
  std::string ceilings_population = "classic";
  const CLI::Option* ceilings = nullptr;  // --ceilings-synth-seed, to ask whether it was given
};

// ---- health

Result Health(const Client& client, const std::vector<std::string>& services) {
  const Globals& g = client.globals();
  const std::vector<std::pair<std::string, std::string>> all = {
      {"store", g.store}, {"trainer", g.trainer}, {"predictor", g.predictor},
      {"gateway", g.gateway}};
  bool all_serving = true;
  bool any_unreachable = false;
  for (const auto& [name, address] : all) {
    if (!services.empty() && std::find(services.begin(), services.end(), name) == services.end()) {
      continue;
    }
    auto stub = grpc::health::v1::Health::NewStub(server::MakeChannel(client.Options(address)));
    grpc::ClientContext ctx;
    client.Prepare(&ctx, address, 5);
    grpc::health::v1::HealthCheckResponse response;
    grpc::Status s = stub->Check(&ctx, {}, &response);
    std::string state = s.ok() ? grpc::health::v1::HealthCheckResponse::ServingStatus_Name(
                                     response.status())
                               : "UNREACHABLE (" + s.error_message() + ")";
    if (!s.ok()) any_unreachable = true;
    if (!s.ok() || response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
      all_serving = false;
    }
    if (g.json) {
      printf("{\"service\":\"%s\",\"address\":\"%s\",\"status\":\"%s\"}\n", name.c_str(),
             address.c_str(), s.ok() ? state.c_str() : "UNREACHABLE");
    } else {
      printf("%-10s %-22s %s\n", name.c_str(), address.c_str(), state.c_str());
    }
  }
  if (all_serving) return std::nullopt;
  return Failure{any_unreachable ? kUnreachable : kFailed, "not every service is serving"};
}

// ---- import

Result Import(const Client& client, const ImportFlags& f) {
  const std::string& path = f.path;
  const std::string& workspace = f.workspace;
  const bool each_item = f.each_item;
  std::ifstream in(path);
  if (!in) return Failure{kInvalid, "cannot read " + path};
  StatusOr<WorkspaceSpec> spec = client.Spec(workspace);
  if (!spec.ok()) return Fail(spec.status(), "workspace " + workspace);

  grpc::ClientContext ctx;
  client.Prepare(&ctx, client.globals().store, 3600);
  v1::BatchSubmitDemonstrationsResponse response;
  auto stub = client.Store();
  auto writer = stub->BatchSubmitDemonstrations(&ctx, &response);
  JsonlReader reader(in, *spec);
  Progress progress("import " + path, 10000);
  Demonstration demo;
  int64_t sent = 0;
  while (true) {
    StatusOr<bool> next = reader.Next(&demo);
    if (!next.ok()) {
      if (!each_item) {
        // Nothing of the file may be stored: abandon the whole batch.
        ctx.TryCancel();
        writer->Finish().ok();
        progress.Done();
        return Fail(next.status(), path + " (nothing stored)");
      }
      fprintf(stderr, "%s: skipped: %s\n", path.c_str(), next.status().message().c_str());
      continue;
    }
    if (!*next) break;
    v1::BatchSubmitDemonstrationsRequest request;
    request.set_mode(each_item ? v1::EACH_ITEM : v1::ALL_OR_NOTHING);
    request.set_line(reader.line());
    auto* d = request.mutable_item()->mutable_demonstration();
    convert::DemonstrationToProto(demo, d);
    d->set_workspace(workspace);
    if (!writer->Write(request)) break;
    progress.Update(++sent);
  }
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  progress.Done();
  if (!s.ok()) return Fail(s, path + " (nothing stored)");
  if (!PrintedAsJson(client, response)) {
    printf("stored %lld demonstrations from %s (%lld already there)\n",
           static_cast<long long>(response.stored()), path.c_str(),
           static_cast<long long>(response.duplicates()));
    for (const auto& e : response.errors()) printf("  refused: %s\n", e.message().c_str());
  }
  return std::nullopt;
}

// ---- export

Result Export(const Client& client, const ExportFlags& f) {
  const std::string& out_path = f.out;
  const v1::DemonstrationFilter filter = f.filter.Filter();
  std::ofstream file;
  if (!out_path.empty()) {
    file.open(out_path, std::ios::trunc);
    if (!file) return Failure{kInvalid, "cannot write " + out_path};
  }
  std::ostream& out = out_path.empty() ? std::cout : file;
  StatusOr<WorkspaceSpec> spec = client.Spec(filter.workspace());
  if (!spec.ok()) return Fail(spec.status(), "workspace");
  JsonlWriter writer(out);
  v1::ListDemonstrationsRequest request;
  *request.mutable_filter() = filter;
  request.set_page_size(1000);
  int64_t written = 0;
  do {
    v1::ListDemonstrationsResponse page;
    if (Result r = client.Call(&v1::DemonstrationStore::Stub::ListDemonstrations, request, &page,
                               "list demonstrations")) {
      return r;
    }
    for (const auto& d : page.demonstrations()) {
      StatusOr<Demonstration> demo = convert::DemonstrationFromProto(*spec, d);
      if (!demo.ok()) return Fail(demo.status(), d.name());
      if (Status w = writer.Write(*demo); !w.ok()) return Fail(w, "write");
      ++written;
    }
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  out.flush();
  if (!out_path.empty()) {
    fprintf(stderr, "exported %lld demonstrations to %s\n", static_cast<long long>(written),
            out_path.c_str());
  }
  return std::nullopt;
}

// ---- stats

Result Stats(const Client& client, const StatsFlags& f) {
  v1::GetStatisticsRequest request;
  *request.mutable_filter() = f.filter.Filter();
  v1::Statistics stats;
  if (Result r = client.Call(&v1::DemonstrationStore::Stub::GetStatistics, request, &stats,
                             "statistics", 300)) {
    return r;
  }
  if (PrintedAsJson(client, stats)) return std::nullopt;
  printf("demonstrations      %lld\n", static_cast<long long>(stats.demonstrations()));
  printf("structures          %lld\n", static_cast<long long>(stats.structures()));
  printf("demonstrators       %lld\n", static_cast<long long>(stats.demonstrators()));
  printf("state-action pairs  %lld\n", static_cast<long long>(stats.state_action_pairs()));
  printf("by source          ");
  for (const auto& [k, v] : std::map<std::string, int64_t>(stats.by_source().begin(),
                                                           stats.by_source().end())) {
    printf(" %s=%lld", k.c_str(), static_cast<long long>(v));
  }
  printf("\nby block count     ");
  std::map<int, int64_t> blocks;
  for (const auto& [k, v] : stats.by_block_count()) blocks[std::stoi(k)] = v;
  for (const auto& [k, v] : blocks) printf(" %d:%lld", k, static_cast<long long>(v));
  printf("\norder agreement     %.3f pairwise, %.3f modal share (mean over structures with 2+ "
         "demonstrations)\n",
         stats.mean_pairwise_order_agreement(), stats.mean_modal_order_share());
  if (f.per_structure) {
    printf("\n%-16s %-6s %-8s %-9s %-7s %s\n", "structure", "demos", "orders", "pairwise",
           "modal", "grid");
    for (const auto& p : stats.per_structure()) {
      printf("%-16s %-6lld %-8lld %-9.3f %-7.3f %s\n", p.structure().c_str(),
             static_cast<long long>(p.demonstrations()),
             static_cast<long long>(p.distinct_orders()), p.pairwise_order_agreement(),
             p.modal_order_share(), p.grid().c_str());
    }
  }
  return std::nullopt;
}

// ---- structures / demos

Result ListStructures(const Client& client, const ListFlags& f) {
  v1::ListStructuresRequest request;
  request.set_workspace(f.workspace);
  request.set_page_size(f.page_size);
  v1::ListStructuresResponse response;
  if (Result r = client.Call(&v1::DemonstrationStore::Stub::ListStructures, request, &response,
                             "list structures")) {
    return r;
  }
  if (PrintedAsJson(client, response)) return std::nullopt;
  printf("%-16s %-8s %-6s %-6s %s\n", "name", "label", "blocks", "demos", "grid");
  for (const auto& st : response.structures()) {
    printf("%-16s %-8s %-6d %-6lld %s\n", st.name().c_str(), st.label().c_str(), st.block_count(),
           static_cast<long long>(st.demonstration_count()), st.grid().c_str());
  }
  printf("(%d of %lld)\n", response.structures_size(), static_cast<long long>(response.total_size()));
  return std::nullopt;
}

Result ListDemos(const Client& client, const ListFlags& f) {
  v1::ListDemonstrationsRequest request;
  *request.mutable_filter() = f.filter.Filter();
  request.set_page_size(f.page_size);
  v1::ListDemonstrationsResponse response;
  if (Result r = client.Call(&v1::DemonstrationStore::Stub::ListDemonstrations, request,
                             &response, "list demonstrations")) {
    return r;
  }
  if (PrintedAsJson(client, response)) return std::nullopt;
  printf("%-20s %-16s %-10s %-10s %s\n", "name", "structure", "person", "source", "actions");
  for (const auto& d : response.demonstrations()) {
    printf("%-20s %-16s %-10s %-10s %d\n", d.name().c_str(), d.structure().c_str(),
           d.demonstrator().c_str(), v1::DemoSource_Name(d.source()).c_str(), d.actions_size());
  }
  printf("(%d of %lld)\n", response.demonstrations_size(),
         static_cast<long long>(response.total_size()));
  return std::nullopt;
}

// ---- synth

// Human-like synthetic demonstrations (core/synth): patterned and patternless structures, people
// of one of two populations (classic or crowd). Writes the training structures' demonstrations
// to `out_path` and, when `test_path` is set, the unseen test structures' to it.
Result Synth(const SynthFlags& f) {
  const std::string& out_path = f.out;
  const std::string& test_path = f.test_out;
  synth::SynthConfig config = f.config;
  config.population = *synth::ParsePopulation(f.population);
  synth::SynthDataset data = synth::GenerateDataset(WorkspaceSpec::Default(), config);
  if (Status w = synth::WriteJsonl(data.train, out_path); !w.ok()) return Fail(w, out_path);
  if (!test_path.empty()) {
    if (Status w = synth::WriteJsonl(data.test, test_path); !w.ok()) return Fail(w, test_path);
  }
  fprintf(stderr,
          "wrote %zu demonstrations of %d structures by %d people to %s%s (seed %llu, "
          "population %s)\n",
          data.train.size(), config.structures, config.demonstrators, out_path.c_str(),
          test_path.empty() ? ""
                            : (", and " + std::to_string(data.test.size()) + " of " +
                               std::to_string(config.test_structures) +
                               " unseen structures to " + test_path)
                                  .c_str(),
          static_cast<unsigned long long>(config.seed),
          std::string(synth::PopulationName(config.population)).c_str());
  return std::nullopt;
}

// ---- eval

// Downloads a model version from the store and evaluates it here on a JSONL file (the
// demonstrations need not be in the store).
// With `ceilings`, the file's demonstrations must come from the synthetic people of that
// SynthConfig (`rtctl synth` with the same flags): the Bayes ceilings (a) state only, (b) state
// and history, (c) knowing the person are added to the reference figures.
Result Eval(const Client& client, const EvalFlags& f) {
  const std::string& version = f.model;
  const std::string& path = f.file;
  const bool reference = f.reference;
  std::optional<synth::SynthConfig> ceilings;
  if (f.ceilings->count() > 0) {
    ceilings.emplace();
    ceilings->seed = f.ceilings_seed;
    ceilings->population = *synth::ParsePopulation(f.ceilings_population);
  }
  server::StoreClient store(client.Options(client.globals().store));
  const std::string name = ModelName(version);
  StatusOr<server::StoreClient::DownloadedModel> downloaded = store.DownloadModel(name);
  if (!downloaded.ok()) return Fail(downloaded.status(), name);
  StatusOr<artifact::LoadedModel> loaded = artifact::ParseModelArtifact(downloaded->artifact);
  if (!loaded.ok()) return Fail(loaded.status(), name);

  std::ifstream in(path);
  if (!in) return Failure{kInvalid, "cannot read " + path};
  JsonlReader jsonl(in, loaded->spec);
  std::vector<Demonstration> demos;
  Demonstration demo;
  while (true) {
    StatusOr<bool> next = jsonl.Next(&demo);
    if (!next.ok()) return Fail(next.status(), path);
    if (!*next) break;
    demos.push_back(demo);
  }
  const training::ModelPolicy policy = loaded->Policy();
  v1::EvaluationMetrics metrics;
  if (reference) {
    // The rule the trainer fitted on the model's own training data, applied to this file.
    StatusOr<std::optional<training::OrderingRule>> rule = artifact::FittedRuleOf(loaded->metadata);
    if (!rule.ok()) return Fail(rule.status(), name);
    StatusOr<training::EvaluationWithBaselines> result =
        training::EvaluateWithBaselines(policy, demos, *rule);
    if (!result.ok()) return Fail(result.status(), path);
    artifact::EvaluationToProto(*result, &metrics);
  } else {
    StatusOr<training::EvaluationResult> result = training::Evaluate(policy, demos);
    if (!result.ok()) return Fail(result.status(), path);
    artifact::MetricsToProto(*result, &metrics);
  }
  if (ceilings) {
    const synth::SynthDataset data = synth::GenerateDataset(loaded->spec, *ceilings);
    std::vector<synth::GeneratedStructure> structures = data.train_structures;
    structures.insert(structures.end(), data.test_structures.begin(), data.test_structures.end());
    StatusOr<synth::Ceilings> c = synth::ComputeCeilings(
        structures, data.persons(), demos, synth::CeilingOptionsFor(ceilings->population));
    if (!c.ok()) return Fail(c.status().WithContext("--ceilings-synth-seed"), path);
    (*metrics.mutable_reference())["ceiling_state_top1"] = c->state_only.expected;
    (*metrics.mutable_reference())["ceiling_history_top1"] = c->state_and_history.expected;
    (*metrics.mutable_reference())["ceiling_person_top1"] = c->known_person.expected;
  }
  if (client.globals().json) {
    metrics.clear_per_structure();
    printf("%s\n", ToJson(metrics).c_str());
    return std::nullopt;
  }
  // The paper's test figures (docs/design.md) beside ours: context, not a target (docs/results.md).
  printf("%s on %s: %lld states of %d structures\n\n", downloaded->model.name().c_str(),
         path.c_str(), static_cast<long long>(metrics.states()), metrics.structures());
  printf("%-34s %-16s %s\n", "", "paper (unseen)", "this model");
  constexpr double kPaperTopK[5] = {75.6, 83.1, 87.4, 90.4, 92.1};
  for (int k = 0; k < metrics.top_k_accuracy_size() && k < 5; ++k) {
    printf("top-%d state accuracy               %5.1f%%           %5.1f%%\n", k + 1, kPaperTopK[k],
           100 * metrics.top_k_accuracy(k));
  }
  printf("structures entirely right          34 of 50         %d of %d\n",
         metrics.structures_all_correct(), metrics.structures());
  printf("structures over 75%% right          45 of 50         %d of %d\n",
         metrics.structures_over_75(), metrics.structures());
  printf("greedy roll-outs complete, masked  -                %d of %d\n",
         metrics.rollout_complete_masked(), metrics.structures());
  printf("  unmasked                         -                %d of %d\n",
         metrics.rollout_complete_unmasked(), metrics.structures());
  printf("mean NLL (nats per state)          -                %.4f\n", metrics.nll());
  printf("demonstrations entirely right      -                %d of %d\n",
         metrics.demonstrations_all_correct(), metrics.demonstrations());
  if (!metrics.best_rule().empty()) {
    printf("best fitted rule                   %s\n", metrics.best_rule().c_str());
  }
  const std::map<std::string, double> references(metrics.reference().begin(),
                                                 metrics.reference().end());  // in name order
  for (const auto& [name, value] : references) {
    if (name.ends_with("_top1")) {
      printf("%-34s -                %5.1f%%\n", name.c_str(), 100 * value);
    } else {  // a count of demonstrations or structures
      printf("%-34s -                %.0f\n", name.c_str(), value);
    }
  }
  return std::nullopt;
}

// ---- models

Result ListModels(const Client& client) {
  v1::ListModelsRequest request;
  request.set_page_size(1000);
  v1::ListModelsResponse response;
  if (Result r = client.Call(&v1::DemonstrationStore::Stub::ListModels, request, &response,
                             "list models")) {
    return r;
  }
  if (PrintedAsJson(client, response)) return std::nullopt;
  printf("%-12s %-10s %-12s %-18s %-8s %s\n", "name", "size", "production", "training job",
         "top-1", "sha256");
  for (const auto& m : response.models()) {
    const double top1 = m.metrics().top_k_accuracy_size() > 0 ? m.metrics().top_k_accuracy(0) : 0;
    printf("%-12s %-10lld %-12s %-18s %-8.3f %.16s\n", m.name().c_str(),
           static_cast<long long>(m.artifact_size_bytes()), m.production() ? "yes" : "",
           m.training_job().c_str(), top1, m.artifact_sha256().c_str());
  }
  return std::nullopt;
}

Result PromoteModel(const Client& client, const std::string& version) {
  v1::PromoteModelRequest request;
  request.set_name(ModelName(version));
  v1::Model model;
  if (Result r = client.Call(&v1::DemonstrationStore::Stub::PromoteModel, request, &model,
                             "promote " + request.name())) {
    return r;
  }
  if (!PrintedAsJson(client, model)) printf("%s is production\n", model.name().c_str());
  return std::nullopt;
}

void AddFilterFlags(CLI::App* cmd, FilterFlags* f) {
  cmd->add_option("--demonstrator", f->demonstrators, "Only these demonstrators");
  cmd->add_option("--structure", f->structures, "Only these structures (structures/{id})");
  cmd->add_option("--workspace", f->workspace,
                  "Workspace (workspaces/{id}); default workspaces/default");
}

void AddDataCommands(CLI::App& app, Runner& run) {
  HealthFlags& health_flags = run.KeepFlags<HealthFlags>();
  auto* health = app.add_subcommand("health", "Health of the services (all by default)");
  health->add_option("services", health_flags.services, "store, trainer, predictor, gateway");
  run.Bind(health, [&run, &health_flags] { return Health(run.client, health_flags.services); });

  ImportFlags& import_flags = run.KeepFlags<ImportFlags>();
  auto* import = app.add_subcommand(
      "import", "Load an interchange JSONL file; a bad line fails the whole file");
  import->add_option("file", import_flags.path, "JSONL file")
      ->required()
      ->check(CLI::ExistingFile);
  import->add_option("--workspace", import_flags.workspace, "Target workspace")
      ->capture_default_str();
  import->add_flag("--each-item", import_flags.each_item,
                   "Store the good lines and report the bad ones instead of refusing the file");
  run.Bind(import, [&run, &import_flags] { return Import(run.client, import_flags); });

  ExportFlags& export_flags = run.KeepFlags<ExportFlags>();
  auto* exp = app.add_subcommand("export", "Write demonstrations as interchange JSONL");
  exp->add_option("--out", export_flags.out, "File (default: standard output)");
  AddFilterFlags(exp, &export_flags.filter);
  run.Bind(exp, [&run, &export_flags] { return Export(run.client, export_flags); });

  StatsFlags& stats_flags = run.KeepFlags<StatsFlags>();
  auto* stats = app.add_subcommand("stats", "Counts and how much demonstrators agree on orders");
  stats->add_flag("--per-structure", stats_flags.per_structure, "One line per structure");
  AddFilterFlags(stats, &stats_flags.filter);
  run.Bind(stats, [&run, &stats_flags] { return Stats(run.client, stats_flags); });

  ListFlags& list_flags = run.KeepFlags<ListFlags>();
  auto* structs = app.add_subcommand("structures", "Structures in the store");
  auto* structs_list = structs->add_subcommand("list", "List structures");
  structs->require_subcommand(1);
  structs_list->add_option("--page-size", list_flags.page_size)->capture_default_str();
  structs_list->add_option("--workspace", list_flags.workspace);
  run.Bind(structs_list, [&run, &list_flags] { return ListStructures(run.client, list_flags); });

  auto* demos = app.add_subcommand("demos", "Demonstrations in the store");
  demos->require_subcommand(1);
  auto* demos_list = demos->add_subcommand("list", "List demonstrations");
  demos_list->add_option("--page-size", list_flags.page_size)->capture_default_str();
  AddFilterFlags(demos_list, &list_flags.filter);
  run.Bind(demos_list, [&run, &list_flags] { return ListDemos(run.client, list_flags); });
}

void AddSynthCommand(CLI::App& app, Runner& run) {
  SynthFlags& f = run.KeepFlags<SynthFlags>();
  auto* synth = app.add_subcommand(
      "synth", "Write human-like synthetic demonstrations (interchange JSONL)");
  synth->add_option("--out", f.out, "JSONL file of the training structures' demonstrations")
      ->required();
  synth->add_option("--test-out", f.test_out, "JSONL file of the unseen test structures'");
  synth->add_option("--structures", f.config.structures, "Training structures")
      ->capture_default_str();
  synth->add_option("--test-structures", f.config.test_structures,
                    "Unseen test structures (none equal to a training one), for --test-out")
      ->capture_default_str();
  synth->add_option("--demonstrators", f.config.demonstrators,
                    "Synthetic people (p01, p02, ...), each with a strategy of their own")
      ->capture_default_str();
  synth->add_option("--per-structure", f.config.demos_per_structure,
                    "Demonstrations per structure")
      ->capture_default_str();
  synth->add_option("--patternless", f.config.patternless_fraction,
                    "Fraction of patternless structures")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  synth->add_option("--seed", f.config.seed,
                    "Seed of every random choice: the same seed writes the same files")
      ->capture_default_str();
  synth->add_option("--population", f.population,
                    "Which synthetic people: classic (one fixed order each, uniform slips) or "
                    "crowd (soft strategies that may switch mid-build, local slips in bursts)")
      ->check(CLI::IsMember({"classic", "crowd"}))
      ->capture_default_str();
  run.Bind(synth, [&f] { return Synth(f); });
}

void AddModelCommands(CLI::App& app, Runner& run) {
  auto* models = app.add_subcommand("models", "The model registry");
  models->require_subcommand(1);
  run.Bind(models->add_subcommand("list", "List model versions"),
           [&run] { return ListModels(run.client); });
  std::string& version = run.KeepFlags<std::string>();
  auto* promote = models->add_subcommand("promote", "Make a version the production model");
  promote->add_option("version", version, "7 or models/7")->required();
  run.Bind(promote, [&run, &version] { return PromoteModel(run.client, version); });

  EvalFlags& f = run.KeepFlags<EvalFlags>();
  auto* eval = app.add_subcommand(
      "eval", "Evaluate a model version on a JSONL file, as the paper reports it");
  eval->add_option("--model", f.model, "Version (7, models/7 or production)")->required();
  eval->add_option("file", f.file, "JSONL demonstrations")->required()->check(CLI::ExistingFile);
  eval->add_flag("--reference", f.reference,
                 "Also the trivial rules' top-1 (row-major, uniform)");
  CLI::Option* ceilings = eval->add_option(
      "--ceilings-synth-seed", f.ceilings_seed,
      "The file came from `rtctl synth --seed N` (default sizes): also the ceilings of what any "
      "predictor can reach on it (state only, with the history, knowing the person)");
  f.ceilings = ceilings;
  eval->add_option("--ceilings-synth-population", f.ceilings_population,
                   "With --ceilings-synth-seed: the file came from `rtctl synth --population P`")
      ->check(CLI::IsMember({"classic", "crowd"}))
      ->needs(ceilings)
      ->capture_default_str();
  run.Bind(eval, [&run, &f] { return Eval(run.client, f); });
}

}  // namespace

void AddStoreCommands(CLI::App& app, Runner& run) {
  AddDataCommands(app, run);
  AddSynthCommand(app, run);
  AddModelCommands(app, run);
}

}  // namespace robotteam::rtctl
