// A human (or synthetic) demonstration: a target structure and the order its blocks were placed.
//
//   Demonstration d;
//   d.structure = *Structure::ParseValid(spec, "xx.../...../.....");
//   d.demonstrator = "p07";
//   d.source = DemoSource::kSimulator;
//   d.actions = {Action{Cell{0, 0, 0}, 0}, Action{Cell{0, 0, 1}, 0}};
//   Status ok = ValidateDemonstration(d);   // core/replay.h
//
// A plain aggregate; nothing here checks validity (see core/replay.h). Safe to copy and to read
// from any thread.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/structure.h"
#include "core/workspace.h"

namespace robotteam {

// Where a demonstration came from. The numbers match the wire enum.
enum class DemoSource { kUnspecified = 0, kArTablet = 1, kSimulator = 2, kSynthetic = 3 };

// "AR_TABLET", "SIMULATOR", "SYNTHETIC", or "UNSPECIFIED" (also for values outside the enum).
std::string_view DemoSourceName(DemoSource s);
// The inverse of DemoSourceName for the three real sources (exact, upper case); nullopt for
// anything else, including "UNSPECIFIED", which the interchange format does not allow.
std::optional<DemoSource> ParseDemoSource(std::string_view name);

struct Demonstration {
  std::string structure_id;  // optional label from the data set (e.g. "s017"); may be empty
  Structure structure;
  std::string demonstrator;  // e.g. "p07"
  DemoSource source = DemoSource::kUnspecified;
  std::vector<Action> actions;  // in placement order

  friend bool operator==(const Demonstration&, const Demonstration&) = default;
};

}  // namespace robotteam
