// Training data of the keylift network: KITTI-layout folders (keylift synth
// output, or real KITTI after keylift label) and scenes generated on the fly
// by the synth library, both turned into TrainingSample at the network's
// input size.
//
// Input size and P2. An image of W0 x H0 pixels is resized to W x H (the
// config's input size). With KITTI's pixel-index coordinates (pixel i has its
// centre at i), a point at u maps to u' = (u + 1/2) sx - 1/2, sx = W / W0
// (likewise v), so P2's first two rows become
//   row0' = sx row0 + (sx - 1) / 2 row2,   row1' = sy row1 + (sy - 1) / 2 row2
// and the resized image is exactly the camera P2' (ScaleProjection). 2D boxes
// and keypoints map with the same rule. This is the one place the half-pixel
// convention is written down; everything else calls these functions.
//
// No torch in this header.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "cad_models/template_library.h"
#include "network/config.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "solver/box3d.h"
#include "solver/cad_template.h"

namespace keylift::network {

struct TrainingObject {
  Eigen::Vector4d box2d = Eigen::Vector4d::Zero();  // x1, y1, x2, y2 (input pixels)
  std::array<Eigen::Vector2d, kNumKeypoints> uv_in_image;
  std::array<bool, kNumKeypoints> visible{};
  Dimensions dims;
  double alpha = 0.0;
  int template_id = 0;
  Box3d box;  // the ground-truth 3D box (camera 0)
};

struct TrainingSample {
  std::string id;
  cv::Mat image;  // CV_8UC3 BGR at the network input size
  Eigen::Matrix<double, 3, 4> projection = Eigen::Matrix<double, 3, 4>::Zero();  // P2 of `image`
  std::vector<TrainingObject> cars;
  std::vector<kitti::Object> labels;  // every label_2 line at the original resolution (eval)
  Eigen::Matrix<double, 3, 4> original_projection = Eigen::Matrix<double, 3, 4>::Zero();
  int original_width = 0;
  int original_height = 0;
};

// P2 of an image resized by (sx, sy) (see the file comment).
Eigen::Matrix<double, 3, 4> ScaleProjection(const Eigen::Matrix<double, 3, 4>& projection,
                                            double sx,
                                            double sy);
// A pixel (pixel-index coordinates) of the original image in the resized one.
Eigen::Vector2d ScalePixel(const Eigen::Vector2d& uv, double sx, double sy);

// Builds a sample at width x height from a full image, its P2, its labels and
// keypoint labels (same order). Cars are the labelled Car objects whose
// resized 2D box is at least min_box_height px tall. Throws
// std::invalid_argument for an empty image or mismatched label counts.
TrainingSample MakeSample(const std::string& id,
                          const cv::Mat& image,
                          const Eigen::Matrix<double, 3, 4>& projection,
                          const std::vector<kitti::Object>& labels,
                          const std::vector<kitti::KeypointLabel>& keypoints,
                          int width,
                          int height,
                          double min_box_height = 6.0);

// One frame of a KITTI-layout folder with its labels, as read from disk.
struct LabelledFrame {
  std::string id;
  cv::Mat image;  // as cv::imread gives it with the caller's flags
  kitti::Calib calib;
  std::vector<kitti::Object> labels;             // label_2
  std::vector<kitti::KeypointLabel> keypoints;   // keypoints_2, one line per label; empty if absent
  bool has_keypoints = false;
};

// Reads frame `id`: image_2 (cv::imread with `imread_flags`), calib, label_2
// and, when present, keypoints_2. Throws std::runtime_error naming the file
// for an unreadable image, a bad calib or label file, a keypoints_2 file whose
// line count is not label_2's, or (require_keypoints) no keypoints_2 file.
// The readers of keylift train, keylift calibrate and Validate.
LabelledFrame ReadLabelledFrame(const kitti::Dataset& dataset,
                                const std::string& id,
                                int imread_flags,
                                bool require_keypoints);

// Mirrors a sample left-right: image, P2 (cx -> W - 1 - cx, t_x -> -t_x),
// boxes, keypoints (left/right names swapped), alpha -> pi - alpha.
void FlipSample(TrainingSample* sample);

// Photometric augmentation of sample->image in place (PhotometricConfig in
// network/config.h); the labels are unchanged. Deterministic: the same seed
// gives the same bytes.
void PhotometricAugment(TrainingSample* sample, const PhotometricConfig& config, uint64_t seed);

// Keypoint j of a car is keypoint kMirroredKeypoint[j] of its mirror image
// (left and right swapped; DESIGN.md's keypoint order).
inline constexpr int kMirroredKeypoint[kNumKeypoints] = {1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12};

// The projection of a left-right mirrored image `width` pixels wide:
// F P diag(-1, 1, 1, 1), F: u -> width - 1 - u (pixel centres at integers).
Eigen::Matrix<double, 3, 4> MirrorProjection(const Eigen::Matrix<double, 3, 4>& projection, int width);

// A source of samples; Get() is thread-safe and deterministic in its index.
class SampleSource {
 public:
  virtual ~SampleSource() = default;
  virtual int64_t size() const = 0;
  virtual TrainingSample Get(int64_t index) const = 0;
  virtual std::string Describe() const = 0;
};

// A KITTI-layout folder: training/{image_2, calib, label_2, keypoints_2}.
// `split` names ImageSets/<split>.txt, or "" for every labelled frame.
// Throws std::runtime_error naming the folder when it has no usable frame.
std::unique_ptr<SampleSource> MakeKittiSource(const std::string& root,
                                              const std::string& split,
                                              int width,
                                              int height);

// `count` scenes drawn on the fly by synth::DatasetGenerator with `seed`
// (frame i = FrameSeed(seed, i)), the default KITTI-like camera at 1242 x 375.
std::unique_ptr<SampleSource> MakeSynthSource(const std::vector<cad::TemplateEntry>& templates,
                                              uint64_t seed,
                                              int64_t count,
                                              int width,
                                              int height);

// Several sources one after the other.
std::unique_ptr<SampleSource> ConcatSources(std::vector<std::unique_ptr<SampleSource>> sources);

}  // namespace keylift::network
