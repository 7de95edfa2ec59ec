#include "network/tfjs_weights.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "util/json_file.h"

namespace keylift::network {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

[[noreturn]] void Fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what);
}

bool LittleEndianHost() {
  const uint32_t one = 1;
  unsigned char first = 0;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

// The string at config[key], or "" when absent; an error naming the file
// when it is there and not a string.
std::string StringOr(const json& object, const char* key, const std::string& path) {
  if (!object.is_object() || !object.contains(key)) return "";
  if (!object[key].is_string()) Fail(path, std::string(key) + " is not a string: " + util::JsonExcerpt(object[key]));
  return object[key].get<std::string>();
}

std::vector<int> IntList(const json& config, const char* key) {
  std::vector<int> out;
  if (!config.contains(key) || !config[key].is_array()) return out;
  for (const json& v : config[key]) {
    if (v.is_number_integer()) out.push_back(v.get<int>());
  }
  return out;
}

TfjsLayer ParseLayer(const json& layer, const std::string& path) {
  if (!layer.is_object() || !layer.contains("config") || !layer["config"].is_object()) {
    Fail(path, "a layer without a config object: " + util::JsonExcerpt(layer));
  }
  const json& config = layer["config"];
  TfjsLayer out;
  out.name = StringOr(config, "name", path);
  if (out.name.empty()) out.name = StringOr(layer, "name", path);
  out.class_name = StringOr(layer, "class_name", path);
  out.strides = IntList(config, "strides");
  out.kernel_size = IntList(config, "kernel_size");
  // ZeroPadding2D's padding is a list of pairs; only Conv2D's and pooling's is kept.
  if (config.contains("padding") && config["padding"].is_string()) out.padding = config["padding"];
  if (config.contains("use_bias") && config["use_bias"].is_boolean()) out.use_bias = config["use_bias"];
  if (config.contains("epsilon")) {
    if (!config["epsilon"].is_number()) Fail(path, "layer " + out.name + ": epsilon is not a number");
    out.epsilon = config["epsilon"].get<double>();
  }
  return out;
}

std::vector<TfjsLayer> ParseLayers(const json& root, const std::string& path) {
  const json* layers = nullptr;
  if (root.contains("modelTopology") && root["modelTopology"].is_object()) {
    const json& topology = root["modelTopology"];
    const json& model = topology.contains("model_config") ? topology["model_config"] : topology;
    if (model.is_object() && model.contains("config") && model["config"].is_object() &&
        model["config"].contains("layers")) {
      layers = &model["config"]["layers"];
    }
  }
  if (layers == nullptr || !layers->is_array()) Fail(path, "no modelTopology.model_config.config.layers array");
  std::vector<TfjsLayer> out;
  for (const json& layer : *layers) out.push_back(ParseLayer(layer, path));
  return out;
}

struct ManifestEntry {
  std::string name;
  std::vector<int64_t> shape;
  int64_t count = 1;
};

ManifestEntry ParseEntry(const json& w, const std::string& path) {
  if (!w.is_object() || !w.contains("name") || !w["name"].is_string()) {
    Fail(path, "a weights entry without a name: " + util::JsonExcerpt(w));
  }
  ManifestEntry e;
  e.name = w["name"];
  std::string dtype = StringOr(w, "dtype", path);
  if (dtype.empty()) dtype = "float32";
  if (dtype != "float32") Fail(path, e.name + ": dtype " + dtype + " (only float32 is read)");
  if (w.contains("quantization")) Fail(path, e.name + ": quantised weights are not supported");
  if (!w.contains("shape") || !w["shape"].is_array()) Fail(path, e.name + ": no shape array");
  for (const json& d : w["shape"]) {
    if (!d.is_number_integer() || d.get<int64_t>() < 0) {
      Fail(path, e.name + ": bad shape " + util::JsonExcerpt(w["shape"]));
    }
    const int64_t size = d.get<int64_t>();
    if (size > 0 && e.count > std::numeric_limits<int32_t>::max() / size) {
      Fail(path, e.name + ": shape " + util::JsonExcerpt(w["shape"]) + " is too large");
    }
    e.shape.push_back(size);
    e.count *= size;
  }
  return e;
}

std::vector<char> ReadShards(const json& group, const fs::path& dir, const std::string& path) {
  if (!group.contains("paths") || !group["paths"].is_array()) Fail(path, "a manifest group without paths");
  std::vector<char> bytes;
  for (const json& p : group["paths"]) {
    if (!p.is_string()) Fail(path, "a shard path that is not a string: " + util::JsonExcerpt(p));
    const std::string name = p;
    if (name.empty() || name.find('/') != std::string::npos || name.find('\\') != std::string::npos ||
        name == "." || name == "..") {
      Fail(path, "shard name '" + name + "' must be a file name beside model.json");
    }
    const fs::path shard = dir / name;
    std::error_code ec;
    if (!fs::is_regular_file(shard, ec)) Fail(shard.string(), "missing shard (named in " + path + ")");
    std::ifstream in(shard, std::ios::binary);
    if (!in) Fail(shard.string(), "cannot open the shard (named in " + path + ")");
    const std::vector<char> data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (in.bad()) Fail(shard.string(), "read error");
    bytes.insert(bytes.end(), data.begin(), data.end());
  }
  return bytes;
}

}  // namespace

