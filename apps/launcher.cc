#include "apps/launcher.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <ostream>
#include <random>
#include <stdexcept>
#include <thread>

namespace keylift {
namespace {

volatile std::sig_atomic_t g_signal = 0;
void RecordSignal(int s) { g_signal = s; }

std::string Describe(int status) {
  if (WIFEXITED(status)) return "exited with code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) {
    return "was killed by signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
  }
  return "stopped (status " + std::to_string(status) + ")";
}

}  // namespace

int LaunchLocalWorkers(int nproc, const std::vector<std::string>& args, std::ostream& err, double grace_s) {
  if (nproc < 1) throw std::invalid_argument("--nproc " + std::to_string(nproc) + " (>= 1)");
  std::error_code ec;
  const std::string self = std::filesystem::read_symlink("/proc/self/exe", ec).string();
  if (ec) throw std::runtime_error("--nproc: cannot find this program (/proc/self/exe): " + ec.message());
  // A fresh rendezvous file that no earlier or concurrent job uses.
  std::random_device entropy;
  const std::string store = (std::filesystem::temp_directory_path() /
                             ("keylift_rendezvous_" + std::to_string(::getpid()) + "_" + std::to_string(entropy())))
                                .string();
  std::vector<pid_t> workers(nproc, -1);
  for (int r = 0; r < nproc; ++r) {
    const pid_t pid = ::fork();
    if (pid < 0) {
      err << "keylift: --nproc: fork failed: " << std::strerror(errno) << "\n";
      for (pid_t w : workers) {
        if (w > 0) ::kill(w, SIGTERM);
      }
      return 1;
    }
    if (pid == 0) {
      ::setenv("RANK", std::to_string(r).c_str(), 1);
      ::setenv("LOCAL_RANK", std::to_string(r).c_str(), 1);
      ::setenv("WORLD_SIZE", std::to_string(nproc).c_str(), 1);
      ::setenv("KEYLIFT_DIST_FILE", store.c_str(), 1);
      std::vector<std::string> argv_text = {self};
      argv_text.insert(argv_text.end(), args.begin(), args.end());
      std::vector<char*> argv;
      for (std::string& a : argv_text) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(self.c_str(), argv.data());
      std::fprintf(stderr, "keylift: --nproc: cannot start %s: %s\n", self.c_str(), std::strerror(errno));
      ::_exit(127);
    }
    workers[r] = pid;
  }
  struct sigaction action {}, old_int {}, old_term {};
  action.sa_handler = RecordSignal;  // no SA_RESTART: waitpid returns on a signal
  sigemptyset(&action.sa_mask);
  ::sigaction(SIGINT, &action, &old_int);
  ::sigaction(SIGTERM, &action, &old_term);

  int running = nproc, code = 0;
  bool stopping = false;
  auto stop_all = [&](int signal) {
    for (pid_t w : workers) {
      if (w > 0) ::kill(w, signal);
    }
  };
  auto deadline = std::chrono::steady_clock::time_point::max();
  while (running > 0) {
    if (g_signal != 0 && !stopping) {
      err << "keylift: --nproc: got signal " << g_signal << "; stopping the workers\n";
      stop_all(static_cast<int>(g_signal));
      stopping = true;
      code = 1;
      deadline = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                        std::chrono::duration<double>(grace_s));
    }
    int status = 0;
    const pid_t done = ::waitpid(-1, &status, stopping ? WNOHANG : 0);
    if (done < 0) {
      if (errno == EINTR) continue;
      break;  // ECHILD: none left
    }
    if (done == 0) {  // stopping, none finished yet
      if (std::chrono::steady_clock::now() > deadline) {
        err << "keylift: --nproc: workers still running " << grace_s << " s after SIGTERM; killing them\n";
        stop_all(SIGKILL);
        deadline = std::chrono::steady_clock::time_point::max();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      continue;
    }
    int rank = -1;
    for (int r = 0; r < nproc; ++r) {
      if (workers[r] == done) rank = r;
    }
    if (rank < 0) continue;
    workers[rank] = -1;
    --running;
    const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
    if (!ok && !stopping) {
      err << "keylift: --nproc: worker " << rank << " (pid " << done << ") " << Describe(status)
          << "; stopping the other " << running << "\n";
      stop_all(SIGTERM);
      stopping = true;
      code = 1;
      deadline = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                        std::chrono::duration<double>(grace_s));
    }
  }
  ::sigaction(SIGINT, &old_int, nullptr);
  ::sigaction(SIGTERM, &old_term, nullptr);
  g_signal = 0;
  std::filesystem::remove(store, ec);
  return code;
}

}  // namespace keylift
