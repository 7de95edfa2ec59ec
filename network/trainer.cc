#include "network/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <optional>
#include <set>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "cad_models/template_library.h"
#include "kitti/evaluation.h"
#include "network/data.h"
#include "network/detector.h"
#include "network/keras_resnet.h"
#include "network/keylift_net.h"
#include "network/model_file.h"
#include "network/process_group.h"
#include "network/validation.h"
#include "util/file_io.h"

namespace keylift::network {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kLossNames = {"rpn_class", "rpn_box",      "box_class",   "box_regression",
                                             "keypoint",  "visibility",   "keypoint_nll", "orientation",
                                             "dims",      "geo_class",    "consistency"};

uint64_t Mix(uint64_t x) {  // splitmix64
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

struct Batch {
  int64_t iteration = 0;
  std::vector<std::vector<TrainingSample>> micro;  // this rank's micro-batches
};

// The key of image j of the global batch (all ranks' micro-batches in rank
// order). The first 64 keep the single-process sequence of earlier versions,
// so runs resumed across versions see the same frames.
uint64_t SampleKey(uint64_t seed, int64_t iteration, int64_t j) {
  const uint64_t base = seed * 1000003ULL + static_cast<uint64_t>(iteration) * 64ULL;
  return j < 64 ? Mix(base + static_cast<uint64_t>(j)) : Mix(Mix(base) + static_cast<uint64_t>(j));
}

// Prepares the batches of iterations [first, last) ahead of the training loop:
// the micro-batches of global index rank × micro_batches + a, a < micro_batches.
class Loader {
 public:
  Loader(const SampleSource& source, const TrainConfig& config, int64_t first, int64_t last, int rank)
      : source_(source), config_(config), rank_(rank), next_(first), last_(last) {
    thread_ = std::thread([this] { Run(); });
  }
  ~Loader() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    changed_.notify_all();
    thread_.join();
  }
  Batch Pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(lock, [this] { return !queue_.empty() || !error_.empty(); });
    if (queue_.empty()) throw std::runtime_error(error_);
    Batch batch = std::move(queue_.front());
    queue_.pop_front();
    changed_.notify_all();
    return batch;
  }

 private:
  void Run() {
    for (int64_t iteration = next_; iteration < last_; ++iteration) {
      Batch batch;
      batch.iteration = iteration;
      try {
        for (int a = 0; a < config_.micro_batches; ++a) {
          const int64_t m = static_cast<int64_t>(rank_) * config_.micro_batches + a;
          batch.micro.emplace_back();
          for (int j = 0; j < config_.images_per_batch; ++j) {
            const uint64_t key = SampleKey(config_.seed, iteration, m * config_.images_per_batch + j);
            // A frame that cannot be read is reported and replaced by another,
            // chosen deterministically, so one bad file does not end the run.
            for (int attempt = 0;; ++attempt) {
              const int64_t index = static_cast<int64_t>(Mix(key + attempt) % source_.size());
              try {
                TrainingSample sample = source_.Get(index);
                if ((Mix(key ^ 0xf11bULL) % 1000000) < config_.flip_probability * 1000000) {
                  FlipSample(&sample);
                }
                PhotometricAugment(&sample, config_.photometric, Mix(key ^ 0xc010ULL));
                batch.micro.back().push_back(std::move(sample));
                break;
              } catch (const std::exception& e) {
                std::cerr << "keylift train: skipping frame " << index << ": " << e.what() << "\n";
                if (attempt >= 20) throw;
              }
            }
          }
        }
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex_);
        error_ = std::string("data loader: ") + e.what();
        changed_.notify_all();
        return;
      }
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return queue_.size() < 3 || stop_; });
      if (stop_) return;
      queue_.push_back(std::move(batch));
      changed_.notify_all();
    }
  }

  const SampleSource& source_;
  TrainConfig config_;
  int rank_;
  int64_t next_, last_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<Batch> queue_;
  std::string error_;
  bool stop_ = false;
  std::thread thread_;
};

