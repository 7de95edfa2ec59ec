// Simple meshes for the labelled objects that are not cars, so that keypoint
// visibility (labelling/keypoint_labels.h) is decided against every labelled
// object of a frame, not only against Car and Van boxes.
//
// All meshes are closed, CCW from outside and normalised like the CAD
// templates (DESIGN §2: x in [-1/2, 1/2] by length, y in [-1, 0] by height,
// z in [-1/2, 1/2] by width), so InstanceInBox (cad_models/rasteriser.h)
// places them on the box:
//   box         the whole 3D box (Truck, Tram, Misc: boxy vehicles and
//               objects that fill their box);
//   pedestrian  an upright octagonal prism inscribed in the box (a person
//               fills about pi/4 of its box's footprint; Pedestrian,
//               Person_sitting);
//   cyclist     a bicycle slab (full length, the lower 45 % of the height,
//               the middle 30 % of the width) plus a rider prism (the middle
//               half of the length, the upper 65 % of the height, full width).
// DontCare regions have no 3D box and get no mesh.
#pragma once

#include <string>

#include "cad_models/rasteriser.h"

namespace keylift::cad {

const TriangleMesh& BoxOccluderMesh();
const TriangleMesh& PedestrianOccluderMesh();
const TriangleMesh& CyclistOccluderMesh();

// The occluder mesh of a KITTI type other than Car/Van (those use their CAD
// template): Truck, Tram, Misc -> box; Pedestrian, Person_sitting ->
// pedestrian; Cyclist -> cyclist; nullptr for DontCare and unknown types.
const TriangleMesh* OccluderMeshForType(const std::string& type);

}  // namespace keylift::cad
