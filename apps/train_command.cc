// keylift train: trains the network (network/trainer.h).
//
//   keylift train --out runs/small --synth 1000000 --threads 2
//   keylift train --config my.json --out runs/kitti --data /data/kitti --split train
//                 --val /data/kitti --val-split val --resume
//   keylift train --nproc 2 --threads 1 ...      data parallel on this machine
//   torchrun-style: RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT in the environment
#include <CLI/CLI.hpp>

#include <cstdlib>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/launcher.h"
#include "network/distributed.h"
#include "network/config.h"
#include "network/trainer.h"

namespace keylift {

int RunTrain(int argc, char** argv) {
  CLI::App app{
      "Trains the keylift network (paper §3-4): staged losses, Adam, checkpoints every\n"
      "train.checkpoint_every iterations in RUN_DIR/checkpoints/last.pt, RUN_DIR/log.csv,\n"
      "RUN_DIR/loss.png and finally RUN_DIR/model.pt. Data: KITTI-layout folders with\n"
      "keypoints_2 (keylift synth, or keylift label on real KITTI) and/or scenes drawn on\n"
      "the fly (--synth N). The config (JSON) holds every size; --print-config shows the\n"
      "defaults.",
      "keylift train"};
  std::string config_path;
  network::TrainOptions options;
  bool print_config = false;
  int nproc = 1;
  app.add_option("--config", config_path, "network config JSON (missing keys keep their defaults)");
  app.add_option("--out", options.out_dir, "run folder");
  app.add_option("--data", options.data_dirs, "KITTI-layout root (repeatable)");
  app.add_option("--split", options.data_split, "ImageSets/<name>.txt of each --data root (default: all)");
  app.add_option("--synth", options.synth_frames, "scenes generated on the fly (seed train.synth_seed)")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 40));
  app.add_option("--val", options.val_dir, "KITTI-layout root for validation AP every train.val_every");
  app.add_option("--val-split", options.val_split, "ImageSets/<name>.txt of --val (default: all)");
  app.add_flag("--resume", options.resume, "continue from RUN_DIR/checkpoints/last.pt if it exists");
  app.add_option("--threads", options.threads, "torch threads")->check(CLI::Range(1, 256));
  app.add_option("--device", options.device, "cpu or cuda")->check(CLI::IsMember({"cpu", "cuda"}));
  app.add_option("--init-backbone", options.init_backbone,
                 "backbone weights: torchvision's (torch.save(dict(model.state_dict()), path)) or Keras'\n"
                 "ImageNet ResNet50 as TensorFlow.js model.json (bash scripts/fetch_weights.sh prints its path)");
  app.add_option("--init-model", options.init_model,
                 "start from this keylift model file's weights (e.g. models/keylift_small.pt) with a fresh\n"
                 "optimizer and the config's stages from iteration 0: fine-tuning (its network must be\n"
                 "--config's, or --config's may add roi.dims_geometry and set another input size; an existing\n"
                 "checkpoint with --resume wins)");
  app.add_option("--templates", options.templates_path, "templates.json (default: the built-in one)");
  app.add_flag("--adopt-templates", options.adopt_templates,
               "with --resume or --init-model: replace the model's template table by --templates' (or the "
               "built-in one) when they differ, instead of refusing to start");
  app.add_option("--max-iterations", options.max_iterations, "stop after this many iterations in all");
  app.add_flag("--quiet", options.quiet, "no progress lines");
  app.add_flag("--print-config", print_config, "print the config (defaults or --config) and exit");
  app.add_option("--nproc", nproc,
                 "data-parallel worker processes on this machine (each with --threads); across machines "
                 "set RANK, WORLD_SIZE, MASTER_ADDR, MASTER_PORT instead (docs/SCALE.md)")
      ->check(CLI::Range(1, 256));
  if (std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  network::NetworkConfig config;
  if (!config_path.empty()) config = network::ReadConfigFile(config_path);
  if (print_config) {
    std::cout << network::ConfigToJson(config);
    return 0;
  }
  if (options.out_dir.empty()) {
    std::cerr << "keylift train: --out RUN_DIR is required\n";
    return 1;
  }
  if (nproc > 1) {
    if (std::getenv("WORLD_SIZE") != nullptr) {
      throw UsageError("--nproc starts its own workers; it cannot run inside a job that sets WORLD_SIZE");
    }
    std::vector<std::string> worker_args = {"train"};
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--nproc") {
        ++i;
        continue;
      }
      if (a.rfind("--nproc=", 0) == 0) continue;
      worker_args.push_back(a);
    }
    std::cerr << "keylift train: starting " << nproc << " worker processes\n";
    return LaunchLocalWorkers(nproc, worker_args, std::cerr);
  }
  options.distributed = network::DistributedOptionsFromEnvironment();
  const network::TrainSummary summary = network::Train(config, options);
  if (options.distributed.rank != 0) return 0;
  std::cerr << "keylift train: " << summary.iterations << " iterations, " << summary.images_per_second
            << " images/s";
  if (options.distributed.enabled()) {
    std::cerr << " (" << options.distributed.world_size << " processes; all-reduce " << summary.allreduce_seconds
              << " s of " << summary.seconds << " s)";
  }
  std::cerr << ", model " << summary.model_path << "\n";
  return 0;
}

}  // namespace keylift
