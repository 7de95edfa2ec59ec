// SceneRenderer: turns a Scene into a picture and the z-buffer it was drawn
// from. Cars and distractors go through keylift::cad::Rasterise (one z-buffer
// for the whole frame, so mutual occlusion is exact); pixels the rasteriser
// leaves empty are ground or sky, found by intersecting the pixel's ray with
// the ground plane.
//
// Shading: Lambertian with ambient and one sun (flat, face normals from the
// rasteriser's face_id), car materials per pixel (paint with a highlight,
// glass reflecting the sky, tyres, head and tail lights, and at realism > 0
// wheel rims, licence plates and view-dependent window reflections;
// CarMaterialMap, from the template's keypoints, so any mesh given with
// keypoints works), window
// patterns on buildings, procedural asphalt/lane markings/kerb/sidewalk/verge
// textures filtered by the pixel's footprint on the ground, cast shadows of
// cars and tall boxes on the ground, a sky gradient (or a background photo)
// above the horizon (at realism > 0 with a dark tree line across the horizon),
// distance haze, then optional blur and sensor noise.
//
// Example:
//   keylift::synth::SceneRenderer renderer(templates);
//   keylift::synth::RenderedScene frame = renderer.Render(scene);
//   cv::imwrite("frame.png", frame.image);
#pragma once

#include <array>
#include <vector>

#include <opencv2/core.hpp>

#include "cad_models/rasteriser.h"
#include "synth/scene.h"

namespace keylift::synth {

struct RenderedScene {
  cv::Mat image;  // CV_8UC3, BGR, scene.height x scene.width
  // Instance ids: car i -> i, distractor j -> kFirstDistractorId + j, -1 ground/sky.
  cad::RenderBuffers buffers;
  // Ground coverage (0..255) of cast shadows and of the darkening under cars.
  cv::Mat shadow;
  cv::Mat contact;
};

// Where paint, glass, tyres and lights are on a car, from its template's
// keypoints: glass between the belt line (window-bottom keypoints) and the
// roof edge (window-top keypoints) on faces that are not roof; tyres inside
// the wheel circle (centre = wheel keypoint, radius = its height) on the
// outer sides; lights in a band around the headlight keypoints on the front
// face and mirrored onto the rear face. Evaluated per pixel, so the borders
// are straight whatever the mesh's triangulation.
struct CarMaterialMap {
  std::array<Eigen::Vector3d, 4> wheel;      // normalised keypoints
  std::array<Eigen::Vector3d, 2> headlight;  // normalised keypoints
  double glass_bottom_y = -0.6;              // normalised
  double glass_top_y = -0.95;

  // EU licence plate (ISO 7591 / DIN 74069: 520 x 110 mm), its centre this
  // far below the headlight keypoints (about bumper height on the templates:
  // 0.46 m on the sedan) and centred across the face.
  static constexpr double kPlateWidth = 0.52;   // m
  static constexpr double kPlateHeight = 0.11;  // m
  static constexpr double kPlateBorder = 0.012; // m, dark frame inside the size
  static constexpr double kPlateBelowHeadlight = 0.22;  // m
  // Rims: the metal disc covers this share of the tyre circle's radius.
  static constexpr double kRimRadius = 0.62;

  static CarMaterialMap FromTemplate(const CadTemplate& cad);
  // Material at a surface point of a car of these dims (object frame, metres)
  // whose face has this unit normal (object frame). The realism-0 materials.
  Material At(const Eigen::Vector3d& point_in_obj,
              const Eigen::Vector3d& normal_in_obj,
              const Dimensions& dims) const;
  // With `details` (realism > 0) the tyre circle also holds a rim
  // (kRim, inside kRimRadius) and the front and rear faces a plate (kPlate).
  // `pattern` (may be null) gets, for kRim, the metal's relief in [0, 1] (1:
  // spoke face or hub, low: the dark gaps between the spokes); for kPlate, 1
  // on the plate and 0 on its border; for kGlass, the height within the glass
  // band (0 at the roof edge, 1 at the belt line). Without `details` it
  // returns what the 3-argument At returns.
  Material At(const Eigen::Vector3d& point_in_obj,
              const Eigen::Vector3d& normal_in_obj,
              const Dimensions& dims,
              bool details,
              float* pattern) const;
  // Centre of the front (or rear) plate, object frame, metres.
  Eigen::Vector3d PlateCentre(const Dimensions& dims, bool front) const;
};

class SceneRenderer {
 public:
  // `backgrounds` (BGR CV_8UC3 photos, any size) are indexed by
  // Scene::background_index. The templates and photos must outlive the
  // renderer.
  explicit SceneRenderer(const std::vector<cad::TemplateEntry>& templates,
                         const std::vector<cv::Mat>* backgrounds = nullptr);

  // Thread-safe (const, no shared mutable state). Throws std::invalid_argument
  // when a car refers to a missing template or the background index is out
  // of range.
  RenderedScene Render(const Scene& scene) const;
  // The same into `out`, reusing its buffers (no page faults per frame when
  // a worker renders many frames of one size).
  void Render(const Scene& scene, RenderedScene* out) const;

  // The mesh instances of a scene as handed to the rasteriser (cars first,
  // then distractors), for label code that re-renders single cars.
  std::vector<cad::MeshInstance> Instances(const Scene& scene) const;


 private:
  const std::vector<cad::TemplateEntry>& templates_;
  const std::vector<cv::Mat>* backgrounds_;
  std::vector<CarMaterialMap> material_maps_;
  cad::TriangleMesh box_mesh_;
};

// A closed box with the normalised object convention (x, z in [-1/2, 1/2], y
// in [-1, 0]), 12 outward-facing triangles.
cad::TriangleMesh UnitBoxMesh();

}  // namespace keylift::synth
