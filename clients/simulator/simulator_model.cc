#include "clients/simulator/simulator_model.h"

#include <charconv>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <utility>

#include "core/jsonl.h"
#include "core/sha256.h"

namespace robotteam::simulator {
namespace {

std::string TypeNames(const WorkspaceSpec& spec) {
  std::string out;
  for (const BlockType& t : spec.block_types()) {
    if (!out.empty()) out += ',';
    out += t.name;
  }
  return out;
}

// Counts of each block type in `s`.
std::vector<int> Needs(const Structure& s) {
  std::vector<int> needs(static_cast<size_t>(s.spec().type_count()), 0);
  for (int8_t b : s.cells()) {
    if (b != Structure::kEmpty) ++needs[static_cast<size_t>(b)];
  }
  return needs;
}

std::string RandomNonce() {
  std::random_device device;
  char buffer[17];
  std::snprintf(buffer, sizeof buffer, "%08x%08x", device(), device());
  return buffer;
}

}  // namespace

StatusOr<std::vector<Target>> ReadTargets(std::istream& in, const WorkspaceSpec& spec,
                                          std::string_view source_name) {
  const std::string where(source_name);
  std::vector<Target> targets;
  std::set<std::string> seen;  // canonical grids already listed
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const size_t start = line.find_first_not_of(" \t\r");
    if (start == std::string::npos || line[start] == '#') continue;
    const std::string prefix = where + ": line " + std::to_string(n) + ": ";
    std::string grid;
    std::string label;
    if (line[start] == '{') {
      nlohmann::json j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
      if (j.is_discarded() || !j.is_object()) {
        return Status::InvalidArgument(prefix + "not valid JSON");
      }
      if (!j.contains("grid") || !j["grid"].is_string()) {
        return Status::InvalidArgument(prefix + "expected a \"grid\" string");
      }
      grid = j["grid"].get<std::string>();
      if (j.contains("structure_id") && j["structure_id"].is_string()) {
        label = j["structure_id"].get<std::string>();
      }
    } else {
      const size_t end = line.find_last_not_of(" \t\r");
      grid = line.substr(start, end - start + 1);
    }
    StatusOr<Structure> s = Structure::ParseValid(spec, grid);
    if (!s.ok()) return s.status().WithContext(prefix.substr(0, prefix.size() - 2));
    if (!seen.insert(s->ToText()).second) continue;
    targets.push_back(Target{std::move(label), std::move(*s)});
  }
  if (in.bad()) return Status::InvalidArgument(where + ": read error");
  if (targets.empty()) return Status::InvalidArgument(where + ": no structures");
  return targets;
}

StatusOr<std::vector<Target>> ReadTargetsFile(const std::string& path, const WorkspaceSpec& spec) {
  std::ifstream in(path);
  if (!in) return Status::InvalidArgument("cannot read " + path);
  return ReadTargets(in, spec, path);
}

StatusOr<std::vector<int>> ParseMaterial(const WorkspaceSpec& spec, std::string_view text) {
  const std::string where = "material \"" + std::string(text) + "\": ";
  std::vector<int> counts;
  size_t pos = 0;
  for (;;) {
    const size_t comma = text.find(',', pos);
    const std::string_view part =
        text.substr(pos, comma == std::string_view::npos ? std::string_view::npos : comma - pos);
    int value = -1;
    const auto [end, error] = std::from_chars(part.data(), part.data() + part.size(), value);
    if (part.empty() || error != std::errc() || end != part.data() + part.size() || value < 0 ||
        value > Session::kMaxMaterial) {
      return Status::InvalidArgument(where + "\"" + std::string(part) +
                                     "\" is not a count from 0 to " +
                                     std::to_string(Session::kMaxMaterial));
    }
    counts.push_back(value);
    if (comma == std::string_view::npos) break;
    pos = comma + 1;
  }
  if (static_cast<int>(counts.size()) != spec.type_count()) {
    return Status::InvalidArgument(where + "expected " + std::to_string(spec.type_count()) +
                                   " counts (" + TypeNames(spec) + ")");
  }
  return counts;
}

