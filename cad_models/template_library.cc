#include "cad_models/template_library.h"

#include <cmath>
#include <filesystem>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>

#include "cad_models/mesh_io.h"
#include "solver/plausibility.h"
#include "util/file_io.h"
#include "util/json_file.h"

namespace keylift::cad {
namespace {

using nlohmann::json;

std::string Directory(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? std::string(".") : path.substr(0, slash);
}

[[noreturn]] void Fail(const std::string& file,
                       const std::string& where,
                       const std::string& what) {
  throw std::runtime_error(file + ": " + where + ": " + what);
}

double Number(const json& j,
              const std::string& file,
              const std::string& where) {
  if (!j.is_number()) Fail(file, where, "expected a number, got " + util::JsonExcerpt(j));
  const double v = j.get<double>();
  if (!std::isfinite(v)) Fail(file, where, "not finite");
  return v;
}

Eigen::Vector3d Vector3(const json& j,
                        const std::string& file,
                        const std::string& where) {
  if (!j.is_array() || j.size() != 3)
    Fail(file, where, "expected [x, y, z], got " + util::JsonExcerpt(j));
  return Eigen::Vector3d(Number(j[0], file, where), Number(j[1], file, where),
                         Number(j[2], file, where));
}

const json& Field(const json& object,
                  const char* key,
                  const std::string& file,
                  const std::string& where) {
  if (!object.is_object() || !object.contains(key)) {
    Fail(file, where, std::string("missing field '") + key + "'");
  }
  return object.at(key);
}

Eigen::Vector2d LogRatios(double h_over_l, double w_over_l) {
  return Eigen::Vector2d(std::log(h_over_l), std::log(w_over_l));
}

}  // namespace

std::vector<TemplateEntry> LoadTemplates(const std::string& json_path) {
  const json root = util::ReadJsonFile(json_path, "templates file");
  const json& list = Field(root, "templates", json_path, "top level");
  if (!list.is_array() || list.empty())
    Fail(json_path, "templates", "expected a non-empty array");
  std::vector<TemplateEntry> entries;
  for (size_t t = 0; t < list.size(); ++t) {
    const json& item = list[t];
    std::string where = "template " + std::to_string(t);
    TemplateEntry e;
    const json& id = Field(item, "id", json_path, where);
    if (!id.is_number_integer() ||
        id.get<int64_t>() != static_cast<int64_t>(t)) {
      Fail(json_path, where,
           "id must be " + std::to_string(t) + ", got " + util::JsonExcerpt(id));
    }
    const json& name = Field(item, "name", json_path, where);
    if (!name.is_string() || name.get<std::string>().empty()) {
      Fail(json_path, where, "name must be a non-empty string");
    }
    e.cad.name = name.get<std::string>();
    where += " '" + e.cad.name + "'";
    const json& ratios = Field(item, "ratios", json_path, where);
    e.h_over_l = Number(Field(ratios, "h_over_l", json_path, where), json_path,
                        where + " ratios");
    e.w_over_l = Number(Field(ratios, "w_over_l", json_path, where), json_path,
                        where + " ratios");
    if (!(e.h_over_l > 0.0 && e.w_over_l > 0.0))
      Fail(json_path, where, "ratios must be > 0");
    if (item.contains("class_centre_hwl")) {
      const Eigen::Vector3d centre =
          Vector3(item.at("class_centre_hwl"), json_path, where + " class_centre_hwl");
      e.class_centre = Dimensions::FromHwl(centre);
      if (!e.class_centre.IsValid() || centre.maxCoeff() > limits::kMaxDimensionM)
        Fail(json_path, where + " class_centre_hwl",
             "must be in (0, " + std::to_string(static_cast<int>(limits::kMaxDimensionM)) +
                 "] m, got " + util::JsonExcerpt(item.at("class_centre_hwl")));
    }
    const Eigen::Vector3d hwl =
        Vector3(Field(item, "mean_dims_hwl", json_path, where), json_path,
                where + " mean_dims_hwl");
    e.cad.mean_dims = Dimensions::FromHwl(hwl);
    if (!e.cad.mean_dims.IsValid() || hwl.maxCoeff() > limits::kMaxDimensionM)
      Fail(json_path, where + " mean_dims_hwl",
           "must be in (0, " + std::to_string(static_cast<int>(limits::kMaxDimensionM)) +
               "] m, got " + util::JsonExcerpt(item.at("mean_dims_hwl")));
    if (item.contains("num_train_cars")) {
      const json& n = item.at("num_train_cars");
      if (!n.is_number_integer() || n.get<int64_t>() < 0 ||
          n.get<int64_t>() > std::numeric_limits<int>::max()) {
        Fail(json_path, where,
             "num_train_cars must be an integer in [0, 2^31), got " +
                 util::JsonExcerpt(n));
      }
      e.num_train_cars = n.get<int>();
    }
    const json& keypoints = Field(item, "keypoints", json_path, where);
    if (!keypoints.is_array() || keypoints.size() != kNumKeypoints) {
      Fail(json_path, where,
           "expected " + std::to_string(kNumKeypoints) + " keypoints, got " +
               std::to_string(keypoints.is_array() ? keypoints.size() : 0));
    }
    std::set<int> seen;
    for (const json& k : keypoints) {
      const json& kname = Field(k, "name", json_path, where + " keypoint");
      const int index =
          kname.is_string() ? KeypointIndexFromName(kname.get<std::string>()) : -1;
      if (index < 0) {
        Fail(json_path, where,
             "unknown keypoint name '" +
                 (kname.is_string() ? kname.get<std::string>().substr(0, 60)
                                    : util::JsonExcerpt(kname)) +
                 "'");
      }
      const std::string n = kKeypointNames[index];
      if (!seen.insert(index).second)
        Fail(json_path, where, "keypoint '" + n + "' given twice");
      e.cad.keypoints[index] =
          Vector3(Field(k, "xyz", json_path, where + " keypoint " + n),
                  json_path, where + " keypoint " + n);
    }
    const json& pairs = Field(item, "vertical_pairs", json_path, where);
    if (!pairs.is_array() || pairs.size() != kNumVerticalPairs) {
      Fail(json_path, where,
           "expected " + std::to_string(kNumVerticalPairs) + " vertical pairs");
    }
    for (int p = 0; p < kNumVerticalPairs; ++p) {
      const json& pair = pairs[p];
      if (!pair.is_array() || pair.size() != 2 || !pair[0].is_string() ||
          !pair[1].is_string()) {
        Fail(json_path, where,
             "vertical pair " + std::to_string(p) + " must be [top, bottom]");
      }
      const int top = KeypointIndexFromName(pair[0].get<std::string>());
      const int bottom = KeypointIndexFromName(pair[1].get<std::string>());
      if (top != kVerticalPairs[p].top || bottom != kVerticalPairs[p].bottom) {
        Fail(json_path, where,
             "vertical pair " + std::to_string(p) + " must be [" +
                 kKeypointNames[kVerticalPairs[p].top] + ", " +
                 kKeypointNames[kVerticalPairs[p].bottom] + "], got " +
                 util::JsonExcerpt(pair));
      }
    }
    try {
      e.cad.Check();
    } catch (const std::invalid_argument& err) {
      Fail(json_path, where, err.what());
    }
    const json& mesh = Field(item, "mesh", json_path, where);
    if (!mesh.is_string()) Fail(json_path, where, "mesh must be a file name");
    e.mesh_file = mesh.get<std::string>();
    const std::string mesh_path =
        e.mesh_file.rfind('/', 0) == 0
            ? e.mesh_file
            : Directory(json_path) + "/" + e.mesh_file;
    try {
      std::vector<std::string> face_groups;
      e.mesh = LoadMesh(mesh_path, &face_groups);
      NormaliseToUnitBox(&e.mesh);
      SplitWindowGroups(face_groups, &e);
    } catch (const std::invalid_argument& err) {
      // NormaliseToUnitBox does not know the file.
      Fail(json_path, where, mesh_path + ": " + err.what());
    } catch (const std::exception& err) {
      Fail(json_path, where, err.what());  // LoadMesh's message names the mesh
    }
    if (!entries.empty() && entries.front().class_centre.IsValid() != e.class_centre.IsValid())
      Fail(json_path, where, "class_centre_hwl must be given for every template or for none");
    entries.push_back(std::move(e));
  }
  return entries;
}

void SplitWindowGroups(const std::vector<std::string>& face_groups,
                       TemplateEntry* entry) {
  entry->mesh_without_windshield.vertices = entry->mesh.vertices;
  entry->mesh_without_windshield.faces.clear();
  entry->mesh_without_rear_window.vertices = entry->mesh.vertices;
  entry->mesh_without_rear_window.faces.clear();
  for (size_t f = 0; f < entry->mesh.faces.size(); ++f) {
    const std::string group =
        f < face_groups.size() ? face_groups[f] : std::string();
    if (group != "windshield")
      entry->mesh_without_windshield.faces.push_back(entry->mesh.faces[f]);
    if (group != "rear_window")
      entry->mesh_without_rear_window.faces.push_back(entry->mesh.faces[f]);
  }
}

void WriteTemplates(const std::string& json_path,
                    const std::vector<TemplateEntry>& entries) {
  json list = json::array();
  for (size_t t = 0; t < entries.size(); ++t) {
    const TemplateEntry& e = entries[t];
    json keypoints = json::array();
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector3d& p = e.cad.keypoints[k];
      keypoints.push_back(
          {{"name", kKeypointNames[k]}, {"xyz", {p.x(), p.y(), p.z()}}});
    }
    json pairs = json::array();
    for (const VerticalPair& p : e.cad.vertical_pairs) {
      pairs.push_back({kKeypointNames[p.top], kKeypointNames[p.bottom]});
    }
    list.push_back(
        {{"id", t},
         {"name", e.cad.name},
         {"mesh", e.mesh_file},
         {"ratios", {{"h_over_l", e.h_over_l}, {"w_over_l", e.w_over_l}}},
         {"mean_dims_hwl",
          {e.cad.mean_dims.h, e.cad.mean_dims.w, e.cad.mean_dims.l}},
         {"num_train_cars", e.num_train_cars},
         {"keypoints", keypoints},
         {"vertical_pairs", pairs}});
  }
  const bool centres = !entries.empty() && entries.front().class_centre.IsValid();
  if (centres) {
    for (size_t t = 0; t < entries.size(); ++t) {
      const Dimensions& c = entries[t].class_centre;
      list[t]["class_centre_hwl"] = {c.h, c.w, c.l};
    }
  }
  const json root = {
      {"format", "keylift-templates-1"},
      {"assignment", centres ? "nearest class_centre_hwl in (log h, log l), Euclidean"
                             : "nearest template in (log h/l, log w/l), Euclidean"},
      {"mean_dims",
       "mean (h, w, l) in metres of the KITTI train-split Car boxes assigned "
       "to "
       "the template (num_train_cars of them); design dimensions when 0"},
      {"templates", list}};
  util::WriteFileAtomically(json_path, root.dump(2) + "\n");
}

