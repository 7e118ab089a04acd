#include "core/training/holdout.h"

#include <algorithm>
#include <random>

#include "core/generate.h"

namespace robotteam::training {

StatusOr<std::set<std::string>> DrawTestStructures(std::vector<std::string> structures,
                                                   double fraction, uint64_t seed) {
  if (!(fraction >= 0 && fraction < 1)) {
    return Status::InvalidArgument("test_fraction: " + std::to_string(fraction) +
                                   " is not in [0, 1)");
  }
  std::sort(structures.begin(), structures.end());
  structures.erase(std::unique(structures.begin(), structures.end()), structures.end());
  std::mt19937_64 rng(seed ^ 0x7e57u);
  Shuffle(structures, rng);
  size_t count = static_cast<size_t>(fraction * static_cast<double>(structures.size()) + 0.5);
  if (fraction > 0 && count == 0 && structures.size() >= 2) count = 1;
  if (count >= structures.size()) {
    return Status::FailedPrecondition("test_fraction " + std::to_string(fraction) +
                                      " leaves no training structure of " +
                                      std::to_string(structures.size()));
  }
  return std::set<std::string>(structures.begin(),
                               structures.begin() + static_cast<std::ptrdiff_t>(count));
}

}  // namespace robotteam::training
