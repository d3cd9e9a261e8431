#include "io/xdmf_writer.hpp"

#include "core/error.hpp"

#include <hdf5.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace soak::io {
namespace fs = std::filesystem;

namespace {

// RAII for an HDF5 file; every failure is SOAK_ERROR_IO naming the file.
struct H5File {
  hid_t id;
  std::string path;
  explicit H5File(const std::string& p) : path(p) {
    // no object timestamps: the same run writes byte-identical files
    hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
    H5Pset_obj_track_times(fcpl, 0);
    id = H5Fcreate(p.c_str(), H5F_ACC_TRUNC, fcpl, H5P_DEFAULT);
    H5Pclose(fcpl);
    if (id < 0) fail(SOAK_ERROR_IO, "cannot create HDF5 file " + p);
  }
  ~H5File() {
    if (id >= 0) H5Fclose(id);
  }
  void close() {
    herr_t e = H5Fclose(id);
    id = -1;
    if (e < 0) fail(SOAK_ERROR_IO, "cannot close HDF5 file " + path);
  }
  void dataset(const char* name, hid_t type, const void* data, hsize_t rows, hsize_t cols) {
    hsize_t dims[2] = {rows, cols};
    hid_t space = H5Screate_simple(cols > 1 ? 2 : 1, dims, nullptr);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_obj_track_times(dcpl, 0);
    hid_t set = H5Dcreate2(id, name, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    H5Pclose(dcpl);
    herr_t e = set < 0 ? -1 : (rows ? H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) : 0);
    if (set >= 0) H5Dclose(set);
    H5Sclose(space);
    if (e < 0) fail(SOAK_ERROR_IO, std::string("cannot write dataset ") + name + " to " + path);
  }
  void attribute(const std::string& name, double value) {
    hid_t space = H5Screate(H5S_SCALAR);
    hid_t attr = H5Acreate2(id, name.c_str(), H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT);
    herr_t e = attr < 0 ? -1 : H5Awrite(attr, H5T_NATIVE_DOUBLE, &value);
    if (attr >= 0) H5Aclose(attr);
    H5Sclose(space);
    if (e < 0) fail(SOAK_ERROR_IO, "cannot write attribute " + name + " to " + path);
  }
};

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
  H5File f((fs::path(dir_) / (name + ".h5")).string());
  f.dataset("position", H5T_NATIVE_FLOAT, position.data(), position.size(), 3);
  f.close();
  statics_.push_back({name, position.size()});
  write_index();
}

void XdmfWriter::add_mesh_series(const std::string& name, const std::vector<std::array<uint32_t, 3>>& triangles,
                                 size_t nodes) {
  H5File f((fs::path(dir_) / (name + ".h5")).string());
  f.dataset("triangles", H5T_NATIVE_UINT32, triangles.data(), triangles.size(), 3);
  f.close();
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
  if (fr.meshes.size() != meshes_.size())
    fail(SOAK_ERROR_INVALID_ARGUMENT, "output frame: " + std::to_string(fr.meshes.size()) + " meshes, " +
                                          std::to_string(meshes_.size()) + " registered");
  for (size_t k = 0; k < meshes_.size(); ++k) {
    const MeshFrame& m = fr.meshes[k];
    if (m.name != meshes_[k].name || !m.position || !m.velocity || !m.mass || m.position->size() != meshes_[k].nodes ||
        m.velocity->size() != meshes_[k].nodes || m.mass->size() != meshes_[k].nodes)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "output frame: mesh '" + meshes_[k].name + "' is missing or has other lengths");
  }
  char rel[64];
  std::snprintf(rel, sizeof rel, "frames/frame_%06zu.h5", frames_.size() + 1);
  H5File f((fs::path(dir_) / rel).string());
  auto optional = [&](const auto* v, const char* name, hid_t type, hsize_t cols) {
    if (v) f.dataset(name, type, v->data(), n, cols);
  };
  f.dataset("position", H5T_NATIVE_FLOAT, fr.position->data(), n, 3);
  optional(fr.velocity, "velocity", H5T_NATIVE_FLOAT, 3);
  optional(fr.density, "density", H5T_NATIVE_FLOAT, 1);
  optional(fr.mass, "mass", H5T_NATIVE_FLOAT, 1);
  optional(fr.id, "id", H5T_NATIVE_UINT32, 1);
  for (const MeshFrame& m : fr.meshes) {
    f.dataset((m.name + "_position").c_str(), H5T_NATIVE_FLOAT, m.position->data(), m.position->size(), 3);
    f.dataset((m.name + "_velocity").c_str(), H5T_NATIVE_FLOAT, m.velocity->data(), m.velocity->size(), 3);
    f.dataset((m.name + "_mass").c_str(), H5T_NATIVE_FLOAT, m.mass->data(), m.mass->size(), 1);
  }
  f.attribute("time", fr.time);
  for (const auto& [k, v] : fr.attributes) f.attribute(k, v);
  f.close();  // the frame is complete on disk before the index names it
  frames_.push_back({fr.time, rel, n, fr.velocity != nullptr, fr.density != nullptr, fr.mass != nullptr,
                     fr.id != nullptr});
  write_index();
  return (fs::path(dir_) / rel).string();
}

