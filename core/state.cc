#include "core/state.h"

#include <algorithm>
#include <cassert>
#include <cstring>
#include <utility>

namespace robotteam {

State::State(Structure target) : target_(std::move(target)), built_(target_.spec()) {}

bool State::CellReady(int cell_index) const {
  const auto cells = built_.cells();
  const auto i = static_cast<size_t>(cell_index);
  if (cells[i] != Structure::kEmpty) return false;
  const int per_level = spec().cells_per_level();
  return cell_index < per_level ||
         cells[static_cast<size_t>(cell_index - per_level)] != Structure::kEmpty;
}

Status State::Check(const Action& a) const {
  const WorkspaceSpec& ws = spec();
  if (!ws.IsValidBlock(a.block)) {
    return Status::InvalidArgument("block type " + std::to_string(a.block) + " unknown at " +
                                   DescribeCell(a.cell));
  }
  if (!ws.Contains(a.cell)) {
    return Status::InvalidArgument(ws.Describe(a) + ": outside the " + std::to_string(ws.levels()) +
                                   "x" + std::to_string(ws.rows()) + "x" +
                                   std::to_string(ws.cols()) + " workspace");
  }
  const int ci = ws.CellIndex(a.cell);
  const int8_t wanted = target_.cells()[static_cast<size_t>(ci)];
  if (wanted == Structure::kEmpty) {
    return Status::InvalidArgument(ws.Describe(a) + ": the structure has no block there");
  }
  if (wanted != a.block) {
    return Status::InvalidArgument(ws.Describe(a) + ": the structure needs a " +
                                   ws.BlockName(wanted) + " there");
  }
  if (built_.cells()[static_cast<size_t>(ci)] != Structure::kEmpty) {
    return Status::InvalidArgument(ws.Describe(a) + ": the cell is already filled");
  }
  if (!CellReady(ci)) {
    return Status::InvalidArgument(ws.Describe(a) + ": nothing beneath it yet");
  }
  return Status::Ok();
}

bool State::CanApply(int action_id) const {
  const WorkspaceSpec& ws = spec();
  if (action_id < 0 || action_id >= ws.action_count()) return false;
  const int ci = action_id % ws.cell_count();
  return target_.cells()[static_cast<size_t>(ci)] == action_id / ws.cell_count() && CellReady(ci);
}

Status State::Apply(const Action& a) {
  RT_RETURN_IF_ERROR(Check(a));
  ApplyUnchecked(spec().ActionId(a));
  return Status::Ok();
}

void State::ApplyUnchecked(int action_id) {
  assert(CanApply(action_id));
  const int cc = spec().cell_count();
  built_.SetIndex(action_id % cc, action_id / cc);
  ++placed_;
}

void State::FillValidActionMask(uint8_t* out) const {
  const WorkspaceSpec& ws = spec();
  std::memset(out, 0, static_cast<size_t>(ws.action_count()));
  const auto target = target_.cells();
  const auto built = built_.cells();
  const int cc = ws.cell_count();
  const int per_level = ws.cells_per_level();
  for (int ci = 0; ci < cc; ++ci) {
    const int8_t t = target[static_cast<size_t>(ci)];
    if (t == Structure::kEmpty || built[static_cast<size_t>(ci)] != Structure::kEmpty) continue;
    if (ci >= per_level && built[static_cast<size_t>(ci - per_level)] == Structure::kEmpty)
      continue;
    out[static_cast<size_t>(t) * static_cast<size_t>(cc) + static_cast<size_t>(ci)] = 1;
  }
}

std::vector<uint8_t> State::ValidActionMask() const {
  std::vector<uint8_t> mask(static_cast<size_t>(spec().action_count()));
  FillValidActionMask(mask.data());
  return mask;
}

void State::AppendValidActionIds(std::vector<int>* out) const {
  // Type-major ids: walk types in the outer loop so the ids come out ascending.
  const WorkspaceSpec& ws = spec();
  const auto target = target_.cells();
  const int cc = ws.cell_count();
  for (int t = 0; t < ws.type_count(); ++t) {
    for (int ci = 0; ci < cc; ++ci) {
      if (target[static_cast<size_t>(ci)] == t && CellReady(ci)) out->push_back(t * cc + ci);
    }
  }
}

std::vector<int> State::ValidActionIds() const {
  std::vector<int> ids;
  AppendValidActionIds(&ids);
  return ids;
}

namespace {

template <typename T>
void EncodeInto(const Structure& target, const Structure& built, T* out) {
  const WorkspaceSpec& ws = target.spec();
  const auto cc = static_cast<size_t>(ws.cell_count());
  std::fill(out, out + cc * static_cast<size_t>(ws.type_count()), T(0));
  const auto t = target.cells();
  const auto b = built.cells();
  for (size_t ci = 0; ci < cc; ++ci) {
    if (b[ci] != Structure::kEmpty) {
      out[static_cast<size_t>(b[ci]) * cc + ci] = T(-1);
    } else if (t[ci] != Structure::kEmpty) {
      out[static_cast<size_t>(t[ci]) * cc + ci] = T(1);
    }
  }
}

}  // namespace

void State::Encode(float* out) const { EncodeInto(target_, built_, out); }
void State::Encode(int8_t* out) const { EncodeInto(target_, built_, out); }

std::vector<int8_t> State::Encoding() const {
  std::vector<int8_t> out(static_cast<size_t>(spec().action_count()));
  Encode(out.data());
  return out;
}

}  // namespace robotteam
