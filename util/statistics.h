// Order statistics over samples of doubles, shared by the calibration, the
// demos and the benchmarks.
#pragma once

#include <vector>

namespace keylift::util {

// The median: the middle value, or the mean of the two middle values for an
// even count; NaN for no values. NaN values have no order: filter them first.
double Median(std::vector<double> values);

// 1.4826 times the median absolute deviation from the median: the standard
// deviation of a Gaussian sample, unmoved by a tail of gross errors. NaN for
// no values.
double RobustStd(const std::vector<double>& values);

}  // namespace keylift::util
