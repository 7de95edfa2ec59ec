#include "network/detection_json.h"

#include "solver/lifting.h"
#include "solver/pose_refiner.h"

namespace keylift::network {
namespace {

nlohmann::json BoxJson(const Box3d& box) {
  return {{"location_in_cam", {box.location_in_cam.x(), box.location_in_cam.y(), box.location_in_cam.z()}},
          {"dims_hwl", {box.dims.h, box.dims.w, box.dims.l}},
          {"yaw", box.yaw}};
}

}  // namespace

nlohmann::json DetectionJson(const Detection& d, const std::vector<CadTemplate>& templates) {
  nlohmann::json keypoints = nlohmann::json::array();
  for (int j = 0; j < kNumKeypoints; ++j) {
    keypoints.push_back({{"name", kKeypointNames[j]},
                         {"uv", {d.keypoints[j].x(), d.keypoints[j].y()}},
                         {"visibility", d.visibility[j]},
                         {"sigma_px", d.keypoint_sigma_px[j]},
                         {"used", d.keypoint_used[j]}});
  }
  nlohmann::json j = {{"box2d", {d.box2d(0), d.box2d(1), d.box2d(2), d.box2d(3)}},
                      {"score", d.score},
                      {"class_score", d.class_score},
                      {"keypoints", keypoints},
                      {"orientation", {{"alpha", d.orientation.alpha}, {"sigma", d.orientation.sigma}}},
                      {"dims_hwl", {d.dims.h, d.dims.w, d.dims.l}},
                      {"template_id", d.template_id},
                      {"template", templates[d.template_id].name},
                      {"template_probs", d.template_probs},
                      {"lift_status", LiftStatusName(d.lift.status)}};
  if (d.lift.status == LiftStatus::kOk) j["lifted"] = BoxJson(d.lift.box);
  if (d.lift_depth_sigma_m > 0.0) j["lift_depth_sigma_m"] = d.lift_depth_sigma_m;
  if (d.lift.status == LiftStatus::kOk) j["lift_keypoints_fitted"] = d.lift.keypoints_fitted;  // 0: pair lift
  if (d.lift.status == LiftStatus::kOk && d.lift.keypoints_fitted > 0) {
    j["lift_fit"] = {{"chi2", d.lift_chi2}, {"dof", d.lift_dof}, {"residual_scale", d.lift_residual_scale}};
  }
  if (d.has_box3d) j["geometric_confidence"] = d.geometric_confidence;
  if (d.lift_from_hidden_pair) j["lift_from_hidden_pair"] = true;
  if (d.cut_side_keypoints > 0) j["cut_side_keypoints"] = d.cut_side_keypoints;
  auto matrix_json = [](const Eigen::Matrix4d& m) {
    nlohmann::json values = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) values.push_back(m(r, c));
    }
    return values;
  };
  if (d.lift_covariance) j["lift_covariance_xyz_yaw"] = matrix_json(*d.lift_covariance);
  if (!d.refined && d.ground_corrected) {  // --frame-ground without --refine moved the lifted box
    j["ground_corrected"] = BoxJson(d.box);
    j["ground_scale"] = d.ground_scale;
    if (d.ground_covariance) j["ground_covariance_xyz_yaw"] = matrix_json(*d.ground_covariance);
  }
  if (d.refined) {
    j["refined"] = BoxJson(d.refinement.box);
    if (d.refinement.covariance) {
      j["refine_fit"] = {{"chi2", d.refine_chi2}, {"dof", d.refine_dof}, {"residual_scale", d.refine_residual_scale}};
    }
    j["quality_flags"] = QualityFlagsToString(d.refinement.quality_flags);
    if (d.refinement.covariance) j["covariance_xyz_yaw"] = matrix_json(*d.refinement.covariance);
    if (d.ground_corrected) j["ground_scale"] = d.ground_scale;  // --frame-ground moved "refined"
  }
  return j;
}

}  // namespace keylift::network
