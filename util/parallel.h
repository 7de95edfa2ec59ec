// ParallelFor: jobs 0..n-1 on up to num_threads std::threads, the caller's
// thread included (num_threads <= 1 or n <= 1 runs them all on the caller's);
// each thread takes the next job as it finishes one, so uneven jobs balance.
// Every index runs exactly once; the order is unspecified. When a thread
// cannot start, the ones that did (and the caller's) run every job. The one
// thread pool of the solver (LiftAndRefineBatch) and kitti (loading,
// evaluation).
// `job` must not throw (an exception on a worker thread ends the process):
// catch inside it and report after, as kitti::LoadEvalInput does.
//
// Example:
//   std::vector<std::string> errors(ids.size());
//   keylift::util::ParallelFor(static_cast<int>(ids.size()), num_threads, [&](int i) {
//     try { frames[i] = Load(ids[i]); } catch (const std::exception& e) { errors[i] = e.what(); }
//   });
#pragma once

#include <algorithm>
#include <atomic>
#include <exception>
#include <functional>
#include <thread>
#include <vector>

namespace keylift::util {

inline void ParallelFor(int n, int num_threads, const std::function<void(int)>& job) {
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int i = next++; i < n; i = next++) job(i);
  };
  const int extra = std::max(0, std::min(num_threads, n) - 1);
  std::vector<std::thread> threads;
  threads.reserve(extra);
  try {
    for (int t = 0; t < extra; ++t) threads.emplace_back(worker);
  } catch (const std::exception&) {  // std::system_error: no more threads (resource limits)
    // The started ones and this one take all jobs; without the catch the
    // joinable threads' destructors would end the process.
  }
  worker();
  for (std::thread& t : threads) t.join();
}

}  // namespace keylift::util
