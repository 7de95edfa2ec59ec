#include "kitti/text_io.h"

#include <charconv>
#include <cmath>
#include <stdexcept>
#include <system_error>

namespace keylift::kitti::internal {

std::string_view StripUtf8Bom(std::string_view text) {
  if (text.size() >= 3 && text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  return text;
}

void SplitBlanks(std::string_view line, std::vector<std::string_view>* tokens) {
  tokens->clear();
  size_t i = 0;
  const size_t n = line.size();
  while (i < n) {
    while (i < n && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    if (i >= n) break;
    const size_t start = i;
    while (i < n && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    tokens->push_back(line.substr(start, i - start));
  }
}

void ThrowAt(const std::string& path, int line, const std::string& message) {
  throw std::runtime_error(path + ":" + std::to_string(line) + ": " + message);
}

double ParseFinite(std::string_view token,
                   const std::string& path,
                   int line,
                   const char* what) {
  std::string_view digits = token;
  if (!digits.empty() && digits.front() == '+') digits.remove_prefix(1);
  double value = 0.0;
  const auto [end, ec] =
      std::from_chars(digits.data(), digits.data() + digits.size(), value);
  if (digits.empty() || end != digits.data() + digits.size() ||
      (ec != std::errc() && ec != std::errc::result_out_of_range)) {
    ThrowAt(path, line, std::string(what) + " '" + std::string(token) +
                            "' is not a number");
  }
  if (ec == std::errc::result_out_of_range || !std::isfinite(value)) {
    ThrowAt(path, line, std::string(what) + " '" + std::string(token) +
                            "' is not finite");
  }
  return value;
}

int ParseInteger(std::string_view token,
                 const std::string& path,
                 int line,
                 const char* what) {
  const double value = ParseFinite(token, path, line, what);
  if (value != std::floor(value) || std::fabs(value) > 1e9) {
    ThrowAt(path, line, std::string(what) + " '" + std::string(token) +
                            "' is not an integer");
  }
  return static_cast<int>(value);
}

}  // namespace keylift::kitti::internal
