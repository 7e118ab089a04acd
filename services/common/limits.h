// Limits every service applies at its edge, in one place so that they read alike on every
// service and docs/reliability.md ("## Limits") can list them once.
//
//   RT_RETURN_IF_ERROR(server::ValidatePageSize("page_size", request->page_size()));
//   int limit = server::EffectivePageSize(request->page_size());    // 0 means the default
//
//   server::StreamLimiter streams(/*max_per_client=*/16);
//   StatusOr<server::StreamLimiter::Slot> slot = streams.Acquire(context.peer(), "StreamReplay");
//   if (!slot.ok()) return ToGrpc(slot.status());   // RESOURCE_EXHAUSTED naming the limit
//   ...                                             // the slot is given back when it goes away
//
// Streaming handlers do not call the limiter themselves: RT_ADMIT_STREAM (server.h) takes a slot
// from the host's limiter for the call's peer.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <string_view>

#include "core/status.h"

namespace robotteam::server {

// List calls: a page holds at most kMaxPageSize items; 0 asks for kDefaultPageSize.
inline constexpr int kDefaultPageSize = 50;
inline constexpr int kMaxPageSize = 1000;

// INVALID_ARGUMENT naming `field` and the limit ("page_size: 5000 is over the limit of 1000
// (max_page_size)") for a value outside 0..kMaxPageSize.
[[nodiscard]] Status ValidatePageSize(std::string_view field, int64_t value);
// The page size a valid request asks for: the value, or kDefaultPageSize for 0.
int EffectivePageSize(int64_t value);

// Counts the open streaming calls of each client and refuses one beyond the limit. A client is
// a transport peer (gRPC's "ipv4:127.0.0.1:54321"): one channel's connection. Every streaming
// call holds a server thread for as long as it is open, so without a bound one client could
// hold them all. Thread-safe.
class StreamLimiter {
 public:
  // One open stream; gives its place back when destroyed (the handler returned: the stream
  // ended, failed, or its client went away).
  class Slot {
   public:
    Slot() = default;
    Slot(Slot&& other) noexcept;
    Slot& operator=(Slot&& other) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    ~Slot();

   private:
    friend class StreamLimiter;
    Slot(StreamLimiter* owner, std::string peer) : owner_(owner), peer_(std::move(peer)) {}
    StreamLimiter* owner_ = nullptr;
    std::string peer_;
  };

  // max_per_client <= 0 means no limit (the counts are still kept).
  explicit StreamLimiter(int max_per_client) : max_per_client_(max_per_client) {}

  // A slot for `peer`'s new stream of `method`, or RESOURCE_EXHAUSTED "StreamReplay: this
  // client already has 16 streams open (max_streams_per_client 16); close one first".
  [[nodiscard]] StatusOr<Slot> Acquire(std::string_view peer, std::string_view method);

  int max_per_client() const { return max_per_client_; }
  // Streams open now: of one peer, and of all.
  int open(std::string_view peer) const;
  int open() const;

 private:
  void Release(const std::string& peer);

  const int max_per_client_;
  mutable std::mutex mu_;
  std::map<std::string, int, std::less<>> open_;  // peer -> open streams (no zero entries)
  int total_ = 0;
};

}  // namespace robotteam::server
