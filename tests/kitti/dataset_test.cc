#include "kitti/dataset.h"

#include <gtest/gtest.h>

#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

using testing::TempDir;

TEST(DatasetTest, PathsAndIds) {
  TempDir dir;
  dir.Write("training/label_2/000002.txt", "");
  dir.Write("training/label_2/000001.txt", "");
  dir.Write("training/label_2/notes.md", "");
  dir.Write("training/calib/000001.txt", "");
  dir.Write("training/image_2/000001.png", "");
  const Dataset kitti(dir.path().string());
  EXPECT_EQ(kitti.LabelPath("000001"), dir.Path("training/label_2/000001.txt"));
  EXPECT_EQ(kitti.ImagePath("000001"), dir.Path("training/image_2/000001.png"));
  EXPECT_EQ(kitti.KeypointsPath("000001"), dir.Path("training/keypoints_2/000001.txt"));
  EXPECT_EQ(kitti.ImageSetPath("val"), dir.Path("ImageSets/val.txt"));
  EXPECT_EQ(kitti.FrameIds(), (std::vector<std::string>{"000001", "000002"}));
  EXPECT_EQ(kitti.IdsIn("image_2"), (std::vector<std::string>{"000001"}));
  EXPECT_TRUE(kitti.IdsIn("keypoints_2").empty());
  EXPECT_TRUE(kitti.HasCalib("000001"));
  EXPECT_FALSE(kitti.HasCalib("000002"));
  EXPECT_TRUE(kitti.HasImage("000001"));
  EXPECT_FALSE(kitti.HasKeypoints("000001"));
}

TEST(DatasetTest, TestingFallsBackToImages) {
  TempDir dir;
  dir.Write("testing/image_2/000005.png", "");
  const Dataset kitti(dir.path().string(), Split::kTesting);
  EXPECT_EQ(kitti.FrameIds(), (std::vector<std::string>{"000005"}));
}

TEST(DatasetTest, Errors) {
  EXPECT_THROW(Dataset("/nonexistent"), std::runtime_error);
  EXPECT_THROW(ListIds("/nonexistent", ".txt"), std::runtime_error);
  EXPECT_EQ(FrameId(42), "000042");
  EXPECT_THROW(FrameId(-1), std::invalid_argument);
}

}  // namespace
}  // namespace keylift::kitti
