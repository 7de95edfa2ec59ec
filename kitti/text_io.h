// Small helpers shared by the KITTI readers and writers (not public API):
// whole-file reads, atomic writes, and a strict, locale-free number parser
// that reports file:line:column on failure.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace keylift::kitti::internal {

// Reads a whole file; throws std::runtime_error("path: cannot open ...").
std::string ReadWholeFile(const std::string& path);

// Writes `contents` to path.tmp.<pid> and renames it over `path`.
void WriteFileAtomically(const std::string& path, const std::string& contents);

// Splits a line on blanks (space, tab, CR) into tokens that view `line`.
void SplitBlanks(std::string_view line, std::vector<std::string_view>* tokens);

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
