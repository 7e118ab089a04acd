#include "core/structure.h"

#include <algorithm>
#include <cassert>
#include <utility>

namespace robotteam {

namespace {

// "1 row" / "2 rows".
std::string Count(size_t n, const char* singular, const char* plural) {
  return std::to_string(n) + " " + (n == 1 ? singular : plural);
}

// "'.', 'x' or 'o'": what a cell of this spec may hold.
std::string ExpectedSymbols(const WorkspaceSpec& spec) {
  std::string out = "'.'";
  const auto& types = spec.block_types();
  for (size_t i = 0; i < types.size(); ++i) {
    out += (i + 1 == types.size()) ? " or " : ", ";
    out += QuoteSymbol(types[i].symbol);
  }
  return out;
}

}  // namespace

Structure::Structure() : Structure(WorkspaceSpec::Default()) {}

Structure::Structure(const WorkspaceSpec& spec)
    : spec_(spec), cells_(static_cast<size_t>(spec.cell_count()), kEmpty) {}

StatusOr<Structure> Structure::Parse(const WorkspaceSpec& spec, std::string_view text) {
  if (text.empty()) return Status::InvalidArgument("empty text");
  const size_t levels = static_cast<size_t>(std::count(text.begin(), text.end(), '|')) + 1;
  if (levels > static_cast<size_t>(spec.levels())) {
    return Status::InvalidArgument(Count(levels, "level", "levels") + ", the workspace has " +
                                   std::to_string(spec.levels()));
  }
  Structure s(spec);
  const auto rows = static_cast<size_t>(spec.rows());
  const auto cols = static_cast<size_t>(spec.cols());
  size_t level_start = 0;
  for (size_t level = 0; level < levels; ++level) {
    size_t level_end = text.find('|', level_start);
    if (level_end == std::string_view::npos) level_end = text.size();
    const std::string_view level_text = text.substr(level_start, level_end - level_start);
    const size_t level_rows =
        static_cast<size_t>(std::count(level_text.begin(), level_text.end(), '/')) + 1;
    if (level_rows != rows) {
      return Status::InvalidArgument("level " + std::to_string(level) + " has " +
                                     Count(level_rows, "row", "rows") + ", the workspace has " +
                                     std::to_string(rows));
    }
    size_t row_start = level_start;
    for (size_t row = 0; row < rows; ++row) {
      size_t row_end = text.find('/', row_start);
      if (row_end == std::string_view::npos || row_end > level_end) row_end = level_end;
      const size_t width = row_end - row_start;
      if (width != cols) {
        return Status::InvalidArgument("level " + std::to_string(level) + ", row " +
                                       std::to_string(row) + " has " +
                                       Count(width, "cell", "cells") + ", the workspace has " +
                                       Count(cols, "column", "columns"));
      }
      const int base = static_cast<int>((level * rows + row) * cols);
      for (size_t col = 0; col < cols; ++col) {
        const char c = text[row_start + col];
        if (c == '.') continue;
        const std::optional<int> block = spec.BlockBySymbol(c);
        if (!block) {
          return Status::InvalidArgument(
              "character " + std::to_string(row_start + col) + " " +
              DescribeCell(
                  Cell{static_cast<int>(level), static_cast<int>(row), static_cast<int>(col)}) +
              ": unknown block symbol " + QuoteSymbol(c) + " (expected " + ExpectedSymbols(spec) +
              ")");
        }
        s.cells_[static_cast<size_t>(base) + col] = static_cast<int8_t>(*block);
        ++s.block_count_;
      }
      row_start = row_end + 1;
    }
    level_start = level_end + 1;
  }
  return s;
}

StatusOr<Structure> Structure::ParseValid(const WorkspaceSpec& spec, std::string_view text) {
  StatusOr<Structure> s = Parse(spec, text);
  if (!s.ok()) return s;
  RT_RETURN_IF_ERROR(s->Validate());
  return s;
}

std::string Structure::ToText() const {
  const int per_level = spec_.cells_per_level();
  int last_level = 0;  // the highest level with a block; level 0 is always written
  for (int ci = spec_.cell_count() - 1; ci >= per_level; --ci) {
    if (cells_[static_cast<size_t>(ci)] != kEmpty) {
      last_level = ci / per_level;
      break;
    }
  }
  const auto& types = spec_.block_types();
  std::string out;
  out.reserve(static_cast<size_t>((last_level + 1) * (per_level + spec_.rows())));
  size_t ci = 0;
  for (int level = 0; level <= last_level; ++level) {
    if (level > 0) out += '|';
    for (int row = 0; row < spec_.rows(); ++row) {
      if (row > 0) out += '/';
      for (int col = 0; col < spec_.cols(); ++col, ++ci) {
        const int8_t b = cells_[ci];
        out += b == kEmpty ? '.' : types[static_cast<size_t>(b)].symbol;
      }
    }
  }
  return out;
}

Status Structure::Validate() const {
  if (block_count_ == 0) return Status::InvalidArgument("the structure has no blocks");
  const int per_level = spec_.cells_per_level();
  for (int ci = per_level; ci < spec_.cell_count(); ++ci) {
    const int8_t b = cells_[static_cast<size_t>(ci)];
    if (b != kEmpty && cells_[static_cast<size_t>(ci - per_level)] == kEmpty) {
      return Status::InvalidArgument(spec_.Describe(Action{spec_.CellAt(ci), b}) +
                                     " has nothing beneath it");
    }
  }
  return Status::Ok();
}

void Structure::Set(const Cell& c, std::optional<int> block) {
  assert(spec_.Contains(c));
  SetIndex(spec_.CellIndex(c), block);
}

void Structure::SetIndex(int cell_index, std::optional<int> block) {
  assert(cell_index >= 0 && cell_index < spec_.cell_count());
  assert(!block || spec_.IsValidBlock(*block));
  int8_t& cell = cells_[static_cast<size_t>(cell_index)];
  const int8_t value = block ? static_cast<int8_t>(*block) : kEmpty;
  block_count_ += (value != kEmpty) - (cell != kEmpty);
  cell = value;
}

bool operator==(const Structure& a, const Structure& b) {
  return a.block_count_ == b.block_count_ && a.cells_ == b.cells_ && a.spec_ == b.spec_;
}

}  // namespace robotteam
