#include "kitti/text_io.h"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <system_error>

namespace keylift::kitti::internal {

namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

}  // namespace

std::string ReadWholeFile(const std::string& path) {
  FilePtr file(std::fopen(path.c_str(), "rb"));
  if (!file) {
    throw std::runtime_error(path + ": cannot open for reading (" +
                             std::generic_category().message(errno) + ")");
  }
  std::string contents;
  char buffer[1 << 14];
  size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof(buffer), file.get())) > 0) {
    contents.append(buffer, n);
  }
  if (std::ferror(file.get())) {
    throw std::runtime_error(path + ": read error");
  }
  return contents;
}

void WriteFileAtomically(const std::string& path, const std::string& contents) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    FilePtr file(std::fopen(tmp.c_str(), "wb"));
    if (!file) {
      throw std::runtime_error(tmp + ": cannot open for writing (" +
                               std::generic_category().message(errno) + ")");
    }
    if (std::fwrite(contents.data(), 1, contents.size(), file.get()) !=
            contents.size() ||
        std::fflush(file.get()) != 0) {
      std::remove(tmp.c_str());
      throw std::runtime_error(tmp + ": write failed");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::generic_category().message(errno);
    std::remove(tmp.c_str());
    throw std::runtime_error(path + ": cannot rename temporary file (" + reason + ")");
  }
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
