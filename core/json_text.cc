#include "core/json_text.h"

#include <string>

namespace robotteam {

StatusOr<nlohmann::json> ParseJsonText(std::string_view text) {
  try {
    return nlohmann::json::parse(text.begin(), text.end());
  } catch (const nlohmann::json::exception& e) {
    // Drop nlohmann's "[json.exception.parse_error.101] " tag; keep its position and reason.
    std::string_view what = e.what();
    if (const size_t tag_end = what.find("] "); tag_end != std::string_view::npos) {
      what.remove_prefix(tag_end + 2);
    }
    constexpr size_t kMaxReason = 300;
    std::string reason(what.substr(0, kMaxReason));
    if (what.size() > kMaxReason) reason += "...";
    return Status::InvalidArgument("not valid JSON: " + reason);
  }
}

}  // namespace robotteam
