// keylift synth end to end: flags, exit codes, the folder it writes.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "tests/apps/run_command.h"
#include "cad_models/mesh_io.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "util/file_io.h"
#include "kitti/label.h"
#include "synth/dataset_generator.h"
#include "synth/scene_renderer.h"
#include "tests/synth/synth_test_util.h"

namespace keylift {
namespace {

using synth::testing::TempDir;

int RunSynthWith(std::vector<std::string> args) {
  args.insert(args.begin(), "synth");
  return keylift::testing::RunCommand(&RunSynth, std::move(args));
}

TEST(SynthCommand, HelpAndMissingOutput) {
  EXPECT_EQ(RunSynthWith({"--help"}), 0);
  EXPECT_THROW(RunSynthWith({"--frames", "1"}), UsageError);  // no --out: exit 2
  EXPECT_EQ(RunSynthWith({"--out", "/tmp/x", "--frames", "-3"}), 2);
  EXPECT_EQ(RunSynthWith({"--out", "/tmp/x", "--bogus"}), 2);
}

// CLI11 read "-1" into the uint64_t seed as 2^64 - 1 and saturated 20-digit
// values, silently.
TEST(SynthCommand, SeedMustBeAnUnsigned64BitInteger) {
  TempDir dir("seed");
  const std::string out = dir.path() + "/data";
  EXPECT_EQ(RunSynthWith({"--out", out, "--frames", "0", "--seed", "-1"}), 2);
  EXPECT_EQ(RunSynthWith({"--out", out, "--frames", "0", "--seed", "99999999999999999999"}), 2);
  EXPECT_EQ(RunSynthWith({"--out", out, "--frames", "0", "--seed", "7x"}), 2);
  EXPECT_FALSE(std::filesystem::exists(out));
  EXPECT_EQ(RunSynthWith({"--out", out, "--frames", "0", "--seed", "18446744073709551615"}), 0);
  EXPECT_THROW(RunSynthWith({"--out", out, "--frames", "0", "--width", "20000"}), UsageError);
}

// A frame's four files are one unit: when the label cannot be written, the
// image, calib and keypoints of that frame are not left behind (they were
// written first), nor any temporary; stale temporaries of a killed run go.
TEST(SynthCommand, AFrameIsWrittenWholeOrNotAtAll) {
  TempDir dir("unit");
  const std::string out = dir.path() + "/data";
  std::filesystem::create_directories(out + "/training/label_2/000000.txt");  // blocks the label
  std::filesystem::create_directories(out + "/training/image_2");
  const std::string stale = out + "/training/image_2/000007.png.tmp.4194305.3";
  std::ofstream(stale) << "half an image";
  EXPECT_THROW(RunSynthWith({"--out", out, "--frames", "1", "--seed", "4", "--threads", "1",
                             "--width", "160", "--height", "60"}),
               std::runtime_error);
  for (const auto& entry : std::filesystem::recursive_directory_iterator(out)) {
    if (entry.is_regular_file()) ADD_FAILURE() << "left behind: " << entry.path();
  }
  EXPECT_FALSE(std::filesystem::exists(stale));
}

// Every file a reader can see is complete, and a frame listed by its label
// has its image, calib and keypoints; returns the number of such frames.
int CheckNoPartialFrames(const std::string& out) {
  namespace fs = std::filesystem;
  int frames = 0;
  const std::string training = out + "/training";
  if (!fs::exists(training + "/label_2")) return 0;
  for (const auto& entry : fs::directory_iterator(training + "/label_2")) {
    const std::string name = entry.path().filename().string();
    if (name.find(".tmp.") != std::string::npos) continue;
    const std::string id = entry.path().stem().string();
    EXPECT_NO_THROW(kitti::ReadLabelFile(entry.path().string())) << name;
    EXPECT_NO_THROW(kitti::ReadCalibFile(training + "/calib/" + id + ".txt")) << id;
    EXPECT_NO_THROW(kitti::ReadKeypointFile(training + "/keypoints_2/" + id + ".txt")) << id;
    EXPECT_FALSE(cv::imread(training + "/image_2/" + id + ".png").empty()) << id;
    ++frames;
  }
  for (const auto& entry : fs::directory_iterator(training + "/image_2")) {
    if (entry.path().filename().string().find(".tmp.") != std::string::npos) continue;
    EXPECT_FALSE(cv::imread(entry.path().string()).empty()) << entry.path();
  }
  return frames;
}

std::vector<std::string> Temporaries(const std::string& out) {
  std::vector<std::string> found;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(out)) {
    if (entry.path().filename().string().find(".tmp.") != std::string::npos) {
      found.push_back(entry.path().string());
    }
  }
  return found;
}

// SIGKILL at random moments: what is left is complete files (and stale
// temporaries), never a half-written file or a label without its frame; the
// next run removes the temporaries and gives the same bytes as an
// uninterrupted run.
TEST(SynthCommand, SurvivesSigkillAtRandomMoments) {
  TempDir dir("kill");
  const std::string out = dir.path() + "/data";
  const std::vector<std::string> args = {KEYLIFT_BINARY, "synth", "--out", out, "--frames", "40",
                                         "--seed", "9", "--threads", "2", "--width", "200",
                                         "--height", "80"};
  auto start = [&]() {
    const pid_t pid = ::fork();
    if (pid == 0) {
      std::vector<char*> argv;
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      ::freopen("/dev/null", "w", stderr);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    return pid;
  };
  std::mt19937 random(12);
  int killed = 0;
  for (int round = 0; round < 6; ++round) {
    const pid_t pid = start();
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(
        std::uniform_int_distribution<int>(30, 400)(random)));
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      ++killed;
    }
    CheckNoPartialFrames(out);
  }
  EXPECT_GT(killed, 0) << "no run was killed: the test proved nothing";
  const pid_t pid = start();
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_EQ(CheckNoPartialFrames(out), 40);
  EXPECT_EQ(Temporaries(out), std::vector<std::string>{});
  // Same bytes as one uninterrupted run.
  const std::string clean = dir.path() + "/clean";
  ASSERT_EQ(RunSynthWith({"--out", clean, "--frames", "40", "--seed", "9", "--threads", "1",
                          "--width", "200", "--height", "80"}),
            0);
  for (const char* file : {"training/image_2/000039.png", "training/label_2/000017.txt",
                           "training/keypoints_2/000017.txt", "ImageSets/val.txt"}) {
    std::ifstream a(out + "/" + file, std::ios::binary), b(clean + "/" + file, std::ios::binary);
    const std::string bytes_a((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
    const std::string bytes_b((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
    EXPECT_EQ(bytes_a, bytes_b) << file;
  }
}

TEST(SynthCommand, WritesASmallDataset) {
  TempDir dir("command");
  const std::string out = dir.path() + "/data";
  ASSERT_EQ(RunSynthWith({"--out", out, "--frames", "3", "--seed", "4", "--threads", "2",
                          "--width", "320", "--height", "120", "--val-fraction", "0.34"}),
            0);
  for (const char* id : {"000000", "000001", "000002"}) {
    const cv::Mat image = cv::imread(out + "/training/image_2/" + id + ".png");
    ASSERT_EQ(image.cols, 320);
    ASSERT_EQ(image.rows, 120);
    EXPECT_TRUE(std::filesystem::exists(out + "/training/label_2/" + id + ".txt"));
    EXPECT_TRUE(std::filesystem::exists(out + "/training/calib/" + id + ".txt"));
    EXPECT_TRUE(std::filesystem::exists(out + "/training/keypoints_2/" + id + ".txt"));
  }
  EXPECT_EQ(kitti::ReadImageSet(out + "/ImageSets/train.txt").size(), 2u);
  EXPECT_EQ(kitti::ReadImageSet(out + "/ImageSets/val.txt").size(), 1u);
}

// --box2d visible changes only the 2D box columns of label_2: the same seed
// gives the same cars, and each visible-pixel box lies inside the default
// (projected) one; a bad value is a usage error.
TEST(SynthCommand, Box2dConventionChangesOnlyTheBoxes) {
  TempDir dir("box2d");
  const std::string projected = dir.path() + "/projected", visible = dir.path() + "/visible";
  ASSERT_EQ(RunSynthWith({"--out", projected, "--frames", "2", "--seed", "4", "--threads", "1"}), 0);
  ASSERT_EQ(RunSynthWith({"--out", visible, "--frames", "2", "--seed", "4", "--threads", "1",
                          "--box2d", "visible"}),
            0);
  int num_cars = 0, num_different = 0;
  for (const char* id : {"000000", "000001"}) {
    const std::vector<kitti::Object> a = kitti::ReadLabelFile(projected + "/training/label_2/" + id + ".txt");
    const std::vector<kitti::Object> b = kitti::ReadLabelFile(visible + "/training/label_2/" + id + ".txt");
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      EXPECT_EQ(a[i].occlusion, b[i].occlusion);
      EXPECT_EQ(a[i].truncation, b[i].truncation);
      EXPECT_LE(a[i].box2d[0], b[i].box2d[0] + 0.5);
      EXPECT_LE(a[i].box2d[1], b[i].box2d[1] + 0.5);
      EXPECT_GE(a[i].box2d[2], b[i].box2d[2] - 0.5);
      EXPECT_GE(a[i].box2d[3], b[i].box2d[3] - 0.5);
      num_different += !a[i].box2d.isApprox(b[i].box2d, 1e-3);
      ++num_cars;
    }
  }
  EXPECT_GT(num_cars, 0);
  EXPECT_GT(num_different, 0);
  EXPECT_EQ(RunSynthWith({"--out", projected, "--frames", "1", "--box2d", "tight"}), 2);
}

// A largely occluded car that is also truncated gets KITTI's level 3
// ("unknown") by default; --unknown-truncation 1 gives level 2, the labels of
// earlier data sets. Nothing else changes. Frame 4 of seed 1 has such a car.
TEST(SynthCommand, UnknownTruncationChangesOnlyTruncatedLargelyOccludedCars) {
  TempDir dir("unknown");
  const std::string kitti = dir.path() + "/kitti", old = dir.path() + "/old";
  ASSERT_EQ(RunSynthWith({"--out", kitti, "--frames", "5", "--seed", "1", "--threads", "1"}), 0);
  ASSERT_EQ(RunSynthWith({"--out", old, "--frames", "5", "--seed", "1", "--threads", "1",
                          "--unknown-truncation", "1"}),
            0);
  int num_cars = 0, num_unknown = 0;
  for (const char* id : {"000000", "000001", "000002", "000003", "000004"}) {
    const std::vector<kitti::Object> a = kitti::ReadLabelFile(kitti + "/training/label_2/" + id + ".txt");
    const std::vector<kitti::Object> b = kitti::ReadLabelFile(old + "/training/label_2/" + id + ".txt");
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      EXPECT_EQ(a[i].box2d, b[i].box2d);
      EXPECT_EQ(a[i].truncation, b[i].truncation);
      EXPECT_NE(b[i].occlusion, 3) << "no car of these frames has fewer than 10 visible pixels";
      if (a[i].occlusion != b[i].occlusion) {
        EXPECT_EQ(a[i].occlusion, 3);
        EXPECT_EQ(b[i].occlusion, 2);
        EXPECT_GE(a[i].truncation, 0.01);
        ++num_unknown;
      } else {
        EXPECT_FALSE(a[i].occlusion == 2 && a[i].truncation >= 0.01) << id << " car " << i;
      }
      ++num_cars;
    }
    EXPECT_EQ(util::ReadWholeFile(kitti + "/training/keypoints_2/" + id + ".txt"),
              util::ReadWholeFile(old + "/training/keypoints_2/" + id + ".txt"));
  }
  EXPECT_GT(num_cars, 5);
  EXPECT_GT(num_unknown, 0);
  EXPECT_EQ(RunSynthWith({"--out", old, "--frames", "1", "--unknown-truncation", "0"}), 2);
}

// --fully-visible-fraction moves the 0/1 boundary of the occlusion levels and
// nothing else: at 0.80 (the rule before 2026-12-22) a car is level 0 where
// the default (0.98) gives 0 or 1, and some of the default's level-1 cars
// become 0; levels 2 and 3, boxes and keypoints stay. A threshold below the
// partly visible one is refused.
TEST(SynthCommand, FullyVisibleFractionMovesOnlyTheZeroOneBoundary) {
  TempDir dir("fully_visible");
  const std::string strict = dir.path() + "/strict", lenient = dir.path() + "/lenient";
  ASSERT_EQ(RunSynthWith({"--out", strict, "--frames", "8", "--seed", "3", "--threads", "1"}), 0);
  ASSERT_EQ(RunSynthWith({"--out", lenient, "--frames", "8", "--seed", "3", "--threads", "1",
                          "--fully-visible-fraction", "0.8"}),
            0);
  int num_cars = 0, num_moved = 0;
  for (int f = 0; f < 8; ++f) {
    char id[16];
    std::snprintf(id, sizeof(id), "%06d", f);
    const std::vector<kitti::Object> a = kitti::ReadLabelFile(strict + "/training/label_2/" + id + ".txt");
    const std::vector<kitti::Object> b = kitti::ReadLabelFile(lenient + "/training/label_2/" + id + ".txt");
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].box2d, b[i].box2d);
      if (a[i].occlusion != b[i].occlusion) {
        EXPECT_EQ(a[i].occlusion, 1) << id << " car " << i;
        EXPECT_EQ(b[i].occlusion, 0) << id << " car " << i;
        ++num_moved;
      }
      ++num_cars;
    }
    EXPECT_EQ(util::ReadWholeFile(strict + "/training/keypoints_2/" + id + ".txt"),
              util::ReadWholeFile(lenient + "/training/keypoints_2/" + id + ".txt"));
  }
  EXPECT_GT(num_cars, 10);
  EXPECT_GT(num_moved, 0) << "of " << num_cars << " cars: the test compares nothing";
  // Below --partly-visible-fraction (0.4).
  EXPECT_THROW(RunSynthWith({"--out", lenient, "--frames", "1", "--fully-visible-fraction", "0.3"}),
               std::invalid_argument);
}

