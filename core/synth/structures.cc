#include "core/synth/structures.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <unordered_set>
#include <utility>

#include "core/generate.h"

namespace robotteam::synth {
namespace {

constexpr std::array<StructureKind, 7> kPatterned = {
    StructureKind::kWall,   StructureKind::kUShape,      StructureKind::kTower,
    StructureKind::kFacade, StructureKind::kAlternating, StructureKind::kStepped,
    StructureKind::kArch,
};

void Put(Structure& s, int level, int row, int col, int block) {
  s.Set(Cell{level, row, col}, block);
}

int RandomType(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  return UniformInt(rng, spec.type_count());
}

// One block type for every level, or an independent type per level (even odds).
std::vector<int> LevelTypes(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  std::vector<int> types(static_cast<size_t>(spec.levels()));
  if (UniformInt(rng, 2) == 0) {
    std::fill(types.begin(), types.end(), RandomType(spec, rng));
  } else {
    for (int& t : types) t = RandomType(spec, rng);
  }
  return types;
}

// A type different from `a` when the workspace has more than one.
int OtherType(const WorkspaceSpec& spec, int a, std::mt19937_64& rng) {
  const int n = spec.type_count();
  if (n < 2) return a;
  return (a + 1 + UniformInt(rng, n - 1)) % n;
}

Structure MakeWall(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  Structure s(spec);
  const int height = 1 + UniformInt(rng, spec.levels());
  std::vector<int> rows = {UniformInt(rng, spec.rows())};
  if (spec.rows() >= 2 && UniformInt(rng, 3) == 0) {
    int other = UniformInt(rng, spec.rows() - 1);
    if (other >= rows[0]) ++other;
    rows.push_back(other);
  }
  const std::vector<int> types = LevelTypes(spec, rng);
  for (int r : rows) {
    for (int l = 0; l < height; ++l) {
      for (int c = 0; c < spec.cols(); ++c) Put(s, l, r, c, types[static_cast<size_t>(l)]);
    }
  }
  return s;
}

Structure MakeUShape(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int R = spec.rows();
  const int C = spec.cols();
  std::vector<int> orientations;  // 0/1: base along row 0 / R-1; 2/3: base along col c0 / c1
  if (R >= 2 && C >= 3) orientations.insert(orientations.end(), {0, 1});
  if (R >= 3 && C >= 2) orientations.insert(orientations.end(), {2, 3});
  assert(!orientations.empty());
  const int n_orientations = static_cast<int>(orientations.size());
  const int o = orientations[static_cast<size_t>(UniformInt(rng, n_orientations))];
  const int height = 1 + UniformInt(rng, spec.levels());
  const std::vector<int> types = LevelTypes(spec, rng);
  std::vector<std::pair<int, int>> footprint;
  if (o <= 1) {
    const int c0 = UniformInt(rng, C - 2);
    const int c1 = c0 + 2 + UniformInt(rng, C - c0 - 2);
    const int base = o == 0 ? 0 : R - 1;
    for (int c = c0; c <= c1; ++c) footprint.emplace_back(base, c);
    for (int r = 0; r < R; ++r) {
      if (r == base) continue;
      footprint.emplace_back(r, c0);
      footprint.emplace_back(r, c1);
    }
  } else {
    const int c0 = UniformInt(rng, C - 1);
    const int c1 = c0 + 1 + UniformInt(rng, C - c0 - 1);
    const int base = o == 2 ? c0 : c1;
    for (int r = 0; r < R; ++r) footprint.emplace_back(r, base);
    for (int c = c0; c <= c1; ++c) {
      if (c == base) continue;
      footprint.emplace_back(0, c);
      footprint.emplace_back(R - 1, c);
    }
  }
  Structure s(spec);
  for (const auto& [r, c] : footprint) {
    for (int l = 0; l < height; ++l) Put(s, l, r, c, types[static_cast<size_t>(l)]);
  }
  return s;
}

Structure MakeTower(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int C = spec.cols();
  const int per_level = spec.cells_per_level();
  const int wanted = 1 + UniformInt(rng, 3);
  std::vector<int> columns;  // row*cols + col
  for (int attempt = 0; attempt < 50 && static_cast<int>(columns.size()) < wanted; ++attempt) {
    const int x = UniformInt(rng, per_level);
    bool ok = true;
    for (int y : columns) {
      const int dr = std::abs(x / C - y / C);
      const int dc = std::abs(x % C - y % C);
      if (dr + dc <= 1) ok = false;  // the same column or side by side
    }
    if (ok) columns.push_back(x);
  }
  Structure s(spec);
  for (int x : columns) {
    const int height = 2 + UniformInt(rng, spec.levels() - 1);
    const std::vector<int> types = LevelTypes(spec, rng);
    for (int l = 0; l < height; ++l) Put(s, l, x / C, x % C, types[static_cast<size_t>(l)]);
  }
  return s;
}

Structure MakeFacade(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int C = spec.cols();
  const int depth = (spec.rows() >= 2 && UniformInt(rng, 2) == 1) ? 2 : 1;
  const int r0 = UniformInt(rng, spec.rows() - depth + 1);
  const bool per_level = UniformInt(rng, 2) == 1;
  const std::vector<int> level_types = LevelTypes(spec, rng);
  Structure s(spec);
  for (int r = r0; r < r0 + depth; ++r) {
    for (int c = 0; c <= (C - 1) / 2; ++c) {
      const int height = 1 + UniformInt(rng, spec.levels());
      for (int l = 0; l < height; ++l) {
        const int t = per_level ? level_types[static_cast<size_t>(l)] : RandomType(spec, rng);
        Put(s, l, r, c, t);
        Put(s, l, r, C - 1 - c, t);
      }
    }
  }
  return s;
}

Structure MakeAlternating(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int R = spec.rows();
  const int C = spec.cols();
  const int a = RandomType(spec, rng);
  const int b = OtherType(spec, a, rng);
  const int mode = R >= 2 ? UniformInt(rng, 2) : 0;  // 0: checkerboard, 1: alternating rows
  int r0 = 0, r1 = 0, c0 = 0, c1 = 0, height = 1;
  for (;;) {  // KindFits guarantees a box of two cells exists; a few draws find one
    if (mode == 1) {
      r0 = UniformInt(rng, R - 1);
      r1 = r0 + 1 + UniformInt(rng, R - 1 - r0);
    } else {
      r0 = UniformInt(rng, R);
      r1 = r0 + UniformInt(rng, R - r0);
    }
    c0 = UniformInt(rng, C);
    c1 = c0 + UniformInt(rng, C - c0);
    height = 1 + UniformInt(rng, spec.levels());
    if ((r1 - r0 + 1) * (c1 - c0 + 1) * height >= 2) break;
  }
  Structure s(spec);
  for (int l = 0; l < height; ++l) {
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const int parity = mode == 0 ? (l + r + c) % 2 : r % 2;
        Put(s, l, r, c, parity == 0 ? a : b);
      }
    }
  }
  return s;
}

