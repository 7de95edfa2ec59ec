// Small helpers shared by the KITTI readers and writers (not public API):
// whole-file reads, atomic writes, and a strict, locale-free number parser
// that reports file:line:column on failure.
#pragma once

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace keylift::kitti::internal {

// Reads a whole file; throws std::runtime_error("path: cannot open ..." /
// "path: is a directory, not a file").
std::string ReadWholeFile(const std::string& path);

// Writes `contents` to a temporary file beside `path` and renames it over
// `path`, so readers see the old file or the new one, never a part. The
// temporary is "<path>.tmp.<pid>.<n>", n counting the process's writes: unique
// per writer even when threads write the same path.
void WriteFileAtomically(const std::string& path, std::string_view contents);

// Several files that must appear together (a synthetic frame's image, calib,
// keypoints and label). Add() writes each file to its temporary name; Commit()
// renames them in the order added, so put last the file that readers look for
// (label_2: a frame exists when its label does). A group destroyed before
// Commit() (an exception) removes its temporaries. A kill between two renames
// (microseconds) can leave the earlier files without the last one; the next
// writer overwrites them.
class AtomicFileGroup {
 public:
  AtomicFileGroup() = default;
  AtomicFileGroup(const AtomicFileGroup&) = delete;
  AtomicFileGroup& operator=(const AtomicFileGroup&) = delete;
  ~AtomicFileGroup();

  void Add(const std::string& path, std::string_view contents);
  void Commit();

 private:
  std::vector<std::pair<std::string, std::string>> files_;  // (temporary, path)
};

// Removes the temporaries of WriteFileAtomically ("*.tmp.<pid>.<n>") in `dir`
// whose process no longer runs (a writer killed before its rename), leaving
// those of live writers alone. Returns how many it removed; a missing folder
// has none.
int RemoveStaleTemporaries(const std::string& dir);

// The text without a leading UTF-8 byte-order mark (editors on Windows write
// one; it would otherwise glue itself to the first token).
std::string_view StripUtf8Bom(std::string_view text);

// Splits a line on blanks (space, tab, CR) into tokens that view `line`.
void SplitBlanks(std::string_view line, std::vector<std::string_view>* tokens);

// Calls visit(line_number) for every line of text that has a token, after
// splitting it into *tokens (SplitBlanks); line numbers count from 1 and
// include blank lines, so errors name the line as an editor shows it.
template <typename Visit>
void ForEachTokenizedLine(std::string_view text,
                          std::vector<std::string_view>* tokens,
                          Visit visit) {
  text = StripUtf8Bom(text);
  int line_number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_number;
    SplitBlanks(line, tokens);
    if (!tokens->empty()) visit(line_number);
  }
}

// Parses a finite double (optional leading '+'); throws
// std::runtime_error("path:line: <what> '<token>' is not a number" / "not finite").
double ParseFinite(std::string_view token,
                   const std::string& path,
                   int line,
                   const char* what);

// Parses an integer; accepts "2" and "2.00" (integral value) as KITTI files
// write both. Same errors as ParseFinite.
int ParseInteger(std::string_view token,
                 const std::string& path,
                 int line,
                 const char* what);

// "path:line: message" as a std::runtime_error.
[[noreturn]] void ThrowAt(const std::string& path, int line, const std::string& message);

}  // namespace keylift::kitti::internal
