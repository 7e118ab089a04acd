#include "services/common/convert.h"

#include <charconv>

#include "core/replay.h"
#include "core/structure.h"

namespace robotteam::convert {

StatusOr<WorkspaceSpec> SpecFromProto(const v1::WorkspaceSpec& proto) {
  std::vector<BlockType> types;
  for (int i = 0; i < proto.block_types_size(); ++i) {
    const auto& t = proto.block_types(i);
    if (t.symbol().size() != 1) {
      return Status::InvalidArgument("block_types[" + std::to_string(i) +
                                     "].symbol: must be one character, got \"" + t.symbol() +
                                     "\"");
    }
    types.push_back({t.name(), t.symbol()[0]});
  }
  return WorkspaceSpec::Create(proto.levels(), proto.rows(), proto.cols(), std::move(types));
}

void SpecToProto(const WorkspaceSpec& spec, v1::WorkspaceSpec* proto) {
  proto->set_levels(spec.levels());
  proto->set_rows(spec.rows());
  proto->set_cols(spec.cols());
  proto->clear_block_types();
  for (const auto& t : spec.block_types()) {
    auto* out = proto->add_block_types();
    out->set_name(t.name);
    out->set_symbol(std::string(1, t.symbol));
  }
}

StatusOr<Action> ActionFromProto(const WorkspaceSpec& spec, const v1::Action& proto) {
  std::optional<int> block = spec.BlockByName(proto.block());
  if (!block) {
    std::string known;
    for (const auto& t : spec.block_types()) known += (known.empty() ? "" : ", ") + t.name;
    return Status::InvalidArgument("field \"block\": unknown block \"" + proto.block() +
                                   "\" (expected " + known + ")");
  }
  return Action{Cell{proto.level(), proto.row(), proto.col()}, *block};
}

void ActionToProto(const WorkspaceSpec& spec, const Action& action, v1::Action* proto) {
  proto->set_level(action.cell.level);
  proto->set_row(action.cell.row);
  proto->set_col(action.cell.col);
  proto->set_block(spec.BlockName(action.block));
}

v1::DemoSource SourceToProto(DemoSource source) {
  switch (source) {
    case DemoSource::kArTablet: return v1::AR_TABLET;
    case DemoSource::kSimulator: return v1::SIMULATOR;
    case DemoSource::kSynthetic: return v1::SYNTHETIC;
    case DemoSource::kUnspecified: break;
  }
  return v1::DEMO_SOURCE_UNSPECIFIED;
}

DemoSource SourceFromProto(v1::DemoSource source) {
  switch (source) {
    case v1::AR_TABLET: return DemoSource::kArTablet;
    case v1::SIMULATOR: return DemoSource::kSimulator;
    case v1::SYNTHETIC: return DemoSource::kSynthetic;
    default: break;
  }
  return DemoSource::kUnspecified;
}

StatusOr<Demonstration> DemonstrationFromProto(const WorkspaceSpec& spec,
                                               const v1::Demonstration& proto) {
  Demonstration demo;
  StatusOr<Structure> structure = Structure::Parse(spec, proto.grid());
  if (!structure.ok()) return structure.status().WithContext("grid");
  demo.structure = std::move(*structure);
  demo.structure_id = proto.structure_label();
  demo.demonstrator = proto.demonstrator();
  demo.source = SourceFromProto(proto.source());
  // A valid demonstration places one block per filled cell, so no more actions than cells;
  // checked before converting any, so a request padded with actions costs nothing more.
  if (proto.actions_size() > spec.cell_count()) {
    return Status::InvalidArgument(
        "actions: " + std::to_string(proto.actions_size()) + " placements, over the limit of " +
        std::to_string(spec.cell_count()) +
        " (max_actions_per_demonstration: one per cell of the workspace)");
  }
  demo.actions.reserve(proto.actions_size());
  for (int i = 0; i < proto.actions_size(); ++i) {
    StatusOr<Action> action = ActionFromProto(spec, proto.actions(i));
    if (!action.ok()) return action.status().WithContext("step " + std::to_string(i + 1));
    demo.actions.push_back(*action);
  }
  return demo;
}

void DemonstrationToProto(const Demonstration& demo, v1::Demonstration* proto) {
  const WorkspaceSpec& spec = demo.structure.spec();
  proto->set_grid(demo.structure.ToText());
  proto->set_structure_label(demo.structure_id);
  proto->set_demonstrator(demo.demonstrator);
  proto->set_source(SourceToProto(demo.source));
  proto->clear_actions();
  for (const Action& a : demo.actions) ActionToProto(spec, a, proto->add_actions());
}

StatusOr<int64_t> ParseName(std::string_view name, std::string_view collection) {
  auto bad = [&] {
    return Status::InvalidArgument("name \"" + std::string(name) + "\": expected " +
                                   std::string(collection) + "/{id}");
  };
  if (name.size() <= collection.size() + 1 || name.substr(0, collection.size()) != collection ||
      name[collection.size()] != '/') {
    return bad();
  }
  std::string_view digits = name.substr(collection.size() + 1);
  int64_t id = 0;
  auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), id);
  if (ec != std::errc() || end != digits.data() + digits.size() || id <= 0) return bad();
  return id;
}

