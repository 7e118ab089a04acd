// Seeded random generators of structures and build orders, for property tests, benchmarks and
// synthetic data.
//
//   std::mt19937_64 rng(42);
//   Structure s = RandomValidStructure(WorkspaceSpec::Default(), rng, 0.6);
//   std::vector<Action> order = RandomValidOrder(s, rng);   // a valid complete build order
//
// Results depend only on the rng's state (they use the raw engine output, not the standard
// distributions, whose results differ between standard libraries), so a seed names the same
// data on every platform. Stateless functions; safe from any thread with one rng per thread.
#pragma once

#include <random>
#include <utility>
#include <vector>

#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam {

// A random valid structure. Each (row, col) column is occupied with probability `fill`; an
// occupied column grows upward from level 0, adding each further level with probability `fill`,
// up to the workspace's height; each block gets a uniformly random type. `fill` in (0, 1]
// controls density (1 fills every cell); values outside are clamped. Never empty: if no column
// came out occupied, one random level-0 cell gets a block.
Structure RandomValidStructure(const WorkspaceSpec& spec, std::mt19937_64& rng, double fill = 0.5);

// A uniformly random valid build order of `s`: at each step one of the currently valid actions,
// each with equal probability. For a valid `s` the order places every block (s.block_count()
// actions); for an invalid one it stops when no valid action remains.
std::vector<Action> RandomValidOrder(const Structure& s, std::mt19937_64& rng);

// A uniformly random integer in [0, n). Precondition: n > 0. Exposed so that other generators
// draw numbers the same portable way.
int UniformInt(std::mt19937_64& rng, int n);
// A uniformly random double in [0, 1).
double UniformDouble(std::mt19937_64& rng);

// Fisher-Yates with UniformInt, so a seed gives the same order with any standard library
// (std::shuffle's does not).
template <typename T>
void Shuffle(std::vector<T>& v, std::mt19937_64& rng) {
  for (size_t i = v.size(); i > 1; --i) {
    std::swap(v[i - 1], v[static_cast<size_t>(UniformInt(rng, static_cast<int>(i)))]);
  }
}

}  // namespace robotteam
