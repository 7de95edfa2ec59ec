// ParallelFor for the kitti module (not public API): jobs 0..n-1 on up to
// num_threads std::threads, the caller's thread included.
#pragma once

#include <algorithm>
#include <atomic>
#include <functional>
#include <thread>
#include <vector>

namespace keylift::kitti::internal {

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

}  // namespace keylift::kitti::internal
