// Loading an evaluation the way the devkit does: one result file per frame in
// a folder, ground truth from a label_2 folder, and only the frames that have
// a result file are evaluated.
//
// Example:
//   keylift::kitti::EvalInputOptions in;
//   in.ground_truth = "/data/kitti";                 // root or label_2 folder
//   in.results = "results/pointgnn_val";
//   in.split_file = "/data/kitti/ImageSets/val.txt";
//   keylift::kitti::EvalInput input = keylift::kitti::LoadEvalInput(in);
#pragma once

#include <string>
#include <vector>

#include "kitti/evaluation.h"
#include "kitti/pose_errors.h"

namespace keylift::kitti {

struct EvalInputOptions {
  // A label_2 folder, or a KITTI root (then <root>/training/label_2) or a
  // folder holding label_2/.
  std::string ground_truth;
  // A folder of <id>.txt result files (16 columns), or a folder whose data/
  // holds them (the devkit's layout).
  std::string results;
  // Optional ImageSets file; without it the split is every label file.
  std::string split_file;
  int num_threads = 1;
};

struct EvalInput {
  std::vector<EvalFrame> frames;     // the frames with a result file, id order
  std::string ground_truth_dir;      // resolved label_2 folder
  std::string results_dir;           // resolved results folder
  int num_split_frames = 0;          // ids in the split (or label files)
  int num_result_files = 0;          // *.txt files in the results folder
  // Result files whose id is not in the split: skipped, listed here.
  std::vector<std::string> skipped_outside_split;
};

// Throws std::runtime_error naming the file (and line) for: no result files,
// a result line without exactly 16 columns, NaN/inf/non-numbers, a result
// frame without a ground-truth file, a malformed ground-truth file, a
// missing split file.
EvalInput LoadEvalInput(const EvalInputOptions& options);

// What an evaluation run measured, for EvaluationJson.
struct EvaluationReport {
  std::string split;                          // the split file, "" for none
  std::vector<std::string> set_names;         // "0.5", "0.7": one per results entry
  std::vector<EvaluationResult> results;
  PoseErrors pose;
  double pose_min_iou = 0.5;
  double load_s = 0.0, evaluate_s = 0.0, total_s = 0.0;
  int threads = 1;
};

// The document `keylift eval --json` writes and keylift.evaluate() returns
// (one writer for both): input counts, per IoU set / class / metric /
// difficulty the AP, AOS and precision-recall curves, the pose errors, the
// timings. Pretty-printed, ending in a newline; bytes of a path that are not
// UTF-8 become U+FFFD.
std::string EvaluationJson(const EvalInput& input, const EvaluationReport& report);

}  // namespace keylift::kitti
