#include "core/demonstration.h"

namespace robotteam {

std::string_view DemoSourceName(DemoSource s) {
  switch (s) {
    case DemoSource::kArTablet: return "AR_TABLET";
    case DemoSource::kSimulator: return "SIMULATOR";
    case DemoSource::kSynthetic: return "SYNTHETIC";
    case DemoSource::kUnspecified: break;
  }
  return "UNSPECIFIED";
}

std::optional<DemoSource> ParseDemoSource(std::string_view name) {
  for (DemoSource s : {DemoSource::kArTablet, DemoSource::kSimulator, DemoSource::kSynthetic}) {
    if (name == DemoSourceName(s)) return s;
  }
  return std::nullopt;
}

}  // namespace robotteam
