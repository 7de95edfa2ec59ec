// ParallelFor, the one thread pool: every index runs exactly once whatever
// the thread count, the job lengths or n.
#include "util/parallel.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace keylift::util {
namespace {

// Runs n jobs on num_threads; returns how often each index ran.
std::vector<int> RunCounts(int n, int num_threads, bool uneven) {
  std::vector<std::atomic<int>> runs(n);
  ParallelFor(n, num_threads, [&](int i) {
    ASSERT_GE(i, 0);
    ASSERT_LT(i, n);
    // Uneven jobs: every 7th sleeps, so that threads finish at different
    // times and take the remaining jobs out of order.
    if (uneven && i % 7 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    ++runs[i];
  });
  std::vector<int> counts;
  for (const std::atomic<int>& r : runs) counts.push_back(r.load());
  return counts;
}

TEST(ParallelForTest, EveryIndexRunsExactlyOnceWithUnevenJobs) {
  for (int num_threads : {1, 2, 3, 8}) {
    for (int n : {1, 2, 5, 64, 257}) {
      EXPECT_EQ(RunCounts(n, num_threads, /*uneven=*/true), std::vector<int>(n, 1))
          << "n = " << n << ", num_threads = " << num_threads;
    }
  }
}

TEST(ParallelForTest, FewerJobsThanThreadsStartsNoIdleThreads) {
  std::mutex mutex;
  std::set<std::thread::id> ids;
  ParallelFor(3, 16, [&](int) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    std::lock_guard<std::mutex> lock(mutex);
    ids.insert(std::this_thread::get_id());
  });
  EXPECT_LE(ids.size(), 3u);  // n < threads: at most n threads, the caller's included
  EXPECT_EQ(RunCounts(3, 16, /*uneven=*/true), std::vector<int>(3, 1));
}

TEST(ParallelForTest, OneThreadRunsOnTheCallersThreadInOrder) {
  for (int num_threads : {1, 0, -4}) {  // <= 1: no threads started
    std::vector<int> order;
    std::set<std::thread::id> ids;
    ParallelFor(5, num_threads, [&](int i) {
      order.push_back(i);
      ids.insert(std::this_thread::get_id());
    });
    EXPECT_EQ(order, (std::vector<int>{0, 1, 2, 3, 4})) << num_threads;
    EXPECT_EQ(ids, std::set<std::thread::id>{std::this_thread::get_id()}) << num_threads;
  }
}

TEST(ParallelForTest, NoJobsRunsNothing) {
  for (int num_threads : {1, 4}) {
    int calls = 0;
    ParallelFor(0, num_threads, [&](int) { ++calls; });
    EXPECT_EQ(calls, 0);
    ParallelFor(-3, num_threads, [&](int) { ++calls; });
    EXPECT_EQ(calls, 0);
  }
}

}  // namespace
}  // namespace keylift::util
