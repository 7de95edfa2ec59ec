#include "util/json_file.h"

#include <cerrno>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <system_error>

namespace keylift::util {
namespace {

// Thrown from the parser callback; carries nothing, the caller knows where.
struct TooDeep {};

}  // namespace

nlohmann::json ParseJsonText(const std::string& text, const std::string& path) {
  using nlohmann::json;
  try {
    // The callback sees each container start with the number of containers
    // around it, before the parser goes deeper.
    return json::parse(text, [](int depth, json::parse_event_t event, json&) {
      if ((event == json::parse_event_t::object_start ||
           event == json::parse_event_t::array_start) &&
          depth >= kMaxJsonDepth) {
        throw TooDeep{};
      }
      return true;
    });
  } catch (const TooDeep&) {
    // Find the byte for the message: the first container opened at depth 64.
    int depth = 0;
    bool in_string = false;
    size_t at = 0;
    for (size_t i = 0; i < text.size(); ++i) {
      const char c = text[i];
      if (in_string) {
        if (c == '\\') ++i;
        else if (c == '"') in_string = false;
      } else if (c == '"') {
        in_string = true;
      } else if (c == '[' || c == '{') {
        if (++depth > kMaxJsonDepth) {
          at = i + 1;
          break;
        }
      } else if (c == ']' || c == '}') {
        --depth;
      }
    }
    throw std::runtime_error(path + ": JSON nested deeper than " + std::to_string(kMaxJsonDepth) +
                             " levels at byte " + std::to_string(at));
  } catch (const json::parse_error& e) {
    throw std::runtime_error(path + ": malformed JSON at byte " + std::to_string(e.byte) + ": " +
                             e.what());
  } catch (const json::exception& e) {
    // e.g. out_of_range.406 for a number beyond double (1e400).
    throw std::runtime_error(path + ": malformed JSON: " + e.what());
  }
}

nlohmann::json ReadJsonFile(const std::string& path, const std::string& what) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    throw std::runtime_error(path + ": is a directory, not a file");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw std::runtime_error(path + ": cannot open " + what + " (" +
                             std::generic_category().message(errno) + ")");
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw std::runtime_error(path + ": read error");
  return ParseJsonText(text.str(), path);
}

std::string JsonExcerpt(const nlohmann::json& value, size_t max_chars) {
  // Parsed values are at most kMaxJsonDepth deep, so dump() is safe.
  std::string text = value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (text.size() > max_chars) {
    text.resize(max_chars);
    text += "...";
  }
  return text;
}

}  // namespace keylift::util
