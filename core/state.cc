#include "core/state.h"

#include <algorithm>
#include <cassert>
#include <cstring>
#include <utility>

namespace robotteam {

namespace {

// The placement rule at one cell (interchange.md): the cell is empty, and on level 0 or on a
// block. `filled(cell)` says whether a block stands on a cell, however the state is kept.
template <typename Filled>
bool Ready(const WorkspaceSpec& ws, int cell, const Filled& filled) {
  const int per_level = ws.cells_per_level();
  return !filled(cell) && (cell < per_level || filled(cell - per_level));
}

}  // namespace

State::State(Structure target) : target_(std::move(target)), built_(target_.spec()) {}

bool State::CellReady(int cell_index) const {
  const auto cells = built_.cells();
  return Ready(spec(), cell_index,
               [&](int c) { return cells[static_cast<size_t>(c)] != Structure::kEmpty; });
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
  const int cc = ws.cell_count();
  for (int ci = 0; ci < cc; ++ci) {
    const int8_t t = target[static_cast<size_t>(ci)];
    if (t == Structure::kEmpty || !CellReady(ci)) continue;
    out[static_cast<size_t>(t) * static_cast<size_t>(cc) + static_cast<size_t>(ci)] = 1;
  }
}

void FillValidActionMask(const WorkspaceSpec& spec, std::span<const int8_t> encoding,
                         uint8_t* out) {
  const int cc = spec.cell_count();
  auto filled = [&](int cell) {
    for (int t = 0; t < spec.type_count(); ++t) {
      if (encoding[static_cast<size_t>(t * cc + cell)] == -1) return true;
    }
    return false;
  };
  for (int a = 0; a < spec.action_count(); ++a) {
    out[a] = encoding[static_cast<size_t>(a)] == 1 && Ready(spec, a % cc, filled) ? 1 : 0;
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
