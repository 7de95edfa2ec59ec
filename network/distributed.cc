#include "network/distributed.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

extern char** environ;

namespace keylift::network {
namespace {

std::string Get(const std::map<std::string, std::string>& env, const std::string& name) {
  auto it = env.find(name);
  return it == env.end() ? std::string() : it->second;
}

int ParseInt(const std::map<std::string, std::string>& env, const std::string& name, int fallback, int lo,
             int hi) {
  const std::string text = Get(env, name);
  if (text.empty()) return fallback;
  errno = 0;
  char* end = nullptr;
  const long value = std::strtol(text.c_str(), &end, 10);
  if (errno != 0 || end == text.c_str() || *end != '\0' || value < lo || value > hi) {
    throw std::invalid_argument("distributed: " + name + "=" + text + " is not an integer in [" +
                                std::to_string(lo) + ", " + std::to_string(hi) + "]");
  }
  return static_cast<int>(value);
}

}  // namespace

void DistributedOptions::Check() const {
  if (world_size < 1) throw std::invalid_argument("distributed: WORLD_SIZE=" + std::to_string(world_size) + " (>= 1)");
  if (rank < 0 || rank >= world_size) {
    throw std::invalid_argument("distributed: RANK=" + std::to_string(rank) + " is not in [0, WORLD_SIZE=" +
                                std::to_string(world_size) + ")");
  }
  if (!(timeout_s > 0) || !std::isfinite(timeout_s)) {
    throw std::invalid_argument("distributed: KEYLIFT_DIST_TIMEOUT_S=" + std::to_string(timeout_s) + " (> 0)");
  }
  if (!enabled()) return;
  if (store_file.empty()) {
    if (master_addr.empty()) {
      throw std::invalid_argument("distributed: WORLD_SIZE=" + std::to_string(world_size) +
                                  " needs MASTER_ADDR and MASTER_PORT (TCPStore) or KEYLIFT_DIST_FILE (FileStore)");
    }
    if (master_port < 1 || master_port > 65535) {
      throw std::invalid_argument("distributed: MASTER_PORT=" + std::to_string(master_port) + " (1..65535)");
    }
  }
}

DistributedOptions DistributedOptionsFromEnvironment(const std::map<std::string, std::string>& env) {
  DistributedOptions o;
  // torchrun's names first; under SLURM (srun) its own, when torchrun's are absent.
  const bool slurm = Get(env, "WORLD_SIZE").empty() && !Get(env, "SLURM_NTASKS").empty();
  o.world_size = ParseInt(env, slurm ? "SLURM_NTASKS" : "WORLD_SIZE", 1, 1, 1 << 20);
  o.rank = ParseInt(env, slurm ? "SLURM_PROCID" : "RANK", 0, 0, 1 << 20);
  o.local_rank = ParseInt(env, slurm ? "SLURM_LOCALID" : "LOCAL_RANK", o.rank, 0, 1 << 20);
  o.master_addr = Get(env, "MASTER_ADDR");
  o.master_port = ParseInt(env, "MASTER_PORT", 0, 0, 65535);
  o.store_file = Get(env, "KEYLIFT_DIST_FILE");
  o.socket_ifname = Get(env, "GLOO_SOCKET_IFNAME");
  const std::string timeout = Get(env, "KEYLIFT_DIST_TIMEOUT_S");
  if (!timeout.empty()) {
    char* end = nullptr;
    o.timeout_s = std::strtod(timeout.c_str(), &end);
    if (end == timeout.c_str() || *end != '\0') {
      throw std::invalid_argument("distributed: KEYLIFT_DIST_TIMEOUT_S=" + timeout + " is not a number");
    }
  }
  o.Check();
  return o;
}

DistributedOptions DistributedOptionsFromEnvironment() {
  std::map<std::string, std::string> env;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    const std::string entry = *e;
    const size_t eq = entry.find('=');
    if (eq != std::string::npos) env[entry.substr(0, eq)] = entry.substr(eq + 1);
  }
  return DistributedOptionsFromEnvironment(env);
}

}  // namespace keylift::network
