// Fuzzes the interchange JSONL reader (core/jsonl.h) over whole files: every line is read as a
// demonstration of the default workspace. Properties: a bad line is INVALID_ARGUMENT prefixed
// with its line number, and reading goes on with the next line; a demonstration read is valid
// (ValidateDemonstration) and survives the writer: its line parses back to the same value.
#include <sstream>

#include "core/jsonl.h"
#include "core/replay.h"
#include "tests/fuzz/fuzz_check.h"

using namespace robotteam;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in{std::string(fuzz::AsText(data, size))};
  JsonlReader reader(in, WorkspaceSpec::Default());
  Demonstration d;
  int last_line = 0;
  for (;;) {
    StatusOr<bool> more = reader.Next(&d);
    // Line numbers only move forward, so a reader can never loop on one line.
    FUZZ_CHECK(reader.line() >= last_line);
    if (!more.ok()) {
      FUZZ_CHECK(more.status().code() == StatusCode::kInvalidArgument);
      FUZZ_CHECK(more.status().message().starts_with("line " + std::to_string(reader.line()) + ": "));
      FUZZ_CHECK(reader.line() > last_line);
      last_line = reader.line();
      continue;
    }
    if (!*more) break;
    FUZZ_CHECK(reader.line() > last_line);
    last_line = reader.line();
    FUZZ_CHECK(ValidateDemonstration(d).ok());
    const std::string line = DemonstrationToJson(d);
    FUZZ_CHECK(line.find('\n') == std::string::npos);
    StatusOr<Demonstration> back = ParseDemonstrationJson(line, WorkspaceSpec::Default());
    FUZZ_CHECK(back.ok());
    // The writer replaces invalid UTF-8 with U+FFFD, so only the canonical line is a fixed point.
    FUZZ_CHECK(DemonstrationToJson(*back) == line);
    FUZZ_CHECK(back->structure == d.structure && back->actions == d.actions &&
               back->source == d.source);
  }
  return 0;
}
