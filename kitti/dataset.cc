#include "kitti/dataset.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <system_error>

namespace keylift::kitti {

namespace fs = std::filesystem;

std::string FrameId(int index) {
  if (index < 0) throw std::invalid_argument("FrameId: negative index " + std::to_string(index));
  char buffer[16];
  std::snprintf(buffer, sizeof(buffer), "%06d", index);
  return buffer;
}

Dataset::Dataset(const std::string& root, Split split)
    : root_(root),
      split_dir_((fs::path(root) / (split == Split::kTraining ? "training" : "testing"))
                     .string()) {
  std::error_code ec;
  if (!fs::is_directory(split_dir_, ec)) {
    throw std::runtime_error(split_dir_ + ": not a folder (expected a KITTI object root)");
  }
}

std::string Dataset::ImagePath(const std::string& id) const {
  return split_dir_ + "/image_2/" + id + ".png";
}
std::string Dataset::LabelPath(const std::string& id) const {
  return split_dir_ + "/label_2/" + id + ".txt";
}
std::string Dataset::CalibPath(const std::string& id) const {
  return split_dir_ + "/calib/" + id + ".txt";
}
std::string Dataset::KeypointsPath(const std::string& id) const {
  return split_dir_ + "/keypoints_2/" + id + ".txt";
}
std::string Dataset::ImageSetPath(const std::string& name) const {
  return root_ + "/ImageSets/" + name + ".txt";
}

namespace {
bool IsFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec);
}
}  // namespace

bool Dataset::HasImage(const std::string& id) const { return IsFile(ImagePath(id)); }
bool Dataset::HasLabel(const std::string& id) const { return IsFile(LabelPath(id)); }
bool Dataset::HasCalib(const std::string& id) const { return IsFile(CalibPath(id)); }
bool Dataset::HasKeypoints(const std::string& id) const {
  return IsFile(KeypointsPath(id));
}

std::vector<std::string> ListIds(const std::string& dir, const std::string& extension) {
  std::error_code ec;
  fs::directory_iterator it(dir, ec);
  if (ec) throw std::runtime_error(dir + ": cannot list folder (" + ec.message() + ")");
  std::vector<std::string> ids;
  for (; it != fs::directory_iterator(); it.increment(ec)) {
    if (ec) throw std::runtime_error(dir + ": cannot list folder (" + ec.message() + ")");
    const std::string name = it->path().filename().string();
    if (name.size() <= extension.size() ||
        name.compare(name.size() - extension.size(), extension.size(), extension) != 0) {
      continue;
    }
    std::error_code file_ec;
    if (!it->is_regular_file(file_ec)) continue;
    ids.push_back(name.substr(0, name.size() - extension.size()));
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::vector<std::string> Dataset::IdsIn(const std::string& subfolder) const {
  const std::string dir = split_dir_ + "/" + subfolder;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return {};
  return ListIds(dir, subfolder == "image_2" ? ".png" : ".txt");
}

std::vector<std::string> Dataset::FrameIds() const {
  std::vector<std::string> ids = IdsIn("label_2");
  if (ids.empty()) ids = IdsIn("image_2");
  return ids;
}

}  // namespace keylift::kitti
