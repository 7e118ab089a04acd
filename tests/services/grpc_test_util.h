// Helpers for tests that talk to real servers over loopback.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>
#include <vector>

#include "tests/util/temp_dir.h"

namespace robotteam::testing {

// Asks the server's reflection service (grpc.reflection.v1alpha, as grpcurl does) for its list
// of services. An error is returned as a single entry starting with "error: ".
std::vector<std::string> ReflectionListServices(const std::shared_ptr<grpc::Channel>& channel);

// Asks reflection for the file that defines `symbol` (a service or message full name) and
// returns "" on success or the server's error message.
std::string ReflectionDescribeSymbol(const std::shared_ptr<grpc::Channel>& channel,
                                     const std::string& symbol);

// Writes `text` to `path` (overwriting).
void WriteFile(const std::string& path, const std::string& text);

}  // namespace robotteam::testing
