#include "kitti/evaluation_io.h"

#include <algorithm>
#include <filesystem>
#include <stdexcept>
#include <system_error>
#include <unordered_set>

#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "util/file_io.h"
#include "util/parallel.h"

namespace keylift::kitti {

namespace fs = std::filesystem;

namespace {

bool IsDir(const std::string& path) {
  std::error_code ec;
  return fs::is_directory(path, ec);
}

bool IsFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}

std::string ResolveGroundTruthDir(const std::string& path) {
  if (!IsDir(path)) throw std::runtime_error(path + ": ground-truth folder not found");
  if (IsDir(path + "/training/label_2")) return path + "/training/label_2";
  if (IsDir(path + "/label_2")) return path + "/label_2";
  return path;
}

std::string ResolveResultsDir(const std::string& path) {
  if (!IsDir(path)) throw std::runtime_error(path + ": results folder not found");
  if (ListIds(path, ".txt").empty() && IsDir(path + "/data")) return path + "/data";
  return path;
}

}  // namespace

EvalInput LoadEvalInput(const EvalInputOptions& options) {
  if (options.num_threads < 1) {
    throw std::invalid_argument("num_threads must be >= 1");
  }
  EvalInput input;
  input.ground_truth_dir = ResolveGroundTruthDir(options.ground_truth);
  input.results_dir = ResolveResultsDir(options.results);
  const std::vector<std::string> result_ids = ListIds(input.results_dir, ".txt");
  input.num_result_files = static_cast<int>(result_ids.size());
  if (result_ids.empty()) {
    throw std::runtime_error(input.results_dir + ": no result files (<id>.txt)");
  }
  std::vector<std::string> ids;
  if (!options.split_file.empty()) {
    const std::vector<std::string> split = ReadImageSet(options.split_file);
    input.num_split_frames = static_cast<int>(split.size());
    const std::unordered_set<std::string> in_split(split.begin(), split.end());
    for (const std::string& id : result_ids) {
      if (in_split.count(id)) {
        ids.push_back(id);
      } else {
        input.skipped_outside_split.push_back(id);
      }
    }
    if (ids.empty()) {
      throw std::runtime_error(input.results_dir + ": none of the " +
                               std::to_string(result_ids.size()) +
                               " result files is in the split " + options.split_file);
    }
  } else {
    input.num_split_frames = static_cast<int>(ListIds(input.ground_truth_dir, ".txt").size());
    ids = result_ids;
  }

  input.frames.resize(ids.size());
  std::vector<std::string> errors(ids.size());
  keylift::util::ParallelFor(static_cast<int>(ids.size()), options.num_threads, [&](int i) {
    EvalFrame& frame = input.frames[i];
    frame.id = ids[i];
    const std::string result_path = input.results_dir + "/" + ids[i] + ".txt";
    const std::string gt_path = input.ground_truth_dir + "/" + ids[i] + ".txt";
    try {
      if (!IsFile(gt_path)) {
        throw std::runtime_error(result_path + ": unknown frame id '" + ids[i] +
                                 "': no ground truth " + gt_path);
      }
      frame.ground_truth = ParseLabelText(util::ReadWholeFile(gt_path), gt_path);
      frame.detections = ReadResultFile(result_path);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  });
  for (const std::string& e : errors) {
    if (!e.empty()) throw std::runtime_error(e);
  }
  return input;
}

}  // namespace keylift::kitti
