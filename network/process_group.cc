#include "network/process_group.h"

#include <chrono>
#include <stdexcept>

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <torch/csrc/distributed/c10d/FileStore.hpp>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>

namespace keylift::network {

struct ProcessGroup::Impl {
  DistributedOptions options;
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;

  [[noreturn]] void Fail(const std::string& what, const std::exception& e) const {
    throw std::runtime_error("distributed: rank " + std::to_string(options.rank) + " of " +
                             std::to_string(options.world_size) + ": " + what +
                             " failed (did another rank stop? A rank that validates or checkpoints for longer "
                             "than KEYLIFT_DIST_TIMEOUT_S = " + std::to_string(static_cast<int>(options.timeout_s)) +
                             " s also ends the job): " + e.what());
  }
  // Launches one collective; a failure to launch is reported like a failure to finish.
  template <typename Launch>
  c10::intrusive_ptr<c10d::Work> Start(const std::string& what, Launch launch) const {
    try {
      return launch();
    } catch (const std::exception& e) {
      Fail(what, e);
    }
  }
  void Wait(const std::string& what, const std::vector<c10::intrusive_ptr<c10d::Work>>& works) const {
    try {
      for (const auto& w : works) w->wait();
    } catch (const std::exception& e) {
      Fail(what, e);
    }
  }
};

ProcessGroup::ProcessGroup(const DistributedOptions& options) : impl_(std::make_unique<Impl>()) {
  options.Check();
  impl_->options = options;
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(options.timeout_s * 1000.0));
  const bool loopback = !options.store_file.empty() || options.master_addr == "127.0.0.1" ||
                        options.master_addr == "localhost";
  try {
    if (!options.store_file.empty()) {
      impl_->store = c10::make_intrusive<c10d::FileStore>(options.store_file, options.world_size);
      impl_->store->setTimeout(timeout);
    } else {
      c10d::TCPStoreOptions t;
      t.port = static_cast<uint16_t>(options.master_port);
      t.isServer = options.rank == 0;
      t.numWorkers = options.world_size;
      t.waitWorkers = false;
      t.timeout = timeout;
      impl_->store = c10::make_intrusive<c10d::TCPStore>(options.master_addr, t);
    }
    auto gloo = c10d::ProcessGroupGloo::Options::create(timeout);
    if (!options.socket_ifname.empty()) {
      gloo->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(options.socket_ifname));
    } else if (loopback) {
      gloo->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
    } else {
      gloo->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    }
    gloo->threads = 2;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, options.rank, options.world_size, gloo);
  } catch (const std::exception& e) {
    const std::string where = options.store_file.empty()
                                  ? "TCPStore " + options.master_addr + ":" + std::to_string(options.master_port)
                                  : "FileStore " + options.store_file;
    impl_->Fail("the rendezvous at " + where, e);
  }
}

ProcessGroup::~ProcessGroup() = default;

int ProcessGroup::rank() const { return impl_->options.rank; }
int ProcessGroup::size() const { return impl_->options.world_size; }

void ProcessGroup::AllReduceGradients(const std::vector<at::Tensor>& parameters, int64_t bucket_bytes) {
  c10::AutoGradMode no_grad(false);
  const int64_t n = static_cast<int64_t>(parameters.size());
  if (n == 0) return;
  std::vector<at::Tensor> flags = {at::zeros({n}, at::kFloat)};
  auto* flag = flags[0].data_ptr<float>();
  // Buckets of consecutive parameters, each one flat buffer.
  std::vector<std::vector<int64_t>> members;
  std::vector<std::vector<at::Tensor>> buffers;
  int64_t bytes = bucket_bytes;
  for (int64_t i = 0; i < n; ++i) {
    const at::Tensor& p = parameters[i];
    if (p.scalar_type() != at::kFloat) {
      throw std::runtime_error("distributed: parameter " + std::to_string(i) + " is not float32");
    }
    const int64_t size = p.numel() * static_cast<int64_t>(sizeof(float));
    if (bytes + size > bucket_bytes && bytes > 0) {
      members.emplace_back();
      buffers.emplace_back();
      bytes = 0;
    }
    members.back().push_back(i);
    bytes += size;
  }
  std::vector<at::Tensor> flat(members.size());
  std::vector<c10::intrusive_ptr<c10d::Work>> works;
  try {
    for (size_t b = 0; b < members.size(); ++b) {
      std::vector<at::Tensor> pieces;
      for (int64_t i : members[b]) {
        const at::Tensor& g = parameters[i].grad();
        if (g.defined()) {
          flag[i] = 1.0f;
          pieces.push_back(g.reshape({-1}).to(at::kFloat));
        } else {
          pieces.push_back(at::zeros({parameters[i].numel()}, parameters[i].options().requires_grad(false)));
        }
      }
      flat[b] = at::cat(pieces);
      std::vector<at::Tensor> one = {flat[b]};
      works.push_back(impl_->group->allreduce(one));
    }
    works.push_back(impl_->group->allreduce(flags));
  } catch (const std::exception& e) {
    impl_->Fail("the gradient all-reduce", e);
  }
  impl_->Wait("the gradient all-reduce", works);
  for (size_t b = 0; b < members.size(); ++b) {
    int64_t offset = 0;
    for (int64_t i : members[b]) {
      const at::Tensor& p = parameters[i];
      const int64_t count = p.numel();
      if (flag[i] > 0.0f) {
        const at::Tensor sum = flat[b].narrow(0, offset, count).view(p.sizes());
        at::Tensor grad = p.grad();
        if (grad.defined()) {
          grad.copy_(sum);
        } else {
          p.mutable_grad() = sum.clone();
        }
      }
      offset += count;
    }
  }
}

void ProcessGroup::AllReduceSum(std::vector<double>* values) {
  if (values->empty()) return;
  std::vector<at::Tensor> t = {at::tensor(*values, at::kDouble)};
  impl_->Wait("an all-reduce", {impl_->Start("an all-reduce", [&] { return impl_->group->allreduce(t); })});
  const double* v = t[0].data_ptr<double>();
  for (size_t i = 0; i < values->size(); ++i) (*values)[i] = v[i];
}

void ProcessGroup::MinMax(int64_t value, int64_t* smallest, int64_t* largest) {
  std::vector<at::Tensor> t = {at::tensor(std::vector<int64_t>{value, -value}, at::kLong)};
  c10d::AllreduceOptions max;
  max.reduceOp = c10d::ReduceOp::MAX;
  impl_->Wait("an all-reduce", {impl_->Start("an all-reduce", [&] { return impl_->group->allreduce(t, max); })});
  *largest = t[0][0].item<int64_t>();
  *smallest = -t[0][1].item<int64_t>();
}

void ProcessGroup::Broadcast(const std::vector<at::Tensor>& tensors) {
  c10::AutoGradMode no_grad(false);
  std::vector<c10::intrusive_ptr<c10d::Work>> works;
  std::vector<std::vector<at::Tensor>> held;
  try {
    for (const at::Tensor& tensor : tensors) {
      held.push_back({tensor.detach()});
      works.push_back(impl_->group->broadcast(held.back()));
    }
  } catch (const std::exception& e) {
    impl_->Fail("a broadcast", e);
  }
  impl_->Wait("a broadcast", works);
}

void ProcessGroup::Barrier() {
  impl_->Wait("a barrier", {impl_->Start("a barrier", [&] { return impl_->group->barrier(); })});
}

}  // namespace keylift::network
