// internal::GroupCommitQueue, the leader/queue of both stores' group commit: every item is
// committed once, in a group no larger than the limit, by at most the allowed number of leaders
// at a time, and its caller returns only after that group's commit.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <ostream>
#include <thread>
#include <vector>

#include "storage/store_common.h"

namespace robotteam::storage::internal {
namespace {

struct Item {
  int id = 0;
  std::atomic<int> commits{0};  // how many groups held it
  bool committed = false;       // set by the commit, read by its caller after Join
};

struct Limits {
  int max_leaders;
  size_t max_group;
};

void PrintTo(const Limits& l, std::ostream* os) {
  *os << l.max_leaders << " leaders, groups of " << l.max_group << " at most (0: any)";
}

class GroupCommitQueueTest : public ::testing::TestWithParam<Limits> {};

TEST_P(GroupCommitQueueTest, EveryItemIsCommittedOnceWithinTheLimits) {
  const Limits run = GetParam();
  GroupCommitQueue<Item> queue(run.max_leaders, run.max_group);
  constexpr int kThreads = 16;
  constexpr int kEach = 200;
  std::atomic<int> leaders{0}, most_leaders{0}, groups{0}, grouped{0};
  std::atomic<size_t> largest{0};
  std::atomic<int> returned_uncommitted{0};
  auto commit = [&](const std::vector<Item*>& group) {
    const int now = ++leaders;
    for (int seen = most_leaders.load();
         now > seen && !most_leaders.compare_exchange_weak(seen, now);) {
    }
    for (size_t seen = largest.load();
         group.size() > seen && !largest.compare_exchange_weak(seen, group.size());) {
    }
    ++groups;
    grouped += group.size() > 1;
    // A commit takes a while, so that others queue meanwhile.
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    for (Item* item : group) {
      ++item->commits;
      item->committed = true;
    }
    --leaders;
  };
  std::vector<std::vector<Item>> items(kThreads);
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    items[static_cast<size_t>(t)] = std::vector<Item>(kEach);
    threads.emplace_back([&, t] {
      for (Item& item : items[static_cast<size_t>(t)]) {
        queue.Join(&item, commit);
        returned_uncommitted += !item.committed;
      }
    });
  }
  for (std::thread& t : threads) t.join();

  for (const std::vector<Item>& mine : items) {
    for (const Item& item : mine) ASSERT_EQ(item.commits.load(), 1);
  }
  EXPECT_EQ(returned_uncommitted.load(), 0);
  EXPECT_LE(most_leaders.load(), run.max_leaders);
  if (run.max_group > 0) {
    EXPECT_LE(largest.load(), run.max_group);
  }
  // 16 callers and commits that take a while: groups do form, and fewer of them than items.
  EXPECT_GT(grouped.load(), 0);
  EXPECT_LT(groups.load(), kThreads * kEach);
}

INSTANTIATE_TEST_SUITE_P(Queues, GroupCommitQueueTest,
                         ::testing::Values(Limits{1, 0}, Limits{1, 3}, Limits{4, 0}, Limits{4, 64}),
                         [](const ::testing::TestParamInfo<Limits>& info) {
                           return std::to_string(info.param.max_leaders) + "Leaders" +
                                  (info.param.max_group == 0
                                       ? std::string("AnyGroup")
                                       : "GroupsOf" + std::to_string(info.param.max_group));
                         });

}  // namespace
}  // namespace robotteam::storage::internal
