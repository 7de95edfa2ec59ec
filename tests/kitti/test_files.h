// Temporary files for the kitti tests: util's, a fresh folder per test,
// removed at exit.
#pragma once

#include "tests/util/test_files.h"

namespace keylift::kitti::testing {

using util::testing::ExpectErrorContaining;
using util::testing::TempDir;

}  // namespace keylift::kitti::testing
