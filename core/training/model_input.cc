#include "core/training/model_input.h"

#include <algorithm>
#include <vector>

namespace robotteam::training {

std::string_view InputEncodingName(InputEncoding encoding) {
  return encoding == InputEncoding::kStateAndHistory ? "STATE_AND_HISTORY" : "STATE_ONLY";
}

int ModelInput::PersonRow(std::string_view demonstrator) const {
  if (!uses_person() || demonstrator.empty()) return 0;
  for (size_t i = 0; i < demonstrators.size(); ++i) {
    if (demonstrators[i] == demonstrator) return static_cast<int>(i) + 1;
  }
  return 0;
}

namespace {

// The history channels, after the state's action_count values.
void EncodeHistory(const WorkspaceSpec& spec, std::span<const int> history, float* out) {
  const int actions = spec.action_count();
  const int cells = spec.cell_count();
  float* order = out + actions;
  float* last = order + cells;
  std::fill(order, last + cells, 0.0f);
  const float t = static_cast<float>(history.size());
  for (size_t i = 0; i < history.size(); ++i) {
    if (history[i] < 0 || history[i] >= actions) continue;
    order[history[i] % cells] = static_cast<float>(i + 1) / t;
  }
  if (!history.empty() && history.back() >= 0 && history.back() < actions) {
    last[history.back() % cells] = 1.0f;
  }
}

// The cell-feature channels at `out`, from the state channels (the first action_count values
// of the input: +1 where the target needs a block of that type, -1 where one is built).
void EncodeCellFeatures(const WorkspaceSpec& spec, const float* state, float* out) {
  const int cells = spec.cell_count();
  const int types = spec.type_count();
  const int rows = spec.rows(), cols = spec.cols();
  const int per_level = rows * cols;
  auto scaled = [](int i, int n) { return n > 1 ? static_cast<float>(i) / (n - 1) : 0.0f; };
  std::vector<int8_t> built(static_cast<size_t>(cells)), target(static_cast<size_t>(cells));
  for (int cell = 0; cell < cells; ++cell) {
    for (int t = 0; t < types; ++t) {
      const float v = state[t * cells + cell];
      built[cell] = built[cell] || v < 0;
      target[cell] = target[cell] || v != 0;
    }
  }
  // The fraction of the target's cells on `level` that pass `in` which are built (1 when
  // there are none: nothing is left to do there).
  auto built_fraction = [&](int level, auto in) {
    int want = 0, have = 0;
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        const int cell = level * per_level + r * cols + c;
        if (!target[cell] || !in(r, c)) continue;
        ++want;
        have += built[cell];
      }
    }
    return want > 0 ? static_cast<float>(have) / want : 1.0f;
  };
  auto channel = [&](int k) { return out + int64_t{k} * cells; };
  for (int cell = 0; cell < cells; ++cell) {
    const int l = cell / per_level, r = cell % per_level / cols, c = cell % cols;
    const bool stands = l == 0 || built[cell - per_level];
    channel(0)[cell] = scaled(l, spec.levels());
    channel(1)[cell] = scaled(r, rows);
    channel(2)[cell] = scaled(c, cols);
    channel(3)[cell] = stands ? 1.0f : 0.0f;
    channel(4)[cell] = stands && target[cell] && !built[cell] ? 1.0f : 0.0f;
    // How far a sweep along each direction has come around this cell.
    channel(5)[cell] = built_fraction(l, [&](int r2, int c2) { return r2 == r && c2 < c; });
    channel(6)[cell] = built_fraction(l, [&](int r2, int c2) { return r2 == r && c2 > c; });
    channel(7)[cell] = built_fraction(l, [&](int r2, int c2) { return c2 == c && r2 < r; });
    channel(8)[cell] = built_fraction(l, [&](int r2, int c2) { return c2 == c && r2 > r; });
    channel(9)[cell] = built_fraction(l, [&](int r2, int) { return r2 < r; });
    channel(10)[cell] = built_fraction(l, [&](int r2, int) { return r2 > r; });
    channel(11)[cell] = built_fraction(l, [&](int, int c2) { return c2 < c; });
    channel(12)[cell] = built_fraction(l, [&](int, int c2) { return c2 > c; });
    channel(13)[cell] = l > 0 ? built_fraction(l - 1, [](int, int) { return true; }) : 1.0f;
    channel(14)[cell] = built_fraction(l, [](int, int) { return true; });
  }
}

}  // namespace

void ModelInput::Encode(const WorkspaceSpec& spec, std::span<const int8_t> state,
                        std::span<const int> history, float* out) const {
  const size_t actions = static_cast<size_t>(spec.action_count());
  std::fill(out, out + actions, 0.0f);
  std::copy(state.begin(), state.begin() + std::min(state.size(), actions), out);
  if (uses_history()) EncodeHistory(spec, history, out);
  if (cell_features) {
    EncodeCellFeatures(spec, out, out + actions + (uses_history() ? 2 * spec.cell_count() : 0));
  }
}

void ModelInput::Encode(const State& state, std::span<const int> history, float* out) const {
  const WorkspaceSpec& spec = state.spec();
  state.Encode(out);
  if (uses_history()) EncodeHistory(spec, history, out);
  if (cell_features) {
    EncodeCellFeatures(spec, out,
                       out + spec.action_count() + (uses_history() ? 2 * spec.cell_count() : 0));
  }
}

nn::Architecture ModelInput::ArchitectureFor(const WorkspaceSpec& spec,
                                             const nn::Architecture& shape) const {
  nn::Architecture a = nn::Architecture::ForWorkspace(spec, extra_channels());
  a.conv_channels = shape.conv_channels;
  a.dense_units = shape.dense_units;
  a.head = shape.head;
  a.global_context = shape.global_context;
  a.dropout = shape.dropout;
  a.embedding_rows = embedding_rows();
  a.embedding_dim = embedding_dim;
  return a;
}

Status ModelInput::CheckArchitecture(const WorkspaceSpec& spec,
                                     const nn::Architecture& arch) const {
  const int channels = spec.type_count() + extra_channels();
  if (arch.input_channels != channels) {
    return Status::InvalidArgument("the network takes " + std::to_string(arch.input_channels) +
                                   " input channels, the " +
                                   std::string(InputEncodingName(encoding)) + " input" +
                                   (cell_features ? " with cell features" : "") + " has " +
                                   std::to_string(channels));
  }
  if (arch.embedding_rows != embedding_rows() || arch.embedding_dim != embedding_dim) {
    return Status::InvalidArgument(
        "the network's embedding is " + std::to_string(arch.embedding_rows) + "x" +
        std::to_string(arch.embedding_dim) + ", the input names " +
        std::to_string(demonstrators.size()) + " demonstrators (plus the unknown person) of " +
        std::to_string(embedding_dim) + " values");
  }
  return Status::Ok();
}

}  // namespace robotteam::training
