#include "network/keras_resnet.h"

#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace keylift::network {
namespace {

constexpr int kBlocks[4] = {3, 4, 6, 3};  // res2..res5

[[noreturn]] void Fail(const TfjsModel& model, const std::string& what) {
  throw std::runtime_error(model.path + ": " + what);
}

torch::Tensor ToTorch(const TfjsTensor& t) {
  return torch::from_blob(const_cast<float*>(t.values.data()), t.shape, torch::kFloat).clone();
}

class Importer {
 public:
  Importer(const TfjsModel& model, const BackboneConfig& config, Resnet resnet)
      : model_(model), config_(config) {
    for (auto& item : resnet->named_parameters()) targets_[item.key()] = item.value();
    for (auto& item : resnet->named_buffers()) targets_[item.key()] = item.value();
  }

  // Keras conv `keras` -> torch conv `conv`; its bias folded into `bn`'s mean.
  void ConvAndNorm(const std::string& keras_conv, const std::string& keras_bn,
                   const std::string& conv, const std::string& bn) {
    CheckEpsilon(keras_bn);
    Copy(keras_conv + "/kernel", ToTorch(model_.Weight(keras_conv + "/kernel")).permute({3, 2, 0, 1}),
         conv + ".weight");
    torch::Tensor mean = ToTorch(model_.Weight(keras_bn + "/moving_mean"));
    if (model_.HasWeight(keras_conv + "/bias")) {
      mean = mean - ToTorch(model_.Weight(keras_conv + "/bias"));
      used_.insert(keras_conv + "/bias");
      ++report_.biases_folded;
    }
    Copy(keras_bn + "/moving_mean", mean, bn + ".running_mean");
    Copy(keras_bn + "/moving_variance", ToTorch(model_.Weight(keras_bn + "/moving_variance")),
         bn + ".running_var");
    Copy(keras_bn + "/gamma", ToTorch(model_.Weight(keras_bn + "/gamma")), bn + ".weight");
    Copy(keras_bn + "/beta", ToTorch(model_.Weight(keras_bn + "/beta")), bn + ".bias");
  }

  KerasImportReport Finish() {
    for (const auto& [name, tensor] : model_.weights) {
      if (!used_.count(name)) report_.unused.push_back(name);
    }
    return report_;
  }

 private:
  void CheckEpsilon(const std::string& keras_bn) {
    const double eps = model_.Layer(keras_bn).epsilon;
    if (std::abs(eps - config_.norm_eps) > 1e-12 * std::max(1.0, eps)) {
      std::ostringstream msg;
      msg << "layer " << keras_bn << " has BatchNorm epsilon " << eps << ", backbone.norm_eps is "
          << config_.norm_eps;
      Fail(model_, msg.str());
    }
  }

  void Copy(const std::string& keras_name, const torch::Tensor& value, const std::string& torch_name) {
    auto it = targets_.find(torch_name);
    if (it == targets_.end()) Fail(model_, "the backbone has no tensor " + torch_name + " for " + keras_name);
    if (it->second.sizes() != value.sizes()) {
      std::ostringstream msg;
      msg << keras_name << " has shape " << value.sizes() << " (as torch), " << torch_name << " needs "
          << it->second.sizes();
      Fail(model_, msg.str());
    }
    torch::NoGradGuard no_grad;
    it->second.copy_(value);
    used_.insert(keras_name);
    ++report_.tensors_copied;
  }

  const TfjsModel& model_;
  const BackboneConfig& config_;
  std::map<std::string, torch::Tensor> targets_;
  std::set<std::string> used_;
  KerasImportReport report_;
};

void CheckConfig(const TfjsModel& model, const BackboneConfig& config) {
  auto need = [&](bool ok, const std::string& what) {
    if (!ok) Fail(model, "Keras' ResNet50 needs " + what);
  };
  need(config.depth == 50, "backbone.depth 50, not " + std::to_string(config.depth));
  need(config.width == 1.0, "backbone.width 1");
  need(config.norm == "frozen_batch", "backbone.norm frozen_batch, not " + config.norm);
  need(config.variant == "msra", "backbone.variant msra (stride on the first 1x1), not " + config.variant);
  // The file's own topology says where its downsampling blocks stride.
  for (int s = 3; s <= config.last_stage; ++s) {
    const std::string branch2a = "res" + std::to_string(s) + "a_branch2a";
    const std::vector<int>& strides = model.Layer(branch2a).strides;
    if (strides != std::vector<int>{2, 2}) {
      Fail(model, branch2a + " does not have stride 2: not the MSRA layout this import maps");
    }
  }
}

}  // namespace

BackboneConfig KerasResnet50Backbone(int last_stage, int freeze_at) {
  BackboneConfig b;
  b.depth = 50;
  b.width = 1.0;
  b.norm = "frozen_batch";
  b.norm_eps = 1e-3;
  b.variant = "msra";
  b.last_stage = last_stage;
  b.freeze_at = freeze_at;
  b.fpn_channels = 64;
  return b;
}

PreprocessConfig KerasResnet50Preprocess() {
  PreprocessConfig p;
  p.channel_order = "bgr";
  p.divisor = 1.0;
  p.mean = {103.939, 116.779, 123.68};
  p.std = {1.0, 1.0, 1.0};
  return p;
}

KerasImportReport ImportKerasResnet50(const TfjsModel& model, const BackboneConfig& config, Resnet resnet) {
  CheckConfig(model, config);
  Importer importer(model, config, resnet);
  importer.ConvAndNorm("conv1", "bn_conv1", "conv1", "bn1");
  for (int s = 2; s <= config.last_stage; ++s) {
    for (int b = 0; b < kBlocks[s - 2]; ++b) {
      const std::string block = std::to_string(s) + static_cast<char>('a' + b);
      const std::string layer = "layer" + std::to_string(s - 1) + "." + std::to_string(b) + ".";
      const char* branches[3] = {"2a", "2b", "2c"};
      for (int k = 0; k < 3; ++k) {
        importer.ConvAndNorm("res" + block + "_branch" + branches[k], "bn" + block + "_branch" + branches[k],
                             layer + "conv" + std::to_string(k + 1), layer + "bn" + std::to_string(k + 1));
      }
      if (b == 0) {
        importer.ConvAndNorm("res" + block + "_branch1", "bn" + block + "_branch1", layer + "downsample.0",
                             layer + "downsample.1");
      }
    }
  }
  return importer.Finish();
}

torch::Tensor KerasImagenetLogits(const TfjsModel& model, const torch::Tensor& c5) {
  TORCH_CHECK(c5.dim() == 4 && c5.size(1) == 2048, "KerasImagenetLogits: need C5 [B, 2048, h, w]");
  const torch::Tensor kernel = ToTorch(model.Weight("fc1000/kernel"));  // [2048, 1000]
  const torch::Tensor bias = ToTorch(model.Weight("fc1000/bias"));      // [1000]
  return torch::addmm(bias, c5.mean({2, 3}), kernel);
}

}  // namespace keylift::network
