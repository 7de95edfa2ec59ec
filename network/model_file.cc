#include "network/model_file.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unistd.h>
#include <vector>

#include <nlohmann/json.hpp>
#include <unzip.h>

#include "util/json_file.h"

namespace keylift::network {
namespace {

// Runs a libtorch call on the model file at `path`. Whatever it throws
// becomes a std::runtime_error naming the file: c10::Error, but also the
// std::out_of_range that libtorch 1.13's unpickler throws on some malformed
// files (found by fuzz/fuzz_model_file; tests/data/model/).
template <typename Call>
auto FromTorch(const std::string& path, const std::string& what, Call&& call) -> decltype(call()) {
  try {
    return call();
  } catch (const c10::Error& e) {
    const std::string message = e.what_without_backtrace();
    throw std::runtime_error(path + ": " + what + " (" + message.substr(0, message.find('\n')) + ")");
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": " + what + " (" + e.what() + ")");
  }
}

// Reads every entry of the zip archive at `path` through minizip, which checks
// each one's CRC-32 once it is read to the end. libtorch 1.13 checks none, and
// some corrupted files make its unpickler or TorchScript type parser crash
// (SIGSEGV, found by fuzz/fuzz_model_file) rather than throw. A corrupted or
// truncated file is refused here, naming the entry. A file crafted to pass the
// CRCs can still reach those parsers: load only model files you trust, as with
// any PyTorch file.
void CheckArchiveIntegrity(const std::string& path) {
  unzFile zip = unzOpen64(path.c_str());
  if (zip == nullptr) {
    throw std::runtime_error(path + ": not a readable model file (not a zip archive, or truncated)");
  }
  std::vector<char> buffer(1 << 16);
  std::string problem;
  int entries = 0;
  for (int status = unzGoToFirstFile(zip); status == UNZ_OK && problem.empty(); status = unzGoToNextFile(zip)) {
    char name[512] = {0};
    unz_file_info64 info;
    if (unzGetCurrentFileInfo64(zip, &info, name, sizeof(name) - 1, nullptr, 0, nullptr, 0) != UNZ_OK ||
        unzOpenCurrentFile(zip) != UNZ_OK) {
      problem = "unreadable zip entry " + std::to_string(entries);
      break;
    }
    int read = 0;
    while ((read = unzReadCurrentFile(zip, buffer.data(), static_cast<unsigned>(buffer.size()))) > 0) {
    }
    const int closed = unzCloseCurrentFile(zip);
    if (read < 0 || closed != UNZ_OK) {
      problem = std::string("entry '") + name + "' is corrupt (" + (closed == UNZ_CRCERROR ? "CRC mismatch" : "bad data") + ")";
    }
    ++entries;
  }
  unzClose(zip);
  if (problem.empty() && entries == 0) problem = "an empty zip archive";
  if (!problem.empty()) throw std::runtime_error(path + ": not a readable model file: " + problem);
}

std::string ArchiveString(torch::serialize::InputArchive& archive, const std::string& key,
                          const std::string& path) {
  c10::IValue value;
  const bool found = FromTorch(path, "not a readable model file", [&] { return archive.try_read(key, value); });
  if (!found || !value.isString()) {
    throw std::runtime_error(path + ": not a keylift model file (no '" + key + "' entry)");
  }
  return value.toStringRef();
}

}  // namespace

std::string TemplatesToJson(const std::vector<CadTemplate>& templates) {
  nlohmann::json list = nlohmann::json::array();
  for (const CadTemplate& t : templates) {
    nlohmann::json keypoints = nlohmann::json::array();
    for (const Eigen::Vector3d& k : t.keypoints) keypoints.push_back({k.x(), k.y(), k.z()});
    list.push_back({{"name", t.name},
                    {"mean_dims_hwl", {t.mean_dims.h, t.mean_dims.w, t.mean_dims.l}},
                    {"keypoints", keypoints}});
  }
  return list.dump();
}

