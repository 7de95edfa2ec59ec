// LoadTorchvisionWeights (network/model_file.h) against torchvision itself:
// a torchvision ResNet-18 written by Python and our Resnet loaded from its
// state_dict must compute the same C2..C5. Needs /usr/bin/python3 with
// torchvision (Debian's python3-torchvision); skipped without it. The error
// paths need no Python.
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "network/backbone.h"
#include "network/config.h"
#include "network/model_file.h"

namespace keylift::network {
namespace {

// Builds resnet18 with seed 0, randomises every BatchNorm's affine parameters
// and running statistics (fresh ones are the identity, which would hide a
// buffer that did not load), evaluates layer1..layer4 on a seed-1 input and
// saves both the state_dict (as a plain dict) and the features.
constexpr const char* kScript = R"(import sys
import torch
import torchvision

out = sys.argv[1]
torch.manual_seed(0)
m = torchvision.models.resnet18()
with torch.no_grad():
    for module in m.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.weight.uniform_(0.5, 1.5)
            module.bias.uniform_(-0.2, 0.2)
            module.running_mean.uniform_(-0.3, 0.3)
            module.running_var.uniform_(0.5, 2.0)
m.eval()
torch.save(dict(m.state_dict()), out + '/resnet18_dict.pt')
torch.manual_seed(1)
x = torch.randn(1, 3, 64, 96)
features = {'input': x}
with torch.no_grad():
    y = m.maxpool(m.relu(m.bn1(m.conv1(x))))
    for name in ['layer1', 'layer2', 'layer3', 'layer4']:
        y = getattr(m, name)(y)
        features[name] = y.contiguous()
torch.save(features, out + '/features.pt')
)";

bool HaveTorchvision() {
  return std::system(
             "/usr/bin/python3 -c 'import torchvision' > /dev/null 2>&1") == 0;
}

std::vector<char> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>((std::istreambuf_iterator<char>(in)),
                           std::istreambuf_iterator<char>());
}

std::map<std::string, torch::Tensor> LoadTensorDict(const std::string& path) {
  const c10::IValue value = torch::pickle_load(ReadBytes(path));
  EXPECT_TRUE(value.isGenericDict()) << path;
  std::map<std::string, torch::Tensor> tensors;
  if (!value.isGenericDict()) return tensors;
  for (const auto& item : value.toGenericDict()) {
    tensors[item.key().toStringRef()] = item.value().toTensor();
  }
  return tensors;
}

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = (std::filesystem::temp_directory_path() /
             ("keylift_torchvision_" + std::to_string(::getpid()) + "_" +
              info->name()))
                .string();
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string Path(const std::string& name) const { return path_ + "/" + name; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

BackboneConfig TorchvisionResnet18() {
  BackboneConfig config;
  config.depth = 18;
  config.width = 1.0;
  config.norm = "batch";
  return config;
}

TEST(LoadTorchvisionWeights, SameFeaturesAsTorchvision) {
  if (!HaveTorchvision())
    GTEST_SKIP() << "/usr/bin/python3 cannot import torchvision";
  TempDir dir;
  { std::ofstream(dir.Path("export.py")) << kScript; }
  const std::string command = "/usr/bin/python3 " + dir.Path("export.py") +
                              " " + dir.path() + " > " + dir.Path("log.txt") +
                              " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0)
      << "python failed:\n"
      << std::string([&] {
           const std::vector<char> log = ReadBytes(dir.Path("log.txt"));
           return std::string(log.begin(), log.end());
         }());
  const std::map<std::string, torch::Tensor> state =
      LoadTensorDict(dir.Path("resnet18_dict.pt"));
  int expected_copies = 0;
  for (const auto& [name, tensor] : state) {
    if (name.rfind("fc.", 0) != 0 &&
        name.find("num_batches_tracked") == std::string::npos) {
      ++expected_copies;
    }
  }
  // conv1 + bn1 (4) + 8 blocks x (2 convs + 2 x 4 bn) + 3 downsamples x (conv +
  // 4 bn).
  ASSERT_EQ(expected_copies, 100);

  torch::manual_seed(5);
  Resnet resnet(TorchvisionResnet18());
  std::vector<std::string> missing;
  const int copied =
      LoadTorchvisionWeights(dir.Path("resnet18_dict.pt"), resnet, &missing);
  EXPECT_EQ(copied, expected_copies);
  EXPECT_TRUE(missing.empty())
      << missing.size() << " missing, first " << missing.front();
  resnet->eval();

  const std::map<std::string, torch::Tensor> features =
      LoadTensorDict(dir.Path("features.pt"));
  ASSERT_EQ(features.count("input"), 1u);
  torch::NoGradGuard no_grad;
  const std::vector<torch::Tensor> ours = resnet->forward(features.at("input"));
  ASSERT_EQ(ours.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    const torch::Tensor& theirs = features.at("layer" + std::to_string(i + 1));
    ASSERT_EQ(ours[i].sizes(), theirs.sizes()) << "C" << i + 2;
    const double scale = std::max(1.0, theirs.abs().max().item<double>());
    EXPECT_LT((ours[i] - theirs).abs().max().item<double>(), 1e-4 * scale)
        << "C" << i + 2 << " (largest value " << scale << ")";
    EXPECT_GT(theirs.abs().max().item<double>(), 1e-2)
        << "C" << i + 2 << " is all zero";
  }
  // Without the weights the features differ: the comparison is not vacuous.
  Resnet fresh(TorchvisionResnet18());
  fresh->eval();
  EXPECT_GT((fresh->forward(features.at("input"))[3] - features.at("layer4"))
                .abs()
                .max()
                .item<double>(),
            1e-2);
}

std::string PickleFile(const TempDir& dir,
                       const std::string& name,
                       const c10::IValue& value) {
  const std::vector<char> bytes = torch::pickle_save(value);
  std::ofstream(dir.Path(name), std::ios::binary)
      .write(bytes.data(), bytes.size());
  return dir.Path(name);
}

// Runs LoadTorchvisionWeights, expects a std::runtime_error with every needle.
void ExpectError(const std::string& path,
                 const std::vector<std::string>& needles) {
  Resnet resnet(TorchvisionResnet18());
  try {
    LoadTorchvisionWeights(path, resnet);
    ADD_FAILURE() << "no error for " << path;
  } catch (const std::runtime_error& e) {
    for (const std::string& needle : needles) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
          << "message '" << e.what() << "' lacks '" << needle << "'";
    }
  }
}

