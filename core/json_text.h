// Parsing JSON text without letting nlohmann's exceptions escape: for the readers inside core/
// (the interchange JSONL, the markers config) that turn bad text into a Status.
//
//   StatusOr<nlohmann::json> doc = ParseJsonText(line);
//   if (!doc.ok()) return doc.status();  // "not valid JSON: parse error at line 1, column 13: ..."
//
// Internal to core/: the public headers keep JSON out of their interfaces.
#ifndef ROBOTTEAM_CORE_JSON_TEXT_H_
#define ROBOTTEAM_CORE_JSON_TEXT_H_

#include <string_view>

#include <nlohmann/json.hpp>

#include "core/status.h"

namespace robotteam {

// The parsed document, or INVALID_ARGUMENT "not valid JSON: <position and reason>" for any text
// nlohmann rejects: a syntax error, and also a number too large for a double (which nlohmann
// reports as out_of_range, not as a parse error). The reason is cut to a few hundred characters,
// because nlohmann quotes the offending token and a token can be a megabyte long.
[[nodiscard]] StatusOr<nlohmann::json> ParseJsonText(std::string_view text);

}  // namespace robotteam

#endif  // ROBOTTEAM_CORE_JSON_TEXT_H_
