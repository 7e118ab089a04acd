// Small durable records on disk (job and session state), written so that a crash leaves either
// the old file or the new one, never a torn one.
//
//   RT_RETURN_IF_ERROR(WriteFileAtomically(dir / "7.binpb", job.SerializeAsString()));
//   StatusOr<std::string> bytes = ReadFile(dir / "7.binpb");
//
// Stateless; safe from any thread (two writers of one path must be serialised by the caller).
#pragma once

#include <filesystem>
#include <string>

#include "core/status.h"

namespace robotteam::server {

// Writes path.tmp, fsyncs it, renames it over `path` and fsyncs the directory. INTERNAL naming
// the file and the system's reason on failure (a full disk among them).
[[nodiscard]] Status WriteFileAtomically(const std::filesystem::path& path, const std::string& bytes);
// The whole file. NOT_FOUND when it does not exist, DATA_LOSS when it cannot be read.
[[nodiscard]] StatusOr<std::string> ReadFile(const std::filesystem::path& path);

}  // namespace robotteam::server
