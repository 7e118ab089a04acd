#include "core/training/holdout.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace robotteam::training {
namespace {

using ::testing::HasSubstr;

std::vector<std::string> Names(int n) {
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.push_back("structures/" + std::to_string(i + 1));
  return out;
}

TEST(HoldoutTest, DrawsTheFractionOfDistinctStructuresTheSameForTheSameSeed) {
  std::vector<std::string> names = Names(40);
  names.insert(names.end(), names.begin(), names.begin() + 10);  // duplicates count once
  StatusOr<std::set<std::string>> a = DrawTestStructures(names, 0.25, 3);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->size(), 10u);
  // Order does not matter; the seed does.
  std::vector<std::string> reversed(names.rbegin(), names.rend());
  EXPECT_EQ(*DrawTestStructures(reversed, 0.25, 3), *a);
  EXPECT_NE(*DrawTestStructures(names, 0.25, 4), *a);
  for (const std::string& s : *a) EXPECT_THAT(s, HasSubstr("structures/"));
  EXPECT_TRUE(DrawTestStructures(names, 0, 3)->empty());
  // A small positive fraction of two or more structures still holds one out.
  EXPECT_EQ(DrawTestStructures(Names(2), 0.01, 3)->size(), 1u);
}

TEST(HoldoutTest, AFractionThatLeavesNothingToTrainOnOrIsOutOfRangeIsRefused) {
  StatusOr<std::set<std::string>> one = DrawTestStructures(Names(1), 0.5, 1);
  EXPECT_EQ(one.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(one.status().message(), HasSubstr("leaves no training structure of 1"));
  EXPECT_THAT(DrawTestStructures(Names(4), 1.0, 1).status().message(),
              HasSubstr("test_fraction: 1.000000 is not in [0, 1)"));
  EXPECT_EQ(DrawTestStructures(Names(4), -0.1, 1).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace robotteam::training
