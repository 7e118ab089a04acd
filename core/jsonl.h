// The interchange JSONL format (docs interchange.md): one demonstration a line.
//
//   std::ifstream in("demos.jsonl");
//   JsonlReader reader(in, WorkspaceSpec::Default());
//   Demonstration d;
//   for (;;) {
//     StatusOr<bool> more = reader.Next(&d);
//     if (!more.ok()) return more.status();   // "line 12: step 4: CUBE at ...: ..."
//     if (!*more) break;                      // end of input
//     Use(d);
//   }
//
//   JsonlWriter writer(std::cout);
//   RT_RETURN_IF_ERROR(writer.Write(d));      // {"structure_id": "s017", "grid": ..., ...}\n
//
// A line is an object with the required fields "grid" (string, the structure text form),
// "demonstrator" (non-empty string), "source" ("AR_TABLET", "SIMULATOR" or "SYNTHETIC") and
// "actions" (array of objects with integer "level", "row", "col" and string "block", the block
// type's name), and the optional "structure_id" (string; null means absent). Unknown fields are
// ignored. Every record is fully validated: the grid must be a valid structure and the actions a
// valid complete build order (ValidateDemonstration).
//
// Reader and writer are not thread-safe (each wraps a stream); use one per thread.
#pragma once

#include <istream>
#include <ostream>
#include <string>
#include <string_view>

#include "core/demonstration.h"
#include "core/status.h"
#include "core/workspace.h"

namespace robotteam {

// Parses and validates one line (without a "line N: " prefix). Errors (INVALID_ARGUMENT):
//   "not valid JSON: <parser's message>"      "expected a JSON object, got array"
//   "missing field \"grid\""                  "field \"grid\": expected a string, got number"
//   "grid: character 3 (level 0, row 0, col 3): unknown block symbol ..." (also grid validity)
//   "field \"demonstrator\": must not be empty"
//   "field \"source\": unknown source \"TABLET\" (expected AR_TABLET, SIMULATOR or SYNTHETIC)"
//   "step 2: missing field \"row\""
//   "step 2: field \"row\": expected an integer, got string"
//   "step 2: field \"row\": 7 is outside 0..2"
//   "step 2: field \"block\": unknown block \"SPHERE\" (expected CUBE or CYLINDER)"
//   and the replay errors of ValidateDemonstration ("step 4: ...", "after step 12 ...").
StatusOr<Demonstration> ParseDemonstrationJson(std::string_view json_line,
                                               const WorkspaceSpec& spec);

// One line, no newline. Keys in the order structure_id (only if non-empty), grid (canonical
// text form), demonstrator, source, actions; separators ", " and ": " as in interchange.md, e.g.
//   {"structure_id": "s017", "grid": "xx", "demonstrator": "p07", "source": "SIMULATOR",
//    "actions": [{"level": 0, "row": 0, "col": 0, "block": "CUBE"}]}
// (on one line). Strings are JSON-escaped; UTF-8 is kept as is, invalid UTF-8 becomes U+FFFD.
// For a line in this form, DemonstrationToJson(*ParseDemonstrationJson(line, spec)) == line.
std::string DemonstrationToJson(const Demonstration& d);

// Reads demonstrations one line at a time (std::getline); never holds more than one line.
class JsonlReader {
 public:
  // `in` must outlive the reader.
  JsonlReader(std::istream& in, WorkspaceSpec spec);

  JsonlReader(const JsonlReader&) = delete;
  JsonlReader& operator=(const JsonlReader&) = delete;

  // Reads up to the next non-blank line (blank = empty or only spaces, tabs, '\r'; blank lines
  // still count for line numbers). Returns true with *out filled, false at end of input, or an
  // error prefixed with the 1-based line number: "line 3: missing field \"grid\"". A failing
  // stream (not end of input) gives DATA_LOSS "line N: read error". After an error in a line,
  // Next may be called again and continues with the following line. On error *out is
  // unspecified.
  StatusOr<bool> Next(Demonstration* out);

  // 1-based number of the last line read (0 before the first).
  int line() const { return line_; }

 private:
  std::istream& in_;
  WorkspaceSpec spec_;
  std::string buffer_;  // reused across lines
  int line_ = 0;
};

// Writes demonstrations as JSONL, one DemonstrationToJson line each.
class JsonlWriter {
 public:
  // `out` must outlive the writer.
  explicit JsonlWriter(std::ostream& out) : out_(out) {}

  JsonlWriter(const JsonlWriter&) = delete;
  JsonlWriter& operator=(const JsonlWriter&) = delete;

  // Writes one line and '\n'. Returns UNAVAILABLE "record N: writing failed" if the stream is
  // (or goes) bad; the writer does not flush.
  Status Write(const Demonstration& d);

  // Records written successfully.
  int count() const { return count_; }

 private:
  std::ostream& out_;
  int count_ = 0;
};

}  // namespace robotteam
