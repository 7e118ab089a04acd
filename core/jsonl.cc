#include "core/jsonl.h"

#include <cstdint>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "core/json_text.h"
#include "core/replay.h"

namespace robotteam {

namespace {

using Json = nlohmann::json;

std::string Quoted(std::string_view s) {
  std::string out;
  out.reserve(s.size() + 2);
  out += '"';
  out += s;
  out += '"';
  return out;
}

// What a value is, for "expected ..., got X": numbers and booleans by value (so "1.5" shows why
// it is not an integer), everything else by type.
std::string Got(const Json& v) {
  if (v.is_number() || v.is_boolean()) return v.dump();
  return v.type_name();
}

Status WrongType(std::string_view field, const char* expected, const Json& v) {
  return Status::InvalidArgument("field " + Quoted(field) + ": expected " + expected + ", got " +
                                 Got(v));
}

// The string field `name` of `obj` into *out. An optional field that is absent or null reads as
// the empty string.
Status GetString(const Json& obj, const char* name, bool required, std::string* out) {
  const auto it = obj.find(name);
  if (it == obj.end() || (!required && it->is_null())) {
    if (required) return Status::InvalidArgument("missing field " + Quoted(name));
    out->clear();
    return Status::Ok();
  }
  if (!it->is_string()) return WrongType(name, "a string", *it);
  *out = it->get_ref<const std::string&>();
  return Status::Ok();
}

// An integer field within 0..limit-1.
Status GetIndex(const Json& obj, const char* name, int limit, int* out) {
  const auto it = obj.find(name);
  if (it == obj.end()) return Status::InvalidArgument("missing field " + Quoted(name));
  if (!it->is_number_integer()) return WrongType(name, "an integer", *it);
  const bool in_range = it->is_number_unsigned()
                            ? it->get<std::uint64_t>() < static_cast<std::uint64_t>(limit)
                            : (it->get<std::int64_t>() >= 0 && it->get<std::int64_t>() < limit);
  if (!in_range) {
    return Status::InvalidArgument("field " + Quoted(name) + ": " + it->dump() + " is outside 0.." +
                                   std::to_string(limit - 1));
  }
  *out = static_cast<int>(it->get<std::int64_t>());
  return Status::Ok();
}

// "CUBE or CYLINDER", "CUBE, CYLINDER or PRISM".
std::string BlockNames(const WorkspaceSpec& spec) {
  std::string out;
  const auto& types = spec.block_types();
  for (size_t i = 0; i < types.size(); ++i) {
    if (i > 0) out += (i + 1 == types.size()) ? " or " : ", ";
    out += types[i].name;
  }
  return out;
}

Status ParseAction(const Json& v, const WorkspaceSpec& spec, Action* out) {
  if (!v.is_object()) {
    return Status::InvalidArgument("expected an object, got " + Got(v));
  }
  RT_RETURN_IF_ERROR(GetIndex(v, "level", spec.levels(), &out->cell.level));
  RT_RETURN_IF_ERROR(GetIndex(v, "row", spec.rows(), &out->cell.row));
  RT_RETURN_IF_ERROR(GetIndex(v, "col", spec.cols(), &out->cell.col));
  const auto it = v.find("block");
  if (it == v.end()) return Status::InvalidArgument("missing field \"block\"");
  if (!it->is_string()) return WrongType("block", "a string", *it);
  const std::string& name = it->get_ref<const std::string&>();
  const std::optional<int> block = spec.BlockByName(name);
  if (!block) {
    return Status::InvalidArgument("field \"block\": unknown block " + Quoted(name) +
                                   " (expected " + BlockNames(spec) + ")");
  }
  out->block = *block;
  return Status::Ok();
}

Status ParseRecord(const Json& j, const WorkspaceSpec& spec, Demonstration* d) {
  if (!j.is_object()) {
    return Status::InvalidArgument(std::string("expected a JSON object, got ") + Got(j));
  }
  RT_RETURN_IF_ERROR(GetString(j, "structure_id", /*required=*/false, &d->structure_id));

  std::string grid;
  RT_RETURN_IF_ERROR(GetString(j, "grid", /*required=*/true, &grid));
  StatusOr<Structure> structure = Structure::ParseValid(spec, grid);
  if (!structure.ok()) return structure.status().WithContext("grid");
  d->structure = std::move(*structure);

  RT_RETURN_IF_ERROR(GetString(j, "demonstrator", /*required=*/true, &d->demonstrator));
  if (d->demonstrator.empty()) {
    return Status::InvalidArgument("field \"demonstrator\": must not be empty");
  }

  std::string source;
  RT_RETURN_IF_ERROR(GetString(j, "source", /*required=*/true, &source));
  const std::optional<DemoSource> parsed_source = ParseDemoSource(source);
  if (!parsed_source) {
    return Status::InvalidArgument("field \"source\": unknown source " + Quoted(source) +
                                   " (expected AR_TABLET, SIMULATOR or SYNTHETIC)");
  }
  d->source = *parsed_source;

  const auto actions = j.find("actions");
  if (actions == j.end()) return Status::InvalidArgument("missing field \"actions\"");
  if (!actions->is_array()) return WrongType("actions", "an array", *actions);
  d->actions.clear();
  d->actions.resize(actions->size());
  for (size_t i = 0; i < actions->size(); ++i) {
    if (Status s = ParseAction((*actions)[i], spec, &d->actions[i]); !s.ok()) {
      return s.WithContext("step " + std::to_string(i + 1));
    }
  }
  return ValidateDemonstration(*d);
}

// Appends `s` as a JSON string. ASCII is escaped here (the common case: no allocation beyond
// `out`); anything else goes through nlohmann, which handles UTF-8 and replaces invalid bytes.
void AppendJsonString(std::string_view s, std::string* out) {
  for (char c : s) {
    if (static_cast<unsigned char>(c) >= 0x80) {
      *out += Json(s).dump(-1, ' ', /*ensure_ascii=*/false, Json::error_handler_t::replace);
      return;
    }
  }
  static constexpr char kHex[] = "0123456789abcdef";
  *out += '"';
  for (char c : s) {
    switch (c) {
      case '"': *out += "\\\""; break;
      case '\\': *out += "\\\\"; break;
      case '\b': *out += "\\b"; break;
      case '\f': *out += "\\f"; break;
      case '\n': *out += "\\n"; break;
      case '\r': *out += "\\r"; break;
      case '\t': *out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          *out += "\\u00";
          *out += kHex[(c >> 4) & 15];
          *out += kHex[c & 15];
        } else {
          *out += c;
        }
    }
  }
  *out += '"';
}

bool IsBlank(const std::string& line) {
  for (char c : line) {
    if (c != ' ' && c != '\t' && c != '\r') return false;
  }
  return true;
}

}  // namespace

