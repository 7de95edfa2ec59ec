#include "synth/dataset_generator.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "synth/random.h"
#include "util/file_io.h"

namespace keylift::synth {
namespace {

namespace fs = std::filesystem;

void CreateFolder(const std::string& dir) {
  std::error_code error;
  fs::create_directories(dir, error);
  if (error || !fs::is_directory(dir)) {
    throw std::runtime_error(dir + ": cannot create folder" +
                             (error ? ": " + error.message() : std::string()));
  }
}

}  // namespace

void GeneratorOptions::Check() const {
  scene.Check();
  labels.Check();
  if (!(val_fraction >= 0.0 && val_fraction <= 1.0)) {
    throw std::invalid_argument("GeneratorOptions: val_fraction = " +
                                std::to_string(val_fraction) + " is not in [0, 1]");
  }
  if (png_compression < -1 || png_compression > 9) {
    throw std::invalid_argument("GeneratorOptions: png_compression = " +
                                std::to_string(png_compression) + " is not in -1..9");
  }
}

std::vector<int> PngParams(int png_compression) {
  // No parameter selects OpenCV's speed preset; an explicit level makes
  // libpng try all five row filters.
  if (png_compression < 0) return {};
  return {cv::IMWRITE_PNG_COMPRESSION, png_compression, cv::IMWRITE_PNG_STRATEGY,
          cv::IMWRITE_PNG_STRATEGY_RLE};
}

bool IsValFrame(int index, double val_fraction) {
  return std::floor((index + 1) * val_fraction) > std::floor(index * val_fraction);
}

kitti::Calib SynthCalibFromP2(const Eigen::Matrix<double, 3, 4>& p2) {
  const Camera camera(p2);  // validates
  kitti::Calib calib;
  const Eigen::Matrix3d& k = camera.intrinsics();
  constexpr double kBaseline = 0.54;  // m, KITTI's colour/grey stereo baseline
  calib.P2 = p2;
  calib.P0.leftCols<3>() = k;
  calib.P0.col(3).setZero();
  calib.P1 = calib.P0;
  calib.P1.col(3) = k * Eigen::Vector3d(-kBaseline, 0.0, 0.0);
  calib.P3 = calib.P2;
  calib.P3.col(3) = k * (camera.translation() + Eigen::Vector3d(-kBaseline, 0.0, 0.0));
  calib.R0_rect.setIdentity();
  calib.Tr_velo_to_cam << 0, -1, 0, 0,  //
      0, 0, -1, 0,                      //
      1, 0, 0, 0;
  calib.Tr_imu_to_velo.setIdentity();
  return calib;
}

kitti::Calib DefaultSynthCalib() {
  return SynthCalibFromP2(Camera::KittiDefault().projection());
}

std::vector<cv::Mat> LoadBackgrounds(const std::string& dir) {
  std::error_code error;
  if (!fs::is_directory(dir, error)) {
    throw std::runtime_error(dir + ": backgrounds folder does not exist");
  }
  std::vector<std::string> paths;
  for (const fs::directory_entry& entry : fs::directory_iterator(dir)) {
    if (!entry.is_regular_file()) continue;
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) {
      return static_cast<char>(std::tolower(c));
    });
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
        ext == ".tiff" || ext == ".webp" || ext == ".ppm") {
      paths.push_back(entry.path().string());
    }
  }
  std::sort(paths.begin(), paths.end());
  std::vector<cv::Mat> photos;
  for (const std::string& path : paths) {
    cv::Mat photo = cv::imread(path, cv::IMREAD_COLOR);
    if (photo.empty()) throw std::runtime_error(path + ": cannot decode image");
    photos.push_back(photo);
  }
  if (photos.empty()) throw std::runtime_error(dir + ": no image files (png, jpg, ...)");
  return photos;
}

DatasetGenerator::DatasetGenerator(const std::vector<cad::TemplateEntry>& templates,
                                   CarDistribution distribution,
                                   kitti::Calib calib,
                                   std::vector<cv::Mat> backgrounds,
                                   GeneratorOptions options)
    : templates_(templates),
      distribution_(std::move(distribution)),
      calib_(std::move(calib)),
      camera_(calib_.P2),
      backgrounds_(std::move(backgrounds)),
      options_(std::move(options)),
      renderer_(templates_, &backgrounds_) {
  options_.Check();
  if (templates_.empty()) {
    throw std::invalid_argument("DatasetGenerator: empty template library");
  }
}

