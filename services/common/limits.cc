#include "services/common/limits.h"

#include <utility>

namespace robotteam::server {

Status ValidatePageSize(std::string_view field, int64_t value) {
  if (value < 0) {
    return Status::InvalidArgument(std::string(field) + ": " + std::to_string(value) +
                                   " must not be negative");
  }
  if (value > kMaxPageSize) {
    return Status::InvalidArgument(std::string(field) + ": " + std::to_string(value) +
                                   " is over the limit of " + std::to_string(kMaxPageSize) +
                                   " (max_page_size)");
  }
  return Status::Ok();
}

int EffectivePageSize(int64_t value) {
  return value == 0 ? kDefaultPageSize : static_cast<int>(value);
}

StreamLimiter::Slot::Slot(Slot&& other) noexcept
    : owner_(std::exchange(other.owner_, nullptr)), peer_(std::move(other.peer_)) {}

StreamLimiter::Slot& StreamLimiter::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    if (owner_) owner_->Release(peer_);
    owner_ = std::exchange(other.owner_, nullptr);
    peer_ = std::move(other.peer_);
  }
  return *this;
}

StreamLimiter::Slot::~Slot() {
  if (owner_) owner_->Release(peer_);
}

StatusOr<StreamLimiter::Slot> StreamLimiter::Acquire(std::string_view peer,
                                                     std::string_view method) {
  std::lock_guard lock(mu_);
  auto it = open_.find(peer);
  const int held = it == open_.end() ? 0 : it->second;
  if (max_per_client_ > 0 && held >= max_per_client_) {
    return Status::ResourceExhausted(
        std::string(method) + ": this client already has " + std::to_string(held) +
        " streams open (max_streams_per_client " + std::to_string(max_per_client_) +
        "); close one first");
  }
  if (it == open_.end()) it = open_.emplace(std::string(peer), 0).first;
  ++it->second;
  ++total_;
  return Slot(this, std::string(peer));
}

void StreamLimiter::Release(const std::string& peer) {
  std::lock_guard lock(mu_);
  auto it = open_.find(peer);
  if (it == open_.end()) return;
  if (--it->second == 0) open_.erase(it);
  --total_;
}

int StreamLimiter::open(std::string_view peer) const {
  std::lock_guard lock(mu_);
  auto it = open_.find(peer);
  return it == open_.end() ? 0 : it->second;
}

int StreamLimiter::open() const {
  std::lock_guard lock(mu_);
  return total_;
}

}  // namespace robotteam::server
