// What every keylift sub-command shares: the exit-code scheme (README.md,
// "Exit codes"), command-line parsing that maps CLI11's errors onto it, the
// top-level catch that prints one line, and progress output on stderr for
// long work.
//
//   int RunFoo(int argc, char** argv) {
//     CLI::App app{"...", "keylift foo"};
//     ...
//     if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
//     if (threads < 1) throw UsageError("--threads must be >= 1");
//     ...
//   }
#pragma once

#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdint>
#include <iosfwd>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>

namespace keylift {

// 0 everything done; 1 bad input (a file, or a value in it, is wrong: the
// error line names it); 2 usage (unknown flag, bad flag value, missing
// required flag); 3 partial (some frames/objects failed, each reported on
// stderr, the others written).
enum ExitCode : int { kExitOk = 0, kExitBadInput = 1, kExitUsage = 2, kExitPartial = 3 };

// A flag value that parses but makes no sense (--threads 0 where >= 1 is
// needed): exit 2, not 1.
class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// app->parse(argc, argv); on --help prints the help and returns 0, on a
// CLI11 error prints CLI11's message and returns kExitUsage; nullopt when the
// command should go on.
std::optional<int> ParseCommandLine(CLI::App* app, int argc, char** argv);

// CLI::Range(min, max) for a floating-point flag that also refuses NaN, which
// CLI11's Range lets through (every comparison with NaN is false): "Value nan
// not in range ..." at parsing, exit 2.
CLI::Validator FiniteRange(double min, double max);

// --flip-average auto|on|off (network::DetectorOptions::flip_average) of
// keylift detect and keylift calibrate.
void AddFlipAverageOption(CLI::App* app, std::string* mode);

// Calls command(argc, argv) (argv[0] = the sub-command's name) the way
// keylift_main does: an exception becomes one line "keylift <name>: error:
// <what>" on `err` (newlines in <what> become spaces) and exit 1 (kExitUsage
// for UsageError and CLI::ParseError). A return value outside the scheme
// (CLI11's 105/106/109 from a command that calls app.exit() itself) becomes
// kExitUsage.
int RunCommandCatchingErrors(const std::string& name,
                             int (*command)(int, char**),
                             int argc,
                             char** argv,
                             std::ostream& err);

// "\r<what>: <done>/<total>" on stderr, at most twice a second and only once
// the work has run for a second (short runs stay quiet); a newline at the
// end when anything was printed. Update() is thread-safe.
class Progress {
 public:
  Progress(std::string what, int64_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Update(int64_t done, const std::string& detail = "");

 private:
  std::string what_;
  int64_t total_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_;
  bool printed_ = false;
  std::mutex mutex_;
};

}  // namespace keylift
