// Synthetic data sets: human-like demonstrations of patterned and patternless structures by a
// population of synthetic people, split by structure into train and test.
//
//   synth::SynthConfig config;                 // 300 + 50 structures, 50 people, 3 demos each
//   config.seed = 7;
//   synth::SynthDataset data = synth::GenerateDataset(WorkspaceSpec::Default(), config);
//   RT_RETURN_IF_ERROR(synth::WriteJsonl(data.train, "train.jsonl"));
//   RT_RETURN_IF_ERROR(synth::WriteJsonl(data.test, "test.jsonl"));
//   data.people[6].name();                     // "p07", who demonstrated some of them
//
// Two populations of people (config.population): "classic", MakePopulation (demonstrator.h), the
// default; and "crowd", MakeCrowd (crowd.h), built differently (soft strategies, local slips in
// bursts, strategies that switch mid-build).
//
// How a data set is drawn, all from one std::mt19937_64 seeded with config.seed, in this order:
// the population (MakePopulation or MakeCrowd of `demonstrators` people); the structures
// (GenerateStructures(structures + test_structures, patternless_fraction)), the first
// `structures` for training, the rest for testing (so test structures differ from every
// training structure); then, structure by structure (train first), demos_per_structure
// demonstrations, each by a person drawn uniformly at random (independently, so one person may
// demonstrate a structure twice) who builds it with PersonPolicy::Demonstrate (patterned or not
// as the structure's kind says). The same spec and config give the same data set with any
// standard library. Stateless functions; safe from any thread.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/synth/crowd.h"
#include "core/synth/demonstrator.h"
#include "core/synth/person_policy.h"
#include "core/synth/structures.h"
#include "core/workspace.h"

namespace robotteam::synth {

enum class Population { kClassic, kCrowd };
// "classic", "crowd".
std::string_view PopulationName(Population p);
// The inverse of PopulationName; nullopt for an unknown name.
std::optional<Population> ParsePopulation(std::string_view name);

struct SynthConfig {
  int structures = 300;              // training structures
  int test_structures = 50;          // held-out structures, none equal to a training one
  int demonstrators = 50;            // people p01..p50
  int demos_per_structure = 3;
  double patternless_fraction = 0.2; // of all structures (train and test together)
  uint64_t seed = 1;
  Population population = Population::kClassic;
};

struct SynthDataset {
  // Demonstrations of train_structures / test_structures, structure by structure in their
  // order. Each: source SYNTHETIC, demonstrator the person's name, structure_id "s001",
  // "s002", ... numbering the training structures first and continuing with the test ones
  // ("s%03d" of the 1-based position; wider beyond 999).
  std::vector<Demonstration> train, test;
  // The people of the population drawn: `people` for classic, `crowd` for crowd (the other
  // empty). persons() points at whichever it is, for the ceilings (reference.h).
  std::vector<Demonstrator> people;
  std::vector<CrowdPerson> crowd;
  std::vector<GeneratedStructure> train_structures, test_structures;
  std::vector<const PersonPolicy*> persons() const;
};

// Draws the data set described above. Negative counts are treated as 0. If the spec is too small
// for structures + test_structures distinct structures, the test set gets what is left after
// training (see GenerateStructures); with no people, there are no demonstrations.
SynthDataset GenerateDataset(const WorkspaceSpec& spec, const SynthConfig& config);

// The structure_id of the structure at 0-based position `index` across train then test: "s001"
// for 0.
std::string StructureId(int index);

// Writes `demos` to `path` (created or truncated) in the interchange JSONL format
// (core/jsonl.h), one line each. Errors: UNAVAILABLE "cannot open <path> for writing" or
// "<path>: record N: writing failed" (from JsonlWriter), or "<path>: writing failed" at the
// final flush.
Status WriteJsonl(const std::vector<Demonstration>& demos, const std::string& path);

}  // namespace robotteam::synth