void XdmfWriter::resume(const std::vector<std::pair<double, size_t>>& frames) {
  frames_.clear();
  for (const auto& [t, n] : frames) {
    char rel[64];
    std::snprintf(rel, sizeof rel, "frames/frame_%06zu.h5", frames_.size() + 1);
    if (!fs::exists(fs::path(dir_) / rel)) fail(SOAK_ERROR_IO, "resume: frame file " + (fs::path(dir_) / rel).string() + " is missing");
    frames_.push_back({t, rel, n, true, true, true, true});
  }
  write_index();
}

void XdmfWriter::write_index() const {
  std::ostringstream x;
  x << "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"2.0\">\n<Domain>\n";
  x << "<Grid Name=\"" << name_ << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const FrameEntry& e : frames_) {
    x << "<Grid Name=\"" << name_ << "\" GridType=\"Uniform\">\n<Time Value=\"" << e.time << "\"/>\n";
    x << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << e.count << "\"/>\n";
    x << "<Geometry GeometryType=\"XYZ\">" << item(e.file, "position", e.count, 3, "Float", 4) << "</Geometry>\n";
    auto attr = [&](bool has, const char* name, const char* kind, int cols, const char* type) {
      if (has)
        x << "<Attribute Name=\"" << name << "\" AttributeType=\"" << kind << "\" Center=\"Node\">"
          << item(e.file, name, e.count, cols, type, 4) << "</Attribute>\n";
    };
    attr(e.velocity, "velocity", "Vector", 3, "Float");
    attr(e.density, "density", "Scalar", 1, "Float");
    attr(e.mass, "mass", "Scalar", 1, "Float");
    attr(e.id, "id", "Scalar", 1, "UInt");
    x << "</Grid>\n";
  }
  x << "</Grid>\n";
  for (const MeshSeries& m : meshes_) {
    x << "<Grid Name=\"" << m.name << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
    for (const FrameEntry& e : frames_) {
      x << "<Grid Name=\"" << m.name << "\" GridType=\"Uniform\">\n<Time Value=\"" << e.time << "\"/>\n";
      x << "<Topology TopologyType=\"Triangle\" NumberOfElements=\"" << m.triangles << "\">"
        << item(m.name + ".h5", "triangles", m.triangles, 3, "UInt", 4) << "</Topology>\n";
      x << "<Geometry GeometryType=\"XYZ\">" << item(e.file, (m.name + "_position").c_str(), m.nodes, 3, "Float", 4)
        << "</Geometry>\n";
      x << "<Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Node\">"
        << item(e.file, (m.name + "_velocity").c_str(), m.nodes, 3, "Float", 4) << "</Attribute>\n";
      x << "<Attribute Name=\"mass\" AttributeType=\"Scalar\" Center=\"Node\">"
        << item(e.file, (m.name + "_mass").c_str(), m.nodes, 1, "Float", 4) << "</Attribute>\n";
      x << "</Grid>\n";
    }
    x << "</Grid>\n";
  }
  for (const auto& [name, count] : statics_) {
    x << "<Grid Name=\"" << name << "\" GridType=\"Uniform\">\n";
    x << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << count << "\"/>\n";
    x << "<Geometry GeometryType=\"XYZ\">" << item(name + ".h5", "position", count, 3, "Float", 4) << "</Geometry>\n";
    x << "</Grid>\n";
  }
  x << "</Domain>\n</Xdmf>\n";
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
