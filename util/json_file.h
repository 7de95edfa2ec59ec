// Reading keylift's JSON inputs (templates.json, the objects of `keylift
// refine`) with the checks every reader shares, so that no input crashes the
// process: the path must be a readable file (not a directory), the text valid
// JSON (numbers within double: 1e400 is refused), nested at most
// kMaxJsonDepth containers deep (nlohmann's dump() recurses, and a value
// nested 70,000 levels deep overflows the stack when an error message prints
// it). Errors are one-line std::runtime_error("path: what").
//
// Needs nlohmann_json (header-only). In the build tree keylift::util passes it
// on to whoever links it; the installed keylift::util does not name it, so
// that keylift::solver's consumers need no nlohmann_json: an installed
// consumer that includes this header finds and links nlohmann_json itself.
//
// Example:
//   nlohmann::json root = keylift::util::ReadJsonFile(path, "templates file");
//   Fail(path + ": name must be a string, got " + keylift::util::JsonExcerpt(root["name"]));
#pragma once

#include <cstddef>
#include <string>

#include <nlohmann/json.hpp>

namespace keylift::util {

// keylift's own files nest 4 deep; 64 leaves room for anything sensible.
inline constexpr int kMaxJsonDepth = 64;

// Throws std::runtime_error("path: cannot open <what>" / "path: is a
// directory, not a file" / "path: malformed JSON at byte N: ..." / "path:
// JSON nested deeper than 64 levels at byte N").
nlohmann::json ReadJsonFile(const std::string& path, const std::string& what);
nlohmann::json ParseJsonText(const std::string& text, const std::string& path);

// value.dump() cut to max_chars (with "..."), for error messages: a 1 MB
// array in a wrong field must not become a 1 MB error line. Never throws
// (invalid UTF-8 is replaced).
std::string JsonExcerpt(const nlohmann::json& value, size_t max_chars = 60);

}  // namespace keylift::util
