// KITTI object calibration files (training/calib/<id>.txt):
//
//   P0: 12 numbers   P1: ...   P2: ...   P3: ...     (3x4, row-major)
//   R0_rect: 9 numbers                                (3x3, row-major)
//   Tr_velo_to_cam: 12 numbers   Tr_imu_to_velo: 12 numbers (3x4)
//
// Variants accepted on reading: `R_rect` for R0_rect, `Tr_velo_cam` /
// `Tr_imu_velo` (tracking benchmark spellings); a missing Tr_imu_to_velo is
// [I | 0]; other keys (e.g. calib_time) are ignored. Strict: every present
// matrix must have exactly its number of finite values, a key may appear once,
// and P0..P3, R0_rect, Tr_velo_to_cam are required. P2 must also be a
// plausible camera (solver/plausibility.h: focal length, principal point,
// translation), refused as "path:line: P2: focal length fx = -707 px ...".
//
// Example:
//   keylift::kitti::Calib calib = keylift::kitti::ReadCalibFile("calib/000001.txt");
//   keylift::Camera camera = calib.camera2();   // projects camera-0 points
#pragma once

#include <string>
#include <string_view>

#include <Eigen/Core>

#include "solver/camera.h"

namespace keylift::kitti {

struct Calib {
  Eigen::Matrix<double, 3, 4> P0 = Eigen::Matrix<double, 3, 4>::Identity();
  Eigen::Matrix<double, 3, 4> P1 = Eigen::Matrix<double, 3, 4>::Identity();
  Eigen::Matrix<double, 3, 4> P2 = Eigen::Matrix<double, 3, 4>::Identity();
  Eigen::Matrix<double, 3, 4> P3 = Eigen::Matrix<double, 3, 4>::Identity();
  Eigen::Matrix3d R0_rect = Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 3, 4> Tr_velo_to_cam = Eigen::Matrix<double, 3, 4>::Identity();
  Eigen::Matrix<double, 3, 4> Tr_imu_to_velo = Eigen::Matrix<double, 3, 4>::Identity();

  // The left colour camera (the one label_2 boxes live in). Throws
  // std::invalid_argument when P2 is not a valid projection (see Camera).
  Camera camera2() const;
};

// Throws std::runtime_error("path:line: problem") / ("path: missing P2").
Calib ReadCalibFile(const std::string& path);
Calib ParseCalibText(std::string_view text, const std::string& path);

// Writes all seven matrices with %.12e, KITTI's layout, atomically.
void WriteCalibFile(const std::string& path, const Calib& calib);
// The text WriteCalibFile writes; `path` names the file in errors.
std::string FormatCalibText(const Calib& calib, const std::string& path);

}  // namespace keylift::kitti
