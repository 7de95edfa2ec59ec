#include "kitti/calib.h"

#include <cstdio>
#include <stdexcept>
#include <vector>

#include "kitti/text_io.h"
#include "solver/plausibility.h"
#include "util/file_io.h"

namespace keylift::kitti {

namespace {

using internal::ThrowAt;

template <int R, int C>
void StoreRowMajor(const std::vector<double>& values, Eigen::Matrix<double, R, C>* m) {
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) (*m)(r, c) = values[r * C + c];
}

void AppendMatrix(const char* key, const double* row_major, int count, std::string* out) {
  *out += key;
  *out += ':';
  char buffer[32];
  for (int i = 0; i < count; ++i) {
    std::snprintf(buffer, sizeof(buffer), " %.12e", row_major[i]);
    *out += buffer;
  }
  *out += '\n';
}

template <int R, int C>
void AppendMatrix(const char* key, const Eigen::Matrix<double, R, C>& m, std::string* out) {
  double values[R * C];
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < C; ++c) values[r * C + c] = m(r, c);
  AppendMatrix(key, values, R * C, out);
}

}  // namespace

Camera Calib::camera2() const { return Camera(P2); }

Calib ParseCalibText(std::string_view text, const std::string& path) {
  Calib calib;
  std::vector<double> values;
  // Index into the slots below, by key spelling.
  struct Key {
    const char* name;
    int slot;
  };
  static const Key kKeys[] = {
      {"P0", 0},      {"P1", 1},          {"P2", 2},
      {"P3", 3},      {"R0_rect", 4},     {"R_rect", 4},
      {"Tr_velo_to_cam", 5}, {"Tr_velo_cam", 5}, {"Tr_imu_to_velo", 6},
      {"Tr_imu_velo", 6}};
  struct SlotState {
    const char* canonical;
    int count;
    bool required;
    int seen_line;
  };
  SlotState slots[7] = {{"P0", 12, true, 0},      {"P1", 12, true, 0},
                        {"P2", 12, true, 0},      {"P3", 12, true, 0},
                        {"R0_rect", 9, true, 0},  {"Tr_velo_to_cam", 12, true, 0},
                        {"Tr_imu_to_velo", 12, false, 0}};
  std::vector<std::string_view> tokens;
  internal::ForEachTokenizedLine(text, &tokens, [&](int line_number) {
    std::string_view key = tokens[0];
    size_t first_value = 1;
    if (key.size() > 1 && key.back() == ':') {
      key.remove_suffix(1);
    } else if (tokens.size() > 1 && tokens[1] == ":") {
      first_value = 2;
    } else {
      ThrowAt(path, line_number, "expected 'KEY: values', got '" +
                                     std::string(tokens[0]) + "'");
    }
    int slot = -1;
    for (const Key& k : kKeys) {
      if (key == k.name) slot = k.slot;
    }
    if (slot < 0) return;  // calib_time and other keys carry nothing we use
    SlotState& s = slots[slot];
    if (s.seen_line != 0) {
      ThrowAt(path, line_number, std::string(s.canonical) +
                                     " given twice (first on line " +
                                     std::to_string(s.seen_line) + ")");
    }
    s.seen_line = line_number;
    const int n = static_cast<int>(tokens.size() - first_value);
    if (n != s.count) {
      ThrowAt(path, line_number, std::string(key) + " needs " +
                                     std::to_string(s.count) + " values, got " +
                                     std::to_string(n));
    }
    values.clear();
    for (size_t i = first_value; i < tokens.size(); ++i) {
      values.push_back(internal::ParseFinite(tokens[i], path, line_number,
                                             std::string(key).c_str()));
    }
    switch (slot) {
      case 0: StoreRowMajor(values, &calib.P0); break;
      case 1: StoreRowMajor(values, &calib.P1); break;
      case 2: StoreRowMajor(values, &calib.P2); break;
      case 3: StoreRowMajor(values, &calib.P3); break;
      case 4: StoreRowMajor(values, &calib.R0_rect); break;
      case 5: StoreRowMajor(values, &calib.Tr_velo_to_cam); break;
      case 6: StoreRowMajor(values, &calib.Tr_imu_to_velo); break;
    }
  });
  for (const SlotState& s : slots) {
    if (s.required && s.seen_line == 0) {
      throw std::runtime_error(path + ": missing " + s.canonical);
    }
  }
  // P2 is the camera every command projects with: refuse implausible ones
  // here, where the file and line are known (solver/plausibility.h). KITTI's
  // image axes point right and down: focal lengths must be positive.
  const std::string problem = limits::ProjectionProblem(calib.P2);
  if (!problem.empty()) ThrowAt(path, slots[2].seen_line, "P2: " + problem);
  return calib;
}

Calib ReadCalibFile(const std::string& path) {
  return ParseCalibText(util::ReadWholeFile(path), path);
}

std::string FormatCalibText(const Calib& calib, const std::string& path) {
  std::string out;
  AppendMatrix("P0", calib.P0, &out);
  AppendMatrix("P1", calib.P1, &out);
  AppendMatrix("P2", calib.P2, &out);
  AppendMatrix("P3", calib.P3, &out);
  AppendMatrix("R0_rect", calib.R0_rect, &out);
  AppendMatrix("Tr_velo_to_cam", calib.Tr_velo_to_cam, &out);
  AppendMatrix("Tr_imu_to_velo", calib.Tr_imu_to_velo, &out);
  if (out.find("nan") != std::string::npos || out.find("inf") != std::string::npos) {
    throw std::runtime_error(path + ": calibration has a non-finite value");
  }
  return out;
}

void WriteCalibFile(const std::string& path, const Calib& calib) {
  util::WriteFileAtomically(path, FormatCalibText(calib, path));
}

}  // namespace keylift::kitti
