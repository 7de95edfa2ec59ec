// ParallelFor (not public API, not installed): jobs 0..n-1 on up to
// num_threads std::threads, the caller's thread included; each thread takes
// the next job as it finishes one, so uneven jobs balance. The one thread pool
// of the solver (LiftAndRefineBatch) and of kitti (loading, evaluation).
#pragma once

#include <algorithm>
#include <atomic>
#include <functional>
#include <thread>
#include <vector>

namespace keylift::internal {

inline void ParallelFor(int n, int num_threads, const std::function<void(int)>& job) {
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int i = next++; i < n; i = next++) job(i);
  };
  const int extra = std::max(0, std::min(num_threads, n) - 1);
  std::vector<std::thread> threads;
  threads.reserve(extra);
  for (int t = 0; t < extra; ++t) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
}

}  // namespace keylift::internal