TEST(SynthCommand, MissingInputsNameTheFile) {
  TempDir dir("missing");
  const std::string out = dir.path() + "/data";
  try {
    RunSynthWith({"--out", out, "--frames", "1", "--calib", "/nonexistent/calib.txt"});
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/calib.txt"), std::string::npos);
  }
  try {
    RunSynthWith({"--out", out, "--frames", "1", "--templates", "/nonexistent/t.json"});
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/t.json"), std::string::npos);
  }
  try {
    RunSynthWith({"--out", out, "--frames", "1", "--meshes", "/nonexistent/meshes"});
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/meshes"), std::string::npos);
  }
}

TEST(SynthCommand, MeshesFolderReplacesTheTemplateMeshes) {
  TempDir dir("meshes");
  const std::string meshes = dir.path() + "/meshes";
  std::filesystem::create_directories(meshes);
  // Boxes in place of the car meshes, one per template, in the template's name.
  const cad::TriangleMesh box = synth::UnitBoxMesh();
  const auto& templates = synth::testing::Templates();
  for (size_t t = 0; t + 1 < templates.size(); ++t) {
    const std::string stem = std::filesystem::path(templates[t].mesh_file).stem().string();
    cad::WriteObj(meshes + "/" + stem + ".obj", box);
  }
  const std::string out = dir.path() + "/data";
  // The last template has no mesh yet: the error names it.
  const std::string last = templates.back().cad.name;
  try {
    RunSynthWith({"--out", out, "--frames", "1", "--meshes", meshes});
    FAIL() << "expected an exception";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find(last), std::string::npos) << e.what();
  }
  cad::WriteObj(meshes + "/" +
                    std::filesystem::path(templates.back().mesh_file).stem().string() + ".obj",
                box);
  ASSERT_EQ(RunSynthWith({"--out", out, "--frames", "6", "--meshes", meshes}), 0);
  EXPECT_TRUE(std::filesystem::exists(out + "/training/image_2/000001.png"));
  // Labels are still read back by the KITTI reader.
  kitti::ReadLabelFile(out + "/training/label_2/000000.txt");
  // The keypoints are those of the box meshes, their glass passes included
  // (a box has no window groups: all three passes are the whole box), not of
  // the replaced car meshes' windowless copies.
  std::vector<cad::TemplateEntry> boxes = templates;
  for (cad::TemplateEntry& entry : boxes) {
    entry.mesh = box;
    cad::NormaliseToUnitBox(&entry.mesh);
    cad::SplitWindowGroups({}, &entry);
  }
  const char* data = std::getenv("KEYLIFT_DATA");
  const std::string kitti_root = data == nullptr ? "" : std::string(data) + "/kitti";
  const synth::CarDistribution distribution =
      !kitti_root.empty() && std::filesystem::is_directory(kitti_root + "/ImageSets")
          ? synth::CarDistribution::FitFromKitti(kitti_root)
          : synth::CarDistribution::Default();
  const synth::GeneratorOptions options;
  const synth::DatasetGenerator generator(boxes, distribution, synth::DefaultSynthCalib(), {},
                                          options);
  int windshield_keypoints = 0;
  for (int frame_index = 0; frame_index < 6; ++frame_index) {
    synth::SynthFrame frame;
    generator.Generate(0, frame_index, &frame);
    const std::vector<kitti::KeypointLabel> written = kitti::ReadKeypointFile(
        out + "/training/keypoints_2/" + kitti::FrameId(frame_index) + ".txt");
    ASSERT_EQ(written.size(), frame.keypoints.size());
    for (size_t i = 0; i < written.size(); ++i) {
      EXPECT_EQ(written[i].visible, frame.keypoints[i].visible)
          << "frame " << frame_index << " car " << i;
      windshield_keypoints += written[i].visible[kWindshieldTopL] +
                              written[i].visible[kWindshieldBottomR];
    }
  }
  EXPECT_GT(windshield_keypoints, 0) << "no glass keypoint visible: the check tested nothing";
}

}  // namespace
}  // namespace keylift
