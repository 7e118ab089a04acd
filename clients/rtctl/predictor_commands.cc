// rtctl's commands over the predictor: plan (as a sequence of grids, like the paper's Fig. 9),
// predict and serving.
#include <CLI/CLI.hpp>
#include <cctype>
#include <cstdio>

#include "clients/common/pictures.h"
#include "clients/rtctl/rtctl.h"
#include "core/structure.h"
#include "services/common/convert.h"

namespace robotteam::rtctl {
namespace {

struct PlanFlags {
  std::string grid;
  int beam = 0;
  std::string model;
  std::string person;
  std::string png;
  int per_row = 5;
};

struct PredictFlags {
  std::string grid;
  std::string built;
  std::vector<std::string> after;  // cells "level,row,col", in placement order
  std::string model;
  std::string person;
  int top_k = 5;
  bool raw = false;
};

// A personalised model falls back to its "unknown person" row for a name it does not know;
// say so, since the plan is then not that person's. Only for the serving model (a pinned
// --model is not looked up).
void NoteUnknownPerson(const Client& client, const std::string& person, const std::string& model) {
  if (person.empty() || !model.empty()) return;
  v1::ServingModel serving;
  if (client.Call(&v1::Predictor::Stub::GetServingModel, {}, &serving, "serving model")) return;
  const v1::ModelArchitecture& a = serving.architecture();
  if (a.demonstrator_embedding_dim() == 0) {
    fprintf(stderr, "note: %s does not know who is building; --as %s changes nothing\n",
            serving.model().c_str(), person.c_str());
    return;
  }
  for (const std::string& d : a.demonstrators()) {
    if (d == person) return;
  }
  fprintf(stderr, "note: %s has not seen %s; planning as an unknown person\n",
          serving.model().c_str(), person.c_str());
}

// "level,row,col" cells in order, each given the block the target has there.
StatusOr<std::vector<v1::Action>> ActionsAt(const WorkspaceSpec& spec, const std::string& grid,
                                            const std::vector<std::string>& cells) {
  StatusOr<Structure> target = Structure::Parse(spec, grid);
  if (!target.ok()) return target.status().WithContext("grid");
  std::vector<v1::Action> out;
  for (size_t i = 0; i < cells.size(); ++i) {
    const std::string where = "--after " + cells[i] + " (step " + std::to_string(i + 1) + ")";
    Cell c{};
    char extra = 0;
    if (std::sscanf(cells[i].c_str(), "%d,%d,%d%c", &c.level, &c.row, &c.col, &extra) != 3) {
      return Status::InvalidArgument(where + ": expected level,row,col");
    }
    if (!spec.Contains(c)) {
      return Status::InvalidArgument(where + ": outside the " + spec.ToString() + " workspace");
    }
    const std::optional<int> block = target->BlockAt(c);
    if (!block) return Status::InvalidArgument(where + ": the structure has no block there");
    v1::Action a;
    convert::ActionToProto(spec, Action{c, *block}, &a);
    out.push_back(std::move(a));
  }
  return out;
}

// One step's picture: the levels side by side; placed blocks by their symbol, the step's new
// block in upper case (or '#'), cells still to build as ':'.
std::vector<std::string> StepLines(const Structure& target, const Structure& built,
                                   const std::optional<Cell>& added) {
  const WorkspaceSpec& spec = target.spec();
  std::vector<std::string> lines(spec.rows());
  for (int row = 0; row < spec.rows(); ++row) {
    for (int level = 0; level < spec.levels(); ++level) {
      if (level > 0) lines[row] += "  ";
      for (int col = 0; col < spec.cols(); ++col) {
        const Cell c{level, row, col};
        char ch = '.';
        if (auto b = built.BlockAt(c)) {
          ch = spec.block_types()[*b].symbol;
          if (added && *added == c) ch = std::isalpha(ch) ? static_cast<char>(std::toupper(ch)) : '#';
        } else if (target.BlockAt(c)) {
          ch = ':';
        }
        lines[row] += ch;
      }
    }
  }
  return lines;
}

void PrintPlanGrids(const Structure& target, const std::vector<Action>& actions,
                    const std::vector<double>& probabilities, int per_row) {
  const WorkspaceSpec& spec = target.spec();
  const int width = spec.levels() * spec.cols() + 2 * (spec.levels() - 1);
  Structure built(spec);
  for (size_t start = 0; start < actions.size(); start += per_row) {
    const size_t end = std::min(actions.size(), start + per_row);
    std::vector<std::string> block(spec.rows() + 1);
    for (size_t i = start; i < end; ++i) {
      built.Set(actions[i].cell, actions[i].block);
      char title[64];
      snprintf(title, sizeof title, "%zu: p=%.2f", i + 1, probabilities[i]);
      std::string t = title;
      t.resize(std::max<size_t>(t.size(), width), ' ');
      block[0] += t + "    ";
      auto lines = StepLines(target, built, actions[i].cell);
      for (int r = 0; r < spec.rows(); ++r) {
        std::string l = lines[r];
        l.resize(t.size(), ' ');
        block[r + 1] += l + "    ";
      }
    }
    for (const auto& l : block) printf("%s\n", l.c_str());
    printf("\n");
  }
}

Result PlanCommand(const Client& client, const PlanFlags& f) {
  v1::PlanRequest request;
  request.set_grid(f.grid);
  if (f.beam > 1) {
    request.set_strategy(v1::BEAM);
    request.set_beam_width(f.beam);
  }
  if (!f.model.empty()) request.mutable_selector()->set_model(ModelName(f.model));
  request.mutable_selector()->set_demonstrator(f.person);
  NoteUnknownPerson(client, f.person, f.model);
  v1::PlanResponse response;
  if (Result r = client.Call(&v1::Predictor::Stub::Plan, request, &response, "plan")) return r;
  const v1::Plan& plan = response.plan();
  StatusOr<Structure> target = Structure::ParseValid(WorkspaceSpec::Default(), plan.grid());
  std::vector<Action> actions;
  std::vector<double> probabilities;
  if (target.ok()) {
    for (const auto& step : plan.steps()) {
      StatusOr<Action> a = convert::ActionFromProto(target->spec(), step.action());
      if (!a.ok()) return Fail(a.status(), "plan from the predictor");
      actions.push_back(*a);
      probabilities.push_back(step.probability());
    }
  }
  if (!f.png.empty()) {
    if (!target.ok()) return Fail(target.status(), "--png");
    if (Status w = pictures::WritePlanPng(*target, actions, f.png); !w.ok()) return Fail(w, "--png");
    fprintf(stderr, "plan picture written to %s\n", f.png.c_str());
  }
  if (PrintedAsJson(client, plan)) return std::nullopt;
  // The header names the search, so a beam plan is not taken for a greedy one.
  const bool beam = f.beam > 1;
  const std::string search = beam ? "beam search plan (width " + std::to_string(f.beam) + ")"
                                  : "greedy plan";
  printf("%s of %s by %s: %d steps, log-likelihood %.3f\n", search.c_str(), plan.grid().c_str(),
         plan.model().c_str(), plan.steps_size(), plan.log_likelihood());
  printf("  (%s)\n", beam ? "the most probable whole sequence the search found"
                          : "the most probable valid block at each step");
  if (target.ok()) {
    std::string symbols;
    for (const BlockType& t : target->spec().block_types()) {
      symbols += std::string(symbols.empty() ? "" : ", ") + t.symbol + " " + t.name;
    }
    printf("each step: its levels side by side, bottom first; %s; upper case the block\n"
           "it places, ':' a cell still to build, '.' empty; p the model's probability of it\n\n",
           symbols.c_str());
    PrintPlanGrids(*target, actions, probabilities, f.per_row);
  } else {
    for (const auto& step : plan.steps()) printf("%s\n", ToJson(step).c_str());
  }
  return std::nullopt;
}

Result Predict(const Client& client, const PredictFlags& f) {
  v1::PredictNextRequest request;
  request.set_grid(f.grid);
  request.set_built_grid(f.built);
  StatusOr<std::vector<v1::Action>> after = ActionsAt(WorkspaceSpec::Default(), f.grid, f.after);
  if (!after.ok()) return Fail(after.status(), "predict");
  for (v1::Action& a : *after) *request.add_actions_so_far() = std::move(a);
  request.set_top_k(f.top_k);
  request.set_raw_distribution(f.raw);
  if (!f.model.empty()) request.mutable_selector()->set_model(ModelName(f.model));
  request.mutable_selector()->set_demonstrator(f.person);
  NoteUnknownPerson(client, f.person, f.model);
  v1::PredictNextResponse response;
  if (Result r = client.Call(&v1::Predictor::Stub::PredictNext, request, &response, "predict")) {
    return r;
  }
  if (PrintedAsJson(client, response)) return std::nullopt;
  printf("next actions by %s:\n", response.model().c_str());
  for (const auto& a : response.actions()) {
    printf("  %5.1f%%  %s at (level %d, row %d, col %d)%s\n", 100 * a.probability(),
           a.action().block().c_str(), a.action().level(), a.action().row(), a.action().col(),
           a.valid() ? "" : "  (not valid now)");
  }
  return std::nullopt;
}

Result Serving(const Client& client) {
  v1::ServingModel model;
  if (Result r = client.Call(&v1::Predictor::Stub::GetServingModel, {}, &model, "serving model")) {
    return r;
  }
  if (!PrintedAsJson(client, model)) {
    printf("%s%s\n", model.model().empty() ? "(no model loaded yet)" : model.model().c_str(),
           model.pinned() ? " (pinned)" : "");
  }
  return std::nullopt;
}

}  // namespace

void AddPredictorCommands(CLI::App& app, Runner& run) {
  PlanFlags& f = run.KeepFlags<PlanFlags>();
  auto* plan = app.add_subcommand("plan", "Plan a structure's whole build as a person would");
  plan->add_option("grid", f.grid, "The structure (text form, levels separated by '|')")->required();
  plan->add_option("--beam", f.beam, "Beam search of this width (default: greedy)")
      ->check(CLI::Range(1, 64));
  plan->add_option("--model", f.model, "Version to use (default: the serving model)");
  plan->add_option("--as", f.person, "Plan as this person would (personalised models)");
  plan->add_option("--png", f.png, "Also write the plan as a picture");
  plan->add_option("--per-row", f.per_row, "Steps per row of grids")->capture_default_str();
  run.Bind(plan, [&run, &f] { return PlanCommand(run.client, f); });

  PredictFlags& p = run.KeepFlags<PredictFlags>();
  auto* predict = app.add_subcommand("predict", "The next actions a person would take");
  predict->add_option("grid", p.grid, "The structure (text form)")->required();
  predict->add_option("--built", p.built, "What is built so far (text form; state-only models)");
  predict->add_option("--after", p.after,
                      "The cells placed so far, in order, as level,row,col (history-aware "
                      "models need the order)");
  predict->add_option("--model", p.model, "Version to use (default: the serving model)");
  predict->add_option("--as", p.person, "Predict for this person (personalised models)");
  predict->add_option("--top-k", p.top_k)->capture_default_str();
  predict->add_flag("--raw", p.raw, "The model's raw distribution, invalid actions included");
  run.Bind(predict, [&run, &p] { return Predict(run.client, p); });

  run.Bind(app.add_subcommand("serving", "Which model the predictor serves"),
           [&run] { return Serving(run.client); });
}

}  // namespace robotteam::rtctl
