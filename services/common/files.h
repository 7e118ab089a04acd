// Small durable records on disk (job and session state), written so that a crash leaves either
// the old file or the new one, never a torn one.
//
//   RT_RETURN_IF_ERROR(WriteFileAtomically(dir / "7.binpb", job.SerializeAsString()));
//   StatusOr<std::string> bytes = ReadFile(dir / "7.binpb");
//
// A log of many messages (an ended job's events) is one file of length-delimited records, the
// format of protobuf's SerializeDelimitedToOstream:
//
//   RT_RETURN_IF_ERROR(WriteRecordsAtomically(dir / "7.events", events));
//   StatusOr<std::vector<v1::JobEvent>> back = ReadRecords<v1::JobEvent>(dir / "7.events");
//
// Stateless; safe from any thread (two writers of one path must be serialised by the caller).
#pragma once

#include <google/protobuf/message_lite.h>

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace robotteam::server {

// Writes path.tmp, fsyncs it, renames it over `path` and fsyncs the directory. INTERNAL naming
// the file and the system's reason on failure (a full disk among them).
[[nodiscard]] Status WriteFileAtomically(const std::filesystem::path& path, const std::string& bytes);
// The whole file. NOT_FOUND when it does not exist, DATA_LOSS when it cannot be read.
[[nodiscard]] StatusOr<std::string> ReadFile(const std::filesystem::path& path);

// Appends `message` to `out` as a record: its size as a varint, then its bytes.
void AppendRecord(const google::protobuf::MessageLite& message, std::string* out);
// Parses the record at `*offset` of `bytes` into `message` and moves `*offset` past it.
// DATA_LOSS naming the byte offset for a truncated or unparsable record.
[[nodiscard]] Status ParseRecord(std::string_view bytes, size_t* offset,
                                 google::protobuf::MessageLite* message);

template <typename Message>
[[nodiscard]] Status WriteRecordsAtomically(const std::filesystem::path& path,
                                            const std::vector<Message>& records) {
  std::string bytes;
  for (const Message& m : records) AppendRecord(m, &bytes);
  return WriteFileAtomically(path, bytes);
}

// Every record of the file, in order. NOT_FOUND when it does not exist; DATA_LOSS naming the
// file and the record when one cannot be parsed.
template <typename Message>
[[nodiscard]] StatusOr<std::vector<Message>> ReadRecords(const std::filesystem::path& path) {
  StatusOr<std::string> bytes = ReadFile(path);
  if (!bytes.ok()) return bytes.status();
  std::vector<Message> records;
  size_t offset = 0;
  while (offset < bytes->size()) {
    Message m;
    RT_RETURN_IF_ERROR(ParseRecord(*bytes, &offset, &m)
                           .WithContext(path.string() + ": record " +
                                        std::to_string(records.size() + 1)));
    records.push_back(std::move(m));
  }
  return records;
}

}  // namespace robotteam::server
