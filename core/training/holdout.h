// The unseen test structures of a training job: whole structures drawn by seed and kept out of
// training, so that a model is judged on structures it has never seen.
//
//   StatusOr<std::set<std::string>> test = DrawTestStructures(names, 0.1, /*seed=*/1);
//   if (!test.ok()) return test.status();        // the fraction would leave nothing to train on
//   for (const auto& d : demos) (test->count(d.structure) ? test_set : train_set).push_back(d);
#pragma once

#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include "core/status.h"

namespace robotteam::training {

// round(fraction * n) of the n distinct `structures` (any order, duplicates counted once), at
// least one when the fraction is positive and there are two or more; the same names and seed
// give the same draw on every platform. FAILED_PRECONDITION when the draw would leave no
// training structure ("test_fraction 0.9 leaves no training structure of 1"); INVALID_ARGUMENT
// for a fraction outside [0, 1).
StatusOr<std::set<std::string>> DrawTestStructures(std::vector<std::string> structures,
                                                   double fraction, uint64_t seed);

}  // namespace robotteam::training
