// Fuzzes the structure text form (core/structure.h): every input is parsed on the default and
// the paper's three-type workspace. Properties: errors are INVALID_ARGUMENT with a message;
// a parsed structure's canonical text parses back to the same structure and the same text;
// ParseValid accepts exactly what Parse accepts and Validate passes.
#include "core/structure.h"
#include "tests/fuzz/fuzz_check.h"

using namespace robotteam;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text = fuzz::AsText(data, size);
  for (const WorkspaceSpec* spec : {&WorkspaceSpec::Default(), &WorkspaceSpec::PaperThreeTypes()}) {
    StatusOr<Structure> parsed = Structure::Parse(*spec, text);
    StatusOr<Structure> valid = Structure::ParseValid(*spec, text);
    if (!parsed.ok()) {
      FUZZ_CHECK(parsed.status().code() == StatusCode::kInvalidArgument);
      FUZZ_CHECK(!parsed.status().message().empty());
      FUZZ_CHECK(!valid.ok());
      continue;
    }
    const std::string canonical = parsed->ToText();
    StatusOr<Structure> again = Structure::Parse(*spec, canonical);
    FUZZ_CHECK(again.ok());
    FUZZ_CHECK(*again == *parsed);
    FUZZ_CHECK(again->ToText() == canonical);
    int blocks = 0;
    for (int8_t c : parsed->cells()) blocks += c != Structure::kEmpty;
    FUZZ_CHECK(blocks == parsed->block_count());
    const Status validity = parsed->Validate();
    FUZZ_CHECK(valid.ok() == validity.ok());
    if (!validity.ok()) FUZZ_CHECK(validity.code() == StatusCode::kInvalidArgument);
  }
  return 0;
}
