#include "services/common/auth.h"

#include <fstream>
#include <sstream>

namespace robotteam::server {

std::string_view RoleName(Role role) {
  switch (role) {
    case Role::kDemonstrator: return "demonstrator";
    case Role::kOperator: return "operator";
    case Role::kAdmin: return "admin";
    case Role::kNone: break;
  }
  return "none";
}

StatusOr<Role> ParseRole(std::string_view name) {
  if (name == "demonstrator") return Role::kDemonstrator;
  if (name == "operator") return Role::kOperator;
  if (name == "admin") return Role::kAdmin;
  return Status::InvalidArgument("unknown role \"" + std::string(name) +
                                 "\" (expected demonstrator, operator or admin)");
}

StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("cannot read token file " + path);
  std::stringstream text;
  text << in.rdbuf();
  return Parse(text.str(), path);
}

StatusOr<TokenTable> TokenTable::Parse(std::string_view text, std::string_view origin) {
  TokenTable table;
  std::istringstream lines{std::string(text)};
  std::string line;
  for (int number = 1; std::getline(lines, line); ++number) {
    const std::string where = std::string(origin) + ":" + std::to_string(number) + ": ";
    std::istringstream words(line);
    std::string token, role_name, extra;
    if (!(words >> token) || token[0] == '#') continue;
    if (!(words >> role_name) || (words >> extra)) {
      return Status::InvalidArgument(where + "expected `TOKEN ROLE`");
    }
    StatusOr<Role> role = ParseRole(role_name);
    if (!role.ok()) return role.status().WithContext(where.substr(0, where.size() - 2));
    if (!table.roles_.emplace(token, *role).second) {
      return Status::InvalidArgument(where + "duplicate token");
    }
  }
  return table;
}

Role TokenTable::RoleOf(std::string_view token) const {
  auto it = roles_.find(std::string(token));
  return it == roles_.end() ? Role::kNone : it->second;
}

Status CheckRole(Role have, Role need) {
  if (static_cast<int>(have) >= static_cast<int>(need)) return Status::Ok();
  return Status::PermissionDenied("this call needs the " + std::string(RoleName(need)) +
                                  " role; the token has " + std::string(RoleName(have)));
}

}  // namespace robotteam::server
