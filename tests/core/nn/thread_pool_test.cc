#include "core/nn/thread_pool.h"

#include <atomic>
#include <future>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace robotteam::nn {
namespace {

TEST(ThreadPoolTest, RunCallsEveryIndexOnceWithIndexZeroOnTheCaller) {
  ThreadPool pool(3);
  ASSERT_EQ(pool.size(), 3);
  std::vector<std::thread::id> ran(3);
  std::vector<int> calls(3, 0);
  pool.Run(3, [&](int i) {
    ran[i] = std::this_thread::get_id();
    ++calls[i];
  });
  EXPECT_EQ(calls, std::vector<int>({1, 1, 1}));
  EXPECT_EQ(ran[0], std::this_thread::get_id());
  EXPECT_NE(ran[1], ran[0]);
  EXPECT_NE(ran[2], ran[1]);
  pool.Run(1, [&](int i) { ++calls[i]; });  // fewer tasks than threads
  EXPECT_EQ(calls, std::vector<int>({2, 1, 1}));
}

TEST(ThreadPoolTest, TryRunRefusesWhileAnotherRunIsInProgressAndInsideATask) {
  ThreadPool pool(2);
  std::promise<void> started, release;
  std::shared_future<void> go = release.get_future().share();
  std::thread busy([&] {
    pool.Run(2, [&](int i) {
      if (i == 1) {
        started.set_value();
        go.wait();
      }
    });
  });
  started.get_future().wait();
  int calls = 0;
  EXPECT_FALSE(pool.TryRun(2, [&](int) { ++calls; }));
  EXPECT_EQ(calls, 0);
  release.set_value();
  busy.join();

  bool nested = true;
  EXPECT_TRUE(pool.TryRun(1, [&](int) { nested = pool.TryRun(1, [](int) {}); }));
  EXPECT_FALSE(nested);
  EXPECT_TRUE(pool.TryRun(2, [&](int) { ++calls; }));
  EXPECT_EQ(calls, 2);
}

TEST(ThreadPoolTest, RunsFromSeveralThreadsTakeTurns) {
  ThreadPool pool(2);
  std::atomic<int> inside{0}, most{0}, total{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < 4; ++c) {
    callers.emplace_back([&] {
      for (int rep = 0; rep < 50; ++rep) {
        pool.Run(2, [&](int) {
          const int now = ++inside;
          int seen = most.load();
          while (now > seen && !most.compare_exchange_weak(seen, now)) {
          }
          ++total;
          --inside;
        });
      }
    });
  }
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(total.load(), 4 * 50 * 2);
  EXPECT_LE(most.load(), 2);  // never two Runs' tasks at once
}

}  // namespace
}  // namespace robotteam::nn
