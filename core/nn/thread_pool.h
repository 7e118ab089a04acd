// ThreadPool: a minimal fork-join pool, so that a training step can split its minibatch across a
// fixed number of threads with a fixed assignment of work to thread index (which is what makes
// results reproducible for a given thread count).
//
//   nn::ThreadPool pool(2);
//   pool.Run(2, [&](int i) { ProcessShard(i); });   // i = 0 runs on the calling thread
//
// Run does not allocate (the task is passed by reference), so it can sit inside a hot loop.
// Thread-safety: any thread may call Run or TryRun. Run waits while another Run or TryRun of
// the pool is in progress, and must not be called from inside a task; TryRun instead returns
// false at once, so that a caller that shares the pool (inference from many request threads)
// can do its work on its own thread rather than wait.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

namespace robotteam::nn {

class ThreadPool {
 public:
  // A pool of `threads` (at least 1) including the caller: threads-1 workers are started.
  explicit ThreadPool(int threads);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return static_cast<int>(workers_.size()) + 1; }

  // Calls fn(i) for every i in [0, n), task i on thread i (0 = the caller), and returns when all
  // have finished. Precondition: 1 <= n <= size().
  template <typename Fn>
  void Run(int n, Fn&& fn) {
    std::lock_guard<std::mutex> running(run_mu_);
    RunImpl(n, Erase(fn), &Call<std::remove_reference_t<Fn>>);
  }

  // Run, if no other Run or TryRun of this pool is in progress (true); otherwise calls nothing
  // and returns false. Safe from inside a task (it returns false there).
  template <typename Fn>
  [[nodiscard]] bool TryRun(int n, Fn&& fn) {
    std::unique_lock<std::mutex> running(run_mu_, std::try_to_lock);
    if (!running.owns_lock()) return false;
    RunImpl(n, Erase(fn), &Call<std::remove_reference_t<Fn>>);
    return true;
  }

 private:
  using Trampoline = void (*)(void*, int);
  template <typename F>
  static void Call(void* f, int i) {
    (*static_cast<F*>(f))(i);
  }
  template <typename F>
  static void* Erase(F& f) {
    return const_cast<void*>(static_cast<const void*>(&f));
  }
  void RunImpl(int n, void* fn, Trampoline call);
  void WorkerLoop(int index);

  std::vector<std::thread> workers_;
  std::mutex run_mu_;  // held for the whole of a Run or TryRun
  std::mutex mu_;
  std::condition_variable start_cv_;
  std::condition_variable done_cv_;
  uint64_t generation_ = 0;  // bumped by every Run; workers wait for a change
  int active_ = 0;           // tasks of the current Run given to workers
  int pending_ = 0;          // of those, not yet finished
  bool stop_ = false;
  void* fn_ = nullptr;
  Trampoline call_ = nullptr;
};

}  // namespace robotteam::nn
