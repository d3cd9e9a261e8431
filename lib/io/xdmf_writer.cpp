#include "io/xdmf_writer.hpp"

#include "core/error.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace soak::io {
namespace fs = std::filesystem;

namespace {

// Owns one HDF5 handle: closed on every path, errors included.
struct Handle {
  hid_t id;
  herr_t (*close)(hid_t);
  Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() {
    if (id >= 0) close(id);
  }
};

// An HDF5 file built in memory (core driver, no backing store): HDF5 never
// touches the disk, so a full disk is our own write's error, not a half-closed
// HDF5 file; the bytes then go to disk through publish().
struct H5File {
  Handle file{-1, H5Fclose};
  std::string path;
  explicit H5File(const std::string& p) : path(p) {
    Handle fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose), fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    // no object timestamps: the same run writes byte-identical files
    if (fcpl.id < 0 || fapl.id < 0 || H5Pset_obj_track_times(fcpl.id, 0) < 0 ||
        H5Pset_fapl_core(fapl.id, size_t(1) << 20, 0) < 0)
      fail(SOAK_ERROR_IO, "cannot set up HDF5 file " + p);
    file.id = H5Fcreate(p.c_str(), H5F_ACC_TRUNC, fcpl.id, fapl.id);
    if (file.id < 0) fail(SOAK_ERROR_IO, "cannot create HDF5 file " + p);
  }
  // The finished file's bytes.
  std::vector<char> image() {
    if (H5Fflush(file.id, H5F_SCOPE_GLOBAL) < 0) fail(SOAK_ERROR_IO, "cannot flush HDF5 file " + path);
    const ssize_t n = H5Fget_file_image(file.id, nullptr, 0);
    std::vector<char> out(n > 0 ? size_t(n) : 0);
    if (n <= 0 || H5Fget_file_image(file.id, out.data(), out.size()) != n)
      fail(SOAK_ERROR_IO, "cannot build HDF5 file " + path);
    return out;
  }
  void dataset(const char* name, hid_t type, const void* data, hsize_t rows, hsize_t cols) {
    hsize_t dims[2] = {rows, cols};
    Handle space(H5Screate_simple(cols > 1 ? 2 : 1, dims, nullptr), H5Sclose);
    Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    if (dcpl.id >= 0) H5Pset_obj_track_times(dcpl.id, 0);
    Handle set(space.id < 0 || dcpl.id < 0 ? -1 : H5Dcreate2(file.id, name, type, space.id, H5P_DEFAULT, dcpl.id, H5P_DEFAULT),
               H5Dclose);
    const herr_t e = set.id < 0 ? -1 : (rows ? H5Dwrite(set.id, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) : 0);
    if (e < 0) fail(SOAK_ERROR_IO, std::string("cannot write dataset ") + name + " to " + path);
  }
  void attribute(const std::string& name, double value) {
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle attr(space.id < 0 ? -1 : H5Acreate2(file.id, name.c_str(), H5T_NATIVE_DOUBLE, space.id, H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose);
    if (attr.id < 0 || H5Awrite(attr.id, H5T_NATIVE_DOUBLE, &value) < 0)
      fail(SOAK_ERROR_IO, "cannot write attribute " + name + " to " + path);
  }
  // Vertex connectivity 0..n-1 for the Polyvertex topology (the Xdmf3 readers
  // make no cells without it).
  void vertices(size_t n) {
    std::vector<uint32_t> v(n);
    for (size_t i = 0; i < n; ++i) v[i] = uint32_t(i);
    dataset("vertices", H5T_NATIVE_UINT32, v.data(), n, 1);
  }
};

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return {};
  return std::vector<char>((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Puts `bytes` at `path` whole: written to <path>.tmp, then renamed (a reader
// or a kill sees the old file or the new one).  An identical file is kept
// untouched (a resume rewrites nothing).
void publish(const fs::path& path, const std::vector<char>& bytes) {
  std::error_code ec;
  if (fs::is_regular_file(path, ec) && fs::file_size(path, ec) == bytes.size() && read_bytes(path) == bytes) return;
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      fail(SOAK_ERROR_IO, "cannot write " + tmp.string() + " (disk full?)");
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) fail(SOAK_ERROR_IO, "cannot replace " + path.string() + ": " + ec.message());
}

std::string item(const std::string& file, const char* set, size_t n, int cols, const char* type, int precision) {
  std::ostringstream s;
  s << "<DataItem Dimensions=\"" << n;
  if (cols > 1) s << " " << cols;
  s << "\" NumberType=\"" << type << "\" Precision=\"" << precision << "\" Format=\"HDF\">" << file << ":/" << set
    << "</DataItem>";
  return s.str();
}

}  // namespace

XdmfWriter::XdmfWriter(const std::string& dir, const std::string& name) : dir_(dir), name_(name) {
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "frames", ec);
  if (ec) fail(SOAK_ERROR_IO, "cannot create output directory " + dir + ": " + ec.message());
  index_ = (fs::path(dir) / (name + ".xdmf")).string();
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // the library never prints: HDF5's own error stack stays quiet
}

void XdmfWriter::write_static(const std::string& name, const std::vector<Vec3>& position) {
  const fs::path path = fs::path(dir_) / (name + ".h5");
  H5File f(path.string());
  f.dataset("position", H5T_NATIVE_FLOAT, position.data(), position.size(), 3);
  f.vertices(position.size());
  publish(path, f.image());
  statics_.push_back({name, position.size(), 0});
}

void XdmfWriter::write_static_mesh(const std::string& name, const std::vector<Vec3>& position,
                                   const std::vector<std::array<uint32_t, 3>>& triangles) {
  for (const auto& t : triangles)
    for (uint32_t k : t)
      if (k >= position.size())
        fail(SOAK_ERROR_INVALID_ARGUMENT, "output mesh '" + name + "': a triangle names vertex " + std::to_string(k) +
                                              " of " + std::to_string(position.size()));
  const fs::path path = fs::path(dir_) / (name + ".h5");
  H5File f(path.string());
  f.dataset("position", H5T_NATIVE_FLOAT, position.data(), position.size(), 3);
  f.dataset("triangles", H5T_NATIVE_UINT32, triangles.data(), triangles.size(), 3);
  publish(path, f.image());
  statics_.push_back({name, position.size(), triangles.size()});
}

void XdmfWriter::add_mesh_series(const std::string& name, const std::vector<std::array<uint32_t, 3>>& triangles,
                                 size_t nodes) {
  const fs::path path = fs::path(dir_) / (name + ".h5");
  H5File f(path.string());
  f.dataset("triangles", H5T_NATIVE_UINT32, triangles.data(), triangles.size(), 3);
  publish(path, f.image());
  meshes_.push_back({name, triangles.size(), nodes});
}

std::string XdmfWriter::write_frame(const ParticleFrame& fr) {
  if (!fr.position) fail(SOAK_ERROR_INVALID_ARGUMENT, "output frame without positions");
  const size_t n = fr.position->size();
  // every length checked before a file exists, so a bad frame leaves nothing behind
  auto check = [&](const auto* v, const char* what) {
    if (v && v->size() != n)
      fail(SOAK_ERROR_INVALID_ARGUMENT, std::string("output frame: ") + what + " has a different length");
  };
  check(fr.velocity, "velocity");
  check(fr.density, "density");
  check(fr.mass, "mass");
  check(fr.id, "id");
  check(fr.radius, "radius");
  if (fr.meshes.size() != meshes_.size())
    fail(SOAK_ERROR_INVALID_ARGUMENT, "output frame: " + std::to_string(fr.meshes.size()) + " meshes, " +
                                          std::to_string(meshes_.size()) + " registered");
  for (size_t k = 0; k < meshes_.size(); ++k) {
    const MeshFrame& m = fr.meshes[k];
    const size_t nodes = meshes_[k].nodes;
    if (m.name != meshes_[k].name || !m.position || !m.velocity || !m.mass || !m.liquid_mass || !m.saturation ||
        m.position->size() != nodes || m.velocity->size() != nodes || m.mass->size() != nodes ||
        m.liquid_mass->size() != nodes || m.saturation->size() != nodes)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "output frame: mesh '" + meshes_[k].name + "' is missing or has other lengths");
  }
  const std::string rel = frame_file(frames_.size() + 1);
  const fs::path path = fs::path(dir_) / rel;
  H5File f(path.string());
  auto optional = [&](const auto* v, const char* name, hid_t type, hsize_t cols) {
    if (v) f.dataset(name, type, v->data(), n, cols);
  };
  f.dataset("position", H5T_NATIVE_FLOAT, fr.position->data(), n, 3);
  f.vertices(n);
  optional(fr.velocity, "velocity", H5T_NATIVE_FLOAT, 3);
  optional(fr.density, "density", H5T_NATIVE_FLOAT, 1);
  optional(fr.mass, "mass", H5T_NATIVE_FLOAT, 1);
  optional(fr.id, "id", H5T_NATIVE_UINT32, 1);
  optional(fr.radius, "radius", H5T_NATIVE_FLOAT, 1);
  for (const MeshFrame& m : fr.meshes) {
    f.dataset((m.name + "_position").c_str(), H5T_NATIVE_FLOAT, m.position->data(), m.position->size(), 3);
    f.dataset((m.name + "_velocity").c_str(), H5T_NATIVE_FLOAT, m.velocity->data(), m.velocity->size(), 3);
    f.dataset((m.name + "_mass").c_str(), H5T_NATIVE_FLOAT, m.mass->data(), m.mass->size(), 1);
    f.dataset((m.name + "_liquid_mass").c_str(), H5T_NATIVE_FLOAT, m.liquid_mass->data(), m.liquid_mass->size(), 1);
    f.dataset((m.name + "_saturation").c_str(), H5T_NATIVE_FLOAT, m.saturation->data(), m.saturation->size(), 1);
  }
  f.attribute("time", fr.time);
  for (const auto& [k, v] : fr.attributes) f.attribute(k, v);
  publish(path, f.image());  // the frame is complete on disk before the index names it
  frames_.push_back({fr.time, rel, n, fr.velocity != nullptr, fr.density != nullptr, fr.mass != nullptr,
                     fr.id != nullptr, fr.radius != nullptr});
  write_index();
  return path.string();
}