// Plots every loss column of log.csv (moving average, log scale) to PNG.
void PlotLosses(const std::vector<std::vector<double>>& rows, const std::string& path) {
  if (rows.size() < 2) return;
  const int width = 1000, height = 560, left = 70, right = 200, top = 30, bottom = 50;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int columns = static_cast<int>(kLossNames.size()) + 1;  // total first
  double lo = 1e30, hi = -1e30;
  for (const auto& row : rows) {
    for (int c = 0; c < columns; ++c) {
      const double v = row[1 + c];
      if (v > 0 && std::isfinite(v)) {
        lo = std::min(lo, std::log10(v));
        hi = std::max(hi, std::log10(v));
      }
    }
  }
  if (!(hi > lo)) hi = lo + 1;
  lo = std::floor(lo);
  hi = std::ceil(hi);
  const double first = rows.front()[0], last = std::max(rows.back()[0], first + 1);
  auto to_x = [&](double it) { return left + (it - first) / (last - first) * (width - left - right); };
  auto to_y = [&](double v) { return top + (hi - std::log10(v)) / (hi - lo) * (height - top - bottom); };
  cv::rectangle(image, {left, top}, {width - right, height - bottom}, cv::Scalar(0, 0, 0));
  for (double e = lo; e <= hi; e += 1) {
    const int y = static_cast<int>(to_y(std::pow(10, e)));
    cv::line(image, {left, y}, {width - right, y}, cv::Scalar(220, 220, 220));
    cv::putText(image, "1e" + std::to_string(static_cast<int>(e)), {8, y + 4}, cv::FONT_HERSHEY_SIMPLEX,
                0.45, cv::Scalar(0, 0, 0));
  }
  cv::putText(image, "iteration " + std::to_string(static_cast<int64_t>(first)) + " .. " +
                         std::to_string(static_cast<int64_t>(last)),
              {left, height - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0));
  const int window = std::max<int>(1, static_cast<int>(rows.size()) / 50);
  for (int c = 0; c < columns; ++c) {
    const cv::Scalar colour = c == 0 ? cv::Scalar(0, 0, 0)
                                     : cv::Scalar((c * 83) % 230, (c * 151) % 230, (c * 47 + 90) % 230);
    std::vector<cv::Point> points;
    double sum = 0;
    int count = 0;
    std::deque<double> recent;
    auto flush = [&] {
      if (points.size() >= 2) cv::polylines(image, points, false, colour, c == 0 ? 2 : 1, cv::LINE_AA);
      points.clear();
    };
    for (const auto& row : rows) {
      const double v = row[1 + c];
      if (!(v > 0 && std::isfinite(v))) {  // absent, or <= 0 (the NLL): a gap in the line
        flush();
        recent.clear();
        sum = 0;
        continue;
      }
      recent.push_back(v);
      sum += v;
      ++count;
      if (static_cast<int>(recent.size()) > window) {
        sum -= recent.front();
        recent.pop_front();
      }
      points.emplace_back(static_cast<int>(to_x(row[0])), static_cast<int>(to_y(sum / recent.size())));
    }
    flush();
    const std::string name = c == 0 ? "total" : kLossNames[c - 1];
    if (count > 0) {
      cv::putText(image, name, {width - right + 10, top + 18 * c + 10}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
                  colour, 1, cv::LINE_AA);
    }
  }
  std::vector<uchar> png;
  cv::imencode(".png", image, png);
  util::WriteFileAtomically(path, std::string(png.begin(), png.end()));
}

std::vector<std::vector<double>> ReadLog(const std::string& path, int64_t up_to) {
  std::vector<std::vector<double>> rows;
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> row;
    int column = 0;
    while (std::getline(ss, cell, ',')) {
      if (column != 1) row.push_back(cell.empty() ? NAN : std::atof(cell.c_str()));  // skip stage
      ++column;
    }
    if (row.size() >= kLossNames.size() + 2 && row[0] <= up_to) rows.push_back(row);
  }
  return rows;
}

std::string LogHeader() {
  std::string header = "iteration,stage,total";
  for (const std::string& n : kLossNames) header += "," + n;
  return header + ",images_per_second,elapsed_s\n";
}

std::string FormatDuration(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds);
  char text[32];
  std::snprintf(text, sizeof(text), "%ldh%02ldm%02lds", static_cast<long>(s / 3600),
                static_cast<long>((s / 60) % 60), static_cast<long>(s % 60));
  return text;
}

