// SHA-256 digests as lower-case hex, for checksums of stored artifacts.
//
//   std::string sum = Sha256Hex(artifact_bytes);   // 64 hex digits, lower case
//
//   Sha256 h;                                      // the same, in pieces
//   h.Update(header);
//   h.Update(body);
//   std::string sum2 = h.FinishHex();
//
// OpenSSL's EVP interface does the work; it stays inside sha256.cc. Sha256Hex may be called from
// any thread. A Sha256 object is not thread-safe (one per thread), but distinct objects are
// independent.
#pragma once

#include <memory>
#include <string>
#include <string_view>

namespace robotteam {

// The SHA-256 of `bytes` as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view bytes);

// Incremental SHA-256: Update any number of times, then FinishHex. After FinishHex the object is
// reset and starts a new, empty digest. Aborts the process only if OpenSSL itself fails (out of
// memory, a broken library), which no caller could handle better.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(Sha256&&) noexcept;
  Sha256& operator=(Sha256&&) noexcept;
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;

  // Adds bytes to the digest.
  void Update(std::string_view bytes);
  // The digest of everything added since construction or the last FinishHex, as 64 lower-case
  // hex digits; then resets.
  std::string FinishHex();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace robotteam
