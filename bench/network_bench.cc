// network_bench: latency of the keylift network per stage and training
// throughput, on the CPU threads given (default 2).
//
// Inference: keylift::network::Detector on a synthetic KITTI frame at the
// model's training resolution and at full KITTI resolution (1248 x 384), the
// median over --repeats runs of each stage (preprocess, backbone + FPN,
// RPN + NMS, RoIAlign + heads, lifting). Peer, measured in the same run: the
// forward pass of torchvision's ResNet-18 architecture (width 1, BatchNorm,
// eval) at the same size, so the ratio survives a noisy machine.
// Training: images/s of Losses + backward + Adam step with every loss on
// (the consistency stage), and the peer's forward + backward.
//
//   GLIBC_TUNABLES=... ./build/bench/network_bench --model models/keylift_small.pt --json network_bench.json
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <set>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "cad_models/template_library.h"
#include "network/backbone.h"
#include "network/data.h"
#include "network/detector.h"
#include "network/keylift_net.h"
#include "network/model_file.h"
#include "synth/dataset_generator.h"
#include "util/statistics.h"

namespace {

using keylift::util::Median;

using Clock = std::chrono::steady_clock;
using keylift::network::NetworkConfig;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

// Forward (and optionally backward) of torchvision's ResNet-18, ms per image.
double PeerMs(int width, int height, int repeats, bool backward) {
  keylift::network::BackboneConfig config;
  config.depth = 18;
  config.width = 1.0;
  config.norm = "batch";
  keylift::network::Resnet resnet(config);
  if (!backward) resnet->eval();
  const torch::Tensor x = torch::randn({backward ? 2 : 1, 3, height, width});
  std::vector<double> times;
  for (int r = 0; r < repeats + 1; ++r) {
    const auto a = Clock::now();
    if (backward) {
      const auto out = resnet->forward(x);
      (out[3].mean() + out[0].mean()).backward();
    } else {
      torch::NoGradGuard no_grad;
      resnet->forward(x);
    }
    if (r > 0) times.push_back(Ms(a, Clock::now()) / x.size(0));
  }
  return Median(times);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"keylift network latency per stage and training images/s"};
  std::string model_path = "models/keylift_small.pt";
  std::string json_path;
  int threads = 2, repeats = 10, train_iterations = 8;
  uint64_t seed = 11;
  app.add_option("--model", model_path, "model file")->capture_default_str();
  app.add_option("--threads", threads, "torch threads")->capture_default_str();
  app.add_option("--repeats", repeats, "timed runs per setting")->capture_default_str();
  app.add_option("--train-iterations", train_iterations, "timed training steps")->capture_default_str();
  app.add_option("--seed", seed, "synthetic scene seed")->capture_default_str();
  app.add_option("--json", json_path, "write the results as JSON");
  CLI11_PARSE(app, argc, argv);
  torch::set_num_threads(threads);

  const auto templates = keylift::cad::LoadTemplates(keylift::cad::DefaultTemplatesPath());
  const keylift::synth::DatasetGenerator generator(templates, keylift::synth::CarDistribution::Default(),
                                                   keylift::synth::DefaultSynthCalib(), {},
                                                   keylift::synth::GeneratorOptions());
  std::vector<keylift::synth::SynthFrame> frames(4);
  for (int i = 0; i < 4; ++i) generator.Generate(seed, i, &frames[i]);

