#include "util/file_io.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <system_error>

namespace keylift::util {

namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

}  // namespace

std::string ReadWholeFile(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    throw std::runtime_error(path + ": is a directory, not a file");
  }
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
    throw std::runtime_error(path + ": read error (" +
                             std::generic_category().message(errno) + ")");
  }
  return contents;
}

namespace {

constexpr const char* kTemporaryInfix = ".tmp.";

std::string TemporaryName(const std::string& path) {
  static std::atomic<uint64_t> counter{0};
  return path + kTemporaryInfix + std::to_string(::getpid()) + "." +
         std::to_string(counter++);
}

// Writes `contents` to `tmp`; removes it and throws on failure.
void WriteTemporary(const std::string& tmp, std::string_view contents) {
  FilePtr file(std::fopen(tmp.c_str(), "wb"));
  if (!file) {
    throw std::runtime_error(tmp + ": cannot open for writing (" +
                             std::generic_category().message(errno) + ")");
  }
  if (std::fwrite(contents.data(), 1, contents.size(), file.get()) != contents.size() ||
      std::fflush(file.get()) != 0 || std::fclose(file.release()) != 0) {
    std::remove(tmp.c_str());
    throw std::runtime_error(tmp + ": write failed");
  }
}

void Rename(const std::string& tmp, const std::string& path) {
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string reason = std::generic_category().message(errno);
    std::remove(tmp.c_str());
    throw std::runtime_error(path + ": cannot rename temporary file (" + reason + ")");
  }
}

}  // namespace

void WriteFileAtomically(const std::string& path, std::string_view contents) {
  AtomicFileGroup group;
  group.Add(path, contents);
  group.Commit();
}

AtomicFileGroup::~AtomicFileGroup() {
  for (const auto& [tmp, path] : files_) std::remove(tmp.c_str());
}

void AtomicFileGroup::Add(const std::string& path, std::string_view contents) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    // rename() would fail after the write; say so before writing anything.
    throw std::runtime_error(path + ": is a directory, cannot write a file there");
  }
  const std::string tmp = TemporaryName(path);
  WriteTemporary(tmp, contents);
  files_.emplace_back(tmp, path);
}

void AtomicFileGroup::Commit() {
  while (!files_.empty()) {
    const auto [tmp, path] = files_.front();
    files_.erase(files_.begin());
    Rename(tmp, path);
  }
}

int RemoveStaleTemporaries(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code error;
  if (!fs::is_directory(dir, error)) return 0;
  int removed = 0;
  for (fs::directory_iterator it(dir, error), end; !error && it != end; it.increment(error)) {
    const std::string name = it->path().filename().string();
    // <name>.tmp.<pid>.<n>: find the last ".tmp." and parse the two numbers.
    const size_t infix = name.rfind(kTemporaryInfix);
    if (infix == std::string::npos) continue;
    const std::string_view rest = std::string_view(name).substr(infix + 5);
    const size_t dot = rest.find('.');
    if (dot == std::string_view::npos) continue;
    long pid = 0;
    uint64_t n = 0;
    const auto [pid_end, pid_ec] = std::from_chars(rest.data(), rest.data() + dot, pid);
    const auto [n_end, n_ec] =
        std::from_chars(rest.data() + dot + 1, rest.data() + rest.size(), n);
    if (pid_ec != std::errc() || pid_end != rest.data() + dot || n_ec != std::errc() ||
        n_end != rest.data() + rest.size() || pid <= 0) {
      continue;
    }
    // kill(pid, 0): 0 or EPERM means a process with that id runs (on this
    // machine); its write may be in flight.
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM) continue;
    std::error_code ignored;
    if (fs::remove(it->path(), ignored)) ++removed;
  }
  return removed;
}

}  // namespace keylift::util