std::string MakeName(std::string_view collection, int64_t id) {
  return std::string(collection) + "/" + std::to_string(id);
}

StatusOr<std::string> ParseWorkspaceName(std::string_view name) {
  if (name.empty()) return std::string("default");
  constexpr std::string_view kPrefix = "workspaces/";
  if (name.substr(0, kPrefix.size()) != kPrefix || name.size() == kPrefix.size()) {
    return Status::InvalidArgument("workspace \"" + std::string(name) +
                                   "\": expected workspaces/{id}");
  }
  return std::string(name.substr(kPrefix.size()));
}

void MillisToTimestamp(int64_t unix_ms, google::protobuf::Timestamp* ts) {
  int64_t seconds = unix_ms / 1000;
  int64_t ms = unix_ms % 1000;
  if (ms < 0) {
    ms += 1000;
    --seconds;
  }
  ts->set_seconds(seconds);
  ts->set_nanos(static_cast<int32_t>(ms * 1'000'000));
}

int64_t TimestampToMillis(const google::protobuf::Timestamp& ts) {
  return ts.seconds() * 1000 + ts.nanos() / 1'000'000;
}

StatusOr<int64_t> ParsePageToken(std::string_view token) {
  if (token.empty()) return int64_t{0};
  int64_t id = 0;
  auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), id);
  if (ec != std::errc() || end != token.data() + token.size() || id <= 0) {
    return Status::InvalidArgument("page_token \"" + std::string(token) +
                                   "\" is not one this service issued");
  }
  return id;
}

std::string MakePageToken(int64_t after_id) {
  return after_id == 0 ? std::string() : std::to_string(after_id);
}

StatusOr<std::vector<Action>> PlanActions(const WorkspaceSpec& spec, const v1::Plan& plan) {
  std::vector<Action> actions;
  for (int i = 0; i < plan.steps_size(); ++i) {
    const std::string step = "plan: step " + std::to_string(i + 1);
    StatusOr<Action> a = ActionFromProto(spec, plan.steps(i).action());
    if (!a.ok()) return a.status().WithContext(step);
    if (!spec.Contains(a->cell)) {
      return Status::InvalidArgument(step + ": " + DescribeCell(a->cell) + " is outside the " +
                                     spec.ToString() + " workspace");
    }
    actions.push_back(*a);
  }
  return actions;
}


StatusOr<CheckedPlan> CheckPlan(const WorkspaceSpec& spec, const v1::Plan& plan) {
  if (plan.steps_size() == 0) return Status::InvalidArgument("plan: no steps");
  StatusOr<std::vector<Action>> actions = PlanActions(spec, plan);
  if (!actions.ok()) return actions.status();
  Structure built(spec);
  for (const Action& a : *actions) built.Set(a.cell, a.block);
  Demonstration as_demo{.structure = built, .actions = *actions};
  RT_RETURN_IF_ERROR(ValidateDemonstration(as_demo).WithContext("plan"));
  if (!plan.grid().empty()) {
    StatusOr<Structure> grid = Structure::Parse(spec, plan.grid());
    if (!grid.ok()) return grid.status().WithContext("plan.grid");
    if (!(*grid == built)) {
      return Status::InvalidArgument("plan.grid: the steps build " + built.ToText() + ", not " +
                                     plan.grid());
    }
  }
  return CheckedPlan{.actions = *std::move(actions), .structure = std::move(built)};
}

}  // namespace robotteam::convert
