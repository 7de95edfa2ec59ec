// KITTI object labels and results: one text line per object, the layout of
// the KITTI object devkit (readme.txt of devkit_object):
//
//   type truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y [score]
//
// Ground-truth files (label_2) have 15 columns, result files 16 (a score).
// Dimensions are KITTI order (h, w, l); the location is the bottom centre of
// the box in camera 0 (see solver/box3d.h).
//
// Example:
//   std::vector<keylift::kitti::Object> objects =
//       keylift::kitti::ReadLabelFile("training/label_2/000001.txt");
//   for (const auto& o : objects) if (o.type == "Car") { ... o.box.dims.h ... }
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "solver/box3d.h"

namespace keylift::kitti {

struct Object {              // one label_2 line
  std::string type;          // "Car", "Van", "DontCare", ...
  double truncation = 0.0;   // [0,1] in ground truth (results often write -1)
  int occlusion = 0;         // 0..3 in ground truth (results often write -1)
  double alpha = 0.0;        // observation angle, rad
  Eigen::Vector4d box2d = Eigen::Vector4d::Zero();  // x1, y1, x2, y2 (pixels)
  Box3d box;                 // dims (h,w,l), location_in_cam (bottom centre), yaw
  std::optional<double> score;  // present in result files (16 columns)
};

// Reads a label or result file. Lines have 15 or 16 columns separated by
// blanks; blank lines are skipped; every number must be finite, dims within
// +-100 m and the location within +-1e4 m (solver/plausibility.h); a leading
// UTF-8 byte-order mark is skipped. An empty file
// is a frame without objects. Throws std::runtime_error("path:line: problem")
// (or "path: cannot open ...").
std::vector<Object> ReadLabelFile(const std::string& path);

// Parses the text of a label file; `path` is only used in error messages.
std::vector<Object> ParseLabelText(std::string_view text,
                                   const std::string& path);

// Result files: like ReadLabelFile but every line must have 16 columns
// ("path:line: result line has 15 columns, expected 16 (the score is missing)").
std::vector<Object> ReadResultFile(const std::string& path);
std::vector<Object> ParseResultText(std::string_view text, const std::string& path);

// Writes one line per object (FormatLabelLine), atomically: a temporary file
// in the same folder, then rename. Throws std::runtime_error on I/O failure.
void WriteLabelFile(const std::string& path, const std::vector<Object>& objects);
// The text WriteLabelFile writes (same checks; `path` names the file in errors).
std::string FormatLabelText(const std::vector<Object>& objects, const std::string& path);

// One line, no newline, in the KITTI layout: every field %.2f like the devkit
// files (occlusion %d); the score, when present, with %.6g so that rankings of
// close scores survive the round trip.
std::string FormatLabelLine(const Object& o);

}  // namespace keylift::kitti
