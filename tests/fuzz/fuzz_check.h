// What every fuzz target shares: a check that turns a broken property into a crash libFuzzer
// reports (and keeps the input of), and the workspaces the parsers are fuzzed against.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "core/status.h"
#include "core/workspace.h"

// Aborts with the failed condition: libFuzzer treats the abort as a crash and saves the input.
#define FUZZ_CHECK(cond)                                                              \
  do {                                                                                \
    if (!(cond)) {                                                                    \
      std::fprintf(stderr, "%s:%d: fuzz property failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                   \
    }                                                                                 \
  } while (0)

namespace robotteam::fuzz {

inline std::string_view AsText(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// A rejected input must be refused as a client error, never as an internal one: the services
// pass these statuses straight to the caller.
inline void CheckRefusal(const Status& s) {
  FUZZ_CHECK(!s.ok());
  FUZZ_CHECK(s.code() == StatusCode::kInvalidArgument || s.code() == StatusCode::kOutOfRange ||
             s.code() == StatusCode::kUnimplemented || s.code() == StatusCode::kFailedPrecondition);
  FUZZ_CHECK(!s.message().empty());
}

}  // namespace robotteam::fuzz
