// The keylift model file (DESIGN §5b): one file holding the format version,
// the network config (JSON), the CAD template table (JSON: name, mean dims,
// keypoints), the weights and, once `keylift calibrate` has measured it, the
// covariance calibration (JSON, network/calibration.h; a file without one
// is still format keylift-model-1), as a torch::serialize archive; a training
// checkpoint is the same file plus the optimizer state and the iteration.
// Written atomically (temporary file + rename). Loading a file of another
// format version, a truncated file or something that is not a model file is
// a std::runtime_error naming the file.
//
// Also: torchvision ResNet weights for the backbone. Export them once with
//   python3 -c "import torch, torchvision; m = torchvision.models.resnet18();
//               m.load_state_dict(torch.load('resnet18.pth'));
//               torch.save(dict(m.state_dict()), 'resnet18_dict.pt')"
// (a plain dict: an OrderedDict state_dict loads as None in libtorch 1.13).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "network/calibration.h"
#include "network/config.h"
#include "network/keylift_net.h"
#include "solver/cad_template.h"

namespace keylift::network {

constexpr const char* kModelFormat = "keylift-model-1";

struct LoadedModel {
  NetworkConfig config;
  std::vector<CadTemplate> templates;
  KeyliftNet net{nullptr};
  int64_t iteration = 0;
  std::optional<CovarianceCalibration> calibration;  // none until keylift calibrate
};

// Writes net (+ the optimizer state and iteration when optimizer is given,
// + the calibration when given).
void SaveModelFile(const std::string& path,
                   KeyliftNet& net,
                   int64_t iteration,
                   torch::optim::Optimizer* optimizer = nullptr,
                   const CovarianceCalibration* calibration = nullptr);

// model_path's network, templates and iteration, with `calibration` in place
// of any it had, written to out_path (atomically; may be model_path itself).
// A checkpoint's optimizer state is not copied: the result is a model file.
void WriteCalibratedModel(const std::string& model_path,
                          const CovarianceCalibration& calibration,
                          const std::string& out_path);

// Reads a model file and builds the network it describes (on the CPU).
LoadedModel LoadModelFile(const std::string& path);

// Restores the optimizer state of a checkpoint written with one; false when
// the file has none.
bool LoadOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer);

// The CAD table as stored in model files.
std::string TemplatesToJson(const std::vector<CadTemplate>& templates);
std::vector<CadTemplate> TemplatesFromJson(const std::string& text, const std::string& path);

// Copies a torchvision ResNet state_dict (torch.save of a plain dict, see the
// file comment) into the backbone's ResNet by name (conv1.weight,
// layer1.0.bn1.running_mean, ...). Throws naming the file and the tensor on a
// shape mismatch; returns the number of tensors copied and fills `missing`
// with the backbone tensors the file lacks (e.g. GroupNorm has no running
// statistics to miss, BatchNorm's num_batches_tracked is skipped).
int LoadTorchvisionWeights(const std::string& path,
                           Resnet resnet,
                           std::vector<std::string>* missing = nullptr);

// Copies every parameter and buffer of `from` into the same-named one of `to`
// (a network that extends from's with new modules) and returns the names of
// to's tensors that got nothing (they keep their initialisation). Throws
// std::runtime_error, naming from_name and the tensor, when one of from's has
// no counterpart of the same shape in `to`.
std::vector<std::string> CopyMatchingTensors(const torch::nn::Module& from, torch::nn::Module* to,
                                             const std::string& from_name);

}  // namespace keylift::network
