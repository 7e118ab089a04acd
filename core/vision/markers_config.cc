// The markers configuration file (JSON). No OpenCV here: the dictionary table mirrors
// cv::aruco::PREDEFINED_DICTIONARY_NAME (same order, so the index is OpenCV's id).
#include "core/vision/markers_config.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/json_text.h"
#include "core/vision/default_workspace.h"

namespace robotteam::vision {
namespace {

struct DictInfo {
  const char* name;
  int count;
};
constexpr DictInfo kDictionaries[] = {
    {"DICT_4X4_50", 50},      {"DICT_4X4_100", 100},      {"DICT_4X4_250", 250},
    {"DICT_4X4_1000", 1000},  {"DICT_5X5_50", 50},        {"DICT_5X5_100", 100},
    {"DICT_5X5_250", 250},    {"DICT_5X5_1000", 1000},    {"DICT_6X6_50", 50},
    {"DICT_6X6_100", 100},    {"DICT_6X6_250", 250},      {"DICT_6X6_1000", 1000},
    {"DICT_7X7_50", 50},      {"DICT_7X7_100", 100},      {"DICT_7X7_250", 250},
    {"DICT_7X7_1000", 1000},  {"DICT_ARUCO_ORIGINAL", 1024}, {"DICT_APRILTAG_16h5", 30},
    {"DICT_APRILTAG_25h9", 35}, {"DICT_APRILTAG_36h10", 2320}, {"DICT_APRILTAG_36h11", 587},
};
constexpr int kDictionaryCount = sizeof(kDictionaries) / sizeof(kDictionaries[0]);

using nlohmann::json;

std::string Join(const std::vector<std::string>& v) {
  std::string out;
  for (const std::string& s : v) out += (out.empty() ? "" : ", ") + s;
  return out;
}

Status Bad(std::string_view source, const std::string& what) {
  return Status::InvalidArgument(std::string(source) + ": " + what);
}

// Reads a finite number field; `required` false leaves *out unchanged when absent.
Status Number(const json& obj, const char* key, const std::string& where, bool required,
              double* out) {
  auto it = obj.find(key);
  if (it == obj.end()) {
    if (required) return Status::InvalidArgument(where + key + " is missing");
    return Status::Ok();
  }
  if (!it->is_number()) return Status::InvalidArgument(where + key + " must be a number");
  const double v = it->get<double>();
  if (!std::isfinite(v)) return Status::InvalidArgument(where + key + " must be finite");
  *out = v;
  return Status::Ok();
}

Status Id(const json& obj, const char* key, const std::string& where, int dict_count, int* out) {
  auto it = obj.find(key);
  if (it == obj.end()) return Status::InvalidArgument(where + key + " is missing");
  if (!it->is_number_integer()) return Status::InvalidArgument(where + key + " must be an integer");
  const long long v = it->get<long long>();
  if (v < 0 || v >= dict_count) {
    return Status::InvalidArgument(where + key + " " + std::to_string(v) +
                                   " is outside the dictionary's ids 0.." +
                                   std::to_string(dict_count - 1));
  }
  *out = static_cast<int>(v);
  return Status::Ok();
}

}  // namespace

std::optional<int> DictionaryIdByName(std::string_view name) {
  for (int i = 0; i < kDictionaryCount; ++i) {
    if (name == kDictionaries[i].name) return i;
  }
  return std::nullopt;
}

const std::vector<std::string>& DictionaryNames() {
  static const std::vector<std::string>* names = [] {
    auto* v = new std::vector<std::string>();
    for (const DictInfo& d : kDictionaries) v->push_back(d.name);
    return v;
  }();
  return *names;
}

int DictionaryMarkerCount(int dictionary_id) {
  if (dictionary_id < 0 || dictionary_id >= kDictionaryCount) return 0;
  return kDictionaries[dictionary_id].count;
}

const MarkersConfig& MarkersConfig::Default() {
  static const MarkersConfig* config = [] {
    auto* c = new MarkersConfig();
    c->dictionary = world::kDictionary;
    for (const world::ReferenceMarkerSpec& r : world::kReferenceMarkers) {
      c->references.push_back({r.id, r.x, r.y, r.side, world::kReferenceMarkerHeadingDeg});
    }
    c->heights.push_back({world::kRobotMarkerIds.front(), world::kRobotMarkerIds.back(),
                          world::kRobotHeight});
    c->heights.push_back({world::kFirstBlockId, world::kLastBlockId, world::BlockTopZ(0)});
    c->default_z = 0;
    return c;
  }();
  return *config;
}

double MarkersConfig::HeightFor(int id) const {
  if (FindReference(id) != nullptr) return 0;
  for (auto it = heights.rbegin(); it != heights.rend(); ++it) {
    if (id >= it->first_id && id <= it->last_id) return it->z;
  }
  return default_z;
}

const ReferenceMarker* MarkersConfig::FindReference(int id) const {
  for (const ReferenceMarker& r : references) {
    if (r.id == id) return &r;
  }
  return nullptr;
}

StatusOr<MarkersConfig> ParseMarkersConfig(std::string_view text, std::string_view source) {
  StatusOr<json> parsed = ParseJsonText(text);
  if (!parsed.ok()) return Bad(source, parsed.status().message());
  const json& doc = *parsed;
  if (!doc.is_object()) return Bad(source, "must be a JSON object");
  static const std::set<std::string> kKnown = {"dictionary", "reference_markers", "marker_heights",
                                               "default_z", "comment"};
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    if (!kKnown.count(it.key())) {
      return Bad(source, "unknown field \"" + it.key() +
                             "\" (known: dictionary, reference_markers, marker_heights, "
                             "default_z, comment)");
    }
  }
  MarkersConfig c;
  c.references.clear();
  c.heights.clear();
  auto dict = doc.find("dictionary");
  if (dict == doc.end()) return Bad(source, "dictionary is missing (e.g. \"DICT_4X4_100\")");
  if (!dict->is_string()) return Bad(source, "dictionary must be a string");
  c.dictionary = dict->get<std::string>();
  std::optional<int> dict_id = DictionaryIdByName(c.dictionary);
  if (!dict_id) {
    return Bad(source, "unknown dictionary \"" + c.dictionary +
                           "\"; valid: " + Join(DictionaryNames()));
  }
  const int count = DictionaryMarkerCount(*dict_id);