Session::Session(WorkspaceSpec spec, std::vector<Target> targets,
                 std::optional<std::vector<int>> material)
    : spec_(spec),
      targets_(std::move(targets)),
      draft_(spec),
      state_(Structure(spec)),
      material_(static_cast<size_t>(spec.type_count()), 0),
      session_nonce_(RandomNonce()) {
  if (material) {
    material_ = *material;
    material_chosen_ = true;
  }
  if (targets_.empty()) {
    mode_ = Mode::kDesign;
    FollowTargetMaterial();
  } else {
    Build(targets_[0].structure, 0, targets_[0].label);
  }
}

void Session::Build(Structure target, int index, std::string label) {
  mode_ = Mode::kBuild;
  state_ = State(std::move(target));
  target_index_ = index;
  target_label_ = std::move(label);
  placements_.clear();
  stored_name_.clear();
  ++attempt_;
  FollowTargetMaterial();
}

void Session::FollowTargetMaterial() {
  if (!material_chosen_) material_ = Needs(target());
}

Status Session::SelectTarget(int index) {
  if (targets_.empty()) {
    return Status::FailedPrecondition("there are no structures to choose from (see --structures)");
  }
  const int n = static_cast<int>(targets_.size());
  index = ((index % n) + n) % n;
  Build(targets_[static_cast<size_t>(index)].structure, index,
        targets_[static_cast<size_t>(index)].label);
  return Status::Ok();
}

Status Session::Place(const Cell& cell) {
  if (mode_ != Mode::kBuild) {
    return Status::FailedPrecondition("designing: press b to start building this structure");
  }
  if (!stored_name_.empty()) {
    return Status::FailedPrecondition("already stored as " + stored_name_ +
                                      "; reset to build it again");
  }
  const Action action{cell, current_block_};
  RT_RETURN_IF_ERROR(state_.Check(action));
  if (material_left(current_block_) <= 0) {
    return Status::InvalidArgument("no " + spec_.BlockName(current_block_) +
                                   " left in the material area (all " +
                                   std::to_string(material_total(current_block_)) + " used)");
  }
  RT_RETURN_IF_ERROR(state_.Apply(action));
  placements_.push_back(action);
  return Status::Ok();
}

Status Session::Undo() {
  if (mode_ != Mode::kBuild) return Status::FailedPrecondition("designing: nothing to undo");
  if (!stored_name_.empty()) {
    return Status::FailedPrecondition("already stored as " + stored_name_ +
                                      "; reset to build it again");
  }
  if (placements_.empty()) return Status::FailedPrecondition("nothing to undo");
  // State has no removal: replaying the remaining placements rebuilds it exactly, and a
  // building has at most a few dozen blocks.
  std::vector<Action> kept(placements_.begin(), placements_.end() - 1);
  State rebuilt(state_.target());
  for (const Action& a : kept) {
    Status s = rebuilt.Apply(a);
    if (!s.ok()) return Status::Internal("undo: replaying the placements failed: " + s.message());
  }
  state_ = std::move(rebuilt);
  placements_ = std::move(kept);
  return Status::Ok();
}

Status Session::Reset() {
  if (mode_ != Mode::kBuild) return Status::FailedPrecondition("designing: nothing to reset");
  Build(state_.target(), target_index_, target_label_);
  return Status::Ok();
}

int Session::StepAt(const Cell& cell) const {
  for (size_t i = 0; i < placements_.size(); ++i) {
    if (placements_[i].cell == cell) return static_cast<int>(i) + 1;
  }
  return 0;
}

int Session::material_left(int block) const {
  int used = 0;
  for (const Action& a : placements_) used += a.block == block ? 1 : 0;
  return material_total(block) - used;
}

