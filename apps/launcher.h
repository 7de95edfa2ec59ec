// keylift train --nproc N: starts N local worker processes of this binary,
// each with RANK, WORLD_SIZE, LOCAL_RANK and a fresh FileStore rendezvous
// (KEYLIFT_DIST_FILE), the way torchrun would, and supervises them: when one
// fails or is killed, the others are stopped and the launcher says which.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

namespace keylift {

// `args` are the worker's arguments after the program name (e.g. {"train",
// "--out", ...}). Returns 0 when every worker exits 0, else 1 (after stopping
// the rest: SIGTERM, then SIGKILL after `grace_s`). SIGINT/SIGTERM to the
// launcher are passed on to the workers.
int LaunchLocalWorkers(int nproc, const std::vector<std::string>& args, std::ostream& err,
                       double grace_s = 10.0);

}  // namespace keylift
