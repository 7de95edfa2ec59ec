// KITTI labels of a rendered scene, computed from the frame's own z-buffer the
// way KITTI defines them:
//
//   2D box      by default (Box2dConvention::kProjected3dBox) KITTI's
//               convention: the rectangle around the 8 projected corners of
//               the 3D box, clipped to [0, width-1] x [0, height-1], whether
//               or not parts of the car are hidden (amodal). Measured on
//               KITTI train with one P2 for all frames (scripts/box_ratio.py
//               --calib): the labelled Car box is 1.01-1.02 of that
//               rectangle's height at every occlusion level 0-2 (24,650
//               cars), against 0.937 for the visible-pixel extent below.
//               kVisiblePixels: the extent of the car's visible pixels in the
//               instance buffer (x1 = leftmost pixel column, x2 = rightmost,
//               y1, y2 likewise, pixel-centre coordinates), the convention of
//               data sets written before 2026-12-15;
//   truncation  fraction of the rectangle around the 8 projected corners of
//               the 3D box that falls outside the image [-1/2, W-1/2] x
//               [-1/2, H-1/2];
//   occlusion   from the visible fraction f = visible pixels / pixels of the
//               car rendered alone (clipped to the image, so truncation does
//               not count as occlusion):
//                 f >= 0.98 -> 0 (fully visible; 0.80 before 2026-12-22:
//                                 on 600 frames of the recommended scenes
//                                 0.98 gives levels 0 / 1 of 49.2 / 27.3 %
//                                 against KITTI train's 46.8 / 28.5 %, 0.80
//                                 gave 58.6 / 18.0; docs/REALISM.md),
//                 f >= 0.40 -> 1 (partly occluded),
//                 f >  0    -> 2 (largely occluded),
//               and 3 (unknown) when fewer than min_visible_pixels pixels are
//               visible, or when level 2 falls on a car truncated by
//               unknown_min_truncation or more (KITTI's annotators gave
//               those 3: on KITTI train 1 of the 3,698 Cars truncated by
//               >= 0.1 is level 2 and 22 % are 3, while 25 % of the untruncated
//               ones are 2 and 0.2 % are 3; 95 % of its level-3 Cars are
//               truncated);
//               a car with no visible pixel gets no label at all;
//   alpha, yaw  alpha = yaw - atan2(x, z) (solver/geometry.h AlphaFromYaw);
//   keypoints   labelling::ComputeKeypointLabels (the code `keylift label` runs
//               on real KITTI, glass rules included) on all cars of the
//               scene; a keypoint it finds visible is then hidden when
//               distractors nearer than the keypoint minus the same
//               tolerance cover more than 1 - min_support of its bilinear
//               pixel neighbourhood in the frame's own z-buffer
//               (ComputeKeypointLabels renders only the labelled objects and
//               takes no buffers in).
#pragma once

#include <string>
#include <vector>

#include "cad_models/rasteriser.h"
#include "kitti/keypoint_label.h"
#include "labelling/keypoint_labels.h"
#include "kitti/label.h"
#include "synth/scene.h"
#include "synth/scene_renderer.h"

namespace keylift::synth {

// How a synthetic car's 2D box is defined (see the file comment).
enum class Box2dConvention {
  kProjected3dBox,  // KITTI: rectangle of the projected 3D box, clipped
  kVisiblePixels,   // tight box of the visible pixels
};

// "projected" / "visible"; ParseBox2dConvention throws std::invalid_argument
// naming the value for anything else.
const char* Box2dConventionName(Box2dConvention convention);
Box2dConvention ParseBox2dConvention(const std::string& name);

struct LabelOptions {
  Box2dConvention box2d = Box2dConvention::kProjected3dBox;
  double fully_visible_fraction = 0.98;   // f >= this: occlusion 0
  double partly_visible_fraction = 0.40;  // f >= this: occlusion 1, else 2
  int min_visible_pixels = 10;            // fewer (but > 0): occlusion 3
  // Level 2 on a car truncated by this or more is 3 (KITTI's "unknown", see
  // the file comment; 0.01 is KITTI's smallest truncation step). 1 turns the
  // rule off (a car truncated by 1 has no pixel): level 2, as in data sets
  // written before 2026-12-15 evening. In (0, 1].
  double unknown_min_truncation = 0.01;
  void Check() const;                     // throws std::invalid_argument
};

struct CarLabel {
  int car_index = 0;         // into Scene::cars (== its instance id)
  kitti::Object object;      // type "Car"
  int visible_pixels = 0;    // pixels of this car in the frame
  int unoccluded_pixels = 0; // pixels of this car rendered alone, in the image
  double visible_fraction = 0.0;
};

// Labels of the cars with at least one visible pixel, in Scene::cars order.
// `buffers` must be the frame's render of `scene` (SceneRenderer::Render).
std::vector<CarLabel> ComputeCarLabels(const Scene& scene,
                                       const SceneRenderer& renderer,
                                       const cad::RenderBuffers& buffers,
                                       const LabelOptions& options = LabelOptions());

// Keypoint labels of `cars` (ComputeCarLabels' output), one per car, same
// order. Every car of the scene is an occluder; distractors occlude through
// `buffers` (the frame's render). Precondition: each scene car's template_id
// is cad::AssignTemplate of its dims (SampleScene draws them so); throws
// std::invalid_argument otherwise.
std::vector<kitti::KeypointLabel> ComputeCarKeypoints(
    const Scene& scene,
    const std::vector<CarLabel>& cars,
    const std::vector<cad::TemplateEntry>& templates,
    const cad::RenderBuffers& buffers,
    const labelling::KeypointLabelOptions& options = labelling::KeypointLabelOptions());

}  // namespace keylift::synth
