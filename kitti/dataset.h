// Dataset: paths into a KITTI object root laid out as published
//
//   <root>/training/{image_2, label_2, calib, keypoints_2}/<id>.{png,txt}
//   <root>/testing/{image_2, calib}/<id>.{png,txt}
//   <root>/ImageSets/{train, val, test}.txt
//
// It only builds paths and lists which frame ids exist; reading goes through
// ReadLabelFile / ReadCalibFile.
//
// Example:
//   keylift::kitti::Dataset kitti("/data/kitti");               // training/
//   for (const std::string& id : kitti.FrameIds()) {
//     auto objects = keylift::kitti::ReadLabelFile(kitti.LabelPath(id));
//   }
#pragma once

#include <string>
#include <vector>

namespace keylift::kitti {

enum class Split { kTraining, kTesting };

// "000042" for 42. Throws std::invalid_argument for a negative index.
std::string FrameId(int index);

class Dataset {
 public:
  // Throws std::runtime_error when <root>/training (or testing) is not a folder.
  explicit Dataset(const std::string& root, Split split = Split::kTraining);

  const std::string& root() const { return root_; }
  // <root>/training or <root>/testing.
  const std::string& split_dir() const { return split_dir_; }

  std::string ImagePath(const std::string& id) const;      // image_2/<id>.png
  std::string LabelPath(const std::string& id) const;      // label_2/<id>.txt
  std::string CalibPath(const std::string& id) const;      // calib/<id>.txt
  std::string KeypointsPath(const std::string& id) const;  // keypoints_2/<id>.txt
  std::string ImageSetPath(const std::string& name) const;  // ImageSets/<name>.txt

  bool HasImage(const std::string& id) const;
  bool HasLabel(const std::string& id) const;
  bool HasCalib(const std::string& id) const;
  bool HasKeypoints(const std::string& id) const;

  // Sorted ids of the files in one sub-folder ("label_2", "image_2", ...);
  // empty when the folder is missing.
  std::vector<std::string> IdsIn(const std::string& subfolder) const;
  // The frames of this split: ids of label_2, or of image_2 when there are
  // no labels (testing).
  std::vector<std::string> FrameIds() const;

 private:
  std::string root_;
  std::string split_dir_;
};

// Sorted stems of the files in `dir` whose name ends with `extension`
// (".txt"); throws std::runtime_error when dir is not a readable folder.
std::vector<std::string> ListIds(const std::string& dir, const std::string& extension);

}  // namespace keylift::kitti
