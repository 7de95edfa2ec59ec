// The TensorFlow.js layers-model reader on hand-made files: values and shapes
// in manifest order across shards, layer settings, and every refusal.
#include "network/tfjs_weights.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "../util/test_files.h"

namespace keylift::network {
namespace {

using util::testing::ExpectErrorContaining;
using util::testing::TempDir;

std::string Bytes(const std::vector<float>& values) {
  std::string out(values.size() * 4, '\0');
  std::memcpy(out.data(), values.data(), out.size());
  return out;
}

// A two-layer model: conv "c" (kernel [1, 1, 2, 3], bias [3]) and BatchNorm
// "bn" (epsilon 0.001), with the weights split over two shards.
std::string ModelJson(const std::string& weights_extra = "", const std::string& paths = R"(["s1.bin", "s2.bin"])") {
  return R"({"format": "layers-model", "modelTopology": {"model_config": {"class_name": "Model", "config": {"layers": [
      {"name": "c", "class_name": "Conv2D", "config": {"name": "c", "strides": [2, 2], "kernel_size": [1, 1],
       "padding": "valid", "use_bias": true}},
      {"name": "bn", "class_name": "BatchNormalization", "config": {"name": "bn", "epsilon": 0.001}},
      {"name": "pad", "class_name": "ZeroPadding2D", "config": {"name": "pad", "padding": [[3, 3], [3, 3]]}}]}}},
    "weightsManifest": [{"paths": )" + paths + R"(, "weights": [
      {"name": "c/kernel", "shape": [1, 1, 2, 3], "dtype": "float32"},
      {"name": "c/bias", "shape": [3], "dtype": "float32")" + weights_extra + R"(}]}]})";
}

void WriteShards(const TempDir& dir, const std::vector<float>& values, size_t split) {
  dir.Write("s1.bin", Bytes(std::vector<float>(values.begin(), values.begin() + split)));
  dir.Write("s2.bin", Bytes(std::vector<float>(values.begin() + split, values.end())));
}

std::vector<float> Nine() { return {1, 2, 3, 4, 5, 6, -1.5f, 0.25f, 7}; }

TEST(TfjsWeights, ReadsTensorsAcrossShardsInManifestOrder) {
  TempDir dir;
  WriteShards(dir, Nine(), 4);  // the kernel straddles the two shards
  const TfjsModel m = ReadTfjsModel(dir.Write("model.json", ModelJson()));
  ASSERT_EQ(m.weights.size(), 2u);
  EXPECT_EQ(m.Weight("c/kernel").shape, (std::vector<int64_t>{1, 1, 2, 3}));
  EXPECT_EQ(m.Weight("c/kernel").values, (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(m.Weight("c/bias").values, (std::vector<float>{-1.5f, 0.25f, 7}));
  EXPECT_EQ(m.Layer("c").strides, (std::vector<int>{2, 2}));
  EXPECT_EQ(m.Layer("c").padding, "valid");
  EXPECT_TRUE(m.Layer("c").use_bias);
  EXPECT_DOUBLE_EQ(m.Layer("bn").epsilon, 0.001);
  EXPECT_EQ(m.Layer("bn").class_name, "BatchNormalization");
  EXPECT_EQ(m.Layer("pad").class_name, "ZeroPadding2D");  // a list of pairs as padding reads
  EXPECT_EQ(m.Layer("pad").padding, "");
  ExpectErrorContaining([&] { m.Weight("nope"); }, "no weight named nope");
  ExpectErrorContaining([&] { m.Layer("nope"); }, "no layer named nope");
}

TEST(TfjsWeights, RefusesShardsOfTheWrongSize) {
  TempDir dir;
  std::vector<float> eight = Nine();
  eight.pop_back();
  WriteShards(dir, eight, 4);
  const std::string path = dir.Write("model.json", ModelJson());
  ExpectErrorContaining([&] { ReadTfjsModel(path); }, "the shards hold 32 bytes, the manifest 36");
}

TEST(TfjsWeights, RefusesAMissingShardNamingIt) {
  TempDir dir;
  dir.Write("s1.bin", Bytes(Nine()));
  const std::string path = dir.Write("model.json", ModelJson());
  ExpectErrorContaining([&] { ReadTfjsModel(path); }, "s2.bin: missing shard");
}

TEST(TfjsWeights, RefusesShardPathsOutsideItsFolder) {
  TempDir dir;
  WriteShards(dir, Nine(), 4);
  const std::string path = dir.Write("model.json", ModelJson("", R"(["../s1.bin", "s2.bin"])"));
  ExpectErrorContaining([&] { ReadTfjsModel(path); }, "shard name '../s1.bin' must be a file name");
}

TEST(TfjsWeights, RefusesOtherDtypesQuantisationAndNonFiniteValues) {
  TempDir dir;
  WriteShards(dir, Nine(), 4);
  std::string text = ModelJson();
  const std::string f32 = R"("dtype": "float32")";
  std::string int32 = text;
  int32.replace(int32.rfind(f32), f32.size(), R"("dtype": "int32")");
  const std::string p1 = dir.Write("int32.json", int32);
  ExpectErrorContaining([&] { ReadTfjsModel(p1); }, "c/bias: dtype int32");
  std::string numeric = text;
  numeric.replace(numeric.rfind(f32), f32.size(), R"("dtype": 32)");
  const std::string p0 = dir.Write("numeric.json", numeric);
  ExpectErrorContaining([&] { ReadTfjsModel(p0); }, "numeric.json: dtype is not a string");
  const std::string p2 = dir.Write("q.json", ModelJson(R"(, "quantization": {"dtype": "uint8"})"));
  ExpectErrorContaining([&] { ReadTfjsModel(p2); }, "c/bias: quantised weights");
  std::vector<float> bad = Nine();
  bad[7] = std::numeric_limits<float>::quiet_NaN();
  WriteShards(dir, bad, 4);
  const std::string p3 = dir.Write("model.json", ModelJson());
  ExpectErrorContaining([&] { ReadTfjsModel(p3); }, "c/bias[1] is not finite");
}

TEST(TfjsWeights, RefusesOtherFormatsAndBadShapes) {
  TempDir dir;
  WriteShards(dir, Nine(), 4);
  std::string graph = ModelJson();
  graph.replace(graph.find("layers-model"), 12, "graph-model");
  const std::string p1 = dir.Write("graph.json", graph);
  ExpectErrorContaining([&] { ReadTfjsModel(p1); }, "format 'graph-model'");
  std::string negative = ModelJson();
  negative.replace(negative.find("[3]"), 3, "[-3]");
  const std::string p2 = dir.Write("neg.json", negative);
  ExpectErrorContaining([&] { ReadTfjsModel(p2); }, "c/bias: bad shape");
  std::string huge = ModelJson();
  huge.replace(huge.find("[3]"), 3, "[100000, 100000]");
  const std::string p3 = dir.Write("huge.json", huge);
  ExpectErrorContaining([&] { ReadTfjsModel(p3); }, "is too large");
  const std::string p4 = dir.Write("broken.json", "{\"format\": ");
  ExpectErrorContaining([&] { ReadTfjsModel(p4); }, "broken.json");
  ExpectErrorContaining([&] { ReadTfjsModel(dir.Path("absent.json")); }, "absent.json");
}

}  // namespace
}  // namespace keylift::network
