// Data-parallel training over processes (docs/SCALE.md): who this process is
// in the group and how the group meets. No torch in this header.
//
// Rendezvous, the way PyTorch jobs are launched (torchrun, SLURM, Kubernetes):
//   RANK, WORLD_SIZE, LOCAL_RANK        this process's place in the group
//   MASTER_ADDR, MASTER_PORT            rank 0 serves a TCPStore there
//   KEYLIFT_DIST_FILE                   instead: a FileStore on a shared path (one machine, or NFS)
//   KEYLIFT_DIST_TIMEOUT_S              how long a collective may wait (default 600 s)
//   GLOO_SOCKET_IFNAME                  the network interface gloo binds (default: the host name's)
// Under srun without these, SLURM_NTASKS, SLURM_PROCID and SLURM_LOCALID
// stand in for WORLD_SIZE, RANK and LOCAL_RANK (MASTER_ADDR/PORT still needed).
// WORLD_SIZE unset or 1: a single process, no rendezvous.
#pragma once

#include <map>
#include <string>

namespace keylift::network {

struct DistributedOptions {
  int world_size = 1;
  int rank = 0;
  int local_rank = 0;
  std::string master_addr;      // TCPStore host (rank 0 serves it)
  int master_port = 0;          // TCPStore port
  std::string store_file;       // FileStore path; when set, MASTER_* are not used
  std::string socket_ifname;    // gloo's interface ("" = the host name's address)
  double timeout_s = 600.0;     // a collective waiting longer than this fails the job

  bool enabled() const { return world_size > 1; }
  // Throws std::invalid_argument naming the variable for a bad combination.
  void Check() const;
};

// Reads the variables above from `environment` (tests) or, by default, from
// the process environment. Throws std::invalid_argument naming the variable
// and its value when one is malformed (RANK=abc, RANK >= WORLD_SIZE, ...).
DistributedOptions DistributedOptionsFromEnvironment();
DistributedOptions DistributedOptionsFromEnvironment(const std::map<std::string, std::string>& environment);

}  // namespace keylift::network