int AssignTemplate(const Dimensions& dims,
                   const std::vector<TemplateEntry>& templates) {
  if (!dims.IsValid()) {
    std::ostringstream msg;
    msg << "AssignTemplate: invalid dimensions (h, w, l) = (" << dims.h << ", "
        << dims.w << ", " << dims.l << ")";
    throw std::invalid_argument(msg.str());
  }
  if (templates.empty())
    throw std::invalid_argument("AssignTemplate: no templates");
  const bool centres = templates.front().class_centre.IsValid();
  const Eigen::Vector2d car = centres ? Eigen::Vector2d(std::log(dims.h), std::log(dims.l))
                                      : LogRatios(dims.h / dims.l, dims.w / dims.l);
  int best = 0;
  double best_distance = std::numeric_limits<double>::infinity();
  for (size_t t = 0; t < templates.size(); ++t) {
    const TemplateEntry& e = templates[t];
    const Eigen::Vector2d centre =
        centres ? Eigen::Vector2d(std::log(e.class_centre.h), std::log(e.class_centre.l))
                : LogRatios(e.h_over_l, e.w_over_l);
    const double d = (car - centre).squaredNorm();
    if (d < best_distance) {
      best_distance = d;
      best = static_cast<int>(t);
    }
  }
  return best;
}

std::string DefaultTemplatesPath() {
  if (const char* env = std::getenv("KEYLIFT_TEMPLATES")) return env;
  const std::string in_source = std::string(KEYLIFT_SOURCE_DIR) + "/cad_models/templates.json";
  if (std::filesystem::exists(in_source)) return in_source;
  return KEYLIFT_INSTALLED_TEMPLATES;
}

}  // namespace keylift::cad
