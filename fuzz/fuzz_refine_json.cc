// The objects JSON of keylift refine, with the repository's templates.
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "apps/object_json.h"
#include "cad_models/template_library.h"
#include "util/json_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<keylift::cad::TemplateEntry> templates =
      keylift::cad::LoadTemplates(std::string(KEYLIFT_FUZZ_SOURCE_DIR) +
                                  "/cad_models/templates.json");
  try {
    const nlohmann::json document = keylift::util::ParseJsonText(
        std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    const keylift::ObjectsFile file = keylift::ParseObjectsJson(document, "fuzz", templates);
    for (const auto& record : file.objects) keylift::ObjectToJson(record).dump();
  } catch (const std::runtime_error&) {
  }
  return 0;
}
