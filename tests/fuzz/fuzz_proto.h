// For the targets that parse protobuf messages: protobuf logs every string field with invalid
// UTF-8 it meets as an ERROR line; the fuzzer makes thousands a second, which would drown its
// own report. Parsing still fails as before; only the log line goes.
#pragma once

#include <google/protobuf/stubs/logging.h>

namespace robotteam::fuzz {

// Called first by every protobuf target's entry point; does the work once.
inline void QuietProtobuf() {
  static const bool done = (google::protobuf::SetLogHandler(nullptr), true);
  (void)done;
}

}  // namespace robotteam::fuzz