void DatasetGenerator::Generate(uint64_t seed, int frame_index, SynthFrame* frame) const {
  frame->scene = SampleScene(options_.scene, distribution_, templates_, camera_,
                             FrameSeed(seed, static_cast<uint64_t>(frame_index)),
                             static_cast<int>(backgrounds_.size()));
  renderer_.Render(frame->scene, &frame->render);
  frame->cars = ComputeCarLabels(frame->scene, renderer_, frame->render.buffers, options_.labels);
  frame->labels.clear();
  for (const CarLabel& car : frame->cars) frame->labels.push_back(car.object);
  labelling::KeypointLabelOptions keypoint_options;
  keypoint_options.rasteriser.num_threads = 1;  // frames are parallel
  frame->keypoints = ComputeCarKeypoints(frame->scene, frame->cars, templates_,
                                         frame->render.buffers, keypoint_options);
}

void DatasetGenerator::WriteDataset(const std::string& out_dir,
                                    int num_frames,
                                    uint64_t seed,
                                    int num_threads,
                                    const ProgressCallback& progress) const {
  if (num_frames < 0) {
    throw std::invalid_argument("WriteDataset: num_frames = " + std::to_string(num_frames));
  }
  if (num_threads < 1) {
    throw std::invalid_argument("WriteDataset: num_threads = " + std::to_string(num_threads));
  }
  const std::string training = out_dir + "/training";
  for (const char* sub : {"image_2", "label_2", "calib", "keypoints_2"}) {
    CreateFolder(training + "/" + sub);
  }
  CreateFolder(out_dir + "/ImageSets");
  // Temporaries of a run killed before its renames.
  for (const char* sub : {"training/image_2", "training/label_2", "training/calib",
                          "training/keypoints_2", "ImageSets"}) {
    util::RemoveStaleTemporaries(out_dir + "/" + sub);
  }
  const kitti::Dataset dataset(out_dir);

  std::atomic<int> next{0};
  std::atomic<bool> failed{false};
  std::mutex mutex;  // guards first_error, done and the progress callback
  std::exception_ptr first_error;
  int done = 0;
  auto worker = [&]() {
    SynthFrame frame;
    std::vector<uchar> png;
    const std::vector<int> png_params = PngParams(options_.png_compression);
    while (!failed) {
      const int index = next++;
      if (index >= num_frames) break;
      try {
        Generate(seed, index, &frame);
        const std::string id = kitti::FrameId(index);
        if (!cv::imencode(".png", frame.render.image, png, png_params)) {
          throw std::runtime_error(dataset.ImagePath(id) + ": PNG encoding failed");
        }
        // One unit: all four written to temporaries first, then renamed with
        // the label (what readers list frames by) last.
        util::AtomicFileGroup files;
        files.Add(dataset.ImagePath(id),
                  std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
        files.Add(dataset.CalibPath(id), kitti::FormatCalibText(calib_, dataset.CalibPath(id)));
        files.Add(dataset.KeypointsPath(id), kitti::FormatKeypointText(frame.keypoints));
        files.Add(dataset.LabelPath(id), kitti::FormatLabelText(frame.labels, dataset.LabelPath(id)));
        files.Commit();
        std::lock_guard<std::mutex> lock(mutex);
        ++done;
        if (progress) progress(done, num_frames);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (!first_error) first_error = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> threads;
  const int workers = std::min(num_threads, std::max(1, num_frames));
  try {
    for (int t = 1; t < workers; ++t) threads.emplace_back(worker);
  } catch (const std::exception&) {  // std::system_error or std::bad_alloc
    // No more threads (resource limits): the started ones and this one
    // write all frames; each frame's bytes depend only on its seed.
  }
  worker();
  for (std::thread& t : threads) t.join();
  if (first_error) std::rethrow_exception(first_error);

  std::vector<std::string> train_ids;
  std::vector<std::string> val_ids;
  for (int i = 0; i < num_frames; ++i) {
    (IsValFrame(i, options_.val_fraction) ? val_ids : train_ids).push_back(kitti::FrameId(i));
  }
  kitti::WriteImageSet(dataset.ImageSetPath("train"), train_ids);
  kitti::WriteImageSet(dataset.ImageSetPath("val"), val_ids);
}

}  // namespace keylift::synth
