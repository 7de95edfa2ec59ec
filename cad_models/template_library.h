// The CAD template library: cad_models/templates.json plus one mesh per
// template, and the geometric-class assignment of a car from its dimensions.
//
// templates.json ("format": "keylift-templates-1"):
//   {"templates": [{"id": 0, "name": "sedan", "mesh": "templates/sedan.obj",
//     "ratios": {"h_over_l": 0.32, "w_over_l": 0.39},
//     "mean_dims_hwl": [1.44, 1.76, 4.50], "num_train_cars": 1234,
//     "keypoints": [{"name": "wheel_fl", "xyz": [0.3, -0.07, 0.485]}, ...14],
//     "vertical_pairs": [["windshield_top_l", "windshield_bottom_l"], ...4]},
//     ...]}
// Mesh paths are relative to the JSON file. Keypoints are normalised (DESIGN
// §2); meshes are normalised to the unit box on load (NormaliseToUnitBox).
//
// Class assignment: a car (h, w, l) gets the template nearest in the plane
// (log h/l, log w/l) to the template's ratios (Euclidean), so the shape, not
// the size, decides; ties go to the lower id.
//
// Example:
//   auto library = keylift::cad::LoadTemplates("cad_models/templates.json");
//   int id = keylift::cad::AssignTemplate(box.dims, library);
//   const keylift::CadTemplate& cad = library[id].cad;
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "cad_models/rasteriser.h"
#include "solver/cad_template.h"

namespace keylift::cad {

struct TemplateEntry {
  CadTemplate cad;
  TriangleMesh mesh;  // normalised
  // The mesh without its "windshield" / "rear_window" face groups (equal to
  // `mesh` when it has no such group): the keypoints of a window are seen
  // through that window's glass, not through the other one.
  TriangleMesh mesh_without_windshield;
  TriangleMesh mesh_without_rear_window;
  std::string mesh_file;  // as written in the JSON (relative to it)
  double h_over_l = 0.0;  // shape ratios used for the assignment
  double w_over_l = 0.0;
  int num_train_cars =
      0;  // cars of the split that set mean_dims (0: design dims)
};

// Reads the JSON and every mesh. Throws std::runtime_error naming the file
// (and template) for a missing/broken file or mesh, a keypoint count other
// than 14, an unknown or repeated keypoint name, vertical pairs that are not
// the four of DESIGN §3, non-finite numbers, or ids not equal to 0..n-1.
std::vector<TemplateEntry> LoadTemplates(const std::string& json_path);

// Fills mesh_without_windshield / mesh_without_rear_window from `mesh` and
// one group name per face (see LoadMesh).
void SplitWindowGroups(const std::vector<std::string>& face_groups,
                       TemplateEntry* entry);

// Writes templates.json atomically; meshes are not written (see WriteObj).
void WriteTemplates(const std::string& json_path,
                    const std::vector<TemplateEntry>& entries);

// Index of the template for dims (see the file comment). Throws
// std::invalid_argument for invalid dims or an empty library.
int AssignTemplate(const Dimensions& dims,
                   const std::vector<TemplateEntry>& templates);

// The default templates.json: $KEYLIFT_TEMPLATES if set, else the source
// tree's cad_models/templates.json if it still exists, else the installed copy
// (<prefix>/share/keylift/cad_models/templates.json).
std::string DefaultTemplatesPath();

}  // namespace keylift::cad
