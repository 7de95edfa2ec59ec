#include "kitti/image_sets.h"

#include <gtest/gtest.h>

#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

using testing::ExpectErrorContaining;
using testing::TempDir;

TEST(ImageSetsTest, RoundTripAndBlankLines) {
  TempDir dir;
  WriteImageSet(dir.Path("val.txt"), {"000001", "000002", "007480"});
  EXPECT_EQ(ReadImageSet(dir.Path("val.txt")),
            (std::vector<std::string>{"000001", "000002", "007480"}));
  EXPECT_EQ(ParseImageSetText("000003\r\n\n  000004 \n", "m"),
            (std::vector<std::string>{"000003", "000004"}));
}

TEST(ImageSetsTest, Errors) {
  ExpectErrorContaining([] { ParseImageSetText("000001\n000002 000003\n", "s.txt"); },
                        "s.txt:2: expected one frame id, got 2 tokens");
  ExpectErrorContaining([] { ReadImageSet("/nonexistent/val.txt"); },
                        "/nonexistent/val.txt: cannot open");
  TempDir dir;
  EXPECT_THROW(WriteImageSet(dir.Path("x.txt"), {"a b"}), std::runtime_error);
}

TEST(ImageSetsTest, SkipsAUtf8ByteOrderMark) {
  EXPECT_EQ(ParseImageSetText("\xEF\xBB\xBF" "000001\n000002\n", "s.txt"),
            (std::vector<std::string>{"000001", "000002"}));
}

}  // namespace
}  // namespace keylift::kitti
