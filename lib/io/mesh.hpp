// Triangle meshes from files, through assimp (OBJ, PLY, STL, glTF, FBX and
// whatever else the installed assimp reads), for mesh boundaries of scene files.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace soak::io {

// Why a mesh could not be loaded; `missing` when the file does not exist (or
// is not a regular file), otherwise the file was unreadable or held no triangles.
struct MeshError : std::runtime_error {
  bool missing = false;
  MeshError(const std::string& what, bool missing_) : std::runtime_error(what), missing(missing_) {}
};

// Vertices and triangles in the layout soak_boundary_desc takes.
struct Mesh {
  std::vector<float> vertices;   // x, y, z per vertex
  std::vector<uint32_t> indices;  // 3 per triangle
  size_t vertex_count() const { return vertices.size() / 3; }
  size_t triangle_count() const { return indices.size() / 3; }
};

// Reads every mesh of the file, with the node transforms of the file's scene
// graph applied, into one triangle list.  Polygons are triangulated, vertices
// at the same position are welded (normals, texture coordinates and colours
// are dropped first), points and lines are skipped.  Throws MeshError naming
// the file: missing, unreadable (with assimp's message), or no triangles.
Mesh load_mesh(const std::string& path);

}  // namespace soak::io
