// Output of particle time series as HDF5 + XDMF that ParaView opens directly
// (the second library, soak_io: the CLI links it, an embedding engine need not).
//
// One HDF5 file per frame, built in memory and written whole (a temporary
// file, renamed) before the XDMF index is rewritten (the same way), so an
// interrupted run still opens and holds every finished frame.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace soak::io {

using Vec3 = std::array<float, 3>;

// One mesh's nodes in a frame (a cloth): same-length arrays.
struct MeshFrame {
  std::string name;                              // as registered with add_mesh_series
  const std::vector<Vec3>* position = nullptr;   // required
  const std::vector<Vec3>* velocity = nullptr;   // required
  const std::vector<float>* mass = nullptr;      // required
  const std::vector<float>* liquid_mass = nullptr;  // required: kg per node (0 for a dry cloth)
  const std::vector<float>* saturation = nullptr;   // required: liquid / capacity (0 for a dry cloth)
};

struct ParticleFrame {
  double time = 0;
  const std::vector<Vec3>* position = nullptr;  // required
  const std::vector<Vec3>* velocity = nullptr;  // optional fields: same length
  const std::vector<float>* density = nullptr;
  const std::vector<float>* mass = nullptr;
  const std::vector<uint32_t>* id = nullptr;
  const std::vector<float>* radius = nullptr;   // m: each particle's, from its mass (soak_particles.radii)
  std::vector<std::pair<std::string, double>> attributes;  // e.g. mass budget, stored on the frame
  std::vector<MeshFrame> meshes;  // every registered mesh series, every frame
};

class XdmfWriter {
 public:
  // Creates `dir` (and `dir/frames`); SOAK_ERROR_IO with the path if it cannot.
  // The index is <dir>/<name>.xdmf; the particles are the grid "fluid".
  explicit XdmfWriter(const std::string& dir, const std::string& name = "fluid");
  // A point set (boundary particles), shown in every frame.  Static files are
  // written whole (a temporary file, renamed) and an identical one is kept.
  void write_static(const std::string& name, const std::vector<Vec3>& position);
  // A static triangle surface (the collision shapes), shown in every frame.
  void write_static_mesh(const std::string& name, const std::vector<Vec3>& position,
                         const std::vector<std::array<uint32_t, 3>>& triangles);
  // A triangle mesh whose nodes move (a cloth): the triangles are written once
  // (<name>.h5), the nodes with every frame (<name>_position, _velocity,
  // _mass, _liquid_mass, _saturation in the frame file); every frame of the
  // index holds its grid.
  void add_mesh_series(const std::string& name, const std::vector<std::array<uint32_t, 3>>& triangles,
                       size_t nodes);
  // Appends a frame and rewrites the index; returns the frame's file.
  std::string write_frame(const ParticleFrame& frame);

  // Continues a run: the index names these earlier frames (time, particle
  // count; written with every field), the next frame follows them, and frame
  // files past them (an earlier run's) are removed.  resume({}) starts afresh.
  // Throws before writing anything if a named frame file is missing.
  void resume(const std::vector<std::pair<double, size_t>>& frames);
  // "frames/frame_000001.h5" for frame 1 (the first).
  static std::string frame_file(size_t k);

  const std::string& index_path() const { return index_; }
  size_t frames() const { return frames_.size(); }

 private:
  struct FrameEntry {
    double time;
    std::string file;
    size_t count;
    bool velocity, density, mass, id, radius;
  };
  void write_index() const;

  std::string dir_, name_, index_;
  std::vector<FrameEntry> frames_;
  struct Static {
    std::string name;  // file <name>.h5
    size_t count, triangles;  // triangles 0: a point set
  };
  std::vector<Static> statics_;
  struct MeshSeries {
    std::string name;
    size_t triangles, nodes;
  };
  std::vector<MeshSeries> meshes_;
};

}  // namespace soak::io
