// The workspace: the grid blocks are placed in, the block types, and the action space.
//
//   const WorkspaceSpec& spec = WorkspaceSpec::Default();   // 3x3x5, CUBE 'x', CYLINDER 'o'
//   Action a{Cell{0, 1, 2}, *spec.BlockByName("CUBE")};
//   int id = spec.ActionId(a);                              // 0 <= id < spec.action_count()
//   assert(spec.ActionAt(id) == a);
//   std::cout << spec.Describe(a);                          // "CUBE at (level 0, row 1, col 2)"
//
//   StatusOr<WorkspaceSpec> custom =
//       WorkspaceSpec::Create(2, 4, 4, {{"CUBE", 'x'}, {"PRISM", 'v'}});
//
// Sizes and block types are data (interchange.md), never constants: everything that walks cells or
// actions asks the spec. A WorkspaceSpec is an immutable value; copies share one read-only
// representation, so copying is cheap (no allocation) and a spec may be used from any thread.
#pragma once

#include <compare>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace robotteam {

// One kind of block: its name in JSON and messages ("CUBE") and its character in the text form.
struct BlockType {
  std::string name;
  char symbol = 0;
  friend bool operator==(const BlockType&, const BlockType&) = default;
};

// A cell of the workspace; level 0 is the bottom. Ordered level-major, then row, then col (the
// same order as WorkspaceSpec::CellIndex).
struct Cell {
  int level = 0;
  int row = 0;
  int col = 0;
  friend auto operator<=>(const Cell&, const Cell&) = default;
};

// Placing one block of type `block` (an index into WorkspaceSpec::block_types()) on `cell`.
struct Action {
  Cell cell;
  int block = 0;
  friend bool operator==(const Action&, const Action&) = default;
};

class WorkspaceSpec {
 public:
  // Limits that Create enforces. They keep every cell index below 4096 and every block index in
  // an int8_t, which the grids rely on.
  static constexpr int kMaxExtent = 16;
  static constexpr int kMaxBlockTypes = 8;

  // Validates and builds a spec. levels, rows and cols must each be in 1..16; there must be 1..8
  // block types; names must be non-empty, match [A-Z0-9_]+ and be unique; symbols must be
  // printable ASCII, unique, and none of '.', '|', '/', ' ' (they mean something in the text
  // form). On failure returns INVALID_ARGUMENT naming the field and value, e.g.
  // "rows: 0 is outside 1..16", "block type 1: name \"cube\" must match [A-Z0-9_]+",
  // "block type 2 (PRISM): symbol 'x' is already used by CUBE".
  static StatusOr<WorkspaceSpec> Create(int levels, int rows, int cols,
                                        std::vector<BlockType> types);

  // The project's default workspace: 3 levels x 3 rows x 5 cols, CUBE 'x', CYLINDER 'o' (90
  // actions). Lives for the whole program.
  static const WorkspaceSpec& Default();
  // The paper's layout: the same grid with CUBE 'x', CYLINDER 'o', PRISM 'v' (135 actions).
  static const WorkspaceSpec& PaperThreeTypes();

  int levels() const { return rep_->levels; }
  int rows() const { return rep_->rows; }
  int cols() const { return rep_->cols; }
  int cells_per_level() const { return rep_->rows * rep_->cols; }  // rows*cols
  int cell_count() const { return rep_->cell_count; }              // levels*rows*cols
  int type_count() const { return static_cast<int>(rep_->types.size()); }
  int action_count() const { return rep_->cell_count * type_count(); }  // cell_count*type_count
  const std::vector<BlockType>& block_types() const { return rep_->types; }

  // The index of the block type with this name / symbol, or nullopt if there is none.
  std::optional<int> BlockByName(std::string_view name) const;
  std::optional<int> BlockBySymbol(char symbol) const {
    const auto u = static_cast<unsigned char>(symbol);
    if (u >= 128 || rep_->by_symbol[u] < 0) return std::nullopt;
    return rep_->by_symbol[u];
  }
  bool IsValidBlock(int block) const { return block >= 0 && block < type_count(); }

  bool Contains(const Cell& c) const {
    return c.level >= 0 && c.level < rep_->levels && c.row >= 0 && c.row < rep_->rows &&
           c.col >= 0 && c.col < rep_->cols;
  }
  // (level*rows + row)*cols + col. Precondition: Contains(c).
  int CellIndex(const Cell& c) const { return (c.level * rep_->rows + c.row) * rep_->cols + c.col; }
  // The inverse of CellIndex. Precondition: 0 <= cell_index < cell_count().
  Cell CellAt(int cell_index) const {
    const int per_level = rep_->rows * rep_->cols;
    const int in_level = cell_index % per_level;
    return Cell{cell_index / per_level, in_level / rep_->cols, in_level % rep_->cols};
  }

  // Action ids are type-major so they line up with the state tensor [types][levels][rows][cols]:
  // id = block*cell_count + CellIndex(cell). Precondition: Contains(a.cell), IsValidBlock(a.block).
  int ActionId(const Action& a) const { return a.block * rep_->cell_count + CellIndex(a.cell); }
  // The inverse of ActionId. Precondition: 0 <= action_id < action_count().
  Action ActionAt(int action_id) const {
    return Action{CellAt(action_id % rep_->cell_count), action_id / rep_->cell_count};
  }

  // "CUBE at (level 0, row 1, col 2)". An unknown block index is written "block type 7".
  std::string Describe(const Action& a) const;
  // The name of a block index, or "block type 7" if it is not one.
  std::string BlockName(int block) const;
  // "3x3x5 [CUBE x, CYLINDER o]" (levels x rows x cols).
  std::string ToString() const;

  // Same sizes and the same block types in the same order.
  friend bool operator==(const WorkspaceSpec& a, const WorkspaceSpec& b);

 private:
  struct Rep {
    int levels = 0;
    int rows = 0;
    int cols = 0;
    int cell_count = 0;
    std::vector<BlockType> types;
    signed char by_symbol[128] = {};  // block index per ASCII symbol, -1 if none
  };
  explicit WorkspaceSpec(std::shared_ptr<const Rep> rep) : rep_(std::move(rep)) {}

  std::shared_ptr<const Rep> rep_;  // never null; immutable, hence safe to share
};

// "(level 0, row 1, col 2)".
std::string DescribeCell(const Cell& c);

// A character for messages: "'x'" when printable ASCII, otherwise its byte value ("byte 0x09").
std::string QuoteSymbol(char c);

}  // namespace robotteam
