// The tokenising helpers of the KITTI readers.
#include "kitti/text_io.h"

#include <gtest/gtest.h>

namespace keylift::kitti::internal {
namespace {

TEST(TextIoTest, StripsOnlyALeadingByteOrderMark) {
  EXPECT_EQ(StripUtf8Bom("\xEF\xBB\xBF" "Car"), "Car");
  EXPECT_EQ(StripUtf8Bom("Car\xEF\xBB\xBF"), "Car\xEF\xBB\xBF");
  EXPECT_EQ(StripUtf8Bom("\xEF\xBB"), "\xEF\xBB");
}

}  // namespace
}  // namespace keylift::kitti::internal
