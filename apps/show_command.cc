// keylift show: one KITTI frame with its ground truth drawn on it: 2D boxes,
// projected 3D boxes, each car's template wireframe (the edges of its faces
// that the z-buffer shows) and its 14 keypoints (visible filled, hidden
// hollow); optionally a result set's boxes in red.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "apps/cli.h"
#include "apps/commands.h"
#include "apps/drawing.h"
#include "apps/image_header.h"
#include "cad_models/occluder_meshes.h"
#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "labelling/keypoint_labels.h"
#include "util/file_io.h"

namespace keylift {
namespace {

cv::Point2d ToCv(const Eigen::Vector2d& p) { return cv::Point2d(p.x(), p.y()); }

}  // namespace

int RunShow(int argc, char** argv) {
  CLI::App app{
      "Draw a KITTI frame's ground truth: 2D/3D boxes, template wireframes and "
      "keypoints (visible filled, hidden hollow)",
      "keylift show"};
  std::string kitti_root, id, results_dir, keypoints_dir, out, calib_fallback;
  std::string templates_path = cad::DefaultTemplatesPath();
  bool with_van = false;
  app.add_option("--kitti-root", kitti_root, "KITTI object root")->required();
  app.add_option("--id", id, "frame id, e.g. 000001")->required();
  app.add_option("--results", results_dir,
                 "KITTI result folder: its boxes are drawn in red");
  app.add_option("--keypoints", keypoints_dir,
                 "keypoints_2 folder to draw instead of computing the labels");
  app.add_option("--out", out, "output PNG")->required();
  app.add_option("--calib", calib_fallback,
                 "calib file when the frame has none");
  app.add_flag("--with-van", with_van, "label Van boxes too");
  app.add_option("--templates", templates_path, "templates.json")
      ->capture_default_str();
  if (const std::optional<int> code = ParseCommandLine(&app, argc, argv)) return *code;
  std::error_code fs_error;
  if (std::filesystem::is_directory(out, fs_error)) {
    throw UsageError(out + ": --out is a directory; give the PNG file to write");
  }
  const kitti::Dataset dataset(kitti_root);
  const std::vector<kitti::Object> objects =
      kitti::ReadLabelFile(dataset.LabelPath(id));
  const std::string calib_path =
      dataset.HasCalib(id) ? dataset.CalibPath(id) : calib_fallback;
  if (calib_path.empty()) {
    throw std::runtime_error(dataset.CalibPath(id) +
                             ": no calib file (pass --calib FILE)");
  }
  const Camera camera = kitti::ReadCalibFile(calib_path).camera2();
  cv::Mat image;
  if (dataset.HasImage(id)) {
    ReadPngSize(dataset.ImagePath(id));  // refuses absurd sizes before decoding
    image = cv::imread(dataset.ImagePath(id), cv::IMREAD_COLOR);
    if (image.empty())
      throw std::runtime_error(dataset.ImagePath(id) + ": cannot read image");
  } else {
    image = cv::Mat(375, 1242, CV_8UC3, cv::Scalar(40, 40, 40));
  }
  const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(templates_path);
  // Steps: the 4 of ComputeKeypointLabels, wireframes, boxes and keypoints.
  std::optional<Progress> progress;
  progress.emplace("show: " + id + " (" + std::to_string(objects.size()) + " objects), step", 6);
  labelling::KeypointLabelOptions options;
  options.with_van = with_van;
  options.progress = [&](int step, int) { progress->Update(step); };
  cad::RenderBuffers render;
  std::vector<kitti::KeypointLabel> labels = labelling::ComputeKeypointLabels(
      objects, camera.WithImageSize(image.cols, image.rows), templates, options, &render);
  if (!keypoints_dir.empty()) {
    const std::string path = keypoints_dir + "/" + id + ".txt";
    std::vector<kitti::KeypointLabel> read = kitti::ReadKeypointFile(path);
    if (read.size() != objects.size()) {
      throw std::runtime_error(path + ": " + std::to_string(read.size()) +
                               " lines for " + std::to_string(objects.size()) +
                               " label_2 objects");
    }
    for (size_t i = 0; i < read.size(); ++i) {
      if (read[i].template_id >= static_cast<int>(templates.size())) {
        throw std::runtime_error(
            path + ":" + std::to_string(i + 1) + ": template_id " +
            std::to_string(read[i].template_id) + " but " + templates_path +
            " has " + std::to_string(templates.size()) + " templates");
      }
    }
    labels = std::move(read);
  }

  // Wireframes: edges of the faces the z-buffer shows, per object.
  std::vector<std::set<int32_t>> shown_faces(objects.size());
  for (size_t i = 0; i < render.instance_id.size(); ++i) {
    if (render.instance_id[i] >= 0)
      shown_faces[render.instance_id[i]].insert(render.face_id[i]);
  }
  cv::Mat overlay = image.clone();
  for (size_t i = 0; i < objects.size(); ++i) {
    const kitti::Object& o = objects[i];
    if (shown_faces[i].empty() || !labelling::IsOccluderType(o.type)) continue;
    // Cars and vans with their template; the other occluders with their
    // simple mesh (cad_models/occluder_meshes.h).
    const bool car_or_van = o.type == "Car" || o.type == "Van";
    const cad::TriangleMesh& mesh =
        car_or_van ? templates[cad::AssignTemplate(o.box.dims, templates)].mesh
                   : *cad::OccluderMeshForType(o.type);
    for (int32_t f : shown_faces[i]) {
      cv::Point2d p[3];
      bool in_front = true;
      for (int v = 0; v < 3; ++v) {
        const Eigen::Vector3d vertex_in_cam =
            o.box.PointInCamera(mesh.vertices[mesh.faces[f](v)].cast<double>());
        // A vertex behind the camera projects mirrored: skip its face.
        in_front = in_front && camera.ProjectiveDepth(vertex_in_cam) > 0.1;
        p[v] = ToCv(camera.Project(vertex_in_cam));
      }
      if (!in_front) continue;
      for (int v = 0; v < 3; ++v) {
        cv::line(overlay, p[v], p[(v + 1) % 3], cv::Scalar(255, 255, 0), 1,
                 cv::LINE_AA);
      }
    }
  }
  cv::addWeighted(overlay, 0.35, image, 0.65, 0.0, image);
  progress->Update(5);

  for (size_t i = 0; i < objects.size(); ++i) {
    const kitti::Object& o = objects[i];
    const bool car = o.type == "Car" || o.type == "Van";
    const cv::Scalar box_colour =
        car ? cv::Scalar(0, 255, 0) : cv::Scalar(160, 160, 160);
    cv::rectangle(image, cv::Point2d(o.box2d(0), o.box2d(1)),
                  cv::Point2d(o.box2d(2), o.box2d(3)), box_colour, 1);
    if (o.type != "DontCare" && o.box.dims.IsValid()) {
      DrawBox3d(&image, camera, o.box,
                car ? cv::Scalar(0, 200, 255) : cv::Scalar(160, 160, 160));
    }
    const kitti::KeypointLabel& label = labels[i];
    if (!label.labelled()) continue;
    cv::putText(image, templates[label.template_id].cad.name,
                cv::Point2d(o.box2d(0), o.box2d(1) - 3),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 255, 0), 1,
                cv::LINE_AA);
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector2d& uv = label.uv_in_image[k];
      if (uv.x() == -1.0 && uv.y() == -1.0) continue;
      cv::circle(image, ToCv(uv), 3, KeypointColour(k),
                 label.visible[k] ? cv::FILLED : 1, cv::LINE_AA);
    }
  }
  if (!results_dir.empty()) {
    for (const kitti::Object& r :
         kitti::ReadLabelFile(results_dir + "/" + id + ".txt")) {
      cv::rectangle(image, cv::Point2d(r.box2d(0), r.box2d(1)),
                    cv::Point2d(r.box2d(2), r.box2d(3)), cv::Scalar(0, 0, 255),
                    1);
      if (r.box.dims.IsValid())
        DrawBox3d(&image, camera, r.box, cv::Scalar(0, 0, 255));
    }
  }
  progress->Update(6);
  // kitti's writer: a temporary name unique per writer, refused directories.
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", image, png)) throw std::runtime_error(out + ": PNG encoding failed");
  util::WriteFileAtomically(
      out, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
  progress.reset();  // ends its line
  std::cerr << "show: wrote " << out << "\n";
  return 0;
}

}  // namespace keylift
