#include "io/mesh.hpp"

#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <system_error>

namespace soak::io {

namespace {

void append_node(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent, Mesh& out) {
  const aiMatrix4x4 m = parent * node.mTransformation;
  for (unsigned k = 0; k < node.mNumMeshes; ++k) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[k]];
    const size_t base = out.vertex_count();
    for (unsigned i = 0; i < mesh.mNumVertices; ++i) {
      const aiVector3D p = m * mesh.mVertices[i];
      out.vertices.insert(out.vertices.end(), {p.x, p.y, p.z});
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines: no surface
      for (int c = 0; c < 3; ++c) out.indices.push_back(uint32_t(base + face.mIndices[c]));
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) append_node(scene, *node.mChildren[c], m, out);
}

}  // namespace

namespace {

// A PLY header's element counts: assimp reserves memory for them before it
// reads one (a 251-byte file claiming 2e9 vertices took 4 GB).  Each element
// takes at least a byte, so counts beyond the file's size are refused.
void check_ply_header(const std::string& path, uintmax_t file_bytes) {
  std::ifstream f(path, std::ios::binary);
  std::string line;
  if (!std::getline(f, line) || line.rfind("ply", 0) != 0) return;  // not PLY
  double elements = 0;
  for (int n = 0; n < 1000 && std::getline(f, line) && line.rfind("end_header", 0) != 0; ++n) {
    std::istringstream in(line);
    std::string word, name;
    double count = 0;
    if (in >> word >> name >> count && word == "element") elements += count;
  }
  if (elements > double(file_bytes))
    throw MeshError("mesh file " + path + ": its PLY header claims " + std::to_string(uint64_t(elements)) +
                        " elements, more than its " + std::to_string(file_bytes) + " bytes can hold",
                    false);
}

}  // namespace

Mesh load_mesh(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw MeshError("mesh file " + path + " not found", true);
  if (!std::filesystem::is_regular_file(path, ec)) throw MeshError("mesh file " + path + " is not a regular file", true);
  check_ply_header(path, std::filesystem::file_size(path, ec));

  Assimp::Importer importer;
  // Only positions matter: dropping the other vertex components first lets
  // JoinIdenticalVertices weld every corner that shares a position.
  importer.SetPropertyInteger(AI_CONFIG_PP_RVC_FLAGS, aiComponent_NORMALS | aiComponent_TANGENTS_AND_BITANGENTS |
                                                          aiComponent_COLORS | aiComponent_TEXCOORDS |
                                                          aiComponent_BONEWEIGHTS | aiComponent_ANIMATIONS |
                                                          aiComponent_TEXTURES | aiComponent_LIGHTS |
                                                          aiComponent_CAMERAS | aiComponent_MATERIALS);
  const unsigned flags = aiProcess_RemoveComponent | aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                         aiProcess_ValidateDataStructure;
  const aiScene* scene = nullptr;
  try {
    scene = importer.ReadFile(path, flags);
  } catch (const std::exception& e) {  // assimp catches its own, but a reader may still throw
    throw MeshError("cannot read mesh file " + path + ": " + e.what(), false);
  }
  if (!scene) {
    std::string why = importer.GetErrorString();
    throw MeshError("cannot read mesh file " + path + ": " + (why.empty() ? "unknown assimp error" : why), false);
  }
  if ((scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE) || !scene->mRootNode)
    throw MeshError("cannot read mesh file " + path + ": assimp found no complete scene in it", false);

  Mesh out;
  append_node(*scene, *scene->mRootNode, aiMatrix4x4(), out);
  if (out.triangle_count() == 0)
    throw MeshError("mesh file " + path + " has no triangles (only points or lines, or nothing)", false);
  if (out.vertex_count() > std::numeric_limits<uint32_t>::max() ||
      out.triangle_count() > std::numeric_limits<uint32_t>::max())
    throw MeshError("mesh file " + path + " has more than 2^32 vertices or triangles", false);
  return out;
}

}  // namespace soak::io
