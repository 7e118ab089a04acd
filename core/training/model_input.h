// What a trained network is fed, beyond its shape: how a state and the build's history become
// input channels, and which person each embedding row stands for. One ModelInput travels with
// a model from training through the artifact to the predictor, so every caller encodes alike.
//
//   ModelInput input{.encoding = InputEncoding::kStateAndHistory,
//                    .embedding_dim = 8, .demonstrators = {"p01", "p02"}};
//   std::vector<float> x(input.input_size(spec));
//   input.Encode(state, history, x.data());            // history: action ids placed so far
//   model.Probabilities(x.data(), mask, probs, input.PersonRow("p02"));   // row 2
//
// History channels (kStateAndHistory), after the block-type channels, each over the cells:
//   "order": the i-th of t placed blocks (0-based) has (i + 1) / t at its cell, so the latest is
//            1 and the order of every placement so far can be read off;
//   "last":  1 at the last placed block's cell.
// Both are 0 everywhere before the first placement.
//
// Cell-feature channels (cell_features), after those, each over the cells: the cell's level,
// row and column, each scaled to [0, 1]; "supported": 1 where a block could stand (level 0, or
// the cell beneath is built); "open": 1 where a block can be placed now (the target needs one
// there, the cell is empty and supported); then ten sweep features, each the fraction of the
// target's cells on the cell's level that are built (1 when there are none) among: those before
// it in its row, after it in its row, before it in its column, after it in its column, in the
// rows before its row, in the rows after, in the columns before, in the columns after; the
// whole level beneath (1 on level 0); the whole level. A convolution cannot tell where in the
// workspace it is, what the rules allow, or how far a sweep across a level has come, without
// them: a per-cell head needs them to rank cells the way people order their work.
//
// Embedding rows: row 0 is the unknown person (trained on everyone, see training.h); row i is
// demonstrators[i - 1]. A name not in the list, or empty, is row 0.
//
// A plain value; const methods are safe from any thread.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/nn/model.h"
#include "core/state.h"
#include "core/status.h"
#include "core/workspace.h"

namespace robotteam::training {

enum class InputEncoding { kStateOnly, kStateAndHistory };

// "STATE_ONLY", "STATE_AND_HISTORY".
std::string_view InputEncodingName(InputEncoding encoding);

struct ModelInput {
  static constexpr int kHistoryChannels = 2;
  static constexpr int kCellFeatureChannels = 15;

  InputEncoding encoding = InputEncoding::kStateOnly;
  int embedding_dim = 0;                   // 0: the model does not know who is building
  std::vector<std::string> demonstrators;  // embedding rows 1..n (only with embedding_dim > 0)
  bool cell_features = false;              // the cell-feature channels above

  bool uses_history() const { return encoding == InputEncoding::kStateAndHistory; }
  bool uses_person() const { return embedding_dim > 0; }
  int extra_channels() const {
    return (uses_history() ? kHistoryChannels : 0) + (cell_features ? kCellFeatureChannels : 0);
  }
  int embedding_rows() const {
    return uses_person() ? static_cast<int>(demonstrators.size()) + 1 : 0;
  }
  // Floats per sample: (type_count + extra_channels) * cell_count.
  int input_size(const WorkspaceSpec& spec) const {
    return (spec.type_count() + extra_channels()) * spec.cell_count();
  }
  // 0 for an unknown or empty name, or when the model has no embedding.
  int PersonRow(std::string_view demonstrator) const;

  // Writes input_size(spec) floats. `state` is State::Encoding's int8 layout (action_count
  // values); `history` the action ids placed so far (ignored by kStateOnly). Ids outside the
  // workspace are skipped, so a bad history cannot write out of bounds (callers validate it).
  void Encode(const WorkspaceSpec& spec, std::span<const int8_t> state,
              std::span<const int> history, float* out) const;
  void Encode(const State& state, std::span<const int> history, float* out) const;

  // The network shape for this input: `shape`'s layers, head and dropout, with input_channels,
  // the workspace's extents, outputs and the embedding filled in.
  nn::Architecture ArchitectureFor(const WorkspaceSpec& spec, const nn::Architecture& shape) const;
  // OK when `arch` takes exactly this input in `spec`; INVALID_ARGUMENT saying what differs
  // ("the network takes 2 input channels, the STATE_AND_HISTORY input has 4").
  Status CheckArchitecture(const WorkspaceSpec& spec, const nn::Architecture& arch) const;

  friend bool operator==(const ModelInput&, const ModelInput&) = default;
};

}  // namespace robotteam::training
