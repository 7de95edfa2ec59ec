#include "network/config.h"

#include <cmath>
#include <set>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "util/file_io.h"
#include "util/json_file.h"

namespace keylift::network {
namespace {

using nlohmann::json;

// One list of fields per struct, used for reading and for writing, so the two
// cannot drift apart. visit(key, field) for scalars, strings and vectors.
template <typename V>
void VisitFields(BackboneConfig& c, V&& visit) {
  visit("depth", c.depth);
  visit("width", c.width);
  visit("norm", c.norm);
  visit("norm_groups", c.norm_groups);
  visit("norm_eps", c.norm_eps);
  visit("fpn_channels", c.fpn_channels);
  visit("variant", c.variant);
  visit("freeze_at", c.freeze_at);
  visit("last_stage", c.last_stage);
}
template <typename V>
void VisitFields(PreprocessConfig& c, V&& visit) {
  visit("channel_order", c.channel_order);
  visit("divisor", c.divisor);
  visit("mean", c.mean);
  visit("std", c.std);
}
template <typename V>
void VisitFields(RpnConfig& c, V&& visit) {
  visit("anchor_sizes", c.anchor_sizes);
  visit("aspect_ratios", c.aspect_ratios);
  visit("head_channels", c.head_channels);
  visit("pre_nms_topk_train", c.pre_nms_topk_train);
  visit("post_nms_topk_train", c.post_nms_topk_train);
  visit("pre_nms_topk_test", c.pre_nms_topk_test);
  visit("post_nms_topk_test", c.post_nms_topk_test);
  visit("nms_threshold", c.nms_threshold);
  visit("min_box_size", c.min_box_size);
  visit("batch_size_per_image", c.batch_size_per_image);
  visit("positive_fraction", c.positive_fraction);
  visit("fg_iou", c.fg_iou);
  visit("bg_iou", c.bg_iou);
}
template <typename V>
void VisitFields(RoiConfig& c, V&& visit) {
  visit("batch_size_per_image", c.batch_size_per_image);
  visit("positive_fraction", c.positive_fraction);
  visit("fg_iou", c.fg_iou);
  visit("box_pool", c.box_pool);
  visit("box_fc", c.box_fc);
  visit("head_pool", c.head_pool);
  visit("sampling_ratio", c.sampling_ratio);
  visit("keypoint_convs", c.keypoint_convs);
  visit("keypoint_channels", c.keypoint_channels);
  visit("keypoint_fc", c.keypoint_fc);
  visit("dims_convs", c.dims_convs);
  visit("dims_channels", c.dims_channels);
  visit("dims_fc", c.dims_fc);
  visit("dims_geometry", c.dims_geometry);
  visit("max_head_rois_per_image", c.max_head_rois_per_image);
  visit("score_threshold", c.score_threshold);
  visit("nms_threshold", c.nms_threshold);
  visit("detections_per_image", c.detections_per_image);
}
template <typename V>
void VisitFields(LossConfig& c, V&& visit) {
  visit("rpn_class", c.rpn_class);
  visit("rpn_box", c.rpn_box);
  visit("box_class", c.box_class);
  visit("box_regression", c.box_regression);
  visit("keypoint", c.keypoint);
  visit("keypoint_beta", c.keypoint_beta);
  visit("visibility", c.visibility);
  visit("keypoint_nll", c.keypoint_nll);
  visit("orientation", c.orientation);
  visit("dims", c.dims);
  visit("geo_class", c.geo_class);
  visit("consistency", c.consistency);
  visit("consistency_beta", c.consistency_beta);
  visit("consistency_dims_grad", c.consistency_dims_grad);
  visit("consistency_box_weight", c.consistency_box_weight);
  visit("consistency_lift", c.consistency_lift);
}
template <typename V>
void VisitFields(StageConfig& c, V&& visit) {
  visit("name", c.name);
  visit("iterations", c.iterations);
  visit("losses", c.losses);
  visit("learning_rate", c.learning_rate);
  visit("consistency_dims_grad", c.consistency_dims_grad);
  visit("consistency_box_weight", c.consistency_box_weight);
}
template <typename V>
void VisitFields(PhotometricConfig& c, V&& visit) {
  visit("probability", c.probability);
  visit("brightness", c.brightness);
  visit("contrast", c.contrast);
  visit("saturation", c.saturation);
  visit("blur_probability", c.blur_probability);
  visit("blur_sigma", c.blur_sigma);
  visit("noise_probability", c.noise_probability);
  visit("noise_sigma", c.noise_sigma);
  visit("jpeg_probability", c.jpeg_probability);
  visit("jpeg_quality_min", c.jpeg_quality_min);
}
template <typename V>
void VisitFields(TrainConfig& c, V&& visit) {
  visit("images_per_batch", c.images_per_batch);
  visit("micro_batches", c.micro_batches);
  visit("learning_rate", c.learning_rate);
  visit("weight_decay", c.weight_decay);
  visit("grad_clip_norm", c.grad_clip_norm);
  visit("seed", c.seed);
  visit("stages", c.stages);
  visit("log_every", c.log_every);
  visit("checkpoint_every", c.checkpoint_every);
  visit("val_every", c.val_every);
  visit("val_frames", c.val_frames);
  visit("synth_seed", c.synth_seed);
  visit("flip_probability", c.flip_probability);
  visit("photometric", c.photometric);
}
template <typename V>
void VisitFields(NetworkConfig& c, V&& visit) {
  visit("input_width", c.input_width);
  visit("input_height", c.input_height);
  visit("num_geo_classes", c.num_geo_classes);
  visit("preprocess", c.preprocess);
  visit("backbone", c.backbone);
  visit("rpn", c.rpn);
  visit("roi", c.roi);
  visit("loss", c.loss);
  visit("train", c.train);
}

template <typename T>
struct IsStruct : std::false_type {};
template <> struct IsStruct<BackboneConfig> : std::true_type {};
template <> struct IsStruct<PreprocessConfig> : std::true_type {};
template <> struct IsStruct<RpnConfig> : std::true_type {};
template <> struct IsStruct<RoiConfig> : std::true_type {};
template <> struct IsStruct<LossConfig> : std::true_type {};
template <> struct IsStruct<StageConfig> : std::true_type {};
template <> struct IsStruct<TrainConfig> : std::true_type {};
template <> struct IsStruct<PhotometricConfig> : std::true_type {};
template <> struct IsStruct<NetworkConfig> : std::true_type {};

template <typename T>
json ToJson(T& value);

struct Writer {
  json* out;
  template <typename T>
  void operator()(const char* key, T& value) const {
    (*out)[key] = ToJson(value);
  }
};

template <typename T>
json ToJson(T& value) {
  if constexpr (IsStruct<T>::value) {
    json object = json::object();
    VisitFields(value, Writer{&object});
    return object;
  } else if constexpr (std::is_same_v<T, std::vector<StageConfig>>) {
    json array = json::array();
    for (StageConfig& stage : value) array.push_back(ToJson(stage));
    return array;
  } else {
    return json(value);
  }
}

[[noreturn]] void Fail(const std::string& path, const std::string& key, const std::string& what) {
  throw std::runtime_error(path + ": " + key + ": " + what);
}

template <typename T>
void FromJson(const json& j, const std::string& path, const std::string& key, T* value);

struct Reader {
  const json* in;
  const std::string* path;
  std::string prefix;
  std::set<std::string>* seen;
  template <typename T>
  void operator()(const char* key, T& value) const {
    seen->insert(key);
    auto it = in->find(key);
    if (it == in->end()) return;
    FromJson(*it, *path, prefix + key, &value);
  }
};

template <typename T>
void FromJson(const json& j, const std::string& path, const std::string& key, T* value) {
  if constexpr (IsStruct<T>::value) {
    if (!j.is_object()) Fail(path, key, "expected an object");
    std::set<std::string> seen;
    VisitFields(*value, Reader{&j, &path, key.empty() ? "" : key + ".", &seen});
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (!seen.count(it.key())) {
        Fail(path, (key.empty() ? "" : key + ".") + it.key(), "unknown key");
      }
    }
  } else if constexpr (std::is_same_v<T, std::vector<StageConfig>>) {
    if (!j.is_array()) Fail(path, key, "expected an array of stages");
    value->assign(j.size(), StageConfig());
    for (size_t i = 0; i < j.size(); ++i) {
      FromJson(j[i], path, key + "[" + std::to_string(i) + "]", &(*value)[i]);
    }
  } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
    if (!j.is_array()) Fail(path, key, "expected an array of strings");
    value->clear();
    for (const json& e : j) {
      if (!e.is_string()) Fail(path, key, "expected an array of strings");
      value->push_back(e.get<std::string>());
    }
  } else if constexpr (std::is_same_v<T, std::vector<double>>) {
    if (!j.is_array()) Fail(path, key, "expected an array of numbers");
    value->clear();
    for (const json& e : j) {
      if (!e.is_number()) Fail(path, key, "expected an array of numbers");
      value->push_back(e.get<double>());
    }
  } else if constexpr (std::is_same_v<T, std::string>) {
    if (!j.is_string()) Fail(path, key, "expected a string");
    *value = j.get<std::string>();
  } else if constexpr (std::is_same_v<T, double>) {
    if (!j.is_number()) Fail(path, key, "expected a number, got " + j.dump());
    *value = j.get<double>();
    if (!std::isfinite(*value)) Fail(path, key, "not finite");
  } else if constexpr (std::is_same_v<T, bool>) {
    if (!j.is_boolean()) Fail(path, key, "expected true or false, got " + j.dump());
    *value = j.get<bool>();
  } else if constexpr (std::is_same_v<T, uint64_t>) {
    if (!j.is_number_unsigned()) Fail(path, key, "expected a non-negative integer, got " + j.dump());
    *value = j.get<uint64_t>();
  } else {
    static_assert(std::is_same_v<T, int>);
    if (!j.is_number_integer()) Fail(path, key, "expected an integer, got " + j.dump());
    const int64_t v = j.get<int64_t>();
    if (v < INT32_MIN || v > INT32_MAX) Fail(path, key, "out of range: " + j.dump());
    *value = static_cast<int>(v);
  }
}