Status Session::AdjustMaterial(int block, int delta) {
  if (!placements_.empty()) {
    return Status::FailedPrecondition(
        "the material layout is fixed once building has started: undo every placement or reset "
        "to change it");
  }
  const int next = material_total(block) + delta;
  if (next < 0) {
    return Status::InvalidArgument("the material area holds no " + spec_.BlockName(block));
  }
  if (next > kMaxMaterial) {
    return Status::InvalidArgument("the material area holds at most " +
                                   std::to_string(kMaxMaterial) + " " + spec_.BlockName(block));
  }
  material_[static_cast<size_t>(block)] = next;
  material_chosen_ = true;
  return Status::Ok();
}

std::string Session::MaterialShortfall() const {
  const std::vector<int> needs = Needs(target());
  std::string out;
  for (int b = 0; b < spec_.type_count(); ++b) {
    const int need = needs[static_cast<size_t>(b)];
    if (material_total(b) >= need) continue;
    if (!out.empty()) out += "; ";
    out += "the material area has " + std::to_string(material_total(b)) + " " + spec_.BlockName(b) +
           ", the target needs " + std::to_string(need);
  }
  return out;
}

void Session::EnterDesign() {
  if (mode_ == Mode::kBuild) draft_ = state_.target();
  mode_ = Mode::kDesign;
  target_index_ = -1;
  target_label_.clear();
  placements_.clear();
  stored_name_.clear();
  state_ = State(Structure(spec_));
  FollowTargetMaterial();
}

Status Session::ToggleDesignCell(const Cell& cell) {
  if (mode_ != Mode::kDesign) {
    return Status::FailedPrecondition("building: press d to design a structure");
  }
  if (!spec_.Contains(cell)) {
    return Status::InvalidArgument(DescribeCell(cell) + " is outside the workspace");
  }
  const std::optional<int> now = draft_.BlockAt(cell);
  draft_.Set(cell, now == current_block_ ? std::nullopt : std::optional<int>(current_block_));
  FollowTargetMaterial();
  return Status::Ok();
}

Status Session::ClearDesign() {
  if (mode_ != Mode::kDesign) return Status::FailedPrecondition("building: nothing to clear");
  draft_ = Structure(spec_);
  FollowTargetMaterial();
  return Status::Ok();
}

Status Session::StartBuilding() {
  if (mode_ != Mode::kDesign) return Status::FailedPrecondition("already building");
  RT_RETURN_IF_ERROR(draft_.Validate());
  Build(draft_, -1, "designed");
  return Status::Ok();
}

StatusOr<Demonstration> Session::Finished(const std::string& demonstrator) const {
  if (mode_ != Mode::kBuild) {
    return Status::FailedPrecondition("designing: build the structure before submitting it");
  }
  if (!stored_name_.empty()) {
    return Status::FailedPrecondition("already stored as " + stored_name_ +
                                      "; reset to build it again");
  }
  if (!state_.IsComplete()) {
    return Status::FailedPrecondition(
        "the build is not complete: " + std::to_string(state_.placed_count()) + " of " +
        std::to_string(state_.target().block_count()) + " blocks placed");
  }
  if (demonstrator.empty()) {
    return Status::InvalidArgument(
        "no demonstrator name: start the simulator with --demonstrator NAME");
  }
  Demonstration d;
  // A designed target has no data-set label; "designed" is only what the screen calls it.
  d.structure_id = target_index_ >= 0 ? target_label_ : "";
  d.structure = state_.target();
  d.demonstrator = demonstrator;
  d.source = DemoSource::kSimulator;
  d.actions = placements_;
  return d;
}

std::string Session::RequestId(const Demonstration& d) const {
  // 9 + 16 + 1 + up to 10 + 1 + 32 characters: well under the store's 128.
  return "simulator-" + session_nonce_ + "-" + std::to_string(attempt_) + "-" +
         Sha256Hex(DemonstrationToJson(d)).substr(0, 32);
}

}  // namespace robotteam::simulator