const TfjsTensor& TfjsModel::Weight(const std::string& name) const {
  auto it = weights.find(name);
  if (it == weights.end()) throw std::runtime_error(path + ": no weight named " + name);
  return it->second;
}

const TfjsLayer& TfjsModel::Layer(const std::string& name) const {
  for (const TfjsLayer& l : layers) {
    if (l.name == name) return l;
  }
  throw std::runtime_error(path + ": no layer named " + name);
}

TfjsModel ReadTfjsModel(const std::string& model_json_path) {
  if (!LittleEndianHost()) Fail(model_json_path, "TF.js shards are little-endian; this host is not");
  const json root = util::ReadJsonFile(model_json_path, "TensorFlow.js model.json");
  if (!root.is_object()) Fail(model_json_path, "not a JSON object");
  const std::string format = StringOr(root, "format", model_json_path);
  if (format != "layers-model") {
    Fail(model_json_path, "format '" + format + "' (expected layers-model, a Keras model)");
  }
  TfjsModel model;
  model.path = model_json_path;
  model.layers = ParseLayers(root, model_json_path);
  if (!root.contains("weightsManifest") || !root["weightsManifest"].is_array()) {
    Fail(model_json_path, "no weightsManifest array");
  }
  const fs::path dir = fs::path(model_json_path).parent_path();
  for (const json& group : root["weightsManifest"]) {
    if (!group.is_object() || !group.contains("weights") || !group["weights"].is_array()) {
      Fail(model_json_path, "a manifest group without a weights array");
    }
    std::vector<ManifestEntry> entries;
    int64_t total = 0;
    for (const json& w : group["weights"]) {
      entries.push_back(ParseEntry(w, model_json_path));
      total += entries.back().count;
    }
    const std::vector<char> bytes = ReadShards(group, dir, model_json_path);
    if (static_cast<int64_t>(bytes.size()) != total * 4) {
      Fail(model_json_path, "the shards hold " + std::to_string(bytes.size()) + " bytes, the manifest " +
                                std::to_string(total * 4) + " (" + std::to_string(total) + " float32)");
    }
    size_t offset = 0;
    for (const ManifestEntry& e : entries) {
      if (model.weights.count(e.name)) Fail(model_json_path, "weight " + e.name + " appears twice");
      TfjsTensor t;
      t.shape = e.shape;
      t.values.resize(static_cast<size_t>(e.count));
      std::memcpy(t.values.data(), bytes.data() + offset, static_cast<size_t>(e.count) * 4);
      offset += static_cast<size_t>(e.count) * 4;
      for (size_t i = 0; i < t.values.size(); ++i) {
        if (!std::isfinite(t.values[i])) {
          Fail(model_json_path, e.name + "[" + std::to_string(i) + "] is not finite");
        }
      }
      model.weights.emplace(e.name, std::move(t));
    }
  }
  return model;
}

}  // namespace keylift::network