std::vector<CadTemplate> TemplatesFromJson(const std::string& text, const std::string& path) {
  std::vector<CadTemplate> templates;
  try {
    const nlohmann::json list = util::ParseJsonText(text, path);
    for (const nlohmann::json& entry : list) {
      CadTemplate t;
      t.name = entry.at("name").get<std::string>();
      const auto& dims = entry.at("mean_dims_hwl");
      t.mean_dims = Dimensions{dims.at(0).get<double>(), dims.at(1).get<double>(), dims.at(2).get<double>()};
      const auto& keypoints = entry.at("keypoints");
      if (keypoints.size() != kNumKeypoints) throw std::runtime_error("template needs 14 keypoints");
      for (int i = 0; i < kNumKeypoints; ++i) {
        t.keypoints[i] = Eigen::Vector3d(keypoints[i].at(0).get<double>(), keypoints[i].at(1).get<double>(),
                                         keypoints[i].at(2).get<double>());
      }
      t.Check();
      templates.push_back(t);
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(path + ": bad template table: " + e.what());
  }
  return templates;
}

void SaveModelFile(const std::string& path,
                   KeyliftNet& net,
                   int64_t iteration,
                   torch::optim::Optimizer* optimizer,
                   const CovarianceCalibration* calibration) {
  torch::serialize::OutputArchive archive;
  archive.write("format", c10::IValue(std::string(kModelFormat)));
  archive.write("config", c10::IValue(ConfigToJson(net->config())));
  archive.write("templates", c10::IValue(TemplatesToJson(net->templates())));
  archive.write("iteration", c10::IValue(iteration));
  if (calibration != nullptr) {
    calibration->Check();
    archive.write("calibration", c10::IValue(CalibrationToJson(*calibration)));
  }
  torch::serialize::OutputArchive weights;
  net->save(weights);
  archive.write("model", weights);
  if (optimizer != nullptr) {
    torch::serialize::OutputArchive state;
    optimizer->save(state);
    archive.write("optimizer", state);
  }
  const std::string temporary = path + ".tmp." + std::to_string(::getpid());
  try {
    archive.save_to(temporary);
  } catch (const c10::Error& e) {
    std::remove(temporary.c_str());
    throw std::runtime_error(path + ": cannot write the model file: " + e.what_without_backtrace());
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) {
    std::remove(temporary.c_str());
    throw std::runtime_error(path + ": cannot rename the temporary model file: " + error.message());
  }
}

LoadedModel LoadModelFile(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) {
    throw std::runtime_error(path + ": model file does not exist");
  }
  CheckArchiveIntegrity(path);
  torch::serialize::InputArchive archive;
  FromTorch(path, "not a readable model file (truncated or not a keylift model)",
            [&] { archive.load_from(path); });
  const std::string format = ArchiveString(archive, "format", path);
  if (format != kModelFormat) {
    throw std::runtime_error(path + ": model format '" + format + "', this keylift reads '" +
                             kModelFormat + "'");
  }
  LoadedModel model;
  model.config = ParseConfigJson(ArchiveString(archive, "config", path), path + " (config)");
  model.templates = TemplatesFromJson(ArchiveString(archive, "templates", path), path);
  c10::IValue iteration;
  if (FromTorch(path, "bad iteration entry", [&] { return archive.try_read("iteration", iteration); }) &&
      iteration.isInt()) {
    model.iteration = iteration.toInt();
  }
  c10::IValue calibration;
  if (FromTorch(path, "bad calibration entry", [&] { return archive.try_read("calibration", calibration); })) {
    if (!calibration.isString()) throw std::runtime_error(path + ": the calibration entry is not a string");
    model.calibration = CalibrationFromJson(calibration.toStringRef(), path);
  }
  model.net = FromTorch(path, "its config builds no network",
                        [&] { return KeyliftNet(model.config, model.templates); });
  torch::serialize::InputArchive weights;
  if (!FromTorch(path, "bad weights entry", [&] { return archive.try_read("model", weights); })) {
    throw std::runtime_error(path + ": no weights");
  }
  FromTorch(path, "weights do not match the config", [&] { model.net->load(weights); });
  return model;
}

