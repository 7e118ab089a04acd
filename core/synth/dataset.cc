#include "core/synth/dataset.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <random>
#include <utility>

#include "core/generate.h"
#include "core/jsonl.h"

namespace robotteam::synth {
namespace {

void Demonstrate(const std::vector<GeneratedStructure>& structures, int first_index,
                 const std::vector<const PersonPolicy*>& people, int per_structure,
                 std::mt19937_64& rng, std::vector<Demonstration>* out) {
  if (people.empty()) return;
  for (size_t i = 0; i < structures.size(); ++i) {
    const GeneratedStructure& g = structures[i];
    const std::string id = StructureId(first_index + static_cast<int>(i));
    for (int k = 0; k < per_structure; ++k) {
      const PersonPolicy& person =
          *people[static_cast<size_t>(UniformInt(rng, static_cast<int>(people.size())))];
      Demonstration d;
      d.structure_id = id;
      d.structure = g.structure;
      d.demonstrator = person.name();
      d.source = DemoSource::kSynthetic;
      d.actions = person.Demonstrate(g.structure, g.patterned, rng);
      out->push_back(std::move(d));
    }
  }
}

}  // namespace

std::string_view PopulationName(Population p) {
  return p == Population::kCrowd ? "crowd" : "classic";
}

std::optional<Population> ParsePopulation(std::string_view name) {
  if (name == "classic") return Population::kClassic;
  if (name == "crowd") return Population::kCrowd;
  return std::nullopt;
}

std::vector<const PersonPolicy*> SynthDataset::persons() const {
  std::vector<const PersonPolicy*> out;
  for (const Demonstrator& p : people) out.push_back(&p);
  for (const CrowdPerson& p : crowd) out.push_back(&p);
  return out;
}

std::string StructureId(int index) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "s%03d", index + 1);
  return buf;
}

SynthDataset GenerateDataset(const WorkspaceSpec& spec, const SynthConfig& config) {
  const int n_train = std::max(0, config.structures);
  const int n_test = std::max(0, config.test_structures);
  const int per_structure = std::max(0, config.demos_per_structure);
  std::mt19937_64 rng(config.seed);

  SynthDataset data;
  if (config.population == Population::kCrowd) {
    data.crowd = MakeCrowd(std::max(0, config.demonstrators), rng);
  } else {
    data.people = MakePopulation(std::max(0, config.demonstrators), rng);
  }
  const std::vector<const PersonPolicy*> persons = data.persons();
  std::vector<GeneratedStructure> all =
      GenerateStructures(spec, n_train + n_test, config.patternless_fraction, rng);
  const size_t split = std::min(all.size(), static_cast<size_t>(n_train));
  data.train_structures.assign(std::make_move_iterator(all.begin()),
                               std::make_move_iterator(all.begin() + static_cast<long>(split)));
  data.test_structures.assign(std::make_move_iterator(all.begin() + static_cast<long>(split)),
                              std::make_move_iterator(all.end()));
  Demonstrate(data.train_structures, 0, persons, per_structure, rng, &data.train);
  Demonstrate(data.test_structures, static_cast<int>(data.train_structures.size()), persons,
              per_structure, rng, &data.test);
  return data;
}

Status WriteJsonl(const std::vector<Demonstration>& demos, const std::string& path) {
  std::ofstream out(path, std::ios::out | std::ios::trunc | std::ios::binary);
  if (!out) return Status::Unavailable("cannot open " + path + " for writing");
  JsonlWriter writer(out);
  for (const Demonstration& d : demos) {
    RT_RETURN_IF_ERROR(writer.Write(d).WithContext(path));
  }
  out.flush();
  if (!out) return Status::Unavailable(path + ": writing failed");
  return Status::Ok();
}

}  // namespace robotteam::synth
