#include "core/nn/thread_pool.h"

#include <cassert>

namespace robotteam::nn {

ThreadPool::ThreadPool(int threads) {
  const int workers = threads > 1 ? threads - 1 : 0;
  workers_.reserve(static_cast<size_t>(workers));
  for (int i = 0; i < workers; ++i) workers_.emplace_back([this, i] { WorkerLoop(i + 1); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  start_cv_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::RunImpl(int n, void* fn, Trampoline call) {
  assert(n >= 1 && n <= size());
  if (n > 1) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      fn_ = fn;
      call_ = call;
      active_ = n - 1;
      pending_ = n - 1;
      ++generation_;
    }
    start_cv_.notify_all();
  }
  call(fn, 0);
  if (n > 1) {
    std::unique_lock<std::mutex> lock(mu_);
    done_cv_.wait(lock, [this] { return pending_ == 0; });
  }
}

void ThreadPool::WorkerLoop(int index) {
  uint64_t seen = 0;
  for (;;) {
    void* fn;
    Trampoline call;
    {
      std::unique_lock<std::mutex> lock(mu_);
      start_cv_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      if (index > active_) continue;  // this Run uses fewer threads
      fn = fn_;
      call = call_;
    }
    call(fn, index);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (--pending_ == 0) done_cv_.notify_one();
    }
  }
}

}  // namespace robotteam::nn