  auto refs = doc.find("reference_markers");
  if (refs == doc.end()) return Bad(source, "reference_markers is missing");
  if (!refs->is_array()) return Bad(source, "reference_markers must be an array");
  std::set<int> ids;
  for (std::size_t i = 0; i < refs->size(); ++i) {
    const json& r = (*refs)[i];
    const std::string where = std::string(source) + ": reference_markers[" + std::to_string(i) + "]: ";
    if (!r.is_object()) return Status::InvalidArgument(where + "must be an object");
    ReferenceMarker m;
    RT_RETURN_IF_ERROR(Id(r, "id", where, count, &m.id));
    RT_RETURN_IF_ERROR(Number(r, "x", where, true, &m.x));
    RT_RETURN_IF_ERROR(Number(r, "y", where, true, &m.y));
    m.side = -1;
    if (r.contains("size")) {
      RT_RETURN_IF_ERROR(Number(r, "size", where, true, &m.side));
    } else if (r.contains("side")) {
      RT_RETURN_IF_ERROR(Number(r, "side", where, true, &m.side));
    } else {
      return Status::InvalidArgument(where + "size (the marker's side in m) is missing");
    }
    if (!(m.side > 0) || m.side > 10) {
      return Status::InvalidArgument(where + "size must be positive (m), got " +
                                     std::to_string(m.side));
    }
    if (r.contains("heading_deg")) {
      double heading = 0;
      RT_RETURN_IF_ERROR(Number(r, "heading_deg", where, true, &heading));
      m.heading_deg = heading;
    }
    if (!ids.insert(m.id).second) {
      return Status::InvalidArgument(where + "id " + std::to_string(m.id) + " appears twice");
    }
    c.references.push_back(m);
  }
  if (c.references.size() < 3) {
    return Bad(source, "reference_markers: need at least 3, got " +
                           std::to_string(c.references.size()));
  }

