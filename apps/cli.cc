#include "apps/cli.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <sstream>

namespace keylift {

CLI::Validator FiniteRange(double min, double max) {
  std::ostringstream range;
  range << "[" << min << " - " << max << "]";
  return CLI::Validator(
      [min, max, bounds = range.str()](std::string& input) -> std::string {
        char* end = nullptr;
        errno = 0;
        const double value = std::strtod(input.c_str(), &end);
        if (input.empty() || end != input.c_str() + input.size() || errno == ERANGE) {
          return "Value " + input + " is not a finite number";
        }
        if (!(value >= min && value <= max)) return "Value " + input + " not in range " + bounds;
        return std::string();
      },
      "FLOAT in " + range.str(), "FINITE_RANGE");
}

void AddFlipAverageOption(CLI::App* app, std::string* mode) {
  app->add_option("--flip-average", *mode,
                  "auto|on|off: also run the keypoint and dims heads on the mirrored image and average the "
                  "two passes (auto: when the model was trained with flips; off: the network about 1.5x faster)")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
}

std::optional<int> ParseCommandLine(CLI::App* app, int argc, char** argv) {
  try {
    app->parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Prints the help (CLI::Success, code 0) or the error and "Run with --help".
    return app->exit(e) == 0 ? kExitOk : kExitUsage;
  }
  return std::nullopt;
}

int RunCommandCatchingErrors(const std::string& name,
                             int (*command)(int, char**),
                             int argc,
                             char** argv,
                             std::ostream& err) {
  auto print = [&](const char* what) {
    std::string line = what;
    for (char& c : line) {
      if (c == '\n' || c == '\r') c = ' ';
    }
    err << "keylift " << name << ": error: " << line << "\n";
  };
  try {
    const int code = command(argc, argv);
    return code >= kExitOk && code <= kExitPartial ? code : kExitUsage;
  } catch (const UsageError& e) {
    print(e.what());
    return kExitUsage;
  } catch (const CLI::ParseError& e) {
    print(e.what());
    return kExitUsage;
  } catch (const std::bad_alloc&) {
    print("out of memory (std::bad_alloc)");
    return kExitBadInput;
  } catch (const std::exception& e) {
    print(e.what());
    return kExitBadInput;
  }
}

Progress::Progress(std::string what, int64_t total)
    : what_(std::move(what)),
      total_(total),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() {
  if (printed_) std::cerr << "\n";
}

void Progress::Update(int64_t done, const std::string& detail) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  using std::chrono::milliseconds;
  if (now - start_ < milliseconds(1000) || (printed_ && now - last_ < milliseconds(500))) {
    return;
  }
  last_ = now;
  printed_ = true;
  std::cerr << "\r" << what_ << ": " << done << "/" << total_ << detail << "   " << std::flush;
}

}  // namespace keylift