// Keras' ImageNet ResNet50 (a TensorFlow.js model.json) into the backbone.
// The weights expect their own input convention: the config must say it, so
// that the model file records it and keylift detect applies it.
void InitFromKeras(const std::string& path, const NetworkConfig& config, KeyliftNet& net) {
  const PreprocessConfig keras = KerasResnet50Preprocess();
  const PreprocessConfig& p = config.preprocess;
  if (p.channel_order != keras.channel_order || p.divisor != keras.divisor || p.mean != keras.mean ||
      p.std != keras.std) {
    throw std::invalid_argument(
        "train: --init-backbone " + path +
        " (Keras' ResNet50) needs \"preprocess\": {\"channel_order\": \"bgr\", \"divisor\": 1, "
        "\"mean\": [103.939, 116.779, 123.68], \"std\": [1, 1, 1]} in the config");
  }
  const KerasImportReport report = ImportKerasResnet50(ReadTfjsModel(path), config.backbone, net->backbone()->resnet());
  std::cerr << "keylift train: " << report.tensors_copied << " backbone tensors from " << path << " ("
            << report.biases_folded << " convolution biases folded into BatchNorm, " << report.unused.size()
            << " tensors of the file unused)\n";
}

}  // namespace

TrainSummary Train(const NetworkConfig& config, const TrainOptions& options) {
  config.Check();
  if (options.out_dir.empty()) throw std::invalid_argument("train: --out is required");
  if (!options.init_model.empty() && !options.init_backbone.empty()) {
    throw std::invalid_argument("train: --init-model and --init-backbone exclude each other");
  }
  if (options.data_dirs.empty() && options.synth_frames <= 0) {
    throw std::invalid_argument("train: give --data DIR (KITTI layout) and/or --synth N");
  }
  if (options.threads < 1 || options.threads > 256) {
    throw std::invalid_argument("train: --threads " + std::to_string(options.threads) + " (1..256)");
  }
  torch::set_num_threads(options.threads);
  // Data parallel: meet the other ranks first, so a bad rendezvous fails
  // before minutes of data loading. Only rank 0 writes RUN_DIR.
  std::unique_ptr<ProcessGroup> group;
  if (options.distributed.enabled()) group = std::make_unique<ProcessGroup>(options.distributed);
  const int rank = group ? group->rank() : 0;
  const int world = group ? group->size() : 1;
  const bool writer = rank == 0;
  const bool quiet = options.quiet || !writer;
  // Denormal floats (Adam's second moments of near-zero gradients, decayed
  // weights of heads that a stage does not train) can slow CPU kernels down
  // a lot; flushing them to zero changes nothing measurable here.
  at::globalContext().setFlushDenormal(true);
  const torch::Device device(options.device);
  fs::create_directories(fs::path(options.out_dir) / "checkpoints");
  const std::string checkpoint = (fs::path(options.out_dir) / "checkpoints" / "last.pt").string();
  const std::string log_path = (fs::path(options.out_dir) / "log.csv").string();

  const std::string templates_path =
      options.templates_path.empty() ? cad::DefaultTemplatesPath() : options.templates_path;
  const std::vector<cad::TemplateEntry> entries = cad::LoadTemplates(templates_path);
  std::vector<CadTemplate> templates;
  for (const cad::TemplateEntry& e : entries) templates.push_back(e.cad);

  std::vector<std::unique_ptr<SampleSource>> sources;
  for (const std::string& dir : options.data_dirs) {
    sources.push_back(MakeKittiSource(dir, options.data_split, config.input_width, config.input_height));
  }
  if (options.synth_frames > 0) {
    sources.push_back(MakeSynthSource(entries, config.train.synth_seed, options.synth_frames,
                                      config.input_width, config.input_height));
  }
  const std::unique_ptr<SampleSource> source = ConcatSources(std::move(sources));

  // The network of a model file the run continues from (--resume) or starts
  // from (--init-model): its config must be --config's but for the training
  // settings (stage lengths, learning rate, loss weights, ...), and its
  // template table templates_path's unless adopt_templates.
  // With `extend` (--init-model), the network may be one that --config's
  // extends (new modules, such as roi.dims_geometry's): every stored tensor is
  // copied into --config's network by name and shape, the new ones keep their
  // initialisation.
  auto load_network = [&](const std::string& flag, const std::string& path, bool extend) {
    LoadedModel loaded = LoadModelFile(path);
    NetworkConfig architecture = config, stored = loaded.config;
    architecture.train = stored.train = TrainConfig();
    architecture.loss = stored.loss = LossConfig();
    const bool same = ConfigToJson(architecture) == ConfigToJson(stored);
    // What --init-model may change: the dims head's geometry input, added,
    // and the input size (every weight is size-free: convolutions and
    // RoI-pooled heads; the network then learns the new object scales).
    NetworkConfig extended_stored = stored;
    if (architecture.roi.dims_geometry) extended_stored.roi.dims_geometry = true;
    extended_stored.input_width = architecture.input_width;
    extended_stored.input_height = architecture.input_height;
    const bool extends = extend && !same && ConfigToJson(architecture) == ConfigToJson(extended_stored);
    if (!same && !extends) {
      throw std::runtime_error("train: " + flag + ": " + path +
                               " holds a network with another config than --config (compare " +
                               options.out_dir + "/config.json" +
                               (extend ? "; --init-model takes roi.dims_geometry added and another input size" : "") +
                               ")");
    }
    if (extends && !quiet &&
        (stored.input_width != architecture.input_width || stored.input_height != architecture.input_height)) {
      std::cerr << "keylift train: " << flag << ": " << path << " was trained at " << stored.input_width << "x"
                << stored.input_height << "; this run trains it at " << architecture.input_width << "x"
                << architecture.input_height << "\n";
    }
    // The training settings are what is left once the architecture is equal.
    NetworkConfig stored_settings = config;
    stored_settings.train = loaded.config.train;
    stored_settings.loss = loaded.config.loss;
    if (ConfigToJson(stored_settings) != ConfigToJson(config) && !quiet) {
      std::cerr << "keylift train: " << flag << ": the training settings differ from " << path
                << "'s; using --config's\n";
    }
    if (TemplatesToJson(loaded.net->templates()) != TemplatesToJson(templates)) {
      if (!options.adopt_templates) {
        throw std::runtime_error(
            "train: " + flag + ": " + path + " holds another template table than " +
            templates_path +
            " (the targets of this run come from " + templates_path +
            "; the model's table would lift them with other 3D keypoints): pass "
            "--adopt-templates to train on with " + templates_path +
            "'s table, or --templates with the model's");
      }
      loaded.net->SetTemplates(templates);
      if (!quiet) {
        std::cerr << "keylift train: " << flag << ": the model's template table is replaced by "
                  << templates_path << "'s (--adopt-templates)\n";
      }
    }
    if (extends) {
      torch::manual_seed(config.train.seed);
      KeyliftNet extended(config, templates);
      const std::vector<std::string> added = CopyMatchingTensors(*loaded.net, extended.get(), flag + ": " + path);
      if (!quiet && !added.empty()) {
        std::cerr << "keylift train: " << flag << ": --config extends " << path << "'s network; "
                  << added.size() << " new tensors start at their initialisation:";
        for (const std::string& name : added) std::cerr << " " << name;
        std::cerr << "\n";
      }
      loaded.net = extended;
      loaded.config = config;
    }
    return loaded;
  };

  NetworkConfig run_config = config;
  KeyliftNet net{nullptr};
  int64_t start = 0;
  if (options.resume && fs::exists(checkpoint)) {
    // Every rank reads the checkpoint (RUN_DIR on a shared file system, or a
    // copy per machine); the iteration check below catches a stale copy.
    LoadedModel loaded = load_network("--resume", checkpoint, false);
    net = loaded.net;
    start = loaded.iteration;
  } else if (!options.init_model.empty()) {
    net = load_network("--init-model", options.init_model, true).net;
    if (!quiet) {
      std::cerr << "keylift train: weights from " << options.init_model
                << "; a fresh optimizer from iteration 0\n";
    }
  } else {
    torch::manual_seed(config.train.seed);
    net = KeyliftNet(config, templates);
    if (!options.init_backbone.empty() && fs::path(options.init_backbone).extension() == ".json") {
      InitFromKeras(options.init_backbone, config, net);
    } else if (!options.init_backbone.empty()) {
      std::vector<std::string> missing;
      const int copied = LoadTorchvisionWeights(options.init_backbone, net->backbone()->resnet(), &missing);
      std::cerr << "keylift train: " << copied << " backbone tensors from " << options.init_backbone
                << " (" << missing.size() << " not in the file)\n";
    }
  }
  net->to(device);
  net->train();
  // Frozen backbone stages (backbone.freeze_at) stay out of the optimizer.
  std::vector<torch::Tensor> trainable;
  for (const torch::Tensor& p : net->parameters()) {
    if (p.requires_grad()) trainable.push_back(p);
  }
  torch::optim::Adam optimizer(trainable, torch::optim::AdamOptions(run_config.train.learning_rate)
                                              .weight_decay(run_config.train.weight_decay));
  if (start > 0) {
    LoadOptimizerState(checkpoint, &optimizer);
    // libtorch's zero_grad() leaves a zero gradient on every parameter that
    // ever had one, and Adam keeps moving those on momentum in iterations
    // whose loss does not reach them (no positive RoI: the heads). The
    // parameters with optimizer state are exactly those; give them their zero
    // gradient back, or a resumed run drifts from an uninterrupted one.
    for (auto& group : optimizer.param_groups()) {
      for (auto& p : group.params()) {
        if (optimizer.state().count(c10::guts::to_string(p.unsafeGetTensorImpl()))) {
          p.mutable_grad() = torch::zeros_like(p);
        }
      }
    }
    // The checkpoint's state carries its learning rate; the config's wins.
    for (auto& group : optimizer.param_groups()) {
      auto& adam = static_cast<torch::optim::AdamOptions&>(group.options());
      adam.lr(run_config.train.learning_rate);
      adam.weight_decay(run_config.train.weight_decay);
    }
  }
  if (group) {
    int64_t first = 0, latest = 0;
    group->MinMax(start, &first, &latest);
    if (first != latest) {
      throw std::runtime_error("train: rank " + std::to_string(rank) + " resumes at iteration " +
                               std::to_string(start) + " but the group's ranks range over " +
                               std::to_string(first) + ".." + std::to_string(latest) + ": every rank must read the same " +
                               checkpoint + " (RUN_DIR on a shared file system)");
    }
    // The same seed initialises every rank alike; broadcasting rank 0's
    // weights makes that a guarantee.
    group->Broadcast(net->parameters());
  }
  if (writer) WriteConfigFile((fs::path(options.out_dir) / "config.json").string(), run_config);

  const TrainConfig& train = run_config.train;
  int64_t total = train.TotalIterations();
  if (options.max_iterations >= 0) total = std::min<int64_t>(total, options.max_iterations);
  // The log keeps the rows up to the checkpoint we resume from.
  std::vector<std::vector<double>> log_rows =
      start > 0 && writer ? ReadLog(log_path, start) : std::vector<std::vector<double>>();
  if (writer) {
    std::string text = LogHeader();
    if (start > 0) {
      std::ifstream in(log_path);
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line)) {
        if (std::atoll(line.c_str()) <= start) text += line + "\n";
      }
    }
    util::WriteFileAtomically(log_path, text);
  }
  std::ofstream log;
  if (writer) log.open(log_path, std::ios::app);
  const int micro_total = world * train.micro_batches;
  if (!quiet) {
    std::cerr << "keylift train: " << source->Describe() << "; iterations " << start << " -> " << total
              << " on " << device << " with " << options.threads << " threads";
    if (world > 1) std::cerr << " per process, " << world << " processes";
    std::cerr << "; " << micro_total * train.images_per_batch << " images per step\n";
  }

  TrainSummary summary;
  summary.iterations = start;
  const auto begin = std::chrono::steady_clock::now();
  std::optional<CovarianceCalibration> final_calibration;  // from the last validation
  std::string calibration_error;
  auto last_log = begin;
  int64_t images_since_log = 0;
  const std::vector<torch::Tensor>& parameters = trainable;  // frozen stages have no gradient
  if (start < total) {
    Loader loader(*source, train, start, total, rank);
    for (int64_t iteration = start; iteration < total; ++iteration) {
      // Stage of this iteration.
      int64_t boundary = 0;
      const StageConfig* stage = &train.stages.back();
      for (const StageConfig& s : train.stages) {
        boundary += s.iterations;
        if (iteration < boundary) {
          stage = &s;
          break;
        }
      }
      const std::set<std::string> enabled(stage->losses.begin(), stage->losses.end());
      // The weights of --config (a resumed network carries its checkpoint's).
      LossConfig weights = run_config.loss;
      if (stage->consistency_dims_grad >= 0) weights.consistency_dims_grad = stage->consistency_dims_grad;
      if (stage->consistency_box_weight >= 0) weights.consistency_box_weight = stage->consistency_box_weight;
      const double learning_rate = stage->learning_rate > 0 ? stage->learning_rate : train.learning_rate;
      for (auto& group : optimizer.param_groups()) {
        auto& adam = static_cast<torch::optim::AdamOptions&>(group.options());
        if (adam.lr() != learning_rate) adam.lr(learning_rate);
      }
      Batch batch = loader.Pop();
      // Each micro-batch's loss enters the step with weight 1 / (all
      // micro-batches of all ranks): the step is the mean over the global batch.
      optimizer.zero_grad();
      std::vector<double> sums(kLossNames.size() + 2, 0.0);  // losses, total, "some gradient"
      std::set<std::string> present;  // the same on every rank: it follows the stage
      for (int a = 0; a < train.micro_batches; ++a) {
        const int64_t m = static_cast<int64_t>(rank) * train.micro_batches + a;
        torch::manual_seed(Mix(train.seed ^ (static_cast<uint64_t>(iteration) << 20)) + static_cast<uint64_t>(m));
        const std::vector<TrainingSample>& samples = batch.micro[a];
        std::vector<ImageTargets> targets;
        for (const TrainingSample& s : samples) targets.push_back(MakeImageTargets(s, device));
        const torch::Tensor images = MakeImageBatch(samples, run_config.preprocess, device);
        const std::map<std::string, torch::Tensor> losses = net->Losses(images, targets, enabled, weights);
        torch::Tensor loss = torch::zeros({}, images.options());
        for (const auto& [name, value] : losses) loss = loss + value;
        if (loss.requires_grad()) {
          (micro_total == 1 ? loss : loss / static_cast<double>(micro_total)).backward();
          sums.back() = 1.0;
        }
        for (size_t n = 0; n < kLossNames.size(); ++n) {
          auto it = losses.find(kLossNames[n]);
          if (it == losses.end()) continue;
          sums[n] += it->second.item<double>() / micro_total;
          present.insert(kLossNames[n]);
        }
        sums[kLossNames.size()] += loss.item<double>() / micro_total;
      }
      if (group) {
        const auto reduce_begin = std::chrono::steady_clock::now();
        group->AllReduceGradients(parameters);
        group->AllReduceSum(&sums);
        summary.allreduce_seconds +=
            std::chrono::duration<double>(std::chrono::steady_clock::now() - reduce_begin).count();
      }
      if (sums.back() > 0.0) {
        if (train.grad_clip_norm > 0) torch::nn::utils::clip_grad_norm_(parameters, train.grad_clip_norm);
        optimizer.step();
      }
      const double total_value = sums[kLossNames.size()];
      if (!std::isfinite(total_value)) {
        throw std::runtime_error("train: the loss became " + std::to_string(total_value) + " at iteration " +
                                 std::to_string(iteration + 1) + " (lower train.learning_rate?)");
      }
      summary.total_losses.push_back(total_value);
      summary.last_losses.clear();
      for (size_t n = 0; n < kLossNames.size(); ++n) {
        if (present.count(kLossNames[n])) summary.last_losses[kLossNames[n]] = sums[n];
      }
      images_since_log += static_cast<int64_t>(micro_total) * train.images_per_batch;
      const int64_t done = iteration + 1;
      summary.iterations = done;
      if (writer && (done % train.log_every == 0 || done == total)) {
        const auto now = std::chrono::steady_clock::now();
        const double window = std::chrono::duration<double>(now - last_log).count();
        const double rate = images_since_log / std::max(1e-9, window);
        const double elapsed = std::chrono::duration<double>(now - begin).count();
        last_log = now;
        images_since_log = 0;
        std::ostringstream row;
        row << done << "," << stage->name << "," << total_value;
        std::vector<double> numeric = {static_cast<double>(done), total_value};
        for (const std::string& name : kLossNames) {
          auto it = summary.last_losses.find(name);
          row << ",";
          if (it != summary.last_losses.end()) row << it->second;
          numeric.push_back(it != summary.last_losses.end() ? it->second : NAN);
        }
        row << "," << rate << "," << elapsed << "\n";
        log << row.str() << std::flush;
        log_rows.push_back(numeric);
        if (!quiet) {
          const double eta = (total - done) * micro_total * train.images_per_batch / std::max(1e-9, rate);
          std::fprintf(stderr, "it %ld/%ld [%s] loss %.4f", static_cast<long>(done), static_cast<long>(total),
                       stage->name.c_str(), total_value);
          for (const auto& [name, value] : summary.last_losses) {
            std::fprintf(stderr, " %s %.3f", name.c_str(), value);
          }
          std::fprintf(stderr, " | %.2f img/s, left %s\n", rate, FormatDuration(eta).c_str());
        }
      }
      const bool last = done == total;
      if (writer && (done % train.checkpoint_every == 0 || last)) {
        net->to(torch::kCPU);
        SaveModelFile(checkpoint, net, done, &optimizer);
        net->to(device);
        PlotLosses(log_rows, (fs::path(options.out_dir) / "loss.png").string());
      }
      if (writer && !options.val_dir.empty() && (done % train.val_every == 0 || last)) {
        // The detector's defaults, so the validation (and the calibration it
        // stores in model.pt) is what keylift detect will see; that includes
        // the test-time flip for a run with train.flip_probability > 0 (on
        // since 2026-12-22: val.csv rows before that date are single-pass),
        // and since 2026-12-23 the lift's geometric score; a checkpoint has
        // no calibration, so that score leaves out the height sigma that
        // model.pt's calibration gives keylift detect.
        DetectorOptions detector_options;
        detector_options.threads = options.threads;
        ValidationResult v;
        try {
          v = Validate(checkpoint, options.val_dir, options.val_split, train.val_frames, detector_options);
        } catch (const std::exception& e) {
          // A bad val frame must not end hours of training: say so, train on.
          std::fprintf(stderr, "keylift train: validation @%ld failed, training goes on: %s\n",
                       static_cast<long>(done), e.what());
          continue;
        }
        if (last) {
          final_calibration = v.calibration;
          calibration_error = v.calibration_error;
        }
        std::ofstream val((fs::path(options.out_dir) / "val.csv").string(), std::ios::app);
        val << done << "," << v.ap2d_moderate_r40 << "," << v.ap3d_moderate_r40_iou05 << ","
            << v.ap3d_moderate_r40_iou07 << "," << v.mean_keypoint_error_px << "\n";
        if (!quiet) {
          std::fprintf(stderr, "val @%ld on %d frames: AP2D(mod, R40, 0.7) %.2f  AP3D(mod, R40) 0.5: %.2f 0.7: %.2f  "
                       "keypoint error %.2f px\n", static_cast<long>(done), v.frames, v.ap2d_moderate_r40,
                       v.ap3d_moderate_r40_iou05, v.ap3d_moderate_r40_iou07, v.mean_keypoint_error_px);
        }
      }
    }
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
  summary.images_per_second = std::max<int64_t>(0, summary.iterations - start) * micro_total *
                              train.images_per_batch / std::max(1e-9, summary.seconds);
  summary.model_path = (fs::path(options.out_dir) / "model.pt").string();
  // Also when --max-iterations stops at the checkpoint itself: the model
  // file of that checkpoint.
  if (writer && summary.iterations == total) {
    // The model file: weights, config, templates and the covariance
    // calibration measured by the last validation, without the optimizer.
    net->to(torch::kCPU);
    SaveModelFile(summary.model_path, net, summary.iterations, nullptr,
                  final_calibration ? &*final_calibration : nullptr);
    if (!quiet) {
      if (final_calibration) {
        std::fprintf(stderr, "model.pt: covariance calibration from %s: dims %.3f,%.3f,%.3f shift %.3f,%.3f\n",
                     final_calibration->source.c_str(), final_calibration->dims_sigmas(0),
                     final_calibration->dims_sigmas(1), final_calibration->dims_sigmas(2),
                     final_calibration->shift_sigmas(0), final_calibration->shift_sigmas(1));
      } else {
        std::fprintf(stderr, "model.pt: no covariance calibration (%s); keylift calibrate measures one\n",
                     options.val_dir.empty() ? "no --val" : calibration_error.c_str());
      }
    }
  }
  return summary;
}

}  // namespace keylift::network
