// parallelFor: every item once whatever the number of threads, the worker index within the
// per-worker scratch, and an item's exception handed back to the caller after all items ran.
#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <string>
#include <vector>

#include "ispace_mapshare/core/parallel.h"

namespace ispace_mapshare {
namespace {

TEST(ParallelFor, EveryItemOnceOnAnyNumberOfThreads) {
  for (int threads : {-1, 0, 1, 2, 8})
    for (size_t n : {size_t{0}, size_t{1}, size_t{100}}) {
      std::vector<std::atomic<int>> runs(n);
      std::atomic<int> bad_worker{0};
      parallelFor(n, threads, [&](size_t i, int worker) {
        ++runs[i];
        if (worker < 0 || worker >= std::max(1, threads)) ++bad_worker;
      });
      for (size_t i = 0; i < n; ++i) EXPECT_EQ(runs[i].load(), 1) << i << " threads " << threads;
      EXPECT_EQ(bad_worker.load(), 0);
    }
}

TEST(ParallelFor, TheLowestFailingItemsExceptionAfterAllItemsRan) {
  for (int threads : {1, 2, 4}) {
    std::vector<std::atomic<int>> runs(50);
    try {
      parallelFor(runs.size(), threads, [&](size_t i, int) {
        ++runs[i];
        if (i == 7 || i == 31) throw std::runtime_error("item " + std::to_string(i));
      });
      ADD_FAILURE() << "nothing thrown, threads " << threads;
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(std::string(e.what()), "item 7") << "threads " << threads;
    }
    for (const auto& r : runs) EXPECT_EQ(r.load(), 1);
  }
}

}  // namespace
}  // namespace ispace_mapshare
