// HDF5 + XDMF output: values read back exactly, the index names every
// finished frame, an interrupted writer (killed mid-run) leaves a readable
// series, and bad output directories are clear errors.
#include "io/xdmf_writer.hpp"

#include "core/error.hpp"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace soak;
using namespace soak::io;
namespace fs = std::filesystem;

namespace {

fs::path fresh(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("soak-io-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p;
}

template <class T>
std::vector<T> read(const fs::path& file, const char* set, hid_t type, size_t count) {
  std::vector<T> out(count);
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_GE(f, 0) << file;
  hid_t d = H5Dopen2(f, set, H5P_DEFAULT);
  EXPECT_GE(d, 0) << set;
  EXPECT_GE(H5Dread(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), 0);
  H5Dclose(d);
  H5Fclose(f);
  return out;
}

double attribute(const fs::path& file, const char* name) {
  double v = -1;
  hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  hid_t a = H5Aopen(f, name, H5P_DEFAULT);
  H5Aread(a, H5T_NATIVE_DOUBLE, &v);
  H5Aclose(a);
  H5Fclose(f);
  return v;
}

std::string text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

size_t count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

}  // namespace

TEST(IoXdmf, FramesReadBackExactlyAndTheIndexNamesThem) {
  fs::path dir = fresh("frames");
  XdmfWriter w(dir.string());
  std::vector<Vec3> boundary = {{0, 0, 0}, {1, 0, 0}};
  w.write_static("boundary", boundary);
  std::vector<Vec3> x = {{0.1f, 0.2f, 0.3f}, {0.4f, 0.5f, 0.6f}, {0.7f, 0.8f, 0.9f}}, v = x;
  std::vector<float> rho = {1000.f, 1001.f, 999.5f}, m = {0.001f, 0.002f, 0.003f};
  std::vector<uint32_t> id = {2, 0, 1};
  for (int k = 0; k < 3; ++k) {
    x[0][0] = 0.1f * float(k);
    ParticleFrame f;
    f.time = 0.01 * (k + 1);
    f.position = &x;
    f.velocity = &v;
    f.density = &rho;
    f.mass = &m;
    f.id = &id;
    f.radius = &rho;  // any floats: written as given
    f.attributes = {{"mass_total", 0.006}, {"mass_left_domain", 0.0}};
    fs::path file = w.write_frame(f);
    EXPECT_EQ(read<float>(file, "position", H5T_NATIVE_FLOAT, 9)[0], 0.1f * float(k));
    EXPECT_EQ(read<uint32_t>(file, "id", H5T_NATIVE_UINT32, 3), id);
    EXPECT_EQ(read<float>(file, "density", H5T_NATIVE_FLOAT, 3), rho);
    EXPECT_EQ(read<float>(file, "radius", H5T_NATIVE_FLOAT, 3), rho);
    EXPECT_DOUBLE_EQ(attribute(file, "time"), 0.01 * (k + 1));
    EXPECT_DOUBLE_EQ(attribute(file, "mass_total"), 0.006);
  }
  std::string xdmf = text(w.index_path());
  EXPECT_EQ(count(xdmf, "<Time Value="), 3u);
  EXPECT_EQ(count(xdmf, "TopologyType=\"Polyvertex\""), 6u);  // 3 frames, each with the boundary
  EXPECT_NE(xdmf.find("frames/frame_000003.h5:/velocity"), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000003.h5:/radius"), std::string::npos);
  EXPECT_NE(xdmf.find("boundary.h5:/position"), std::string::npos);
  EXPECT_EQ(count(xdmf, "CollectionType=\"Temporal\""), 1u);  // one top-level grid: the Xdmf3 readers read only that
  EXPECT_EQ(count(xdmf, "CollectionType=\"Spatial\""), 3u);
  fs::remove_all(dir);
}

TEST(IoXdmf, AKilledRunKeepsEveryFinishedFrame) {
  fs::path dir = fresh("killed");
  pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {  // writes frames until it is killed
    XdmfWriter w(dir.string());
    std::vector<Vec3> x(20000, Vec3{0.5f, 0.5f, 0.5f});
    for (int k = 0;; ++k) {
      ParticleFrame f;
      f.time = k;
      f.position = &x;
      w.write_frame(f);
    }
  }
  // wait until a few frames are on disk, then kill it mid-write
  for (int i = 0; i < 500 && !fs::exists(dir / "frames" / "frame_000004.h5"); ++i) usleep(10000);
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(fs::exists(dir / "fluid.xdmf")) << "no index after the kill";
  std::string xdmf = text(dir / "fluid.xdmf");
  size_t frames = count(xdmf, "<Time Value=");
  EXPECT_GE(frames, 3u);
  EXPECT_NE(xdmf.find("</Xdmf>"), std::string::npos) << "the index is cut short";
  for (size_t k = 1; k <= frames; ++k) {  // every frame the index names opens and is whole
    char name[64];
    std::snprintf(name, sizeof name, "frame_%06zu.h5", k);
    EXPECT_EQ(read<float>(dir / "frames" / name, "position", H5T_NATIVE_FLOAT, 60000)[59999], 0.5f) << name;
  }
  fs::remove_all(dir);
}

TEST(IoXdmf, BadOutputIsAClearError) {
  fs::path file = fresh("file");
  std::ofstream(file) << "x";
  try {
    XdmfWriter w((file / "sub").string());
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_IO);
    EXPECT_NE(std::string(e.what()).find(file.string()), std::string::npos) << e.what();
  }
  fs::remove(file);
  fs::path dir = fresh("mismatch");
  XdmfWriter w(dir.string());
  std::vector<Vec3> x(3);
  std::vector<float> rho(2);
  ParticleFrame f;
  f.position = &x;
  f.density = &rho;
  EXPECT_THROW(w.write_frame(f), Error);
  EXPECT_FALSE(fs::exists(dir / "frames" / "frame_000001.h5")) << "a rejected frame left a file";
  ParticleFrame none;
  EXPECT_THROW(w.write_frame(none), Error);
  fs::remove_all(dir);
}

TEST(IoXdmf, EmptyFramesHaveNoGridAndPointsHaveCells) {
  fs::path dir = fresh("empty");
  XdmfWriter w(dir.string(), "scene");
  std::vector<Vec3> none, three(3, Vec3{1, 2, 3});
  ParticleFrame f;
  f.position = &none;
  w.write_frame(f);  // an emitter's first frame: no particles yet
  f.time = 1, f.position = &three;
  w.write_frame(f);
  std::string xdmf = text(dir / "scene.xdmf");
  EXPECT_EQ(xdmf.find("Dimensions=\"0"), std::string::npos) << xdmf;  // ParaView: "Error in Update() of Geometry"
  EXPECT_EQ(count(xdmf, "<Time Value="), 2u);
  EXPECT_EQ(count(xdmf, "<Grid Name=\"fluid\""), 1u);  // frame 1 has none
  // Xdmf3 readers make cells only from an explicit connectivity
  EXPECT_NE(xdmf.find("<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"3\" NodesPerElement=\"1\">"
                      "<DataItem Dimensions=\"3\" NumberType=\"UInt\" Precision=\"4\" Format=\"HDF\">"
                      "frames/frame_000002.h5:/vertices</DataItem></Topology>"),
            std::string::npos)
      << xdmf;
  EXPECT_EQ(read<uint32_t>(dir / "frames" / "frame_000002.h5", "vertices", H5T_NATIVE_UINT32, 3),
            (std::vector<uint32_t>{0, 1, 2}));
  // only empty frames (a cloth-only run): no fluid collection at all
  XdmfWriter cloth((dir / "cloth").string(), "cloth");
  f.position = &none;
  cloth.write_frame(f);
  EXPECT_EQ(text(dir / "cloth" / "cloth.xdmf").find("Name=\"fluid\""), std::string::npos);
  fs::remove_all(dir);
}

TEST(IoXdmf, StaticFilesAreWholeAndAnIdenticalOneIsKept) {
  fs::path dir = fresh("static");
  std::vector<Vec3> p = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, q = {{0, 0, 0}, {2, 0, 0}, {0, 2, 0}};
  const std::vector<std::array<uint32_t, 3>> tri = {{0, 1, 2}};
  {
    XdmfWriter w(dir.string());
    w.write_static("boundary", p);
    w.write_static_mesh("shapes", p, tri);
    w.resume({});
  }
  auto stamp = [&](const char* f) {
    struct stat st {};
    stat((dir / f).c_str(), &st);
    return std::make_pair(st.st_ino, st.st_mtim.tv_nsec + 1000000000LL * st.st_mtim.tv_sec);
  };
  const auto b0 = stamp("boundary.h5"), s0 = stamp("shapes.h5");
  XdmfWriter w(dir.string());
  w.write_static("boundary", p);  // as a resume does: the same content
  w.write_static_mesh("shapes", q, tri);  // other content: replaced (renamed over)
  EXPECT_EQ(stamp("boundary.h5"), b0) << "an identical static file was rewritten";
  EXPECT_NE(stamp("shapes.h5").first, s0.first);
  EXPECT_EQ(read<float>(dir / "shapes.h5", "position", H5T_NATIVE_FLOAT, 9)[3], 2.0f);
  EXPECT_EQ(read<uint32_t>(dir / "shapes.h5", "triangles", H5T_NATIVE_UINT32, 3), (std::vector<uint32_t>{0, 1, 2}));
  std::vector<Vec3> none;
  ParticleFrame f;
  f.position = &none;
  w.write_frame(f);
  const std::string xdmf = text(w.index_path());
  EXPECT_NE(xdmf.find("<Grid Name=\"shapes\" GridType=\"Uniform\">\n<Topology TopologyType=\"Triangle\" "
                      "NumberOfElements=\"1\">"),
            std::string::npos)
      << xdmf;
  for (const auto& e : fs::recursive_directory_iterator(dir)) EXPECT_NE(e.path().extension(), ".tmp") << e.path();
  EXPECT_THROW(w.write_static_mesh("bad", p, {{0, 1, 3}}), Error);  // a triangle past the vertices
  fs::remove_all(dir);
}

TEST(IoXdmf, ResumeRemovesOnlyStaleFramesItWrote) {
  fs::path dir = fresh("stale");
  std::vector<Vec3> x(2);
  ParticleFrame f;
  f.position = &x;
  {
    XdmfWriter w(dir.string());
    for (int k = 0; k < 4; ++k) w.write_frame(f);
  }
  std::ofstream(dir / "frames" / "frame_000009.h5.keep") << "not ours";
  std::ofstream(dir / "frames" / "frame_12.h5") << "not ours";
  std::ofstream(dir / "frames" / "frame_000001.h5.tmp") << "cut short";
  XdmfWriter w(dir.string());
  w.resume({{0.0, 2}, {0.1, 2}});
  EXPECT_TRUE(fs::exists(dir / "frames" / "frame_000002.h5"));
  EXPECT_FALSE(fs::exists(dir / "frames" / "frame_000003.h5"));
  EXPECT_FALSE(fs::exists(dir / "frames" / "frame_000004.h5"));
  EXPECT_TRUE(fs::exists(dir / "frames" / "frame_000009.h5.keep"));
  EXPECT_TRUE(fs::exists(dir / "frames" / "frame_12.h5"));
  EXPECT_FALSE(fs::exists(dir / "frames" / "frame_000001.h5.tmp"));
  EXPECT_EQ(count(text(w.index_path()), "<Time Value="), 2u);
  // a frame the index would name is missing: refused before the index changes
  const std::string before = text(w.index_path());
  XdmfWriter v(dir.string());
  EXPECT_THROW(v.resume({{0.0, 2}, {0.1, 2}, {0.2, 2}}), Error);
  EXPECT_EQ(text(v.index_path()), before);
  fs::remove_all(dir);
}
