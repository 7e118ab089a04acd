// The markers configuration: the design's `rtctl camera locate --markers FILE` (JSON).
//
//   {
//     "dictionary": "DICT_4X4_100",
//     "reference_markers": [
//       {"id": 0, "x": 0.06, "y": 0.06, "size": 0.08},  ...      (m, table frame, centre)
//     ],
//     "marker_heights": [                                          (optional, our extension)
//       {"ids": [4, 5], "z": 0.09},
//       {"from": 10, "to": 99, "z": 0.05},
//       {"id": 42, "z": 0.10}
//     ],
//     "default_z": 0.0                                             (optional)
//   }
//
// "dictionary" is OpenCV's name of a predefined ArUco dictionary; "size" (alias "side") is the
// outer side of the marker's black square in metres. A reference marker's heading is not needed:
// the locator reads each reference's printed rotation from the image (a marker is taped down
// however it lands). An optional "heading_deg" is a check: when the image shows the marker more
// than 10 degrees from it, the localization carries a warning (and uses the image's).
// "marker_heights" gives the height above the table top of a
// marker's plane per id, per id list or per inclusive id range; later entries override earlier
// ones; ids not covered use "default_z". Reference markers are always at z = 0.
//
//   StatusOr<MarkersConfig> c = LoadMarkersConfig("markers.json");
//   const MarkersConfig& d = MarkersConfig::Default();   // the world of default_workspace.h
//   double z = d.HeightFor(4);                            // 0.09
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace robotteam::vision {

struct ReferenceMarker {
  int id = 0;
  double x = 0;     // m, centre
  double y = 0;
  double side = 0;  // m
  // Degrees, as the file gives it (a check only, see above); nullopt when the file does not.
  std::optional<double> heading_deg;
};

struct HeightRule {
  int first_id = 0;  // inclusive
  int last_id = 0;   // inclusive
  double z = 0;      // m above the table top
};

struct MarkersConfig {
  std::string dictionary = "DICT_4X4_100";
  std::vector<ReferenceMarker> references;
  std::vector<HeightRule> heights;  // later rules win
  double default_z = 0;

  // The default workspace (default_workspace.h): DICT_4X4_100, references 0..3 at the corners,
  // robots 4..5 at 0.09 m, blocks 10..99 at 0.05 m (level 0; a caller that knows a block's level
  // passes its height per frame, see LocateOptions).
  static const MarkersConfig& Default();

  // The height of marker `id`'s plane: 0 for references, else the last matching rule, else
  // default_z.
  double HeightFor(int id) const;
  const ReferenceMarker* FindReference(int id) const;
};

// Parses the JSON text. `source` names it in errors ("markers.json: reference_markers[2]: size
// must be positive"). Unknown dictionary: INVALID_ARGUMENT listing the valid names. Requires at
// least 3 reference markers, distinct ids, each id within the dictionary.
StatusOr<MarkersConfig> ParseMarkersConfig(std::string_view json_text,
                                           std::string_view source = "markers");
// Reads and parses a file; NOT_FOUND when it does not exist.
StatusOr<MarkersConfig> LoadMarkersConfig(const std::string& path);
// The configuration as JSON (the format above), e.g. to write the default to a file.
std::string MarkersConfigToJson(const MarkersConfig& config);

// OpenCV's predefined ArUco dictionaries: the id for a name (nullopt if unknown), the names, and
// the number of markers in one.
std::optional<int> DictionaryIdByName(std::string_view name);
const std::vector<std::string>& DictionaryNames();
int DictionaryMarkerCount(int dictionary_id);

}  // namespace robotteam::vision