  nlohmann::json results;
  results["threads"] = threads;
  results["model"] = model_path;
  std::printf("keylift network_bench, %d threads, model %s\n\n", threads, model_path.c_str());
  std::printf("%-11s %8s %9s %8s %8s %8s %8s %9s %10s %7s\n", "input", "prep ms", "backb ms", "rpn ms",
              "heads ms", "lift ms", "total ms", "cars", "peer ms", "ratio");
  NetworkConfig config;
  {
    const keylift::network::Detector probe(model_path);
    config = probe.config();
  }
  const std::vector<std::pair<int, int>> sizes = {{config.input_width, config.input_height}, {1248, 384}};
  for (const auto& [w, h] : sizes) {
    keylift::network::DetectorOptions options;
    options.threads = threads;
    options.input_width = w;
    options.input_height = h;
    const keylift::network::Detector detector(model_path, options);
    std::vector<double> prep, backbone, rpn, heads, lift, total;
    size_t cars = 0;
    for (int r = 0; r < repeats + 1; ++r) {
      keylift::network::DetectTimings t;
      const auto a = Clock::now();
      const auto detections = detector.Detect(frames[r % 4].render.image, generator.camera(), &t);
      const double all = Ms(a, Clock::now());
      if (r == 0) continue;  // warm-up
      cars += detections.size();
      prep.push_back(t.preprocess_ms);
      backbone.push_back(t.backbone_ms);
      rpn.push_back(t.rpn_ms);
      heads.push_back(t.heads_ms);
      lift.push_back(t.lift_ms);
      total.push_back(all);
    }
    const double peer = PeerMs(w, h, repeats, false);
    const std::string name = std::to_string(w) + "x" + std::to_string(h);
    std::printf("%-11s %8.1f %9.1f %8.1f %8.1f %8.2f %8.1f %9.1f %10.1f %7.2f\n", name.c_str(), Median(prep),
                Median(backbone), Median(rpn), Median(heads), Median(lift), Median(total),
                static_cast<double>(cars) / repeats, peer, Median(total) / peer);
    results["inference"][name] = {{"preprocess_ms", Median(prep)}, {"backbone_fpn_ms", Median(backbone)},
                                  {"rpn_nms_ms", Median(rpn)},     {"roialign_heads_ms", Median(heads)},
                                  {"lift_ms", Median(lift)},       {"total_ms", Median(total)},
                                  {"cars_per_frame", static_cast<double>(cars) / repeats},
                                  {"peer_resnet18_forward_ms", peer},
                                  {"ratio_to_peer", Median(total) / peer}};
  }

  // Training throughput with every loss on.
  torch::manual_seed(seed);
  std::vector<keylift::CadTemplate> cads;
  for (const auto& t : templates) cads.push_back(t.cad);
  keylift::network::KeyliftNet net(config, cads);
  net->train();
  torch::optim::Adam optimizer(net->parameters(), torch::optim::AdamOptions(1e-4));
  std::vector<keylift::network::TrainingSample> samples;
  for (const auto& f : frames) {
    samples.push_back(keylift::network::MakeSample("bench", f.render.image, generator.calib().P2, f.labels,
                                                   f.keypoints, config.input_width, config.input_height));
  }
  const std::set<std::string> all = {"rpn", "box", "keypoint", "orientation", "dims", "consistency"};
  std::vector<double> per_image;
  for (int it = 0; it < train_iterations + 1; ++it) {
    std::vector<keylift::network::TrainingSample> batch;
    for (int j = 0; j < config.train.images_per_batch; ++j) {
      batch.push_back(samples[(it * config.train.images_per_batch + j) % samples.size()]);
    }
    std::vector<keylift::network::ImageTargets> targets;
    for (const auto& s : batch) targets.push_back(keylift::network::MakeImageTargets(s, torch::kCPU));
    const torch::Tensor images = keylift::network::MakeImageBatch(batch, config.preprocess, torch::kCPU);
    const auto a = Clock::now();
    const auto losses = net->Losses(images, targets, all);
    torch::Tensor loss = torch::zeros({});
    for (const auto& [n, v] : losses) loss = loss + v;
    optimizer.zero_grad();
    loss.backward();
    optimizer.step();
    if (it > 0) per_image.push_back(Ms(a, Clock::now()) / config.train.images_per_batch);
  }
  const double train_ms = Median(per_image);
  const double peer_train = PeerMs(config.input_width, config.input_height, train_iterations, true);
  std::printf("\ntraining at %dx%d, batch %d, all losses: %.2f images/s (%.0f ms/image); "
              "peer ResNet-18 fwd+bwd %.2f images/s; ratio %.2f\n",
              config.input_width, config.input_height, config.train.images_per_batch, 1000.0 / train_ms, train_ms,
              1000.0 / peer_train, train_ms / peer_train);
  results["training"] = {{"input", std::to_string(config.input_width) + "x" + std::to_string(config.input_height)},
                         {"images_per_second", 1000.0 / train_ms},
                         {"peer_resnet18_fwd_bwd_images_per_second", 1000.0 / peer_train},
                         {"ratio_to_peer", train_ms / peer_train}};
  if (!json_path.empty()) {
    std::ofstream(json_path) << results.dump(2) << "\n";
    std::printf("wrote %s\n", json_path.c_str());
  }
  return 0;
}
