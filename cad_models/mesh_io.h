// Mesh files: reading any format assimp knows (OBJ, PLY, glTF, OFF, AC3D,
// ...) through one path, normalising a car mesh to the unit box of DESIGN §2,
// and writing OBJ (the format of cad_models/templates/).
//
// Example:
//   keylift::cad::TriangleMesh mesh = keylift::cad::LoadMesh("car.ply");
//   keylift::cad::NormaliseToUnitBox(&mesh);  // x, z in [-1/2, 1/2], y in [-1,
//   0]
#pragma once

#include <string>
#include <vector>

#include "cad_models/rasteriser.h"

namespace keylift::cad {

// Reads every mesh of the file's scene (node transforms applied, polygons
// triangulated, identical vertices merged) into one triangle mesh; points and
// lines are dropped. Throws std::runtime_error naming the file when it is
// missing, assimp cannot parse it, it holds no triangle, or a vertex is not
// finite. `face_groups`, when not null, receives one name per face: the
// name of the assimp mesh it came from (OBJ `g` group), empty if unnamed.
TriangleMesh LoadMesh(const std::string& path,
                      std::vector<std::string>* face_groups = nullptr);

// Maps the mesh's axis-aligned bounding box onto [-1/2, 1/2] x [-1, 0] x
// [-1/2, 1/2] (x by length, y by height with 0 at the bottom, z by width), the
// frame of normalised keypoints. The mesh must already use the object axes of
// DESIGN §2 (x forward, y down, z to the driver's left). Throws
// std::invalid_argument for an empty or flat (zero-extent) mesh.
void NormaliseToUnitBox(TriangleMesh* mesh);

// Writes a Wavefront OBJ atomically (util::WriteFileAtomically: temp file +
// rename). `groups` names the face groups: face_groups[f] indexes
// group_names; pass empty vectors for one group. Throws std::runtime_error
// naming the file when it cannot be written.
void WriteObj(const std::string& path,
              const TriangleMesh& mesh,
              const std::vector<std::string>& group_names = {},
              const std::vector<int>& face_groups = {});

}  // namespace keylift::cad
