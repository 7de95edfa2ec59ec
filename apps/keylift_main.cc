// keylift: one executable, COLMAP-style sub-commands. An error ends a command
// with one clear line on stderr and the exit code of apps/cli.h (0 ok, 1 bad
// input, 2 usage, 3 partial).
#include <cstring>
#include <exception>
#include <iostream>
#include <string>
#include <utility>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"

namespace {

using Command = int (*)(int, char**);

const std::vector<std::pair<std::string, std::pair<Command, const char*>>>&
Commands() {
  static const std::vector<std::pair<std::string, std::pair<Command, const char*>>>
      commands = {
          {"demo", {&keylift::RunDemo, "the detector on a generated scene against its truth (--solver: the solver alone)"}},
          {"eval", {&keylift::RunEval, "official KITTI AP (2D/AOS/BEV/3D, R11+R40) and pose errors"}},
          {"refine", {&keylift::RunRefine, "refine 3D poses of objects given as JSON"}},
          {"synth", {&keylift::RunSynth, "render a synthetic KITTI-format dataset of road scenes"}},
          {"templates", {&keylift::RunTemplates, "generate CAD templates, recompute class mean dims"}},
          {"label", {&keylift::RunLabel, "keypoint labels (keypoints_2) from KITTI 3D ground truth"}},
          {"show", {&keylift::RunShow, "draw a frame's boxes, template wireframes and keypoints"}},
          {"merge", {&keylift::RunMerge, "gather the shards of keylift detect --shard K/N into one folder"}},
#ifdef KEYLIFT_HAVE_NETWORK
          {"train", {&keylift::RunTrain, "train the network (staged losses, checkpoints, --resume)"}},
          {"detect", {&keylift::RunDetect, "3D cars in images with a trained model (KITTI results + JSON)"}},
          {"calibrate", {&keylift::RunCalibrate, "measure a model's covariance calibration on labelled frames"}},
#endif
      };
  return commands;
}

void PrintUsage() {
  std::cout << "keylift: monocular 3D car detection by geometric reasoning on keypoints\n\n"
               "usage: keylift <command> [options]   (keylift <command> --help)\n\n"
               "commands:\n";
  for (const auto& [name, entry] : Commands()) {
    std::cout << "  " << name << std::string(10 - std::min<size_t>(9, name.size()), ' ')
              << entry.second << "\n";
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "-h") == 0 || std::strcmp(argv[1], "help") == 0) {
    PrintUsage();
    return argc < 2 ? keylift::kExitUsage : keylift::kExitOk;
  }
  const std::string name = argv[1];
  for (const auto& [command_name, entry] : Commands()) {
    if (command_name == name) {
      return keylift::RunCommandCatchingErrors(name, entry.first, argc - 1, argv + 1, std::cerr);
    }
  }
  std::cerr << "keylift: unknown command '" << name << "' (see keylift --help)\n";
  return keylift::kExitUsage;
}
