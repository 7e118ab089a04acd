// Target structures for synthetic data: patterned ones of the kinds people build (walls, U shapes,
// towers, symmetric facades, alternating block types, staircases, arches on pillars) and
// patternless random ones.
//
//   std::mt19937_64 rng(1);
//   std::vector<synth::GeneratedStructure> set =
//       synth::GenerateStructures(WorkspaceSpec::Default(), 350, 0.2, rng);
//   for (const synth::GeneratedStructure& g : set) {
//     Use(g.structure, g.kind, g.patterned);   // e.g. "u_shape", true
//   }
//   Structure tower = synth::MakeStructure(WorkspaceSpec::Default(), synth::StructureKind::kTower,
//                                          rng);
//
// Every generator returns a valid structure (Structure::Validate is OK) that fits the spec. The
// workspace rules allow no overhang (every block above level 0 stands on the block directly
// beneath it), so an arch cannot have an empty opening: see kArch for how it is built.
//
// Randomness: only the rng's raw output is used, through UniformInt/UniformDouble of
// core/generate.h, so a seed gives the same structures with any standard library. Stateless
// functions; safe from any thread with one rng per thread.
#pragma once

#include <optional>
#include <random>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam::synth {

enum class StructureKind {
  // One or two walls: a full row (every column) stacked 1..levels high, parallel when two.
  // Block types: one type for the whole wall, or one type per level.
  kWall,
  // A U in plan view, 1..levels high: a base along a row (row 0 or the last) with two arms along
  // columns running through every row, or a base along a column with arms along the first and
  // the last row (needs rows >= 3). The opening is an empty notch between the arms touching one
  // side of the U's bounding box. Block types as for walls.
  kUShape,
  // One to three free-standing towers: each a single (row, col) column at least 2 levels high,
  // no two towers side by side (4-neighbours). Each tower has one type or one type per level.
  kTower,
  // A facade 1 or 2 rows deep: per row, a random height profile (each column 1..levels high)
  // and random block types, mirror-symmetric along the columns: cell (l, r, c) equals cell
  // (l, r, cols-1-c).
  kFacade,
  // A box (a rectangle of rows x cols, 1..levels high, at least two cells) whose two block types
  // alternate: a 3-D checkerboard (type by the parity of level+row+col) or alternating rows (by
  // the parity of row). Needs two block types.
  kAlternating,
  // A staircase: a band of rows over a run of at least 2 columns whose heights fall from the top
  // height (2..levels) to at least 1, one step at a time, descending to the right or to the
  // left. Block types as for walls.
  kStepped,
  // Two pillars (columns cA and cB, cB - cA >= 2) of one type with a span of the same type on top
  // at level p >= 1, in a band of 1 or 2 rows. Since blocks cannot overhang, the opening under
  // the span is filled with a "centering" (as masons build arches on) of another block type
  // (the same type only when the workspace has one type).
  kArch,
  // No pattern: RandomValidStructure (core/generate.h) with a fill drawn from [0.3, 0.7).
  kPatternless,
};

// "wall", "u_shape", "tower", "facade", "alternating", "stepped", "arch", "patternless".
std::string_view KindName(StructureKind kind);
// The inverse of KindName; nullopt for an unknown name.
std::optional<StructureKind> ParseKind(std::string_view name);
// The seven patterned kinds, in enum order.
std::span<const StructureKind> PatternedKinds();

// Whether MakeStructure can build `kind` in `spec`. Every kind fits any spec with rows >= 2,
// cols >= 3, levels >= 2 and two block types (the default 3x3x5 included); in smaller specs
// some do not (e.g. a tower needs 2 levels, kAlternating 2 block types, the column-based U
// orientation 3 rows). kPatternless fits every spec.
bool KindFits(const WorkspaceSpec& spec, StructureKind kind);

// A random structure of `kind`. Precondition: KindFits(spec, kind) (asserted; in release builds
// a misfit gives a patternless structure). The result is valid and, for a patterned kind, has
// the properties documented on StructureKind.
Structure MakeStructure(const WorkspaceSpec& spec, StructureKind kind, std::mt19937_64& rng);

struct GeneratedStructure {
  Structure structure;
  std::string kind;  // KindName of the generator: "wall", "u_shape", ..., "patternless"
  bool patterned = false;  // kind != "patternless"
};

// `count` distinct structures (no two equal), a mix of kinds: round(count *
// patternless_fraction) patternless ones (the fraction is clamped to [0, 1]) and the rest spread
// evenly over the patterned kinds that fit the spec (round robin), then shuffled. A structure
// equal to an earlier one is redrawn (up to 100 times for its kind, then as patternless up to
// 1000 times); only in a spec too small to hold `count` distinct structures can the result be
// shorter than `count`. The same rng state gives the same list. count <= 0 gives an empty list.
std::vector<GeneratedStructure> GenerateStructures(const WorkspaceSpec& spec, int count,
                                                   double patternless_fraction,
                                                   std::mt19937_64& rng);

}  // namespace robotteam::synth