TEST(LoadTorchvisionWeights, PartialDictsAndBadFiles) {
  TempDir dir;
  // A dict with one tensor: copied by name, the rest reported missing
  // (num_batches_tracked never is).
  const torch::Tensor conv1 = torch::randn({64, 3, 7, 7});
  c10::Dict<std::string, torch::Tensor> one;
  one.insert("conv1.weight", conv1);
  one.insert("fc.weight",
             torch::randn({1000, 512}));  // not in the backbone: ignored
  const std::string one_path = PickleFile(dir, "one.pt", c10::IValue(one));
  Resnet resnet(TorchvisionResnet18());
  std::vector<std::string> missing;
  EXPECT_EQ(LoadTorchvisionWeights(one_path, resnet, &missing), 1);
  EXPECT_TRUE(torch::equal(resnet->named_parameters()["conv1.weight"], conv1));
  auto has = [&](const std::string& name) {
    return std::find(missing.begin(), missing.end(), name) != missing.end();
  };
  EXPECT_TRUE(has("bn1.weight"));
  EXPECT_TRUE(has("bn1.running_var"));
  EXPECT_TRUE(has("layer1.0.conv1.weight"));
  EXPECT_TRUE(has("layer2.0.downsample.0.weight"));
  EXPECT_TRUE(has("layer4.1.bn2.running_mean"));
  EXPECT_FALSE(has("conv1.weight"));
  for (const std::string& name : missing) {
    EXPECT_EQ(name.find("num_batches_tracked"), std::string::npos) << name;
  }

  // Wrong shape (a width-0.5 net's stem): named in the error.
  c10::Dict<std::string, torch::Tensor> wrong;
  wrong.insert("conv1.weight", torch::randn({32, 3, 7, 7}));
  const std::string wrong_path =
      PickleFile(dir, "wrong.pt", c10::IValue(wrong));
  ExpectError(wrong_path, {wrong_path, "conv1.weight"});
  // Not a dict (an OrderedDict state_dict loads as None; a bare tensor here).
  const std::string tensor_path =
      PickleFile(dir, "tensor.pt", c10::IValue(torch::ones({2})));
  ExpectError(tensor_path, {tensor_path, "dict"});
  // Garbage and missing files.
  const std::string garbage = dir.Path("garbage.pt");
  std::ofstream(garbage, std::ios::binary)
      << std::string(5000, '\x7f') << "not a pickle";
  ExpectError(garbage, {garbage});
  ExpectError(dir.Path("nothing.pt"), {dir.Path("nothing.pt")});
}

}  // namespace
}  // namespace keylift::network
