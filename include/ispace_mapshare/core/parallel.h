/** \file
 * \brief The package's one way to spread independent items over threads (the RBPF's proposals,
 * a sensor filter's particles, the sensors' robot fits, the loop search's submaps).
 */
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace ispace_mapshare {

/** \brief The cores this machine runs threads on (std::thread::hardware_concurrency(); 1 when
 * it cannot tell): what a `threads` setting of 0 means. */
inline int hardwareThreads() {
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

/** \brief Calls fn(i, worker) for every i in [0, n), on min(threads, n) workers (this thread
 * among them, so threads <= 1 runs them all here, in order); items are handed out in order as
 * workers free up, and worker (in [0, max(1, threads))) indexes per-worker scratch. Each item
 * writes its own result, so the results do not depend on the number of threads. Every item runs
 * even when another throws; the exception of the lowest such item is then rethrown here. */
template <typename Fn>
void parallelFor(size_t n, int threads, Fn&& fn) {
  const size_t workers = std::min(n, static_cast<size_t>(std::max(1, threads)));
  std::vector<std::exception_ptr> errors(n);
  std::atomic<size_t> next{0};
  const auto work = [&](int worker) {
    for (size_t i = next++; i < n; i = next++) try {
        fn(i, worker);
      } catch (...) {
        errors[i] = std::current_exception();
      }
  };
  std::vector<std::thread> pool;
  for (size_t w = 1; w < workers; ++w) pool.emplace_back(work, static_cast<int>(w));
  work(0);
  for (auto& t : pool) t.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace ispace_mapshare
