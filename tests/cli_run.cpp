// `soak run` as a user runs it: the JSON summary and its stable keys, exit
// codes, frames on disk, bitwise-identical reruns, resume from a checkpoint,
// and a run killed mid-way that still leaves every finished frame readable.
#include <hdf5.h>
#include <nlohmann/json.hpp>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct Result {
  int code;
  std::string out;
};

// The CLI under test: the build's, or SOAK_CLI_UNDER_TEST (to show a test
// fails on an older binary).
std::string cli() {
  const char* e = std::getenv("SOAK_CLI_UNDER_TEST");
  return e && *e ? e : SOAK_CLI;
}

// stderr of the last run, one file per test process (ctest runs them in parallel)
fs::path stderr_path() { return fs::temp_directory_path() / ("soak_cli_err_" + std::to_string(getpid()) + ".txt"); }

// Runs the CLI with `args`, stdout captured, stderr to stderr_path().
Result soak(const std::string& args) {
  const std::string cmd = cli() + " " + args + " 2>" + stderr_path().string();
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}
std::string stderr_text() {
  std::ifstream f(stderr_path());
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
fs::path fresh(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("soak_cli_run_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  return d;
}
std::string bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
const std::string kTank = std::string(SOAK_TEST_DATA) + "/run_tank.json";

// The dimensions of one dataset of an HDF5 file ({0, 0} when the file or
// dataset does not open).
std::array<hsize_t, 2> h5_dims(const fs::path& file, const char* dataset) {
  std::array<hsize_t, 2> dims{0, 0};
  hid_t f = H5Fopen(file.string().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (f < 0) return dims;
  hid_t set = H5Dopen2(f, dataset, H5P_DEFAULT);
  if (set >= 0) {
    hid_t space = H5Dget_space(set);
    H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    H5Sclose(space);
    H5Dclose(set);
  }
  H5Fclose(f);
  return dims;
}

// Every frame the index names opens and holds `position` with the count the
// index says.  (Plain string search: std::regex trips GCC 12's
// maybe-uninitialized warning in the sanitizer build.)
size_t check_index(const fs::path& dir, const std::string& index = "run_tank.xdmf") {
  const std::string x = bytes(dir / index);
  const std::string count_key = "NumberOfElements=\"", file_key = ">frames/";
  size_t frames = 0, at = 0;
  while ((at = x.find(file_key, at)) != std::string::npos) {
    const size_t name_begin = at + 1, name_end = x.find(':', name_begin);
    const std::string name = x.substr(name_begin, name_end - name_begin);
    at = name_end;
    if (x.compare(name_end, 10, ":/position") != 0) continue;  // one item per frame: its geometry
    const size_t c = x.rfind(count_key, name_begin);
    const uint64_t count = std::stoull(x.substr(c + count_key.size()));
    const fs::path f = dir / name;
    EXPECT_EQ(h5_dims(f, "position")[0], count) << f;
    ++frames;
  }
  return frames;
}

}  // namespace

TEST(CliRun, JsonSummaryHasTheStableKeys) {
  const fs::path out = fresh("json");
  Result r = soak("run " + kTank + " --out " + out.string() + " --frames 3 --json");
  ASSERT_EQ(r.code, 0) << stderr_text();
  json j = json::parse(r.out);
  for (const char* k : {"scene", "device", "steps", "frames", "sim_time", "wall_s", "stage_s", "particles", "mass",
                        "density_error", "iterations", "max_speed", "cloth_max_speed", "cloth_pin_force", "no_leak_corrections",
                        "stable", "status"})
    EXPECT_TRUE(j.contains(k)) << k;
  EXPECT_TRUE(j["cloth_pin_force"].is_array() && j["cloth_pin_force"].empty()) << "a tank has no cloth";
  for (const char* k : {"initial", "final", "emitted", "removed"}) EXPECT_TRUE(j["particles"].contains(k)) << k;
  for (const char* k : {"initial", "final", "left_domain", "relative_drift"}) EXPECT_TRUE(j["mass"].contains(k)) << k;
  for (const char* k : {"density_avg", "density_max", "divergence_avg", "divergence_max"})
    EXPECT_TRUE(j["iterations"].contains(k)) << k;
  for (const char* k : {"neighbors", "density", "divergence", "forces", "pressure", "integrate", "lifecycle", "cloth",
                        "coupling", "porous"})
    EXPECT_TRUE(j["stage_s"].contains(k)) << k;
  EXPECT_EQ(j["scene"], "run_tank");
  EXPECT_EQ(j["status"], "SOAK_OK");
  EXPECT_TRUE(j["stable"].get<bool>());
  EXPECT_EQ(j["frames"], 4);  // the initial state and 3 more
  EXPECT_NEAR(j["sim_time"].get<double>(), 0.06, 0.002);
  EXPECT_EQ(j["particles"]["initial"], 4 * 4 * 10);
  EXPECT_EQ(j["mass"]["relative_drift"].get<double>(), 0.0);
  EXPECT_LE(j["density_error"]["avg"].get<double>(), 1e-4);
  EXPECT_EQ(check_index(out), 4u);
  EXPECT_TRUE(fs::exists(out / "boundary.h5"));
}

// The library's warnings reach the user: on stderr as they come, once each, and in --json's
// "warnings" (a tank's none; a step's own, once for the run); the run goes on.  Before, the CLI set no log callback, so a
// fluid too full for a cloth's drops or a light cloth coupled weakly said nothing.
TEST(CliRun, WarningsAreSaidOnceOnStderrAndListedInTheJson) {
  const fs::path out = fresh("warn");
  Result r = soak("run " + std::string(SOAK_TEST_DATA) + "/run_light_cloth.json --out " + out.string() + " --json");
  ASSERT_EQ(r.code, 0) << stderr_text();
  json j = json::parse(r.out);
  ASSERT_TRUE(j["warnings"].is_array());
  ASSERT_EQ(j["warnings"].size(), 1u) << j["warnings"].dump();
  const std::string w = j["warnings"][0].get<std::string>();
  EXPECT_NE(w.find("cloths[0]: areal density 0.2 kg/m^2"), std::string::npos) << w;
  const std::string err = stderr_text();
  EXPECT_NE(err.find("soak run: warning: " + w), std::string::npos) << err;
  EXPECT_EQ(err.find("warning", err.find("warning") + 1), std::string::npos) << "said twice: " << err;
  EXPECT_TRUE(j["stable"].get<bool>());
  Result tank = soak("run " + kTank + " --out " + fresh("warn_tank").string() + " --frames 1 --json");
  ASSERT_EQ(tank.code, 0) << stderr_text();
  EXPECT_TRUE(json::parse(tank.out)["warnings"].empty());
  // a solve capped every step (a fixed step: the CFL step would be redone smaller) warns every
  // step: said the first time, the rest counted
  Result capped = soak("run " + kTank + " --out " + fresh("warn_capped").string() +
                       " --frames 2 --json --set time.cfl=0 --set fluid.solver.min_iterations=1"
                       " --set fluid.solver.max_iterations=1"
                       " --set fluid.solver.density_tolerance=1e-9 --set fluid.solver.max_unconverged_steps=1000");
  ASSERT_EQ(capped.code, 0) << stderr_text();
  json jc = json::parse(capped.out);
  EXPECT_GT(jc["not_converged_steps"].get<int>(), 5) << capped.out;
  ASSERT_EQ(jc["warnings"].size(), 1u) << jc["warnings"].dump();
  EXPECT_NE(jc["warnings"][0].get<std::string>().find("soak_solver_step: step 1: the density solve stopped"),
            std::string::npos)
      << jc["warnings"].dump();
  const std::string cerr = stderr_text();
  EXPECT_NE(cerr.find("counted in the summary's not_converged_steps"), std::string::npos) << cerr;
  EXPECT_EQ(cerr.find("warning", cerr.find("warning") + 1), std::string::npos) << "said twice: " << cerr;
}

TEST(CliRun, BadScenesExitWithOneAndNameTheKey) {
  Result r = soak("run " + std::string(SOAK_TEST_DATA) + "/bad_unknown_key.json --out " + fresh("bad").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("bad_unknown_key.json"), std::string::npos) << stderr_text();
  r = soak("run " + kTank + " --set fluid.particle_radius=-1 --out " + fresh("bad2").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("fluid.particle_radius"), std::string::npos) << stderr_text();
  r = soak("run /nonexistent/scene.json");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("/nonexistent/scene.json"), std::string::npos) << stderr_text();
}

TEST(CliRun, AFailingRunExitsWithTwoAndKeepsItsGoodFrames) {
  const fs::path out = fresh("fail");
  // a 40 ms fixed step drops the column through the floor within a few steps
  Result r = soak("run " + kTank + " --out " + out.string() + " --set time.cfl=0 --set time.dt=0.04 --set run.fps=50 --json");
  EXPECT_EQ(r.code, 2) << r.out;
  json j = json::parse(r.out);
  EXPECT_FALSE(j["stable"].get<bool>());
  EXPECT_EQ(j["status"], "SOAK_ERROR_NUMERICAL");
  EXPECT_NE(j["error"].get<std::string>().find("dt = 0.04"), std::string::npos) << j["error"];
  EXPECT_NE(stderr_text().find("last good frame"), std::string::npos) << stderr_text();
  EXPECT_EQ(check_index(out), j["frames"].get<size_t>());
}

TEST(CliRun, RerunsAreBitwiseIdenticalAndResumeContinuesBitwise) {
  const fs::path a = fresh("a"), b = fresh("b"), c = fresh("c");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 5 --out " + a.string()).code, 0) << stderr_text();
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 5 --out " + b.string()).code, 0) << stderr_text();
  // stopped after frame 3 (checkpoint at frame 2), then resumed to frame 5
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 3 --out " + c.string()).code, 0) << stderr_text();
  ASSERT_TRUE(fs::exists(c / "checkpoint.bin"));
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 5 --resume " + c.string()).code, 0) << stderr_text();
  for (int f = 1; f <= 6; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "frames/frame_%06d.h5", f);
    const std::string fa = bytes(a / name);
    ASSERT_FALSE(fa.empty()) << name;
    EXPECT_EQ(fa, bytes(b / name)) << name << ": two runs differ";
    EXPECT_EQ(fa, bytes(c / name)) << name << ": the resumed run differs";
  }
  EXPECT_EQ(check_index(c), 6u);
  // a checkpoint of another scene is refused
  Result r = soak("run " + kTank + " --set fluid.particle_radius=0.004 --quiet --resume " + c.string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("different scene"), std::string::npos) << stderr_text();
}

