// JSON reading with the checks every keylift reader shares: the file must be
// a file, the text valid JSON with numbers within double, nested at most
// kMaxJsonDepth deep; errors are one line naming the path. The readers built
// on it (templates.json, refine's objects, the network config) test their own
// messages in their modules.
#include "util/json_file.h"

#include <string>

#include <gtest/gtest.h>

#include "tests/util/test_files.h"

namespace keylift::util {
namespace {

using testing::ExpectErrorContaining;
using testing::TempDir;

std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

std::string ErrorOf(const std::string& text) {
  try {
    ParseJsonText(text, "in.json");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(JsonFileTest, ParsesValidText) {
  const nlohmann::json j = ParseJsonText(R"({"a": [1, 2.5, "x"], "b": {"c": null}})", "in.json");
  EXPECT_EQ(j["a"][1].get<double>(), 2.5);
  EXPECT_TRUE(j["b"]["c"].is_null());
}

TEST(JsonFileTest, MalformedTextNamesThePathAndByte) {
  // nlohmann's byte is 1-based; at the end of the input it is one past the last byte.
  EXPECT_EQ(ErrorOf("{\"a\": [").rfind("in.json: malformed JSON at byte 8: ", 0), 0u)
      << ErrorOf("{\"a\": [");
  EXPECT_EQ(ErrorOf("[1, x]").rfind("in.json: malformed JSON at byte 5: ", 0), 0u)
      << ErrorOf("[1, x]");
  EXPECT_EQ(ErrorOf("[1e400]"),
            "in.json: malformed JSON: [json.exception.out_of_range.406] number overflow parsing "
            "'1e400'");
}

TEST(JsonFileTest, NestingBeyondTheLimitIsAnErrorNotACrash) {
  EXPECT_NO_THROW(ParseJsonText(Nested(kMaxJsonDepth), "in.json"));
  // The byte is that of the first container beyond the limit (1-based).
  EXPECT_EQ(ErrorOf(Nested(kMaxJsonDepth + 1)),
            "in.json: JSON nested deeper than 64 levels at byte 65");
  // 70,000 deep overflowed the stack in nlohmann's recursive dump().
  EXPECT_EQ(ErrorOf(Nested(70000)), "in.json: JSON nested deeper than 64 levels at byte 65");
  // Brackets inside strings (escaped quotes included) are not containers.
  const std::string in_string = "[\"[[\\\"[[\", " + Nested(kMaxJsonDepth) + "]";
  EXPECT_EQ(ErrorOf(in_string), "in.json: JSON nested deeper than 64 levels at byte " +
                                    std::to_string(in_string.find("[[[") + 64));
}

TEST(JsonFileTest, ReadJsonFileRefusesMissingFilesAndDirectories) {
  TempDir dir;
  EXPECT_EQ(ReadJsonFile(dir.Write("ok.json", "{\"n\": 3}"), "test file")["n"].get<int>(), 3);
  ExpectErrorContaining([&] { ReadJsonFile(dir.Path("missing.json"), "test file"); },
                        dir.Path("missing.json") + ": cannot open test file (");
  ExpectErrorContaining([&] { ReadJsonFile(dir.path().string(), "test file"); },
                        dir.path().string() + ": is a directory, not a file");
  ExpectErrorContaining([&] { ReadJsonFile(dir.Write("bad.json", "{"), "test file"); },
                        dir.Path("bad.json") + ": malformed JSON at byte");
}

TEST(JsonFileTest, ExcerptIsCutAndNeverThrows) {
  EXPECT_EQ(JsonExcerpt(nlohmann::json::parse("[1, 2]")), "[1,2]");
  const std::string big = JsonExcerpt(nlohmann::json(std::vector<int>(100000, 7)));
  EXPECT_EQ(big.size(), 63u);  // 60 characters and "..."
  EXPECT_EQ(big.substr(0, 5), "[7,7,");
  EXPECT_EQ(big.substr(60), "...");
  EXPECT_EQ(JsonExcerpt(nlohmann::json("abcdef"), 4), "\"abc...");
  // Invalid UTF-8 in a string (possible from a binary-safe caller) is replaced.
  EXPECT_NO_THROW(JsonExcerpt(nlohmann::json(std::string("a\xff" "b"))));
}

}  // namespace
}  // namespace keylift::util
