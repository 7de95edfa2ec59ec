#include "kitti/image_sets.h"

#include <stdexcept>

#include "kitti/text_io.h"
#include "util/file_io.h"

namespace keylift::kitti {

std::vector<std::string> ParseImageSetText(std::string_view text,
                                           const std::string& path) {
  std::vector<std::string> ids;
  std::vector<std::string_view> tokens;
  internal::ForEachTokenizedLine(text, &tokens, [&](int line_number) {
    if (tokens.size() != 1) {
      internal::ThrowAt(path, line_number,
                        "expected one frame id, got " + std::to_string(tokens.size()) +
                            " tokens");
    }
    ids.emplace_back(tokens[0]);
  });
  return ids;
}

std::vector<std::string> ReadImageSet(const std::string& path) {
  return ParseImageSetText(util::ReadWholeFile(path), path);
}

void WriteImageSet(const std::string& path, const std::vector<std::string>& ids) {
  std::string out;
  for (const std::string& id : ids) {
    if (id.empty() || id.find_first_of(" \t\r\n") != std::string::npos) {
      throw std::runtime_error(path + ": frame id '" + id + "' is empty or has blanks");
    }
    out += id;
    out += '\n';
  }
  util::WriteFileAtomically(path, out);
}

}  // namespace keylift::kitti