Structure MakeStepped(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int C = spec.cols();
  const int depth = (spec.rows() >= 2 && UniformInt(rng, 2) == 1) ? 2 : 1;
  const int r0 = UniformInt(rng, spec.rows() - depth + 1);
  const int n = 2 + UniformInt(rng, C - 1);  // columns in the run, 2..C
  const int c0 = UniformInt(rng, C - n + 1);
  const int top = 2 + UniformInt(rng, spec.levels() - 1);
  // `drops` distinct step positions among 1..n-1, each lowering the height by one.
  const int drops = 1 + UniformInt(rng, std::min(top - 1, n - 1));
  std::vector<int> positions;
  for (int j = 1; j < n; ++j) positions.push_back(j);
  for (int i = 0; i < drops; ++i) {  // partial Fisher-Yates: the first `drops` are the steps
    const int k = i + UniformInt(rng, static_cast<int>(positions.size()) - i);
    std::swap(positions[static_cast<size_t>(i)], positions[static_cast<size_t>(k)]);
  }
  std::vector<bool> step(static_cast<size_t>(n), false);
  for (int i = 0; i < drops; ++i) {
    step[static_cast<size_t>(positions[static_cast<size_t>(i)])] = true;
  }
  const bool to_the_left = UniformInt(rng, 2) == 1;  // the high end on the right
  const std::vector<int> types = LevelTypes(spec, rng);
  Structure s(spec);
  int height = top;
  for (int j = 0; j < n; ++j) {
    if (step[static_cast<size_t>(j)]) --height;
    const int c = to_the_left ? c0 + n - 1 - j : c0 + j;
    for (int r = r0; r < r0 + depth; ++r) {
      for (int l = 0; l < height; ++l) Put(s, l, r, c, types[static_cast<size_t>(l)]);
    }
  }
  return s;
}

Structure MakeArch(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const int C = spec.cols();
  const int depth = (spec.rows() >= 2 && UniformInt(rng, 2) == 1) ? 2 : 1;
  const int r0 = UniformInt(rng, spec.rows() - depth + 1);
  const int ca = UniformInt(rng, C - 2);
  const int cb = ca + 2 + UniformInt(rng, C - ca - 2);
  const int span = 1 + UniformInt(rng, spec.levels() - 1);  // the span's level
  const int pillar = RandomType(spec, rng);
  const int centering = OtherType(spec, pillar, rng);
  Structure s(spec);
  for (int r = r0; r < r0 + depth; ++r) {
    for (int l = 0; l < span; ++l) {
      Put(s, l, r, ca, pillar);
      Put(s, l, r, cb, pillar);
      for (int c = ca + 1; c < cb; ++c) Put(s, l, r, c, centering);
    }
    for (int c = ca; c <= cb; ++c) Put(s, span, r, c, pillar);
  }
  return s;
}

