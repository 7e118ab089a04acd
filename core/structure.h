// A target building: which block type, if any, fills each cell of a workspace.
//
//   StatusOr<Structure> s = Structure::ParseValid(WorkspaceSpec::Default(),
//                                                 "xxxxx/x...x/xxxxx|o...o/...../o...o");
//   if (!s.ok()) return s.status();  // "character 7 (level 0, row 1, col 1): unknown block ..."
//   s->block_count();                // 16
//   s->BlockAt({1, 0, 0});           // index of CYLINDER
//   s->ToText();                     // canonical text form, trailing empty levels omitted
//
// The text form is the `grid` of interchange.md: levels bottom first separated by '|', rows
// separated by '/', one character a cell ('.' empty, otherwise a block symbol of the spec).
// A Structure is a plain value (copyable, no shared mutable state); a const one may be read from
// any number of threads.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "core/workspace.h"

namespace robotteam {

class Structure {
 public:
  // The value of an empty cell in cells().
  static constexpr int8_t kEmpty = -1;

  Structure();                                    // empty, on WorkspaceSpec::Default()
  explicit Structure(const WorkspaceSpec& spec);  // empty

  // Parses the text form. Checks syntax and shape only, not validity (see Validate). Trailing
  // empty levels may be omitted. On failure returns INVALID_ARGUMENT saying where, e.g.
  //   "empty text"
  //   "4 levels, the workspace has 3"
  //   "level 0 has 2 rows, the workspace has 3"
  //   "level 0, row 1 has 4 cells, the workspace has 5 columns"
  //   "character 7 (level 0, row 1, col 1): unknown block symbol 'q' (expected '.', 'x' or 'o')"
  // Character positions are 0-based byte offsets into `text`.
  static StatusOr<Structure> Parse(const WorkspaceSpec& spec, std::string_view text);
  // Parse, then Validate; returns the first error of either.
  static StatusOr<Structure> ParseValid(const WorkspaceSpec& spec, std::string_view text);

  // Canonical text form: every row written, trailing empty levels omitted (at least one level is
  // always written, so an empty structure is "...../...../.....").
  std::string ToText() const;

  // OK when the structure has at least one block and every block above level 0 has a block
  // directly beneath it. Otherwise INVALID_ARGUMENT: "the structure has no blocks" or, for the
  // first unsupported block in cell order, "CYLINDER at (level 1, row 0, col 2) has nothing
  // beneath it".
  Status Validate() const;

  const WorkspaceSpec& spec() const { return spec_; }

  // The block type at `c`, or nullopt when the cell is empty. Precondition: spec().Contains(c).
  std::optional<int> BlockAt(const Cell& c) const { return BlockAtIndex(spec_.CellIndex(c)); }
  // Same, by cell index. Precondition: 0 <= cell_index < spec().cell_count().
  std::optional<int> BlockAtIndex(int cell_index) const {
    const int8_t b = cells_[static_cast<size_t>(cell_index)];
    if (b == kEmpty) return std::nullopt;
    return b;
  }
  // Sets or clears one cell. Preconditions: spec().Contains(c); block, if set, is a valid index.
  void Set(const Cell& c, std::optional<int> block);
  void SetIndex(int cell_index, std::optional<int> block);

  // Every cell in CellIndex order: the block index, or kEmpty. For loops that cannot afford an
  // optional per cell.
  std::span<const int8_t> cells() const { return cells_; }

  int block_count() const { return block_count_; }
  bool empty() const { return block_count_ == 0; }

  // Same spec and the same block in every cell.
  friend bool operator==(const Structure& a, const Structure& b);

 private:
  WorkspaceSpec spec_;
  std::vector<int8_t> cells_;  // cell_count entries
  int block_count_ = 0;
};

}  // namespace robotteam
