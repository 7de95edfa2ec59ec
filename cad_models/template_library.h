// The CAD template library: cad_models/templates.json plus one mesh per
// template, and the geometric-class assignment of a car from its dimensions.
//
// templates.json ("format": "keylift-templates-1"):
//   {"templates": [{"id": 0, "name": "sedan", "mesh": "templates/sedan.obj",
//     "ratios": {"h_over_l": 0.32, "w_over_l": 0.39},
//     "class_centre_hwl": [1.45, 1.65, 4.20],  (optional, see below)
//     "mean_dims_hwl": [1.44, 1.76, 4.50], "num_train_cars": 1234,
//     "keypoints": [{"name": "wheel_fl", "xyz": [0.3, -0.07, 0.485]}, ...14],
//     "vertical_pairs": [["windshield_top_l", "windshield_bottom_l"], ...4]},
//     ...]}
// Mesh paths are relative to the JSON file. Keypoints are normalised (DESIGN
// §2); meshes are normalised to the unit box on load (NormaliseToUnitBox).
//
// Class assignment: when every template has a class centre
// ("class_centre_hwl", metres, KITTI box dimensions), a car (h, w, l) gets the
// template whose centre is nearest in the plane (log h, log l), Euclidean;
// otherwise (older files, no template has one) the template nearest in
// (log h/l, log w/l) to its ratios. Ties go to the lower id. Why (log h, log l)
// and not the ratios: on the 14,357 Car boxes of KITTI train.txt a +-5 %
// (uniform, per dimension) error in the dims changes the class of 27.7 % of
// the cars with the ratio rule and of 16 % with the (log h, log l) rule;
// KITTI's box widths are nearly constant (1.62 +- 0.11 m) and add noise, not
// shape (docs/REALISM.md, "Classes").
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
  double h_over_l = 0.0;  // shape ratios (the legacy assignment)
  double w_over_l = 0.0;
  // Class centre for the assignment (see above); all zero = none.
  Dimensions class_centre{0.0, 0.0, 0.0};
  int num_train_cars =
      0;  // cars of the split that set mean_dims (0: design dims)
};

// Reads the JSON and every mesh. Throws std::runtime_error naming the file
// (and template) for a missing/broken file or mesh, a keypoint count other
// than 14, an unknown or repeated keypoint name, vertical pairs that are not
// the four of DESIGN §3, non-finite numbers, ids not equal to 0..n-1, or a
// class centre on some templates but not on others.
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
