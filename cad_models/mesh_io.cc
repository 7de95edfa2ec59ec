#include "cad_models/mesh_io.h"

#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>

#include <cctype>
#include <cstdint>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "util/file_io.h"

namespace keylift::cad {
namespace {

// Collects the meshes below `node` with the accumulated node transform.
void Collect(const aiScene& scene,
             const aiNode& node,
             const aiMatrix4x4& parent,
             const std::string& path,
             TriangleMesh* out,
             std::vector<std::string>* face_groups) {
  const aiMatrix4x4 transform = parent * node.mTransformation;
  for (unsigned m = 0; m < node.mNumMeshes; ++m) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[m]];
    const int base = static_cast<int>(out->vertices.size());
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D p = transform * mesh.mVertices[v];
      const Eigen::Vector3f vertex(p.x, p.y, p.z);
      if (!vertex.allFinite()) {
        std::ostringstream msg;
        msg << path << ": vertex " << v << " of mesh '" << mesh.mName.C_Str()
            << "' is not finite (" << vertex.transpose() << ")";
        throw std::runtime_error(msg.str());
      }
      out->vertices.push_back(vertex);
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines
      for (unsigned k = 0; k < 3; ++k) {
        if (face.mIndices[k] >= mesh.mNumVertices) {
          std::ostringstream msg;
          msg << path << ": face " << f << " of mesh '" << mesh.mName.C_Str()
              << "' indexes vertex " << face.mIndices[k] << " of "
              << mesh.mNumVertices;
          throw std::runtime_error(msg.str());
        }
      }
      if (face_groups != nullptr) face_groups->push_back(mesh.mName.C_Str());
      out->faces.emplace_back(base + static_cast<int>(face.mIndices[0]),
                              base + static_cast<int>(face.mIndices[1]),
                              base + static_cast<int>(face.mIndices[2]));
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) {
    Collect(scene, *node.mChildren[c], transform, path, out, face_groups);
  }
}

// Text mesh formats can spell non-finite numbers ("nan", "-inf"); assimp's
// number parsers read such tokens as garbage or drop the vertex, so they are
// refused here, with the line. Binary files (a NUL byte in the first 4 KiB)
// are checked after loading instead.
void RejectNonFiniteTokens(const std::string& path, std::ifstream& in) {
  in.clear();
  in.seekg(0);
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    std::istringstream tokens(line);
    std::string token;
    while (tokens >> token) {
      std::string t;
      for (char c : token)
        t += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      if (!t.empty() && (t[0] == '+' || t[0] == '-')) t.erase(0, 1);
      if (t == "nan" || t == "inf" || t == "infinity" ||
          t.rfind("nan(", 0) == 0) {
        std::ostringstream msg;
        msg << path << ":" << line_number << ": non-finite number '" << token
            << "'";
        throw std::runtime_error(msg.str());
      }
    }
  }
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// assimp 5.2's PLY reader loops forever on a header without end_header. It
// gets a file by its extension (.ply, any case), or, when no importer claims
// the extension, when "ply" appears in the first 200 bytes in any case
// (SearchFileHeaderForToken lower-cases them): "PLY\n" counts.
bool GoesToPlyReader(const std::string& path,
                     const std::string& head,
                     const Assimp::Importer& importer) {
  const std::string extension = Lower(std::filesystem::path(path).extension().string());
  if (extension == ".ply") return true;
  if (!extension.empty() && importer.IsExtensionSupported(extension)) return false;
  return Lower(head.substr(0, 200)).find("ply") != std::string::npos;
}

// True when a line "end_header" (the PLY reader compares the first token)
// appears anywhere in the file: headers with long comment blocks are fine.
bool HasEndHeader(std::ifstream& in) {
  in.clear();
  in.seekg(0);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream tokens(line);
    std::string first;
    if (tokens >> first && first == "end_header") return true;
  }
  return false;
}

}  // namespace

TriangleMesh LoadMesh(const std::string& path,
                      std::vector<std::string>* face_groups) {
  Assimp::Importer importer;
  {
    std::error_code error;
    if (std::filesystem::is_directory(path, error)) {
      throw std::runtime_error(path + ": is a directory, not a mesh file");
    }
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw std::runtime_error(path + ": cannot open mesh file");
    std::string head(4096, '\0');
    probe.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<size_t>(probe.gcount()));
    if (GoesToPlyReader(path, head, importer) && !HasEndHeader(probe)) {
      throw std::runtime_error(path + ": PLY header has no end_header line");
    }
    if (head.find('\0') == std::string::npos)
      RejectNonFiniteTokens(path, probe);
  }
  const aiScene* scene = importer.ReadFile(
      path, aiProcess_ValidateDataStructure | aiProcess_Triangulate |
                aiProcess_JoinIdenticalVertices | aiProcess_SortByPType);
  if (scene == nullptr || scene->mRootNode == nullptr ||
      (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) {
    throw std::runtime_error(
        path + ": cannot read mesh: " + importer.GetErrorString());
  }
  TriangleMesh mesh;
  if (face_groups != nullptr) face_groups->clear();
  Collect(*scene, *scene->mRootNode, aiMatrix4x4(), path, &mesh, face_groups);
  if (mesh.faces.empty())
    throw std::runtime_error(path + ": mesh has no triangles");
  return mesh;
}

void NormaliseToUnitBox(TriangleMesh* mesh) {
  if (mesh == nullptr || mesh->vertices.empty()) {
    throw std::invalid_argument("NormaliseToUnitBox: empty mesh");
  }
  Eigen::Vector3f lo = mesh->vertices.front(), hi = lo;
  for (const Eigen::Vector3f& v : mesh->vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const Eigen::Vector3f extent = hi - lo;
  if (!(extent.minCoeff() > 0.0f) || !extent.allFinite()) {
    std::ostringstream msg;
    msg << "NormaliseToUnitBox: mesh has a zero or non-finite extent ("
        << extent.transpose() << ")";
    throw std::invalid_argument(msg.str());
  }
  for (Eigen::Vector3f& v : mesh->vertices) {
    v = Eigen::Vector3f((v.x() - lo.x()) / extent.x() - 0.5f,
                        (v.y() - hi.y()) / extent.y(),
                        (v.z() - lo.z()) / extent.z() - 0.5f);
  }
}

void WriteObj(const std::string& path,
              const TriangleMesh& mesh,
              const std::vector<std::string>& group_names,
              const std::vector<int>& face_groups) {
  if (!face_groups.empty() && face_groups.size() != mesh.faces.size()) {
    throw std::invalid_argument(path + ": WriteObj needs one group per face");
  }
  std::ostringstream out;
  out << "# keylift CAD template mesh, normalised (DESIGN.md section 2)\n";
  out.precision(7);
  for (const Eigen::Vector3f& v : mesh.vertices) {
    out << "v " << v.x() << " " << v.y() << " " << v.z() << "\n";
  }
  int current = -1;
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const int group = face_groups.empty() ? 0 : face_groups[f];
    if (group != current && !group_names.empty()) {
      out << "g " << group_names.at(group) << "\n";
      current = group;
    }
    const Eigen::Vector3i& face = mesh.faces[f];
    out << "f " << face(0) + 1 << " " << face(1) + 1 << " " << face(2) + 1
        << "\n";
  }
  util::WriteFileAtomically(path, out.str());
}

}  // namespace keylift::cad
