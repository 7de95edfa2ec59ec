// keylift train: the staged training of the paper (§4) as a library call.
//
//   RUN_DIR/config.json            the config of the run
//   RUN_DIR/log.csv                every loss of every logged iteration
//   RUN_DIR/loss.png               the loss curves (log scale)
//   RUN_DIR/val.csv                validation AP (with val_dir)
//   RUN_DIR/checkpoints/last.pt    model + optimizer + iteration (atomic)
//   RUN_DIR/model.pt               the final model file (with the covariance calibration
//                                  of the last validation, network/calibration.h, when
//                                  val_dir gives enough cars)
//
// Determinism: iteration i's samples, flips and RoI sampling depend only on
// (train.seed, i, micro-batch index), so a resumed run continues the same
// sequence, the same seed on one thread gives the same loss curve, and N
// processes with train.micro_batches = 1 take the steps of one process with
// train.micro_batches = N (tests/network/distributed_test.cc).
// No torch in this header.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "network/config.h"
#include "network/distributed.h"

namespace keylift::network {

struct TrainOptions {
  std::string out_dir;
  std::vector<std::string> data_dirs;  // KITTI-layout roots
  std::string data_split;              // ImageSets/<split>.txt of each, "" = all frames
  int64_t synth_frames = 0;            // > 0: scenes drawn on the fly (train.synth_seed)
  std::string val_dir;                 // KITTI-layout root evaluated every val_every
  std::string val_split;
  bool resume = false;
  int threads = 2;
  std::string device = "cpu";          // "cpu" or "cuda"
  std::string init_backbone;           // torchvision ResNet weights (model_file.h) or a Keras ResNet50 model.json
  // A keylift model file (models/keylift_small.pt, a run's model.pt or a
  // checkpoint) whose weights a new run starts from, with a fresh optimizer at
  // iteration 0 and the config's stages: fine-tuning. Its network must be
  // --config's (the training settings may differ), or --config's may add
  // roi.dims_geometry to it: the stored tensors are then copied by name and
  // shape and the new ones start at their initialisation (CopyMatchingTensors);
  // any other difference is refused.
  // With resume and an existing checkpoint, the checkpoint wins. Not with
  // init_backbone.
  std::string init_model;
  std::string templates_path;          // templates.json (default: cad::DefaultTemplatesPath)
  // On --resume (or init_model), a model whose template table differs from
  // templates_path's is refused (the keypoint and dims targets come from
  // templates_path, the lift and the consistency loss from the table), unless
  // adopt_templates: then the run replaces the table with templates_path's.
  bool adopt_templates = false;
  int max_iterations = -1;             // stop early (tests); -1: the config's stages
  bool quiet = false;                  // no progress lines
  // Data-parallel training (docs/SCALE.md): this process's rank in the
  // group; world_size 1 trains alone. Only rank 0 writes RUN_DIR.
  DistributedOptions distributed;
};

struct TrainSummary {
  int64_t iterations = 0;              // the last iteration done
  double seconds = 0.0;                // of this call
  double images_per_second = 0.0;     // of the whole group
  double allreduce_seconds = 0.0;      // of this call, waiting on the group's collectives
  std::map<std::string, double> last_losses;  // of the last iteration
  std::vector<double> total_losses;    // every iteration of this call
  std::string model_path;
};

// Throws std::runtime_error / std::invalid_argument with a clear message for
// a bad config, missing data, or a checkpoint that does not match.
TrainSummary Train(const NetworkConfig& config, const TrainOptions& options);

}  // namespace keylift::network
