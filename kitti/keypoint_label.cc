#include "kitti/keypoint_label.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "kitti/text_io.h"
#include "util/file_io.h"

namespace keylift::kitti {
namespace {

constexpr int kColumns = 2 + 3 * kNumKeypoints;

}  // namespace

int KeypointLabel::num_visible() const {
  return static_cast<int>(std::count(visible.begin(), visible.end(), true));
}

std::string FormatKeypointLine(const KeypointLabel& label) {
  std::string line = label.type + " " + std::to_string(label.template_id);
  // " %.2f %.2f %d" of any finite doubles: up to 2 * (1 + 309 + 3) + 3 chars.
  char buffer[700];
  for (int k = 0; k < kNumKeypoints; ++k) {
    const Eigen::Vector2d& uv = label.uv_in_image[k];
    if (label.labelled() && uv.allFinite() &&
        !(uv.x() == -1.0 && uv.y() == -1.0)) {
      std::snprintf(buffer, sizeof(buffer), " %.2f %.2f %d", uv.x(), uv.y(),
                    label.visible[k] ? 1 : 0);
    } else {
      std::snprintf(buffer, sizeof(buffer), " -1 -1 0");
    }
    line += buffer;
  }
  return line;
}

std::string FormatKeypointText(const std::vector<KeypointLabel>& labels) {
  std::string text;
  for (const KeypointLabel& label : labels)
    text += FormatKeypointLine(label) + "\n";
  return text;
}

void WriteKeypointFile(const std::string& path,
                       const std::vector<KeypointLabel>& labels) {
  util::WriteFileAtomically(path, FormatKeypointText(labels));
}

std::vector<KeypointLabel> ParseKeypointText(std::string_view text,
                                             const std::string& path) {
  text = internal::StripUtf8Bom(text);
  std::vector<KeypointLabel> labels;
  std::vector<std::string_view> tokens;
  int line_number = 0;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t end = std::min(text.find('\n', start), text.size());
    const std::string_view line = text.substr(start, end - start);
    start = end + 1;
    ++line_number;
    internal::SplitBlanks(line, &tokens);
    if (tokens.empty()) {
      if (end >= text.size()) break;
      continue;
    }
    if (tokens.size() != kColumns) {
      internal::ThrowAt(path, line_number,
                        "expected " + std::to_string(kColumns) +
                            " columns, got " + std::to_string(tokens.size()));
    }
    KeypointLabel label;
    label.type = std::string(tokens[0]);
    label.template_id =
        internal::ParseInteger(tokens[1], path, line_number, "template_id");
    if (label.template_id < -1) {
      internal::ThrowAt(
          path, line_number,
          "template_id must be >= -1, got " + std::string(tokens[1]));
    }
    for (int k = 0; k < kNumKeypoints; ++k) {
      const double u =
          internal::ParseFinite(tokens[2 + 3 * k], path, line_number, "u");
      const double v =
          internal::ParseFinite(tokens[3 + 3 * k], path, line_number, "v");
      const int vis =
          internal::ParseInteger(tokens[4 + 3 * k], path, line_number, "vis");
      if (vis != 0 && vis != 1) {
        internal::ThrowAt(path, line_number,
                          std::string("vis of ") + kKeypointNames[k] +
                              " must be 0 or 1, got " +
                              std::string(tokens[4 + 3 * k]));
      }
      if (!label.labelled() && vis == 1) {
        internal::ThrowAt(
            path, line_number,
            "an unlabelled object (template_id -1) has a visible keypoint");
      }
      label.uv_in_image[k] = Eigen::Vector2d(u, v);
      label.visible[k] = vis == 1;
    }
    labels.push_back(std::move(label));
    if (end >= text.size()) break;
  }
  return labels;
}

std::vector<KeypointLabel> ReadKeypointFile(const std::string& path) {
  return ParseKeypointText(util::ReadWholeFile(path), path);
}

}  // namespace keylift::kitti
