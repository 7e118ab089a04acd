#include "services/common/logged_records.h"

#include <algorithm>
#include <charconv>

#include "services/common/convert.h"

namespace robotteam::server {

namespace fs = std::filesystem;

RecordFiles::RecordFiles(LoggedRecordsOptions options) : options_(std::move(options)) {}

StatusOr<std::vector<RecordFiles::Stored>> RecordFiles::Load() const {
  const fs::path& dir = options_.dir;
  std::error_code ec;
  if (!options_.persist_records) fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) return Status::InvalidArgument("data dir " + dir.string() + ": " + ec.message());
  std::vector<Stored> stored;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const fs::path& path = entry.path();
    if (path.extension() == ".tmp") {
      fs::remove(path, ec);  // an interrupted write; the previous file is intact
      continue;
    }
    if (path.extension() != ".binpb") continue;
    const std::string stem = path.stem().string();
    Stored s{.path = path};
    auto [end, parse] = std::from_chars(stem.data(), stem.data() + stem.size(), s.id);
    if (parse != std::errc() || end != stem.data() + stem.size() || s.id <= 0) {
      return Status::DataLoss(path.string() + ": not a record file (its name is no id)");
    }
    StatusOr<std::string> bytes = ReadFile(path);
    if (!bytes.ok()) return Status::DataLoss(bytes.status().message());
    s.bytes = std::move(*bytes);
    s.has_log = fs::exists(LogPath(s.id), ec);
    stored.push_back(std::move(s));
  }
  if (ec) return Status::InvalidArgument("data dir " + dir.string() + ": " + ec.message());
  std::sort(stored.begin(), stored.end(),
            [](const Stored& a, const Stored& b) { return a.id < b.id; });
  return stored;
}

std::string RecordFiles::Name(int64_t id) const { return convert::MakeName(options_.collection, id); }

StatusOr<int64_t> RecordFiles::Id(std::string_view name) const {
  return convert::ParseName(name, options_.collection);
}

fs::path RecordFiles::RecordPath(int64_t id) const {
  return options_.dir / (std::to_string(id) + ".binpb");
}

fs::path RecordFiles::LogPath(int64_t id) const {
  return options_.dir / (std::to_string(id) + options_.log_extension);
}

void RecordFiles::WriteRecord(int64_t id, const std::string& bytes) const {
  if (Status s = WriteFileAtomically(RecordPath(id), bytes); !s.ok()) {
    // The record goes on in memory; the log says its file is behind.
    spdlog::error("{}: cannot persist its record: {}", Name(id), s.ToString());
  }
}

void RecordFiles::Remove(int64_t id) const {
  std::error_code ignored;  // a file never written (or already gone) is not an error
  fs::remove(RecordPath(id), ignored);
  fs::remove(LogPath(id), ignored);
}

}  // namespace robotteam::server
