// Small helpers shared by the KITTI readers (not public API): tokenising and
// a strict, locale-free number parser that reports file:line on failure. The
// file plumbing they read and write through is keylift::util's util/file_io.h.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace keylift::kitti::internal {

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