  auto heights = doc.find("marker_heights");
  if (heights != doc.end()) {
    if (!heights->is_array()) return Bad(source, "marker_heights must be an array");
    for (std::size_t i = 0; i < heights->size(); ++i) {
      const json& h = (*heights)[i];
      const std::string where = std::string(source) + ": marker_heights[" + std::to_string(i) + "]: ";
      if (!h.is_object()) return Status::InvalidArgument(where + "must be an object");
      double z = 0;
      RT_RETURN_IF_ERROR(Number(h, "z", where, true, &z));
      if (z < 0 || z > 10) {
        return Status::InvalidArgument(where + "z must be in 0..10 m, got " + std::to_string(z));
      }
      const int forms = static_cast<int>(h.contains("id")) + static_cast<int>(h.contains("ids")) +
                        static_cast<int>(h.contains("from") || h.contains("to"));
      if (forms != 1) {
        return Status::InvalidArgument(where + "give exactly one of id, ids, or from+to");
      }
      if (h.contains("id")) {
        int id = 0;
        RT_RETURN_IF_ERROR(Id(h, "id", where, count, &id));
        c.heights.push_back({id, id, z});
      } else if (h.contains("ids")) {
        const json& list = h["ids"];
        if (!list.is_array() || list.empty()) {
          return Status::InvalidArgument(where + "ids must be a non-empty array of ids");
        }
        for (std::size_t j = 0; j < list.size(); ++j) {
          json one = {{"id", list[j]}};
          int id = 0;
          RT_RETURN_IF_ERROR(Id(one, "id", where + "ids[" + std::to_string(j) + "]: ", count, &id));
          c.heights.push_back({id, id, z});
        }
      } else {
        int from = 0, to = 0;
        RT_RETURN_IF_ERROR(Id(h, "from", where, count, &from));
        RT_RETURN_IF_ERROR(Id(h, "to", where, count, &to));
        if (to < from) {
          return Status::InvalidArgument(where + "to (" + std::to_string(to) +
                                         ") is below from (" + std::to_string(from) + ")");
        }
        c.heights.push_back({from, to, z});
      }
    }
  }
  RT_RETURN_IF_ERROR(Number(doc, "default_z", std::string(source) + ": ", false, &c.default_z));
  return c;
}

StatusOr<MarkersConfig> LoadMarkersConfig(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return Status::NotFound("markers file '" + path + "' does not exist");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::InvalidArgument("markers file '" + path + "' cannot be read");
  std::ostringstream text;
  text << in.rdbuf();
  return ParseMarkersConfig(text.str(), "markers file '" + path + "'");
}

std::string MarkersConfigToJson(const MarkersConfig& c) {
  json doc;
  doc["dictionary"] = c.dictionary;
  doc["reference_markers"] = json::array();
  for (const ReferenceMarker& r : c.references) {
    json one = {{"id", r.id}, {"x", r.x}, {"y", r.y}, {"size", r.side}};
    if (r.heading_deg) one["heading_deg"] = *r.heading_deg;
    doc["reference_markers"].push_back(one);
  }
  doc["marker_heights"] = json::array();
  for (const HeightRule& h : c.heights) {
    if (h.first_id == h.last_id) {
      doc["marker_heights"].push_back({{"id", h.first_id}, {"z", h.z}});
    } else {
      doc["marker_heights"].push_back({{"from", h.first_id}, {"to", h.last_id}, {"z", h.z}});
    }
  }
  doc["default_z"] = c.default_z;
  return doc.dump(2);
}

}  // namespace robotteam::vision