StatusOr<Demonstration> ParseDemonstrationJson(std::string_view json_line,
                                               const WorkspaceSpec& spec) {
  StatusOr<Json> j = ParseJsonText(json_line);
  if (!j.ok()) return j.status();
  Demonstration d;
  RT_RETURN_IF_ERROR(ParseRecord(*j, spec, &d));
  return d;
}

std::string DemonstrationToJson(const Demonstration& d) {
  const WorkspaceSpec& spec = d.structure.spec();
  std::string out;
  out.reserve(128 + d.actions.size() * 56);
  out += '{';
  if (!d.structure_id.empty()) {
    out += "\"structure_id\": ";
    AppendJsonString(d.structure_id, &out);
    out += ", ";
  }
  out += "\"grid\": ";
  AppendJsonString(d.structure.ToText(), &out);
  out += ", \"demonstrator\": ";
  AppendJsonString(d.demonstrator, &out);
  out += ", \"source\": \"";
  out += DemoSourceName(d.source);
  out += "\", \"actions\": [";
  for (size_t i = 0; i < d.actions.size(); ++i) {
    const Action& a = d.actions[i];
    if (i > 0) out += ", ";
    out += "{\"level\": ";
    out += std::to_string(a.cell.level);
    out += ", \"row\": ";
    out += std::to_string(a.cell.row);
    out += ", \"col\": ";
    out += std::to_string(a.cell.col);
    out += ", \"block\": ";
    AppendJsonString(spec.BlockName(a.block), &out);
    out += '}';
  }
  out += "]}";
  return out;
}

JsonlReader::JsonlReader(std::istream& in, WorkspaceSpec spec) : in_(in), spec_(std::move(spec)) {}

StatusOr<bool> JsonlReader::Next(Demonstration* out) {
  while (std::getline(in_, buffer_)) {
    ++line_;
    if (IsBlank(buffer_)) continue;
    StatusOr<Demonstration> d = ParseDemonstrationJson(buffer_, spec_);
    if (!d.ok()) return d.status().WithContext("line " + std::to_string(line_));
    *out = std::move(*d);
    return true;
  }
  if (in_.bad()) return Status::DataLoss("line " + std::to_string(line_ + 1) + ": read error");
  return false;
}

Status JsonlWriter::Write(const Demonstration& d) {
  const std::string line = DemonstrationToJson(d);
  out_.write(line.data(), static_cast<std::streamsize>(line.size()));
  out_.put('\n');
  if (!out_) {
    return Status::Unavailable("record " + std::to_string(count_ + 1) + ": writing failed");
  }
  ++count_;
  return Status::Ok();
}

}  // namespace robotteam