std::string XdmfWriter::frame_file(size_t k) {
  char rel[64];
  std::snprintf(rel, sizeof rel, "frames/frame_%06zu.h5", k);
  return rel;
}

void XdmfWriter::resume(const std::vector<std::pair<double, size_t>>& frames) {
  std::vector<FrameEntry> kept;
  for (const auto& [t, n] : frames) {
    const std::string rel = frame_file(kept.size() + 1);
    if (!fs::exists(fs::path(dir_) / rel))
      fail(SOAK_ERROR_IO, "resume: frame file " + (fs::path(dir_) / rel).string() + " is missing");
    kept.push_back({t, rel, n, true, true, true, true, true});
  }
  frames_ = std::move(kept);
  write_index();
  // frames past these, from an earlier run in this folder, are stale: only
  // names this writer makes (frame_NNNNNN.h5) are removed
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(fs::path(dir_) / "frames", ec)) {
    const std::string f = e.path().filename().string();
    const bool tmp = f.size() == 19 && f.compare(15, 4, ".tmp") == 0;  // a write cut short by a kill
    if ((f.size() != 15 && !tmp) || f.rfind("frame_", 0) != 0 || f.compare(12, 3, ".h5") != 0 ||
        f.find_first_not_of("0123456789", 6) != 12)
      continue;
    if (tmp || std::stoull(f.substr(6, 6)) > frames_.size()) fs::remove(e.path(), ec);
  }
}