void Require(bool ok, const std::string& field, double value, const char* rule) {
  if (!ok) {
    throw std::invalid_argument("network config: " + field + " = " + std::to_string(value) +
                                " (must be " + rule + ")");
  }
}

}  // namespace

int TrainConfig::TotalIterations() const {
  int total = 0;
  for (const StageConfig& stage : stages) total += stage.iterations;
  return total;
}

void NetworkConfig::Check() const {
  Require(input_width >= 32 && input_width <= 8192 && input_width % 32 == 0, "input_width",
          input_width, "a multiple of 32 in [32, 8192]");
  Require(input_height >= 32 && input_height <= 8192 && input_height % 32 == 0, "input_height",
          input_height, "a multiple of 32 in [32, 8192]");
  Require(num_geo_classes >= 1 && num_geo_classes <= 64, "num_geo_classes", num_geo_classes,
          "in [1, 64]");
  const int d = backbone.depth;
  Require(d == 18 || d == 34 || d == 50 || d == 101, "backbone.depth", d, "18, 34, 50 or 101");
  Require(backbone.width >= 0.125 && backbone.width <= 4, "backbone.width", backbone.width,
          "in [0.125, 4]");
  if (backbone.norm != "group" && backbone.norm != "batch" && backbone.norm != "frozen_batch" &&
      backbone.norm != "none") {
    throw std::invalid_argument("network config: backbone.norm = '" + backbone.norm +
                                "' (must be group, batch, frozen_batch or none)");
  }
  Require(backbone.norm_groups >= 1, "backbone.norm_groups", backbone.norm_groups, ">= 1");
  Require(backbone.norm_eps > 0 && backbone.norm_eps < 1, "backbone.norm_eps", backbone.norm_eps,
          "in (0, 1)");
  if (backbone.variant != "torchvision" && backbone.variant != "msra") {
    throw std::invalid_argument("network config: backbone.variant = '" + backbone.variant +
                                "' (must be torchvision or msra)");
  }
  Require(backbone.last_stage == 4 || backbone.last_stage == 5, "backbone.last_stage",
          backbone.last_stage, "4 or 5");
  Require(backbone.freeze_at >= 0 && backbone.freeze_at <= backbone.last_stage, "backbone.freeze_at",
          backbone.freeze_at, "in [0, backbone.last_stage]");
  if (backbone.freeze_at > 0 && backbone.norm == "batch") {
    throw std::invalid_argument(
        "network config: backbone.freeze_at = " + std::to_string(backbone.freeze_at) +
        " with backbone.norm = batch (BatchNorm's statistics would still move in training: use frozen_batch)");
  }
  if (backbone.variant == "msra" && (d == 18 || d == 34)) {
    throw std::invalid_argument("network config: backbone.variant = msra needs a bottleneck ResNet (depth 50 or "
                                "101), not depth " + std::to_string(d));
  }
  if (preprocess.channel_order != "rgb" && preprocess.channel_order != "bgr") {
    throw std::invalid_argument("network config: preprocess.channel_order = '" +
                                preprocess.channel_order + "' (must be rgb or bgr)");
  }
  Require(preprocess.divisor > 0, "preprocess.divisor", preprocess.divisor, "> 0");
  Require(preprocess.mean.size() == 3, "preprocess.mean (count)", preprocess.mean.size(), "3");
  Require(preprocess.std.size() == 3, "preprocess.std (count)", preprocess.std.size(), "3");
  for (double m : preprocess.mean) Require(std::isfinite(m), "preprocess.mean[]", m, "finite");
  for (double s : preprocess.std) Require(std::isfinite(s) && s > 0, "preprocess.std[]", s, "> 0");
  Require(backbone.fpn_channels >= 4, "backbone.fpn_channels", backbone.fpn_channels, ">= 4");
  Require(rpn.anchor_sizes.size() == 5, "rpn.anchor_sizes (count)", rpn.anchor_sizes.size(),
          "5, one per FPN level P2..P6");
  for (double s : rpn.anchor_sizes) Require(s > 0, "rpn.anchor_sizes[]", s, "> 0");
  Require(!rpn.aspect_ratios.empty(), "rpn.aspect_ratios (count)", 0, ">= 1");
  for (double r : rpn.aspect_ratios) Require(r > 0, "rpn.aspect_ratios[]", r, "> 0");
  Require(rpn.head_channels >= 0, "rpn.head_channels", rpn.head_channels, ">= 0");
  Require(rpn.pre_nms_topk_train >= 1, "rpn.pre_nms_topk_train", rpn.pre_nms_topk_train, ">= 1");
  Require(rpn.post_nms_topk_train >= 1, "rpn.post_nms_topk_train", rpn.post_nms_topk_train, ">= 1");
  Require(rpn.pre_nms_topk_test >= 1, "rpn.pre_nms_topk_test", rpn.pre_nms_topk_test, ">= 1");
  Require(rpn.post_nms_topk_test >= 1, "rpn.post_nms_topk_test", rpn.post_nms_topk_test, ">= 1");
  Require(rpn.nms_threshold > 0 && rpn.nms_threshold <= 1, "rpn.nms_threshold",
          rpn.nms_threshold, "in (0, 1]");
  Require(rpn.batch_size_per_image >= 2, "rpn.batch_size_per_image", rpn.batch_size_per_image, ">= 2");
  Require(rpn.positive_fraction > 0 && rpn.positive_fraction <= 1, "rpn.positive_fraction",
          rpn.positive_fraction, "in (0, 1]");
  Require(rpn.bg_iou >= 0 && rpn.bg_iou <= rpn.fg_iou && rpn.fg_iou <= 1, "rpn.fg_iou/bg_iou",
          rpn.fg_iou, "0 <= bg_iou <= fg_iou <= 1");
  Require(roi.batch_size_per_image >= 2, "roi.batch_size_per_image", roi.batch_size_per_image, ">= 2");
  Require(roi.positive_fraction > 0 && roi.positive_fraction <= 1, "roi.positive_fraction",
          roi.positive_fraction, "in (0, 1]");
  Require(roi.fg_iou > 0 && roi.fg_iou <= 1, "roi.fg_iou", roi.fg_iou, "in (0, 1]");
  Require(roi.box_pool >= 1 && roi.box_pool <= 32, "roi.box_pool", roi.box_pool, "in [1, 32]");
  Require(roi.head_pool >= 2 && roi.head_pool <= 64 && roi.head_pool % 2 == 0, "roi.head_pool",
          roi.head_pool, "even, in [2, 64]");
  Require(roi.sampling_ratio >= 1 && roi.sampling_ratio <= 8, "roi.sampling_ratio",
          roi.sampling_ratio, "in [1, 8]");
  Require(roi.box_fc >= 1, "roi.box_fc", roi.box_fc, ">= 1");
  Require(roi.keypoint_convs >= 0, "roi.keypoint_convs", roi.keypoint_convs, ">= 0");
  Require(roi.keypoint_channels >= 1, "roi.keypoint_channels", roi.keypoint_channels, ">= 1");
  Require(roi.keypoint_fc >= 1, "roi.keypoint_fc", roi.keypoint_fc, ">= 1");
  Require(roi.dims_convs >= 0, "roi.dims_convs", roi.dims_convs, ">= 0");
  Require(roi.dims_channels >= 1, "roi.dims_channels", roi.dims_channels, ">= 1");
  Require(roi.dims_fc >= 1, "roi.dims_fc", roi.dims_fc, ">= 1");
  Require(roi.max_head_rois_per_image >= 1, "roi.max_head_rois_per_image",
          roi.max_head_rois_per_image, ">= 1");
  Require(roi.score_threshold >= 0 && roi.score_threshold < 1, "roi.score_threshold",
          roi.score_threshold, "in [0, 1)");
  Require(roi.nms_threshold > 0 && roi.nms_threshold <= 1, "roi.nms_threshold",
          roi.nms_threshold, "in (0, 1]");
  Require(roi.detections_per_image >= 1, "roi.detections_per_image", roi.detections_per_image, ">= 1");
  const double weights[] = {loss.rpn_class, loss.rpn_box,     loss.box_class, loss.box_regression,
                            loss.keypoint,  loss.visibility,  loss.keypoint_nll,
                            loss.orientation, loss.dims,      loss.geo_class, loss.consistency};
  for (double w : weights) Require(w >= 0 && std::isfinite(w), "loss.<weight>", w, ">= 0");
  Require(loss.keypoint_beta > 0, "loss.keypoint_beta", loss.keypoint_beta, "> 0");
  Require(loss.consistency_beta > 0, "loss.consistency_beta", loss.consistency_beta, "> 0");
  Require(loss.consistency_dims_grad >= 0 && loss.consistency_dims_grad <= 1, "loss.consistency_dims_grad",
          loss.consistency_dims_grad, "in [0, 1]");
  Require(loss.consistency_box_weight >= 0 && loss.consistency_box_weight <= 1, "loss.consistency_box_weight",
          loss.consistency_box_weight, "in [0, 1]");
  if (loss.consistency_lift != "pair" && loss.consistency_lift != "fit") {
    throw std::invalid_argument("network config: loss.consistency_lift = '" + loss.consistency_lift +
                                "' (pair or fit)");
  }
  Require(train.images_per_batch >= 1, "train.images_per_batch", train.images_per_batch, ">= 1");
  Require(train.micro_batches >= 1 && train.micro_batches <= 1024, "train.micro_batches", train.micro_batches,
          "in [1, 1024]");
  Require(train.learning_rate > 0, "train.learning_rate", train.learning_rate, "> 0");
  Require(train.weight_decay >= 0, "train.weight_decay", train.weight_decay, ">= 0");
  Require(train.grad_clip_norm >= 0, "train.grad_clip_norm", train.grad_clip_norm, ">= 0");
  Require(!train.stages.empty(), "train.stages (count)", 0, ">= 1");
  static const std::set<std::string> kLosses = {"rpn",         "box",  "keypoint",
                                                "orientation", "dims", "consistency"};
  for (const StageConfig& stage : train.stages) {
    Require(stage.iterations >= 0, "train.stages[" + stage.name + "].iterations",
            stage.iterations, ">= 0");
    Require(stage.learning_rate >= 0 && std::isfinite(stage.learning_rate),
            "train.stages[" + stage.name + "].learning_rate", stage.learning_rate, ">= 0 (0: train.learning_rate)");
    Require(stage.consistency_dims_grad == -1.0 ||
                (stage.consistency_dims_grad >= 0 && stage.consistency_dims_grad <= 1),
            "train.stages[" + stage.name + "].consistency_dims_grad", stage.consistency_dims_grad,
            "in [0, 1] (-1: loss.consistency_dims_grad)");
    Require(stage.consistency_box_weight == -1.0 ||
                (stage.consistency_box_weight >= 0 && stage.consistency_box_weight <= 1),
            "train.stages[" + stage.name + "].consistency_box_weight", stage.consistency_box_weight,
            "in [0, 1] (-1: loss.consistency_box_weight)");
    for (const std::string& l : stage.losses) {
      if (!kLosses.count(l)) {
        throw std::invalid_argument("network config: train.stages[" + stage.name +
                                    "].losses: unknown loss '" + l +
                                    "' (rpn, box, keypoint, orientation, dims, consistency)");
      }
    }
  }
  Require(train.log_every >= 1, "train.log_every", train.log_every, ">= 1");
  Require(train.checkpoint_every >= 1, "train.checkpoint_every", train.checkpoint_every, ">= 1");
  Require(train.val_every >= 1, "train.val_every", train.val_every, ">= 1");
  Require(train.val_frames >= 0, "train.val_frames", train.val_frames, ">= 0");
  Require(train.flip_probability >= 0 && train.flip_probability <= 1, "train.flip_probability",
          train.flip_probability, "in [0, 1]");
  const PhotometricConfig& ph = train.photometric;
  for (const auto& [name, p] : {std::pair<const char*, double>{"probability", ph.probability},
                                {"blur_probability", ph.blur_probability},
                                {"noise_probability", ph.noise_probability},
                                {"jpeg_probability", ph.jpeg_probability}}) {
    Require(p >= 0 && p <= 1, std::string("train.photometric.") + name, p, "in [0, 1]");
  }
  Require(ph.brightness >= 0 && ph.brightness <= 128, "train.photometric.brightness", ph.brightness,
          "in [0, 128]");
  Require(ph.contrast >= 0 && ph.contrast < 1, "train.photometric.contrast", ph.contrast, "in [0, 1)");
  Require(ph.saturation >= 0 && ph.saturation <= 1, "train.photometric.saturation", ph.saturation,
          "in [0, 1]");
  Require(ph.blur_sigma >= 0.3 && ph.blur_sigma <= 10, "train.photometric.blur_sigma", ph.blur_sigma,
          "in [0.3, 10]");
  Require(ph.noise_sigma >= 0 && ph.noise_sigma <= 64, "train.photometric.noise_sigma", ph.noise_sigma,
          "in [0, 64]");
  Require(ph.jpeg_quality_min >= 1 && ph.jpeg_quality_min <= 95, "train.photometric.jpeg_quality_min",
          ph.jpeg_quality_min, "in [1, 95]");
}

NetworkConfig ParseConfigJson(const std::string& text, const std::string& path) {
  // Depth-limited: a value nested thousands deep is an error, not a stack overflow.
  const json document = util::ParseJsonText(text, path);
  NetworkConfig config;
  FromJson(document, path, "", &config);
  try {
    config.Check();
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  return config;
}

NetworkConfig ReadConfigFile(const std::string& path) {
  return ParseConfigJson(util::ReadWholeFile(path), path);
}

std::string ConfigToJson(const NetworkConfig& config) {
  NetworkConfig copy = config;
  return ToJson(copy).dump(2) + "\n";
}

void WriteConfigFile(const std::string& path, const NetworkConfig& config) {
  util::WriteFileAtomically(path, ConfigToJson(config));
}

}  // namespace keylift::network
