#include "cad_models/mesh_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "cad_models/car_generator.h"
#include "solver/geometry.h"

namespace keylift::cad {
namespace {

std::string TempPath(const std::string& name) {
  const auto dir =
      std::filesystem::temp_directory_path() / "keylift_mesh_io_test";
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
}

// ASCII PLY written by hand from the mesh (a second, independent writer).
void WritePly(const std::string& path, const TriangleMesh& mesh) {
  std::ofstream out(path);
  out << "ply\nformat ascii 1.0\nelement vertex " << mesh.vertices.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nelement face "
      << mesh.faces.size()
      << "\nproperty list uchar int vertex_indices\nend_header\n";
  out.precision(9);
  for (const auto& v : mesh.vertices)
    out << v.x() << " " << v.y() << " " << v.z() << "\n";
  for (const auto& f : mesh.faces)
    out << "3 " << f(0) << " " << f(1) << " " << f(2) << "\n";
}

RenderBuffers Render(const TriangleMesh& mesh) {
  MeshInstance instance;
  instance.mesh = &mesh;
  instance.rotation = RotationY(0.7);
  instance.translation = Eigen::Vector3d(1.0, 1.65, 9.0);
  instance.scale = Eigen::Vector3d(4.2, 1.5, 1.7);
  RenderBuffers buffers;
  Rasterise({instance}, Camera::KittiDefault(), 1242, 375, &buffers);
  return buffers;
}

TEST(MeshIoTest, ObjAndPlyOfTheSameCarLoadToTheSameGeometry) {
  const GeneratedCar car = GenerateCar(DefaultCarProfiles()[0]);
  const std::string obj = TempPath("car.obj");
  const std::string ply = TempPath("car.ply");
  std::vector<int> groups(car.face_parts.size());
  for (size_t f = 0; f < groups.size(); ++f)
    groups[f] = static_cast<int>(car.face_parts[f]);
  WriteObj(obj, car.mesh,
           {"body", "side_glass", "windshield", "rear_window", "wheel"},
           groups);
  WritePly(ply, car.mesh);
  std::vector<std::string> face_groups;
  TriangleMesh from_obj = LoadMesh(obj, &face_groups);
  ASSERT_EQ(face_groups.size(), from_obj.faces.size());
  EXPECT_EQ(std::count(face_groups.begin(), face_groups.end(), "windshield"),
            std::count(car.face_parts.begin(), car.face_parts.end(),
                       CarPart::kWindshield));
  TriangleMesh from_ply = LoadMesh(ply);
  EXPECT_EQ(from_obj.faces.size(), car.mesh.faces.size());
  EXPECT_EQ(from_ply.faces.size(), car.mesh.faces.size());
  NormaliseToUnitBox(&from_obj);
  NormaliseToUnitBox(&from_ply);
  // Face order and vertex sharing differ between importers; the rendered
  // surfaces must not.
  const RenderBuffers a = Render(from_obj);
  const RenderBuffers b = Render(from_ply);
  const RenderBuffers reference = Render(car.mesh);
  int covered = 0, differ = 0;
  for (size_t i = 0; i < a.depth.size(); ++i) {
    const bool ca = std::isfinite(a.depth[i]), cb = std::isfinite(b.depth[i]),
               cr = std::isfinite(reference.depth[i]);
    covered += cr;
    if (ca != cr || cb != cr) {
      ++differ;
    } else if (cr) {
      EXPECT_NEAR(a.depth[i], reference.depth[i], 1e-4);
      EXPECT_NEAR(b.depth[i], reference.depth[i], 1e-4);
    }
  }
  EXPECT_GT(covered, 5000);
  EXPECT_LE(differ, 3) << "pixels covered in one format only";
}

TEST(MeshIoTest, NormaliseMapsTheBoundingBoxToTheUnitBox) {
  TriangleMesh mesh;
  mesh.vertices = {Eigen::Vector3f(2, 5, -1), Eigen::Vector3f(6, 7, 1),
                   Eigen::Vector3f(4, 6, 0)};
  mesh.faces = {Eigen::Vector3i(0, 1, 2)};
  NormaliseToUnitBox(&mesh);
  EXPECT_TRUE(mesh.vertices[0].isApprox(Eigen::Vector3f(-0.5f, -1.0f, -0.5f)));
  EXPECT_TRUE(mesh.vertices[1].isApprox(Eigen::Vector3f(0.5f, 0.0f, 0.5f)));
  EXPECT_TRUE(mesh.vertices[2].isApprox(Eigen::Vector3f(0.0f, -0.5f, 0.0f)));
  TriangleMesh flat = mesh;
  for (auto& v : flat.vertices) v.z() = 0.0f;
  EXPECT_THROW(NormaliseToUnitBox(&flat), std::invalid_argument);
  TriangleMesh empty;
  EXPECT_THROW(NormaliseToUnitBox(&empty), std::invalid_argument);
}

TEST(MeshIoTest, BadFilesGiveErrorsNamingTheFile) {
  const std::string missing = TempPath("does_not_exist.obj");
  try {
    LoadMesh(missing);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos)
        << e.what();
  }
  const std::string garbage = TempPath("garbage.ply");
  WriteText(
      garbage,
      "ply\nformat ascii 1.0\nelement vertex 3\nthis is not a ply file\n");
  try {
    LoadMesh(garbage);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(garbage), std::string::npos)
        << e.what();
  }
  const std::string truncated = TempPath("truncated.ply");
  WriteText(truncated,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float "
            "x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int "
            "vertex_indices\n"
            "end_header\n0 0 0\n1 0\n");
  EXPECT_THROW(LoadMesh(truncated), std::runtime_error);
  const std::string bad_index = TempPath("bad_index.obj");
  WriteText(bad_index, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
  EXPECT_THROW(LoadMesh(bad_index), std::runtime_error);
  const std::string no_faces = TempPath("points.obj");
  WriteText(no_faces, "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  EXPECT_THROW(LoadMesh(no_faces), std::runtime_error);
  const std::string nan = TempPath("nan.ply");
  WriteText(nan,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float "
            "x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int "
            "vertex_indices\n"
            "end_header\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
  try {
    LoadMesh(nan);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(nan + ":11: non-finite number 'nan'"),
              std::string::npos)
        << e.what();
  }
  const std::string inf = TempPath("inf.obj");
  WriteText(inf, "v 0 0 0\nv 1 1e999 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_THROW(LoadMesh(inf), std::runtime_error);
}

std::string ErrorOf(const std::string& path) {
  try {
    LoadMesh(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

// assimp 5.2's PLY reader loops forever without end_header and takes "PLY"
// in any case (and by content when the extension is not one it knows).
TEST(MeshIoTest, PlyWithoutEndHeaderIsRefusedInAnyCase) {
  for (const std::string& name : {"upper.ply", "upper_no_ext", "upper.PLY", "upper.dat"}) {
    const std::string path = TempPath(name);
    WriteText(path, "PLY\nformat ascii 1.0\nelement vertex 3\nproperty float x\n");
    EXPECT_EQ(ErrorOf(path), path + ": PLY header has no end_header line");
  }
  const std::string lower = TempPath("lower.ply");
  WriteText(lower, "ply\nformat ascii 1.0\nelement vertex 3\n");
  EXPECT_EQ(ErrorOf(lower), lower + ": PLY header has no end_header line");
}

TEST(MeshIoTest, PlyWithAHeaderBeyond4KiBLoads) {
  const GeneratedCar car = GenerateCar(DefaultCarProfiles()[1]);
  const std::string plain = TempPath("plain.ply");
  WritePly(plain, car.mesh);
  std::ifstream in(plain);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::string comments;
  while (comments.size() < 10000) comments += "comment exported by a tool that writes a lot\n";
  text.insert(text.find('\n', text.find("format")) + 1, comments);
  const std::string commented = TempPath("commented.ply");
  WriteText(commented, text);
  EXPECT_EQ(LoadMesh(commented).faces.size(), car.mesh.faces.size());
}

TEST(MeshIoTest, DirectoryIsNotAMesh) {
  const std::string dir = TempPath("a_folder.obj");
  std::filesystem::create_directories(dir);
  EXPECT_EQ(ErrorOf(dir), dir + ": is a directory, not a mesh file");
}

}  // namespace
}  // namespace keylift::cad