// One temporal collection; each time step a spatial collection of every grid
// (fluid, cloths, static sets): the Xdmf3 readers read only the first
// top-level grid, so everything sits inside it.
void XdmfWriter::write_index() const {
  std::ostringstream x;
  x.precision(10);
  x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"2.0\">\n<Domain>\n";
  x << "<Grid Name=\"" << name_ << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  auto polyvertex = [&](const std::string& file, size_t count) {
    x << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << count << "\" NodesPerElement=\"1\">"
      << item(file, "vertices", count, 1, "UInt", 4) << "</Topology>\n";
  };
  auto attr = [&](const std::string& file, const std::string& name, const std::string& set, size_t n, int cols,
                  const char* type) {
    x << "<Attribute Name=\"" << name << "\" AttributeType=\"" << (cols > 1 ? "Vector" : "Scalar")
      << "\" Center=\"Node\">" << item(file, set.c_str(), n, cols, type, 4) << "</Attribute>\n";
  };
  for (const FrameEntry& e : frames_) {
    x << "<Grid Name=\"frame\" GridType=\"Collection\" CollectionType=\"Spatial\">\n<Time Value=\"" << e.time
      << "\"/>\n";
    // a grid of 0 points is an error to ParaView's readers: a frame without
    // fluid has no fluid grid
    if (e.count > 0) {
      x << "<Grid Name=\"fluid\" GridType=\"Uniform\">\n";
      polyvertex(e.file, e.count);
      x << "<Geometry GeometryType=\"XYZ\">" << item(e.file, "position", e.count, 3, "Float", 4) << "</Geometry>\n";
      if (e.velocity) attr(e.file, "velocity", "velocity", e.count, 3, "Float");
      if (e.density) attr(e.file, "density", "density", e.count, 1, "Float");
      if (e.mass) attr(e.file, "mass", "mass", e.count, 1, "Float");
      if (e.id) attr(e.file, "id", "id", e.count, 1, "UInt");
      if (e.radius) attr(e.file, "radius", "radius", e.count, 1, "Float");
      x << "</Grid>\n";
    }
    for (const MeshSeries& m : meshes_) {
      x << "<Grid Name=\"" << m.name << "\" GridType=\"Uniform\">\n";
      x << "<Topology TopologyType=\"Triangle\" NumberOfElements=\"" << m.triangles << "\">"
        << item(m.name + ".h5", "triangles", m.triangles, 3, "UInt", 4) << "</Topology>\n";
      x << "<Geometry GeometryType=\"XYZ\">" << item(e.file, (m.name + "_position").c_str(), m.nodes, 3, "Float", 4)
        << "</Geometry>\n";
      attr(e.file, "velocity", m.name + "_velocity", m.nodes, 3, "Float");
      attr(e.file, "mass", m.name + "_mass", m.nodes, 1, "Float");
      attr(e.file, "liquid_mass", m.name + "_liquid_mass", m.nodes, 1, "Float");
      attr(e.file, "saturation", m.name + "_saturation", m.nodes, 1, "Float");
      x << "</Grid>\n";
    }
    for (const Static& st : statics_) {
      if (st.count == 0) continue;
      const std::string file = st.name + ".h5";
      x << "<Grid Name=\"" << st.name << "\" GridType=\"Uniform\">\n";
      if (st.triangles)
        x << "<Topology TopologyType=\"Triangle\" NumberOfElements=\"" << st.triangles << "\">"
          << item(file, "triangles", st.triangles, 3, "UInt", 4) << "</Topology>\n";
      else
        polyvertex(file, st.count);
      x << "<Geometry GeometryType=\"XYZ\">" << item(file, "position", st.count, 3, "Float", 4) << "</Geometry>\n";
      x << "</Grid>\n";
    }
    x << "</Grid>\n";
  }
  x << "</Grid>\n</Domain>\n</Xdmf>\n";
  const std::string tmp = index_ + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << x.str();
    out.close();
    if (!out) fail(SOAK_ERROR_IO, "cannot write " + tmp);
  }
  std::error_code ec;
  fs::rename(tmp, index_, ec);  // readers see the old index or the new one, never half of it
  if (ec) fail(SOAK_ERROR_IO, "cannot replace " + index_ + ": " + ec.message());
}

}  // namespace soak::io
