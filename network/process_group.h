// The collectives data-parallel training needs, on libtorch's c10d
// (ProcessGroupGloo over a TCPStore or FileStore; network/distributed.h says
// how the group meets). Internal to network/: the trainer is its only user.
//
// Every collective failure (a peer that died, a timeout) is rethrown as
// std::runtime_error naming this rank and the collective, so a job with a
// dead rank ends with a message instead of hanging.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "network/distributed.h"

namespace keylift::network {

class ProcessGroup {
 public:
  // Meets the other ranks (blocks up to options.timeout_s). Throws
  // std::runtime_error when the rendezvous fails.
  explicit ProcessGroup(const DistributedOptions& options);
  ~ProcessGroup();
  ProcessGroup(const ProcessGroup&) = delete;
  ProcessGroup& operator=(const ProcessGroup&) = delete;

  int rank() const;
  int size() const;

  // Sums the gradients of `parameters` over the group, in buckets of at most
  // `bucket_bytes` (flattened, all launched before any is waited on). A
  // gradient that is undefined on some ranks counts as zero there; it is
  // defined after the call iff it was defined on at least one rank, so the
  // optimizer skips exactly the parameters that no rank's loss reached.
  void AllReduceGradients(const std::vector<at::Tensor>& parameters, int64_t bucket_bytes = 25 << 20);
  // Element-wise sum over the group, in place.
  void AllReduceSum(std::vector<double>* values);
  // The smallest and largest `value` over the group.
  void MinMax(int64_t value, int64_t* smallest, int64_t* largest);
  // Copies rank 0's tensors into every rank's (same shapes), in place.
  void Broadcast(const std::vector<at::Tensor>& tensors);
  void Barrier();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace keylift::network
