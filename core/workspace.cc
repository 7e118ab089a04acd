#include "core/workspace.h"

#include <utility>

namespace robotteam {

namespace {

bool IsNameChar(char c) { return (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_'; }

Status CheckExtent(const char* field, int value) {
  if (value >= 1 && value <= WorkspaceSpec::kMaxExtent) return Status::Ok();
  return Status::InvalidArgument(std::string(field) + ": " + std::to_string(value) +
                                 " is outside 1.." + std::to_string(WorkspaceSpec::kMaxExtent));
}

}  // namespace

StatusOr<WorkspaceSpec> WorkspaceSpec::Create(int levels, int rows, int cols,
                                              std::vector<BlockType> types) {
  RT_RETURN_IF_ERROR(CheckExtent("levels", levels));
  RT_RETURN_IF_ERROR(CheckExtent("rows", rows));
  RT_RETURN_IF_ERROR(CheckExtent("cols", cols));
  const int n = static_cast<int>(types.size());
  if (n < 1 || n > kMaxBlockTypes) {
    return Status::InvalidArgument("block types: " + std::to_string(n) + " given, 1.." +
                                   std::to_string(kMaxBlockTypes) + " allowed");
  }
  auto rep = std::make_shared<Rep>();
  rep->levels = levels;
  rep->rows = rows;
  rep->cols = cols;
  rep->cell_count = levels * rows * cols;
  for (auto& b : rep->by_symbol) b = -1;
  for (int i = 0; i < n; ++i) {
    const BlockType& t = types[static_cast<size_t>(i)];
    const std::string where = "block type " + std::to_string(i);
    if (t.name.empty()) return Status::InvalidArgument(where + ": name is empty");
    for (char c : t.name) {
      if (!IsNameChar(c)) {
        return Status::InvalidArgument(where + ": name \"" + t.name + "\" must match [A-Z0-9_]+");
      }
    }
    const std::string named = where + " (" + t.name + ")";
    for (int j = 0; j < i; ++j) {
      if (types[static_cast<size_t>(j)].name == t.name) {
        return Status::InvalidArgument(named + ": name is already used by block type " +
                                       std::to_string(j));
      }
    }
    const auto u = static_cast<unsigned char>(t.symbol);
    if (u < 0x20 || u >= 0x7f) {
      return Status::InvalidArgument(named + ": symbol " + QuoteSymbol(t.symbol) +
                                     " is not printable ASCII");
    }
    if (t.symbol == '.' || t.symbol == '|' || t.symbol == '/' || t.symbol == ' ') {
      return Status::InvalidArgument(named + ": symbol " + QuoteSymbol(t.symbol) +
                                     " is reserved by the text form");
    }
    if (rep->by_symbol[u] >= 0) {
      return Status::InvalidArgument(named + ": symbol " + QuoteSymbol(t.symbol) +
                                     " is already used by " +
                                     types[static_cast<size_t>(rep->by_symbol[u])].name);
    }
    rep->by_symbol[u] = static_cast<signed char>(i);
  }
  rep->types = std::move(types);
  return WorkspaceSpec(std::move(rep));
}

const WorkspaceSpec& WorkspaceSpec::Default() {
  // Never destroyed, so it stays usable from other statics' destructors.
  static const WorkspaceSpec* const spec =
      new WorkspaceSpec(*Create(3, 3, 5, {{"CUBE", 'x'}, {"CYLINDER", 'o'}}));
  return *spec;
}

const WorkspaceSpec& WorkspaceSpec::PaperThreeTypes() {
  static const WorkspaceSpec* const spec =
      new WorkspaceSpec(*Create(3, 3, 5, {{"CUBE", 'x'}, {"CYLINDER", 'o'}, {"PRISM", 'v'}}));
  return *spec;
}

std::optional<int> WorkspaceSpec::BlockByName(std::string_view name) const {
  for (size_t i = 0; i < rep_->types.size(); ++i) {
    if (rep_->types[i].name == name) return static_cast<int>(i);
  }
  return std::nullopt;
}

std::string WorkspaceSpec::BlockName(int block) const {
  if (IsValidBlock(block)) return rep_->types[static_cast<size_t>(block)].name;
  return "block type " + std::to_string(block);
}

std::string WorkspaceSpec::Describe(const Action& a) const {
  return BlockName(a.block) + " at " + DescribeCell(a.cell);
}

std::string WorkspaceSpec::ToString() const {
  std::string out = std::to_string(rep_->levels) + "x" + std::to_string(rep_->rows) + "x" +
                    std::to_string(rep_->cols) + " [";
  for (size_t i = 0; i < rep_->types.size(); ++i) {
    if (i > 0) out += ", ";
    out += rep_->types[i].name;
    out += ' ';
    out += rep_->types[i].symbol;
  }
  out += ']';
  return out;
}

bool operator==(const WorkspaceSpec& a, const WorkspaceSpec& b) {
  if (a.rep_ == b.rep_) return true;  // the common case: copies of one spec
  return a.rep_->levels == b.rep_->levels && a.rep_->rows == b.rep_->rows &&
         a.rep_->cols == b.rep_->cols && a.rep_->types == b.rep_->types;
}

std::string QuoteSymbol(char c) {
  const auto u = static_cast<unsigned char>(c);
  if (u >= 0x20 && u < 0x7f) return std::string("'") + c + "'";
  static constexpr char kHex[] = "0123456789abcdef";
  return std::string("byte 0x") + kHex[u >> 4] + kHex[u & 15];
}

std::string DescribeCell(const Cell& c) {
  return "(level " + std::to_string(c.level) + ", row " + std::to_string(c.row) + ", col " +
         std::to_string(c.col) + ")";
}

}  // namespace robotteam
