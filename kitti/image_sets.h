// KITTI ImageSets files (ImageSets/train.txt, val.txt): one frame id per line
// ("000001"). Blank lines are skipped; a line with more than one token is an
// error.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace keylift::kitti {

// Throws std::runtime_error("path:line: problem").
std::vector<std::string> ReadImageSet(const std::string& path);
std::vector<std::string> ParseImageSetText(std::string_view text,
                                           const std::string& path);

// One id per line, atomically. Throws when an id is empty or has blanks.
void WriteImageSet(const std::string& path, const std::vector<std::string>& ids);

}  // namespace keylift::kitti