TEST(CliRun, AKilledRunLeavesEveryFinishedFrameReadable) {
  const fs::path out = fresh("killed");
  pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const std::string o = out.string();
    const std::string c = cli();
    execl(c.c_str(), c.c_str(), "run", kTank.c_str(), "--quiet", "--end", "100", "--out", o.c_str(), (char*)nullptr);
    _exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  while (!fs::exists(out / "frames" / "frame_000004.h5") && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before it was killed";
  EXPECT_GE(check_index(out), 3u);
}

TEST(CliRun, AClothSceneWritesItsTriangleSeries) {
  const fs::path out = fresh("cloth");
  Result r = soak("run " + std::string(SOAK_TEST_DATA) + "/cloth_only.json --frames 2 --json --out " + out.string());
  ASSERT_EQ(r.code, 0) << stderr_text();
  json j = json::parse(r.out);
  EXPECT_EQ(j["cloths"], 1);
  ASSERT_EQ(j["cloth_pin_force"].size(), 1u);
  EXPECT_EQ(j["cloth_pin_force"][0], json::array({0.0, 0.0, 0.0})) << "an unpinned cloth";
  EXPECT_EQ(j["particles"]["initial"], 0);
  const std::string x = bytes(out / "cloth_only.xdmf");
  EXPECT_EQ(x.find("<Grid Name=\"fluid\""), std::string::npos) << "a fluid grid without fluid";
  size_t cloth_grids = 0;
  for (size_t at = x.find("<Grid Name=\"cloth0\" GridType=\"Uniform\">"); at != std::string::npos;
       at = x.find("<Grid Name=\"cloth0\" GridType=\"Uniform\">", at + 1))
    ++cloth_grids;
  EXPECT_EQ(cloth_grids, 3u);  // one per frame
  EXPECT_NE(x.find("TopologyType=\"Triangle\""), std::string::npos);
  // the triangles once, the nodes in every frame, with the counts the index names
  const std::array<hsize_t, 2> tdims = h5_dims(out / "cloth0.h5", "triangles");
  EXPECT_GT(tdims[0], 0u);
  EXPECT_EQ(tdims[1], 3u);
  EXPECT_NE(x.find("NumberOfElements=\"" + std::to_string(tdims[0]) + "\""), std::string::npos);
  for (const char* frame : {"frames/frame_000001.h5", "frames/frame_000003.h5"}) {
    hid_t f = H5Fopen((out / frame).string().c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(f, 0) << frame;
    for (const char* name : {"cloth0_position", "cloth0_velocity", "cloth0_mass"}) {
      hid_t d = H5Dopen2(f, name, H5P_DEFAULT);
      EXPECT_GE(d, 0) << frame << " " << name;
      if (d >= 0) H5Dclose(d);
    }
    H5Fclose(f);
  }
}

// Every command-line error exits with 1 (not CLI11's 104-114) and says what
// was expected; --end nan is refused, not ignored.
TEST(CliRun, CommandLineErrorsExitWithOneAndSayWhatWasExpected) {
  struct Case {
    const char* args;
    const char* says;
  };
  const std::string run = "run " + kTank + " --out " + fresh("args").string() + " --json ";
  for (const Case& c : std::vector<Case>{
           {"--end -1", "--end: expected a finite number of seconds >= 0, found '-1'"},
           {"--end abc", "found 'abc'"},
           {"--end nan", "found 'nan'"},
           {"--end inf", "found 'inf'"},
           {"--frames 1.5", "--frames: expected a whole number from 0 to 1000000000, found '1.5'"},
           {"--frames 2147483648", "found '2147483648'"},
           {"--checkpoint-every -2", "found '-2'"},
           {"--frames 3 --end 1", "excludes"},
           {"--bogus", "--bogus"},
       }) {
    SCOPED_TRACE(c.args);
    Result r = soak(run + c.args);
    EXPECT_EQ(r.code, 1);
    EXPECT_NE(stderr_text().find(c.says), std::string::npos) << stderr_text();
    EXPECT_EQ(stderr_text().find("1797693"), std::string::npos) << "no 300-digit bound";
  }
  // with --json, one JSON object on stdout as for a bad scene
  Result j = soak(run + "--end nan");
  EXPECT_EQ(j.code, 1);
  EXPECT_NE(stderr_text().find("soak run: SOAK_ERROR_INVALID_ARGUMENT: --end: "), std::string::npos) << stderr_text();
  const json o = json::parse(j.out);
  EXPECT_EQ(o["status"], "SOAK_ERROR_INVALID_ARGUMENT");
  EXPECT_FALSE(o["stable"].get<bool>());
  Result r = soak("bench neighbors --n abc");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("--n: expected a whole number from 0 to 50000000, found 'abc'"), std::string::npos)
      << stderr_text();
  r = soak("frobnicate");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("unknown command 'frobnicate'"), std::string::npos) << stderr_text();
  r = soak("");
  EXPECT_EQ(r.code, 1);
  r = soak("--help");
  EXPECT_EQ(r.code, 0);
}

