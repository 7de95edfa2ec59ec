#include "util/statistics.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace keylift::util {
namespace {

TEST(Statistics, MedianOfOddAndEvenCounts) {
  EXPECT_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_EQ(Median({4.0, 1.0, 3.0, 2.0}), 2.5);  // the two middle values' mean
  EXPECT_EQ(Median({5.0}), 5.0);
  EXPECT_EQ(Median({-1.0, -1.0, 7.0, 7.0}), 3.0);
  EXPECT_TRUE(std::isnan(Median({})));
}

TEST(Statistics, RobustStdIgnoresATailAndMatchesAGaussian) {
  // 1.4826 x MAD: for {1, 2, 3, 4, 100} the median is 3 and the absolute
  // deviations {2, 1, 0, 1, 97} have median 1; the outlier moves nothing.
  EXPECT_DOUBLE_EQ(RobustStd({1.0, 2.0, 3.0, 4.0, 100.0}), 1.4826);
  EXPECT_DOUBLE_EQ(RobustStd({1.0, 2.0, 3.0, 4.0, 5.0}), 1.4826);
  EXPECT_EQ(RobustStd({2.0, 2.0, 2.0}), 0.0);
  // A seeded N(0, 2) sample: the MAD of a Gaussian is 0.6745 sigma.
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0.0, 2.0);
  std::vector<double> gaussian(20000);
  for (double& v : gaussian) v = normal(rng);
  for (int i = 0; i < 2000; ++i) gaussian.push_back(1e6);  // 9 % gross errors
  EXPECT_NEAR(RobustStd(gaussian), 2.0 * 1.12, 0.06);  // the tail widens the MAD a little
  EXPECT_TRUE(std::isnan(RobustStd({})));
}

}  // namespace
}  // namespace keylift::util
