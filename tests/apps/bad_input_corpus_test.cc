// Walks tests/data/bad/ (one small file per failure class) and runs each file
// through the command that reads it, the way keylift_main does
// (RunCommandCatchingErrors): the exact one-line error naming the file and
// its line or field, the exit code of the scheme (1 bad input), and no output
// or temporary file left behind. A file in the folder without a case here
// fails the test, so the corpus and its expectations stay together.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "apps/cli.h"
#include "apps/commands.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "solver/camera.h"

namespace keylift {
namespace {

namespace fs = std::filesystem;

fs::path SourceDir() {
  const char* dir = std::getenv("KEYLIFT_SOURCE_DIR");
  return dir != nullptr ? fs::path(dir) : fs::path(KEYLIFT_TEST_SOURCE_DIR);
}

fs::path CorpusDir() { return SourceDir() / "tests/data/bad"; }

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
}

// A small valid KITTI root the bad file is dropped into.
struct Workspace {
  fs::path root;
  std::string bad;  // the corpus file as the command is given it

  std::string Path(const std::string& name) const { return (root / name).string(); }
  void Write(const std::string& name, const std::string& text) const {
    fs::create_directories((root / name).parent_path());
    std::ofstream(root / name, std::ios::binary) << text;
  }
  void CopyBad(const std::string& name) const {
    fs::create_directories((root / name).parent_path());
    fs::copy_file(bad, root / name, fs::copy_options::overwrite_existing);
  }
};

struct Case {
  // Sets up the workspace and returns the command line (argv[0] first).
  std::function<std::vector<std::string>(const Workspace&)> args;
  int exit_code;
  // The error line, {bad} = the corpus file, {root} = the workspace.
  std::string line;
};

int (*CommandOf(const std::string& name))(int, char**) {
  if (name == "refine") return &RunRefine;
  if (name == "label") return &RunLabel;
  if (name == "show") return &RunShow;
  if (name == "eval") return &RunEval;
  if (name == "templates") return &RunTemplates;
  return nullptr;
}

std::vector<std::string> Refine(const Workspace& w, const std::string& objects,
                                const std::string& calib) {
  return {"refine", "--objects", objects, "--calib", calib, "--out", w.Path("out/poses.json"),
          "--kitti-out", w.Path("out/000000.txt")};
}
std::vector<std::string> RefineCalib(const Workspace& w) {
  return Refine(w, w.Path("objects.json"), w.bad);
}
std::vector<std::string> RefineObjects(const Workspace& w) {
  return Refine(w, w.bad, w.Path("training/calib/000000.txt"));
}
std::vector<std::string> EvalGt(const Workspace& w) {
  w.CopyBad("gt/000000.txt");
  return {"eval", "--gt", w.Path("gt"), "--results", w.Path("results"), "--json",
          w.Path("out/eval.json")};
}
std::vector<std::string> EvalResults(const Workspace& w) {
  w.CopyBad("bad_results/000000.txt");
  return {"eval", "--gt", w.Path("training/label_2"), "--results", w.Path("bad_results"),
          "--json", w.Path("out/eval.json")};
}
std::vector<std::string> LabelSplit(const Workspace& w) {
  return {"label", "--kitti-root", w.root.string(), "--split", w.bad, "--out", w.Path("kp")};
}
std::vector<std::string> LabelImage(const Workspace& w) {
  w.CopyBad("training/image_2/000000.png");
  return {"label", "--kitti-root", w.root.string(), "--out", w.Path("kp")};
}
std::vector<std::string> ShowKeypoints(const Workspace& w) {
  w.CopyBad("keypoints/000000.txt");
  return {"show", "--kitti-root", w.root.string(), "--id", "000000", "--keypoints",
          w.Path("keypoints"), "--out", w.Path("out/show.png")};
}
std::vector<std::string> Templates(const Workspace& w) {
  return {"templates", "--templates", w.bad};
}
// templates.json of the repository with template 0's mesh replaced.
std::vector<std::string> TemplatesMesh(const Workspace& w) {
  const fs::path source = SourceDir() / "cad_models/templates.json";
  std::ifstream in(source);
  nlohmann::json root = nlohmann::json::parse(in);
  for (auto& t : root["templates"]) {
    t["mesh"] = (source.parent_path() / t["mesh"].get<std::string>()).string();
  }
  root["templates"][0]["mesh"] = w.bad;
  w.Write("templates.json", root.dump());
  return {"templates", "--templates", w.Path("templates.json")};
}

const std::map<std::string, Case>& Cases() {
  static const std::map<std::string, Case> cases = {
      {"calib_negative_focal.txt",
       {RefineCalib, 1,
        "keylift refine: error: {bad}:3: P2: focal length fx = -721.538 px is not in [1, 100000]"}},
      {"calib_huge_translation.txt",
       {RefineCalib, 1,
        "keylift refine: error: {bad}:3: P2: translation t_x = 1.38593e+297 m is beyond +-100 m"}},
      {"calib_missing_p2.txt", {RefineCalib, 1, "keylift refine: error: {bad}: missing P2"}},
      {"calib_nan.txt", {RefineCalib, 1, "keylift refine: error: {bad}:3: P2 'nan' is not finite"}},
      {"calib_short_p2.txt",
       {RefineCalib, 1, "keylift refine: error: {bad}:3: P2 needs 12 values, got 11"}},
      {"label_huge_dims.txt",
       {EvalGt, 1, "keylift eval: error: {root}/gt/000000.txt:1: w = 1e+308 m is beyond +-100 m"}},
      {"label_14_columns.txt",
       {EvalGt, 1,
        "keylift eval: error: {root}/gt/000000.txt:1: expected 15 (label) or 16 (result) "
        "columns, got 14"}},
      {"label_inf.txt",
       {EvalGt, 1, "keylift eval: error: {root}/gt/000000.txt:1: z 'inf' is not finite"}},
      {"result_no_score.txt",
       {EvalResults, 1,
        "keylift eval: error: {root}/bad_results/000000.txt:1: result line has 15 columns, "
        "expected 16 (the score is missing)"}},
      {"split_two_ids_on_a_line.txt",
       {LabelSplit, 1, "keylift label: error: {bad}:2: expected one frame id, got 2 tokens"}},
      {"keypoints_bad_vis.txt",
       {ShowKeypoints, 1,
        "keylift show: error: {root}/keypoints/000000.txt:1: vis of wheel_fl must be 0 or 1, "
        "got 2"}},
      {"keypoints_43_columns.txt",
       {ShowKeypoints, 1,
        "keylift show: error: {root}/keypoints/000000.txt:1: expected 44 columns, got 43"}},
      {"objects_deep_nesting.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: JSON nested deeper than 64 levels at byte 80"}},
      {"objects_truncated.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: malformed JSON at byte 14: [json.exception.parse_error.101] "
        "parse error at line 1, column 14: syntax error while parsing value - unexpected "
        "end of input; expected '[', '{', or a literal"}},
      {"objects_huge_number.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: malformed JSON: [json.exception.out_of_range.406] number "
        "overflow parsing '1e400'"}},
      {"objects_huge_dims.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: objects[0].dims_hwl[1]: dimension = 1e+308 m is beyond "
        "+-100 m"}},
      {"objects_bad_confidence.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: objects[0].keypoints.wheel_fl[2]: confidence must be in "
        "[0, 1], got 1.500000"}},
      {"objects_huge_image.json",
       {RefineObjects, 1,
        "keylift refine: error: {bad}: image_width, image_height: image size 16384x16384 is not "
        "within 1..16384 px a side and 16777216 pixels"}},
      {"templates_deep_nesting.json",
       {Templates, 1,
        "keylift templates: error: {bad}: JSON nested deeper than 64 levels at byte 78"}},
      {"templates_huge_number.json",
       {Templates, 1,
        "keylift templates: error: {bad}: malformed JSON: [json.exception.out_of_range.406] "
        "number overflow parsing '1e400'"}},
      {"templates_no_templates.json",
       {Templates, 1, "keylift templates: error: {bad}: top level: missing field 'templates'"}},
      {"mesh_uppercase_ply_no_end_header.ply",
       {TemplatesMesh, 1,
        "keylift templates: error: {root}/templates.json: template 0 'sedan': {bad}: PLY header "
        "has no end_header line"}},
      {"mesh_flat.obj",
       {TemplatesMesh, 1,
        "keylift templates: error: {root}/templates.json: template 0 'sedan': {bad}: "
        "NormaliseToUnitBox: mesh has a zero or non-finite extent (1 0 1)"}},
      {"mesh_nan.obj",
       {TemplatesMesh, 1,
        "keylift templates: error: {root}/templates.json: template 0 'sedan': {bad}:2: "
        "non-finite number 'nan'"}},
      {"mesh_no_triangles.obj",
       {TemplatesMesh, 1,
        "keylift templates: error: {root}/templates.json: template 0 'sedan': {bad}: cannot "
        "read mesh: Validation failed: Mesh  contains no faces"}},
      // label reports each frame and goes on; every frame failed: exit 1.
      {"png_huge_header.png",
       {LabelImage, 1,
        "label: frame 000000: {root}/training/image_2/000000.png: PNG header says "
        "16384x16384: image size 16384x16384 is not within 1..16384 px a side and 16777216 "
        "pixels"}},
      {"png_truncated.png",
       {LabelImage, 1,
        "label: frame 000000: {root}/training/image_2/000000.png: not a PNG (no PNG "
        "signature)"}},
      {"png_not_a_png.png",
       {LabelImage, 1,
        "label: frame 000000: {root}/training/image_2/000000.png: not a PNG (no PNG "
        "signature)"}},
  };
  return cases;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::string line;
  for (char c : text) {
    if (c == '\n' || c == '\r') {
      if (!line.empty()) lines.push_back(line);
      line.clear();
    } else {
      line += c;
    }
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

class BadInputCorpusTest : public ::testing::Test {
 protected:
  void SetUp() override {
    base_ = fs::temp_directory_path() / ("keylift_bad_corpus_" + std::to_string(::getpid()));
    fs::remove_all(base_);
  }
  void TearDown() override { fs::remove_all(base_); }

  Workspace MakeWorkspace(const std::string& name) const {
    Workspace w;
    w.root = base_ / name;
    w.bad = (CorpusDir() / name).string();
    const std::string car =
        "Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70 -1.59\n";
    w.Write("training/label_2/000000.txt", car);
    w.Write("results/000000.txt", Replace(car, "\n", " 0.9\n"));
    kitti::Calib calib;
    calib.P2 = Camera::KittiDefault().projection();
    w.Write("training/calib/000000.txt",
            kitti::FormatCalibText(calib, w.Path("training/calib/000000.txt")));
    w.Write("objects.json", "{\"objects\": []}\n");
    fs::create_directories(w.root / "out");
    return w;
  }

  fs::path base_;
};

TEST_F(BadInputCorpusTest, EveryFileGivesItsOneLineErrorAndLeavesNothing) {
  std::set<std::string> files;
  for (const auto& entry : fs::directory_iterator(CorpusDir())) {
    files.insert(entry.path().filename().string());
  }
  for (const auto& [name, c] : Cases()) {
    EXPECT_TRUE(files.count(name)) << "case without a file: " << name;
  }
  for (const std::string& name : files) {
    SCOPED_TRACE(name);
    const auto it = Cases().find(name);
    if (it == Cases().end()) {
      ADD_FAILURE() << "tests/data/bad/" << name << " has no case in " << __FILE__;
      continue;
    }
    const Case& c = it->second;
    const Workspace w = MakeWorkspace(name);
    std::vector<std::string> args = c.args(w);
    const std::string command = args[0];
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    ::testing::internal::CaptureStderr();
    const int code = RunCommandCatchingErrors(command, CommandOf(command),
                                              static_cast<int>(argv.size()), argv.data(),
                                              std::cerr);
    const std::string err = ::testing::internal::GetCapturedStderr();
    EXPECT_EQ(code, c.exit_code);
    const std::string expected = Replace(Replace(c.line, "{bad}", w.bad), "{root}", w.root.string());
    const std::vector<std::string> lines = Lines(err);
    EXPECT_NE(std::find(lines.begin(), lines.end(), expected), lines.end())
        << "expected the line\n  " << expected << "\nstderr was\n" << err;
    // Nothing written: no output, no partial keypoints, no temporary.
    EXPECT_TRUE(fs::is_empty(w.root / "out")) << "output left in " << w.Path("out");
    EXPECT_FALSE(fs::exists(w.root / "kp/000000.txt"));
    for (const auto& entry : fs::recursive_directory_iterator(w.root)) {
      EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos)
          << "temporary left: " << entry.path();
    }
  }
}

}  // namespace
}  // namespace keylift
