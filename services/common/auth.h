// Bearer-token roles: who may call what.
//
//   StatusOr<TokenTable> tokens = TokenTable::Load("/etc/robotteam/tokens");
//   Role r = tokens->RoleOf("s3cr3t");          // Role::kNone when unknown
//   Status s = CheckRole(r, Role::kAdmin);       // PERMISSION_DENIED when too low
//
// A token file has one `TOKEN ROLE` a line (ROLE: demonstrator, operator or admin); blank lines
// and lines starting with '#' are ignored. Roles are ordered: admin includes operator includes
// demonstrator. A TokenTable is immutable after Load, so any thread may read it.
#pragma once

#include <string>
#include <string_view>
#include <unordered_map>

#include "core/status.h"

namespace robotteam::server {

enum class Role { kNone = 0, kDemonstrator = 1, kOperator = 2, kAdmin = 3 };

std::string_view RoleName(Role role);  // "demonstrator", ...; "none"
// INVALID_ARGUMENT for anything but the three role names.
StatusOr<Role> ParseRole(std::string_view name);

class TokenTable {
 public:
  // Errors name the file and line: "tokens.txt:3: unknown role \"root\"", "...: duplicate token",
  // "...: expected `TOKEN ROLE`". NOT_FOUND when the file cannot be read.
  static StatusOr<TokenTable> Load(const std::string& path);
  static StatusOr<TokenTable> Parse(std::string_view text, std::string_view origin);

  Role RoleOf(std::string_view token) const;
  size_t size() const { return roles_.size(); }

 private:
  std::unordered_map<std::string, Role> roles_;
};

// OK when `have` is at least `need`; PERMISSION_DENIED naming both otherwise.
Status CheckRole(Role have, Role need);

}  // namespace robotteam::server
