#include "services/common/files.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace robotteam::server {

namespace fs = std::filesystem;

Status WriteFileAtomically(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Internal("cannot write " + tmp.string() + ": " + strerror(errno));
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      return Status::Internal("cannot write " + tmp.string() + ": " + strerror(err));
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    return Status::Internal("cannot sync " + tmp.string() + ": " + strerror(err));
  }
  ::close(fd);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return Status::Internal("cannot rename " + tmp.string() + ": " + ec.message());
  const int dir = ::open(path.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
  return Status::Ok();
}

StatusOr<std::string> ReadFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return Status::NotFound(path.string() + " does not exist");
  std::ifstream in(path, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return Status::DataLoss("cannot read " + path.string());
  return bytes;
}

void AppendRecord(const google::protobuf::MessageLite& message, std::string* out) {
  uint64_t size = message.ByteSizeLong();
  do {
    const auto low = static_cast<char>(size & 0x7f);
    size >>= 7;
    out->push_back(size ? static_cast<char>(low | 0x80) : low);
  } while (size);
  message.AppendToString(out);
}

Status ParseRecord(std::string_view bytes, size_t* offset, google::protobuf::MessageLite* message) {
  const size_t start = *offset;
  uint64_t size = 0;
  size_t at = start;
  for (int shift = 0;; shift += 7) {
    if (at >= bytes.size() || shift > 63) {
      return Status::DataLoss("the record at byte " + std::to_string(start) +
                              " has a truncated size");
    }
    const auto byte = static_cast<uint8_t>(bytes[at++]);
    size |= static_cast<uint64_t>(byte & 0x7f) << shift;
    if (!(byte & 0x80)) break;
  }
  if (size > bytes.size() - at) {
    return Status::DataLoss("the record at byte " + std::to_string(start) +
                            " is truncated: it declares " +
                            std::to_string(size) + " bytes but " +
                            std::to_string(bytes.size() - at) + " remain");
  }
  if (!message->ParseFromArray(bytes.data() + at, static_cast<int>(size))) {
    return Status::DataLoss("the record at byte " + std::to_string(start) + " is not a " +
                            message->GetTypeName());
  }
  *offset = at + size;
  return Status::Ok();
}

}  // namespace robotteam::server