Structure MakePatternless(const WorkspaceSpec& spec, std::mt19937_64& rng) {
  const double fill = 0.3 + 0.4 * UniformDouble(rng);
  return RandomValidStructure(spec, rng, fill);
}

}  // namespace

std::string_view KindName(StructureKind kind) {
  switch (kind) {
    case StructureKind::kWall: return "wall";
    case StructureKind::kUShape: return "u_shape";
    case StructureKind::kTower: return "tower";
    case StructureKind::kFacade: return "facade";
    case StructureKind::kAlternating: return "alternating";
    case StructureKind::kStepped: return "stepped";
    case StructureKind::kArch: return "arch";
    case StructureKind::kPatternless: return "patternless";
  }
  return "patternless";
}

std::optional<StructureKind> ParseKind(std::string_view name) {
  for (StructureKind k : kPatterned) {
    if (KindName(k) == name) return k;
  }
  if (name == KindName(StructureKind::kPatternless)) return StructureKind::kPatternless;
  return std::nullopt;
}

std::span<const StructureKind> PatternedKinds() { return kPatterned; }

bool KindFits(const WorkspaceSpec& spec, StructureKind kind) {
  const int L = spec.levels();
  const int R = spec.rows();
  const int C = spec.cols();
  switch (kind) {
    case StructureKind::kWall: return true;
    case StructureKind::kUShape: return (R >= 2 && C >= 3) || (R >= 3 && C >= 2);
    case StructureKind::kTower: return L >= 2;
    case StructureKind::kFacade: return C >= 2;
    case StructureKind::kAlternating: return spec.type_count() >= 2 && spec.cell_count() >= 2;
    case StructureKind::kStepped: return C >= 2 && L >= 2;
    case StructureKind::kArch: return C >= 3 && L >= 2;
    case StructureKind::kPatternless: return true;
  }
  return false;
}

Structure MakeStructure(const WorkspaceSpec& spec, StructureKind kind, std::mt19937_64& rng) {
  assert(KindFits(spec, kind));
  if (!KindFits(spec, kind)) kind = StructureKind::kPatternless;
  switch (kind) {
    case StructureKind::kWall: return MakeWall(spec, rng);
    case StructureKind::kUShape: return MakeUShape(spec, rng);
    case StructureKind::kTower: return MakeTower(spec, rng);
    case StructureKind::kFacade: return MakeFacade(spec, rng);
    case StructureKind::kAlternating: return MakeAlternating(spec, rng);
    case StructureKind::kStepped: return MakeStepped(spec, rng);
    case StructureKind::kArch: return MakeArch(spec, rng);
    case StructureKind::kPatternless: break;
  }
  return MakePatternless(spec, rng);
}

std::vector<GeneratedStructure> GenerateStructures(const WorkspaceSpec& spec, int count,
                                                   double patternless_fraction,
                                                   std::mt19937_64& rng) {
  std::vector<GeneratedStructure> out;
  if (count <= 0) return out;
  if (!(patternless_fraction >= 0.0)) patternless_fraction = 0.0;  // also NaN
  patternless_fraction = std::min(patternless_fraction, 1.0);

  std::vector<StructureKind> fitting;
  for (StructureKind k : kPatterned) {
    if (KindFits(spec, k)) fitting.push_back(k);
  }
  int patternless = static_cast<int>(std::lround(count * patternless_fraction));
  if (fitting.empty()) patternless = count;

  // The slots: patternless ones, then the patterned kinds round robin; shuffled (Fisher-Yates).
  std::vector<StructureKind> slots;
  slots.reserve(static_cast<size_t>(count));
  for (int i = 0; i < patternless; ++i) slots.push_back(StructureKind::kPatternless);
  for (int i = 0; static_cast<int>(slots.size()) < count; ++i) {
    slots.push_back(fitting[static_cast<size_t>(i) % fitting.size()]);
  }
  for (int i = count - 1; i > 0; --i) {
    std::swap(slots[static_cast<size_t>(i)], slots[static_cast<size_t>(UniformInt(rng, i + 1))]);
  }

  std::unordered_set<std::string> seen;
  out.reserve(static_cast<size_t>(count));
  for (StructureKind kind : slots) {
    bool placed = false;
    for (int attempt = 0; attempt < 1100 && !placed; ++attempt) {
      const StructureKind k = attempt < 100 ? kind : StructureKind::kPatternless;
      Structure s = MakeStructure(spec, k, rng);
      if (!seen.insert(s.ToText()).second) continue;
      out.push_back(GeneratedStructure{std::move(s), std::string(KindName(k)),
                                       k != StructureKind::kPatternless});
      placed = true;
    }
  }
  return out;
}

}  // namespace robotteam::synth
