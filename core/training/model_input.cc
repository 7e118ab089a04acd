#include "core/training/model_input.h"

#include <algorithm>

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

}  // namespace

void ModelInput::Encode(const WorkspaceSpec& spec, std::span<const int8_t> state,
                        std::span<const int> history, float* out) const {
  const size_t actions = static_cast<size_t>(spec.action_count());
  std::fill(out, out + actions, 0.0f);
  std::copy(state.begin(), state.begin() + std::min(state.size(), actions), out);
  if (uses_history()) EncodeHistory(spec, history, out);
}

void ModelInput::Encode(const State& state, std::span<const int> history, float* out) const {
  state.Encode(out);
  if (uses_history()) EncodeHistory(state.spec(), history, out);
}

nn::Architecture ModelInput::ArchitectureFor(const WorkspaceSpec& spec,
                                             std::vector<int> conv_channels,
                                             std::vector<int> dense_units, float dropout) const {
  nn::Architecture a = nn::Architecture::ForWorkspace(spec, extra_channels());
  a.conv_channels = std::move(conv_channels);
  a.dense_units = std::move(dense_units);
  a.dropout = dropout;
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
                                   std::string(InputEncodingName(encoding)) + " input has " +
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
