#include "kitti/label.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "kitti/text_io.h"
#include "solver/plausibility.h"
#include "util/file_io.h"

namespace keylift::kitti {

namespace {

using internal::ParseFinite;
using internal::ParseInteger;
using internal::ThrowAt;

constexpr const char* kColumnNames[16] = {
    "type", "truncation", "occlusion", "alpha", "x1", "y1", "x2", "y2",
    "h",    "w",          "l",         "x",     "y",  "z",  "rotation_y",
    "score"};

}  // namespace

namespace {

// required_columns: 0 accepts 15 or 16, otherwise exactly that many.
std::vector<Object> Parse(std::string_view text, const std::string& path, int required_columns) {
  std::vector<Object> objects;
  std::vector<std::string_view> tokens;
  tokens.reserve(17);
  internal::ForEachTokenizedLine(text, &tokens, [&](int line_number) {
    if (tokens.size() != 15 && tokens.size() != 16) {
      ThrowAt(path, line_number,
              "expected 15 (label) or 16 (result) columns, got " +
                  std::to_string(tokens.size()));
    }
    if (required_columns == 16 && tokens.size() != 16) {
      ThrowAt(path, line_number,
              "result line has 15 columns, expected 16 (the score is missing)");
    }
    Object o;
    o.type = std::string(tokens[0]);
    double v[16];
    for (size_t i = 1; i < tokens.size(); ++i) {
      if (i == 2) continue;
      v[i] = ParseFinite(tokens[i], path, line_number, kColumnNames[i]);
    }
    // Plausibility (solver/plausibility.h): |dims| <= 100 m keeps KITTI's
    // DontCare -1, |location| <= 1e4 m its -1000.
    for (int i = 8; i <= 13; ++i) {
      const std::string problem = limits::MagnitudeProblem(
          v[i], i <= 10 ? limits::kMaxDimensionM : limits::kMaxDistanceM, kColumnNames[i], "m");
      if (!problem.empty()) ThrowAt(path, line_number, problem);
    }
    o.truncation = v[1];
    o.occlusion = ParseInteger(tokens[2], path, line_number, kColumnNames[2]);
    o.alpha = v[3];
    o.box2d = Eigen::Vector4d(v[4], v[5], v[6], v[7]);
    o.box.dims = Dimensions{v[8], v[9], v[10]};
    o.box.location_in_cam = Eigen::Vector3d(v[11], v[12], v[13]);
    o.box.yaw = v[14];
    if (tokens.size() == 16) o.score = v[15];
    objects.push_back(std::move(o));
  });
  return objects;
}

}  // namespace

std::vector<Object> ParseLabelText(std::string_view text, const std::string& path) {
  return Parse(text, path, 0);
}

std::vector<Object> ParseResultText(std::string_view text, const std::string& path) {
  return Parse(text, path, 16);
}

std::vector<Object> ReadLabelFile(const std::string& path) {
  return Parse(util::ReadWholeFile(path), path, 0);
}

std::vector<Object> ReadResultFile(const std::string& path) {
  return Parse(util::ReadWholeFile(path), path, 16);
}

std::string FormatLabelLine(const Object& o) {
  char buffer[512];
  int n = std::snprintf(
      buffer, sizeof(buffer),
      "%s %.2f %d %.2f %.2f %.2f %.2f %.2f %.2f %.2f %.2f %.2f %.2f %.2f %.2f",
      o.type.c_str(), o.truncation, o.occlusion, o.alpha, o.box2d(0),
      o.box2d(1), o.box2d(2), o.box2d(3), o.box.dims.h, o.box.dims.w,
      o.box.dims.l, o.box.location_in_cam.x(), o.box.location_in_cam.y(),
      o.box.location_in_cam.z(), o.box.yaw);
  std::string line(buffer, n > 0 ? static_cast<size_t>(n) : 0);
  if (o.score) {
    n = std::snprintf(buffer, sizeof(buffer), " %.6g", *o.score);
    line.append(buffer, n > 0 ? static_cast<size_t>(n) : 0);
  }
  return line;
}

std::string FormatLabelText(const std::vector<Object>& objects, const std::string& path) {
  std::string contents;
  for (const Object& o : objects) {
    if (o.type.empty() ||
        o.type.find_first_of(" \t\r\n") != std::string::npos) {
      throw std::runtime_error(path + ": object type '" + o.type +
                               "' is empty or contains blanks");
    }
    const bool finite =
        std::isfinite(o.truncation) && std::isfinite(o.alpha) &&
        o.box2d.allFinite() && o.box.dims.AsHwl().allFinite() &&
        o.box.location_in_cam.allFinite() && std::isfinite(o.box.yaw) &&
        (!o.score || std::isfinite(*o.score));
    if (!finite) {
      throw std::runtime_error(path + ": object of type '" + o.type +
                               "' has a non-finite value");
    }
    contents += FormatLabelLine(o);
    contents += '\n';
  }
  return contents;
}

void WriteLabelFile(const std::string& path, const std::vector<Object>& objects) {
  util::WriteFileAtomically(path, FormatLabelText(objects, path));
}

}  // namespace keylift::kitti