TEST(CliRun, SolverErrorsNameTheSceneFileAndTheKey) {
  Result r = soak("run " + kTank + " --set max_particles=10 --out " + fresh("cap").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(stderr_text().find("run_tank.json: fluid.blocks[0]: "), std::string::npos) << stderr_text();
  EXPECT_NE(stderr_text().find("above the limit of 10 (max_particles)"), std::string::npos) << stderr_text();
}

namespace {
struct FileId {
  ino_t ino;
  long long mtime_ns;
  bool operator==(const FileId& o) const { return ino == o.ino && mtime_ns == o.mtime_ns; }
};
FileId file_id(const fs::path& p) {
  struct stat st {};
  EXPECT_EQ(stat(p.c_str(), &st), 0) << p;
  return {st.st_ino, (long long)st.st_mtim.tv_sec * 1000000000LL + st.st_mtim.tv_nsec};
}
}  // namespace

TEST(CliRun, AFailedResumeLeavesTheOutputAsItWas) {
  const fs::path out = fresh("failed_resume");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 3 --checkpoint-every 1 --out " + out.string()).code, 0)
      << stderr_text();
  const std::string index = bytes(out / "run_tank.xdmf"), ckpt = bytes(out / "checkpoint.bin");
  ASSERT_EQ(check_index(out), 4u);
  auto refused = [&](const std::string& extra, const char* why) {
    Result r = soak("run " + kTank + " --quiet --frames 5 --checkpoint-every 1 --resume " + out.string() + extra);
    EXPECT_EQ(r.code, 1) << why;
    EXPECT_EQ(bytes(out / "run_tank.xdmf"), index) << why << ": the index changed";
    EXPECT_EQ(check_index(out), 4u) << why;
  };
  refused(" --set fluid.viscosity.xsph=0.2", "other overrides");
  EXPECT_NE(stderr_text().find("different scene"), std::string::npos) << stderr_text();
  std::ofstream(out / "checkpoint.bin", std::ios::binary | std::ios::trunc) << ckpt.substr(0, ckpt.size() / 2);
  refused("", "a truncated checkpoint");
  fs::remove(out / "checkpoint.bin");
  refused("", "no checkpoint");
}

TEST(CliRun, ADamagedCheckpointIsRefused) {
  const fs::path out = fresh("damaged");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 2 --checkpoint-every 1 --out " + out.string()).code, 0)
      << stderr_text();
  const std::string ckpt = bytes(out / "checkpoint.bin");
  // one byte changed in the metadata, in the solver blob's header and in its particle data
  for (size_t at : {size_t(20), ckpt.size() / 2, ckpt.size() - 20}) {
    std::string bad = ckpt;
    bad[at] = char(bad[at] ^ 0x10);
    std::ofstream(out / "checkpoint.bin", std::ios::binary | std::ios::trunc) << bad;
    Result r = soak("run " + kTank + " --quiet --frames 4 --resume " + out.string());
    EXPECT_EQ(r.code, 1) << "byte " << at << " of " << ckpt.size();
    EXPECT_NE(stderr_text().find("damaged"), std::string::npos) << stderr_text();
  }
}

TEST(CliRun, StaticFilesAreWrittenWholeAndNotRewrittenOnResume) {
  const fs::path out = fresh("statics");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 2 --checkpoint-every 1 --out " + out.string()).code, 0)
      << stderr_text();
  const FileId boundary = file_id(out / "boundary.h5"), shapes = file_id(out / "shapes.h5");
  const std::string before = bytes(out / "boundary.h5");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 4 --resume " + out.string()).code, 0) << stderr_text();
  EXPECT_TRUE(file_id(out / "boundary.h5") == boundary) << "boundary.h5 was rewritten";
  EXPECT_TRUE(file_id(out / "shapes.h5") == shapes) << "shapes.h5 was rewritten";
  EXPECT_EQ(bytes(out / "boundary.h5"), before);
  for (const auto& e : fs::recursive_directory_iterator(out)) EXPECT_NE(e.path().extension(), ".tmp") << e.path();
}

TEST(CliRun, AReusedFolderHoldsOnlyTheNewRun) {
  const fs::path out = fresh("reused");
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 5 --checkpoint-every 2 --out " + out.string()).code, 0)
      << stderr_text();
  std::ofstream(out / "frames" / "notes.txt") << "mine";  // not soak's: kept
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 2 --checkpoint-every 0 --out " + out.string()).code, 0)
      << stderr_text();
  size_t frame_files = 0;
  for (const auto& e : fs::directory_iterator(out / "frames")) frame_files += e.path().extension() == ".h5";
  EXPECT_EQ(frame_files, 3u) << "stale frames of the earlier run are left";
  EXPECT_EQ(check_index(out), 3u);
  EXPECT_TRUE(fs::exists(out / "frames" / "notes.txt"));
  EXPECT_FALSE(fs::exists(out / "checkpoint.bin")) << "the earlier run's checkpoint no longer matches the frames";
}

TEST(CliRun, AFullDiskIsAnErrorWithItsJson) {
  const fs::path out = fresh("full");
  const std::string json_path = out.string() + ".json", err_path = stderr_path().string();
  const std::string cloth = std::string(SOAK_TEST_DATA) + "/cloth_only.json";
  // warm the kernel caches (soak's and pocl's): under the limit only the output may fail
  ASSERT_EQ(soak("run " + kTank + " --quiet --frames 10 --out " + out.string()).code, 0) << stderr_text();
  ASSERT_EQ(soak("run " + cloth + " --quiet --frames 10 --out " + out.string()).code, 0) << stderr_text();
  // the tank fails at its first file (boundary.h5, 46 kB); the cloth (small
  // frames of 7.1 kB, with its saturation and liquid mass) when its growing
  // index (1.3 kB a frame) passes 10 kB, mid-run
  for (const auto& [scene, limit] : {std::pair{kTank, rlim_t(4096)}, std::pair{cloth, rlim_t(10000)}}) {
    fs::remove_all(out);
    const std::string cmd = cli() + " run " + scene + " --frames 10 --checkpoint-every 1 --json --out " +
                            out.string() + " > " + json_path + " 2> " + err_path;
    pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {  // no file may grow past `limit` bytes: writes fail with EFBIG, as on a full disk
      signal(SIGXFSZ, SIG_IGN);
      rlimit rl{limit, limit};
      setrlimit(RLIMIT_FSIZE, &rl);
      execl("/bin/sh", "sh", "-c", cmd.c_str(), (char*)nullptr);
      _exit(127);
    }
    int status = 0;
    waitpid(child, &status, 0);
    ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << WTERMSIG(status) << ": " << stderr_text();
    EXPECT_EQ(WEXITSTATUS(status), 1) << stderr_text();
    const json j = json::parse(bytes(json_path));
    EXPECT_EQ(j["status"], "SOAK_ERROR_IO");
    EXPECT_FALSE(j["stable"].get<bool>());
    EXPECT_NE(j["error"].get<std::string>().find(out.string()), std::string::npos) << j["error"];
    if (scene == cloth) {
      EXPECT_GT(std::distance(fs::directory_iterator(out / "frames"), fs::directory_iterator()), 2);
    }
    fs::remove(json_path);
  }
}

TEST(CliRun, JsonSurvivesBytesThatAreNotUtf8) {
  const fs::path out = fresh("utf8");
  Result r = soak("run " + kTank + " --quiet --frames 1 --json --set 'fluid.particle_radius=\"\xff\"' --out " + out.string());
  EXPECT_EQ(r.code, 1);
  const json j = json::parse(r.out);
  EXPECT_NE(j["error"].get<std::string>().find("\\xFF"), std::string::npos) << j["error"];
  r = soak("run " + kTank + " --quiet --frames 1 --json --set 'name=a\xff' --out " + out.string());
  EXPECT_EQ(r.code, 0) << stderr_text();
  EXPECT_EQ(json::parse(r.out)["scene"], "a\\xFF");
  EXPECT_TRUE(fs::exists(out / "a_.xdmf"));
}

TEST(CliRun, FrameNumbersAreTheFileNumbers) {
  const fs::path out = fresh("numbers");
  // run_tank at 50 fps: 0.03 s is the initial frame, 0.02, 0.03 (the end): frame 3 of 3
  Result r = soak("run " + kTank + " --end 0.03 --out " + out.string());
  ASSERT_EQ(r.code, 0) << stderr_text();
  const std::string err = stderr_text();
  EXPECT_NE(err.find("frame 3/3 "), std::string::npos) << err;
  EXPECT_EQ(err.find("/2 "), std::string::npos) << err;
  EXPECT_NE(r.out.find("3 frames"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(out / "frames" / "frame_000003.h5"));
  EXPECT_FALSE(fs::exists(out / "frames" / "frame_000004.h5"));
  // a failure names the last frame on disk by its file
  r = soak("run " + kTank + " --out " + out.string() + " --set time.cfl=0 --set time.dt=0.04 --set run.fps=50");
  ASSERT_EQ(r.code, 2);
  const std::string fail = stderr_text();
  const size_t at = fail.find("last good frame is frame ");
  ASSERT_NE(at, std::string::npos) << fail;
  const int k = std::stoi(fail.substr(at + 25));
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.h5", k);
  EXPECT_NE(fail.find(name), std::string::npos) << fail;
  EXPECT_TRUE(fs::exists(out / "frames" / name)) << fail;
  std::snprintf(name, sizeof name, "frame_%06d.h5", k + 1);
  EXPECT_FALSE(fs::exists(out / "frames" / name)) << fail;
}

TEST(CliRun, OutputHasNoEmptyGridsAndShowsTheShapes) {
  const fs::path out = fresh("shapes");
  Result r = soak("run " + std::string(SOAK_TEST_DATA) + "/cloth_sphere.json --frames 2 --quiet --out " + out.string());
  ASSERT_EQ(r.code, 0) << stderr_text();
  const std::string x = bytes(out / "cloth_sphere.xdmf");
  EXPECT_EQ(x.find("Dimensions=\"0"), std::string::npos) << "an empty grid";
  EXPECT_EQ(x.find("<Grid Name=\"fluid\""), std::string::npos) << "a fluid grid without fluid";
  EXPECT_NE(x.find("<Grid Name=\"shapes\" GridType=\"Uniform\">\n<Topology TopologyType=\"Triangle\""), std::string::npos)
      << x;
  EXPECT_EQ(h5_dims(out / "shapes.h5", "position")[0], 13u * 24 + 4);  // a 24 x 12 sphere (13 rings of 24) and a plane (4)
}
