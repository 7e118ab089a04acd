#include "core/generate.h"

#include <algorithm>
#include <cassert>

#include "core/state.h"

namespace robotteam {

int UniformInt(std::mt19937_64& rng, int n) {
  assert(n > 0);
  // Multiply-shift (Lemire): the high 64 bits of a 64x64 product. Bias is below n / 2^64.
  const unsigned __int128 product =
      static_cast<unsigned __int128>(rng()) * static_cast<unsigned __int128>(n);
  return static_cast<int>(product >> 64);
}

double UniformDouble(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;  // 53 random bits: every double step
}

Structure RandomValidStructure(const WorkspaceSpec& spec, std::mt19937_64& rng, double fill) {
  if (!(fill > 0.0)) fill = 1e-9;  // also catches NaN
  fill = std::min(fill, 1.0);
  Structure s(spec);
  const int per_level = spec.cells_per_level();
  for (int column = 0; column < per_level; ++column) {
    if (UniformDouble(rng) >= fill) continue;
    int level = 0;
    do {
      s.SetIndex(level * per_level + column, UniformInt(rng, spec.type_count()));
      ++level;
    } while (level < spec.levels() && UniformDouble(rng) < fill);
  }
  if (s.empty()) s.SetIndex(UniformInt(rng, per_level), UniformInt(rng, spec.type_count()));
  return s;
}

std::vector<Action> RandomValidOrder(const Structure& s, std::mt19937_64& rng) {
  const WorkspaceSpec& spec = s.spec();
  std::vector<Action> order;
  order.reserve(static_cast<size_t>(s.block_count()));
  State state(s);
  std::vector<int> valid;
  valid.reserve(static_cast<size_t>(spec.action_count()));
  while (!state.IsComplete()) {
    valid.clear();
    state.AppendValidActionIds(&valid);
    if (valid.empty()) break;  // only for an invalid structure: a block without support
    const int id = valid[static_cast<size_t>(UniformInt(rng, static_cast<int>(valid.size())))];
    state.ApplyUnchecked(id);
    order.push_back(spec.ActionAt(id));
  }
  return order;
}

}  // namespace robotteam
