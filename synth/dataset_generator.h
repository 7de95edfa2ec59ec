// DatasetGenerator: synthetic frames and whole KITTI-layout datasets.
//
//   <out>/training/image_2/<id>.png     rendered frame (PNG, BGR 8-bit)
//   <out>/training/label_2/<id>.txt     KITTI labels (scene_labels.h)
//   <out>/training/calib/<id>.txt       the camera (same for every frame)
//   <out>/training/keypoints_2/<id>.txt keypoint labels (kitti/keypoint_label.h)
//   <out>/ImageSets/train.txt, val.txt  frame ids, val_fraction of them in val
//
// Determinism: frame i is drawn from FrameSeed(seed, i) alone, so a dataset is
// the same bytes whatever num_threads is (threads only decide who renders
// which frame). Every file is written atomically (temporary file + rename),
// and a frame's four files as one unit: all four are written to temporaries,
// then renamed with label_2 last (util::AtomicFileGroup), so a
// frame listed by its label has its image, calib and keypoints. Temporaries
// of a killed run are removed by the next WriteDataset into the folder.
//
// Example:
//   keylift::synth::DatasetGenerator generator(templates, CarDistribution::Default(),
//                                              DefaultSynthCalib(), {}, options);
//   generator.WriteDataset("/tmp/synth", 100, /*seed=*/7, /*num_threads=*/2);
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "synth/car_distribution.h"
#include "synth/scene.h"
#include "synth/scene_labels.h"
#include "synth/scene_renderer.h"

namespace keylift::synth {

struct GeneratorOptions {
  SceneOptions scene;
  LabelOptions labels;
  double val_fraction = 0.2;  // share of frames listed in ImageSets/val.txt
  // zlib level 0..9 of the PNGs, or -1 for OpenCV's speed preset (SUB
  // filter, level 1, RLE): measured 14.5 ms against 24 ms for level 1 with
  // libpng's adaptive filters on a 1242x375 frame, 5% larger files.
  int png_compression = -1;
  void Check() const;         // throws std::invalid_argument
};

// The cv::imencode parameters for a png_compression setting.
std::vector<int> PngParams(int png_compression);

// One generated frame, in memory.
struct SynthFrame {
  Scene scene;
  RenderedScene render;
  std::vector<CarLabel> cars;                   // visible cars, Scene order
  std::vector<kitti::Object> labels;            // label_2 lines (= cars[i].object)
  std::vector<kitti::KeypointLabel> keypoints;  // keypoints_2 lines, same order
};

// (done, total) after each finished frame; called from worker threads, one
// call at a time.
using ProgressCallback = std::function<void(int, int)>;

class DatasetGenerator {
 public:
  // `templates` and the photos must outlive the generator. Throws
  // std::invalid_argument for bad options, an empty template library, or a
  // calib whose P2 is not a valid camera.
  DatasetGenerator(const std::vector<cad::TemplateEntry>& templates,
                   CarDistribution distribution,
                   kitti::Calib calib,
                   std::vector<cv::Mat> backgrounds,
                   GeneratorOptions options);

  // Renders and labels frame `frame_index` of a dataset seeded with `seed`.
  // Reuses `frame`'s buffers. Thread-safe.
  void Generate(uint64_t seed, int frame_index, SynthFrame* frame) const;

  // Writes frames [0, num_frames) as described in the file comment, with
  // num_threads workers (>= 1). Creates the folders; overwrites existing
  // files of the same ids. Throws std::runtime_error on I/O errors (the
  // first error of any worker, after all workers stopped).
  void WriteDataset(const std::string& out_dir,
                    int num_frames,
                    uint64_t seed,
                    int num_threads,
                    const ProgressCallback& progress = nullptr) const;

  const SceneRenderer& renderer() const { return renderer_; }
  const kitti::Calib& calib() const { return calib_; }
  const Camera& camera() const { return camera_; }

 private:
  const std::vector<cad::TemplateEntry>& templates_;
  CarDistribution distribution_;
  kitti::Calib calib_;
  Camera camera_;
  std::vector<cv::Mat> backgrounds_;
  GeneratorOptions options_;
  SceneRenderer renderer_;
};

// A KITTI-like calibration around P2 = Camera::KittiDefault(): P0 = K [I | 0],
// P1 and P3 the same cameras moved 0.54 m to the right (KITTI's stereo
// baseline), R0_rect = I, Tr_velo_to_cam the axis permutation from Velodyne
// axes (x forward, y left, z up) to camera axes with zero translation (there
// is no LiDAR in a synthetic scene), Tr_imu_to_velo = [I | 0].
kitti::Calib DefaultSynthCalib();
// The same with the given P2 (its K and t kept).
kitti::Calib SynthCalibFromP2(const Eigen::Matrix<double, 3, 4>& p2);

// Every image in `dir` that OpenCV reads (sorted by file name), as BGR 8-bit.
// Throws std::runtime_error naming the folder when it is missing or holds no
// readable image, or naming a file that cannot be decoded.
std::vector<cv::Mat> LoadBackgrounds(const std::string& dir);

// True when frame `index` goes to ImageSets/val.txt for this val_fraction
// (spread evenly: floor((i + 1) f) > floor(i f)).
bool IsValFrame(int index, double val_fraction);

}  // namespace keylift::synth
