// The exit-code scheme every command shares (apps/cli.h, README "Exit
// codes"): 0 ok, 1 bad input, 2 usage, 3 partial; one error line.
#include "apps/cli.h"

#include <algorithm>
#include <chrono>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "apps/commands.h"

namespace keylift {
namespace {

struct Result {
  int code;
  std::string err;
};

Result RunNamed(const std::string& name, int (*command)(int, char**), std::vector<std::string> args) {
  args.insert(args.begin(), name);
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  std::ostringstream err;
  const int code =
      RunCommandCatchingErrors(name, command, static_cast<int>(argv.size()), argv.data(), err);
  return {code, err.str()};
}

int ThrowsTwoLines(int, char**) { throw std::runtime_error("f.txt:3: first\nsecond"); }
int ThrowsUsage(int, char**) { throw UsageError("--threads must be >= 1"); }
int ReturnsCli11Code(int, char**) { return 106; }
int ReturnsPartial(int, char**) { return kExitPartial; }

TEST(CliTest, Cli11ErrorsAreUsageErrors) {
  // CLI11's own codes were 109 (extra argument), 106 (validation), 105
  // (conversion), 106 (required).
  EXPECT_EQ(RunNamed("refine", &RunRefine, {"--bogus"}).code, kExitUsage);
  EXPECT_EQ(RunNamed("refine", &RunRefine, {}).code, kExitUsage);  // --objects is required
  EXPECT_EQ(RunNamed("label", &RunLabel, {"--kitti-root", "/x", "--threads", "0"}).code, kExitUsage);
  EXPECT_EQ(RunNamed("synth", &RunSynth, {"--frames", "many"}).code, kExitUsage);
  EXPECT_EQ(RunNamed("eval", &RunEval, {"--gt", "g", "--results", "r", "--iou", "0.6"}).code,
            kExitUsage);
  EXPECT_EQ(RunNamed("show", &RunShow, {"--help"}).code, kExitOk);
}

// FiniteRange is CLI::Range that also refuses NaN (and infinities, overflow
// and trailing text); CLI11's Range lets NaN through.
TEST(CliTest, FiniteRangeRefusesNanAndKeepsTheRange) {
  for (const std::string bad : {"nan", "NaN", "-nan", "inf", "-inf", "1e400", "0.5x", "", "abc", "2", "-0.1"}) {
    double value = 0.25;
    CLI::App app;
    app.add_option("--v", value)->check(FiniteRange(0.0, 1.0));
    std::vector<std::string> args = {"--v", bad};
    std::reverse(args.begin(), args.end());  // CLI11 takes a reversed vector
    EXPECT_THROW(app.parse(args), CLI::ValidationError) << "'" << bad << "'";
  }
  for (const auto& [good, expected] : std::vector<std::pair<std::string, double>>{
           {"0", 0.0}, {"1", 1.0}, {"0.5", 0.5}, {"1e-3", 1e-3}}) {
    double value = -1.0;
    CLI::App app;
    app.add_option("--v", value)->check(FiniteRange(0.0, 1.0));
    std::vector<std::string> args = {good, "--v"};
    EXPECT_NO_THROW(app.parse(args)) << good;
    EXPECT_EQ(value, expected) << good;
  }
  // The flags of a command: refused as usage, exit 2.
  EXPECT_EQ(RunNamed("eval", &RunEval, {"--gt", "g", "--results", "r", "--pose-iou", "nan"}).code, kExitUsage);
  EXPECT_EQ(RunNamed("synth", &RunSynth, {"--out", "o", "--realism", "nan"}).code, kExitUsage);
}

TEST(CliTest, ExceptionsBecomeOneLineAndTheirExitCode) {
  Result r = RunNamed("x", &ThrowsTwoLines, {});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_EQ(r.err, "keylift x: error: f.txt:3: first second\n");
  r = RunNamed("x", &ThrowsUsage, {});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_EQ(r.err, "keylift x: error: --threads must be >= 1\n");
  EXPECT_EQ(RunNamed("x", &ReturnsCli11Code, {}).code, kExitUsage);
  EXPECT_EQ(RunNamed("x", &ReturnsPartial, {}).code, kExitPartial);
  r = RunNamed("refine", &RunRefine, {"--objects", "/nonexistent/o.json", "--calib", "/nonexistent/c"});
  EXPECT_EQ(r.code, kExitBadInput);
  EXPECT_EQ(r.err,
            "keylift refine: error: /nonexistent/c: cannot open for reading (No such file or "
            "directory)\n");
  // Usage errors found after parsing exit 2 as well.
  r = RunNamed("synth", &RunSynth, {"--frames", "1"});
  EXPECT_EQ(r.code, kExitUsage);
  EXPECT_EQ(r.err, "keylift synth: error: --out is required (see --help)\n");
}

TEST(CliTest, ProgressStaysQuietForShortWorkAndReportsLongWork) {
  ::testing::internal::CaptureStderr();
  {
    Progress quick("quick", 10);
    quick.Update(5);
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  ::testing::internal::CaptureStderr();
  {
    Progress slow("slow", 10);
    std::this_thread::sleep_for(std::chrono::milliseconds(1100));
    slow.Update(7, " frames");
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "\rslow: 7/10 frames   \n");
}

}  // namespace
}  // namespace keylift