std::vector<std::string> CopyMatchingTensors(const torch::nn::Module& from, torch::nn::Module* to,
                                             const std::string& from_name) {
  torch::NoGradGuard no_grad;
  const auto source = from.named_parameters(true), source_buffers = from.named_buffers(true);
  auto target = to->named_parameters(true), target_buffers = to->named_buffers(true);
  std::set<std::string> copied;
  auto copy = [&](const torch::OrderedDict<std::string, torch::Tensor>& in,
                  torch::OrderedDict<std::string, torch::Tensor>& out) {
    for (const auto& item : in) {
      torch::Tensor* destination = out.find(item.key());
      if (destination == nullptr || !destination->sizes().equals(item.value().sizes())) {
        throw std::runtime_error(from_name + ": tensor '" + item.key() + "' " +
                                 (destination == nullptr ? std::string("is not in the new network")
                                                         : "has another shape in the new network") +
                                 " (the new network must hold every tensor of the old one)");
      }
      destination->copy_(item.value());
      copied.insert(item.key());
    }
  };
  copy(source, target);
  copy(source_buffers, target_buffers);
  std::vector<std::string> added;
  for (const auto& item : target) {
    if (!copied.count(item.key())) added.push_back(item.key());
  }
  for (const auto& item : target_buffers) {
    if (!copied.count(item.key())) added.push_back(item.key());
  }
  return added;
}

void WriteCalibratedModel(const std::string& model_path,
                          const CovarianceCalibration& calibration,
                          const std::string& out_path) {
  LoadedModel model = LoadModelFile(model_path);
  SaveModelFile(out_path, model.net, model.iteration, nullptr, &calibration);
}

bool LoadOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer) {
  CheckArchiveIntegrity(path);
  torch::serialize::InputArchive archive;
  FromTorch(path, "not a readable checkpoint", [&] { archive.load_from(path); });
  torch::serialize::InputArchive state;
  if (!FromTorch(path, "bad optimizer entry", [&] { return archive.try_read("optimizer", state); })) return false;
  FromTorch(path, "optimizer state does not match the network", [&] { optimizer->load(state); });
  return true;
}

int LoadTorchvisionWeights(const std::string& path, Resnet resnet, std::vector<std::string>* missing) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open the torchvision weights");
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  c10::IValue value;
  try {
    value = torch::pickle_load(bytes);
  } catch (const c10::Error& e) {
    throw std::runtime_error(path + ": not a torch.save file: " + e.what_without_backtrace());
  }
  if (!value.isGenericDict()) {
    throw std::runtime_error(path + ": expected torch.save(dict(model.state_dict())), got " +
                             value.tagKind() + " (an OrderedDict loads as None: wrap it in dict())");
  }
  std::map<std::string, torch::Tensor> tensors;
  for (const auto& item : value.toGenericDict()) {
    if (item.key().isString() && item.value().isTensor()) {
      tensors[item.key().toStringRef()] = item.value().toTensor();
    }
  }
  int copied = 0;
  torch::NoGradGuard no_grad;
  auto copy = [&](const std::string& name, torch::Tensor& target) {
    if (name.find("num_batches_tracked") != std::string::npos) return;
    auto it = tensors.find(name);
    if (it == tensors.end()) {
      if (missing) missing->push_back(name);
      return;
    }
    if (it->second.sizes() != target.sizes()) {
      std::ostringstream msg;
      msg << path << ": " << name << " has shape " << it->second.sizes() << ", the backbone needs "
          << target.sizes() << " (width 1.0 and the same depth as the file)";
      throw std::runtime_error(msg.str());
    }
    target.copy_(it->second.to(target.dtype()));
    ++copied;
  };
  for (auto& item : resnet->named_parameters()) copy(item.key(), item.value());
  for (auto& item : resnet->named_buffers()) copy(item.key(), item.value());
  return copied;
}

}  // namespace keylift::network
