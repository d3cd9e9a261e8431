// Scene files (lib/io/scene_file.*, lib/io/mesh.*): every shipped scene and
// test scene builds; the built SceneSpec holds what the file says; overrides;
// meshes through assimp in several formats; and each kind of bad scene gives a
// SceneError naming the file and the exact key path.
//
// The scene is built through the shared library's C API; its SceneSpec is
// read through api/handles.hpp (the handle's layout, no internal symbols).
#include "api/handles.hpp"
#include "io/mesh.hpp"
#include "io/scene_file.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using soak::io::LoadedScene;
using soak::io::SceneError;

namespace {

const std::string kData = SOAK_TEST_DATA;
const std::string kScenes = SOAK_SCENES;

struct Log {
  std::vector<std::string> errors;
};

void on_log(void* user, soak_log_level level, const char* msg) {
  if (level == SOAK_LOG_ERROR) static_cast<Log*>(user)->errors.push_back(msg);
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

class SceneFileTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    soak_context_desc d;
    soak_context_desc_init(&d);
    d.log_callback = on_log;
    d.log_user = &log_;
    d.log_level = SOAK_LOG_DEBUG;
    soak_status s = soak_context_create(&d, &ctx_);
    if (s != SOAK_OK) {
      std::string why = ctx_ ? soak_context_last_error(ctx_) : "no context";
      soak_context_destroy(ctx_);
      ctx_ = nullptr;
      FAIL() << "soak_context_create: " << why;
    }
  }
  static void TearDownTestSuite() {
    soak_context_destroy(ctx_);
    ctx_ = nullptr;
  }
  void SetUp() override {
    ASSERT_NE(ctx_, nullptr);
    log_.errors.clear();
  }
  void TearDown() override {
    // the core logs an error for every C API call it rejects; only tests that
    // make it reject something expect one
    for (size_t i = expected_errors_; i < log_.errors.size(); ++i)
      ADD_FAILURE() << "the library logged an unexpected error: " << log_.errors[i];
  }

  static LoadedScene load(const std::string& file, const std::vector<std::string>& sets = {}) {
    return soak::io::load_scene(ctx_, file, sets);
  }
  static const soak::SceneSpec& spec(const LoadedScene& s) { return s.scene->spec; }

  // The SceneError that loading `file` gives (a failure if none).
  static SceneError error_of(const std::string& file, const std::vector<std::string>& sets = {}) {
    try {
      load(file, sets);
    } catch (const SceneError& e) {
      return e;
    }
    ADD_FAILURE() << file << " loaded without an error";
    return SceneError(SOAK_OK, file, "", "");
  }

  static soak_context* ctx_;
  static Log log_;
  size_t expected_errors_ = 0;
};

soak_context* SceneFileTest::ctx_ = nullptr;
Log SceneFileTest::log_;

std::vector<std::string> json_files(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".json") out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}
bool is_bad(const std::string& file) { return fs::path(file).filename().string().rfind("bad_", 0) == 0; }

void expect_vec(const soak::Vec3f& v, float x, float y, float z, const char* what) {
  EXPECT_FLOAT_EQ(v[0], x) << what;
  EXPECT_FLOAT_EQ(v[1], y) << what;
  EXPECT_FLOAT_EQ(v[2], z) << what;
}

void bounds(const soak::BoundarySpec& b, soak::Vec3f& lo, soak::Vec3f& hi) {
  lo = hi = b.vertices.at(0);
  for (const auto& v : b.vertices)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], v[a]);
      hi[a] = std::max(hi[a], v[a]);
    }
}

// Fluid particles a scene starts with or emits, roughly: blocks' volume over
// (2r)^3 (boundaries ignored), emitters' flow over their active time.
double particle_estimate(const soak::SceneSpec& s) {
  const double dx = 2.0 * s.fluid.radius, pi = 3.14159265358979;
  double n = 0;
  for (const auto& b : s.blocks)
    n += double(b.max[0] - b.min[0]) * (b.max[1] - b.min[1]) * (b.max[2] - b.min[2]) / (dx * dx * dx);
  for (const auto& e : s.emitters) n += pi * e.radius * e.radius * e.speed * (e.end - e.start) / (dx * dx * dx);
  return n;
}

}  // namespace

// ---- good scenes ------------------------------------------------------------

TEST_F(SceneFileTest, EveryShippedSceneBuildsAtAFewThousandParticles) {
  const auto files = json_files(kScenes);
  std::set<std::string> names;
  for (const auto& f : files) names.insert(fs::path(f).stem().string());
  for (const char* want : {"hydrostatic_tank", "dam_break_mm", "dam_break_ko", "jet_obstacle", "dam_break_mesh"})
    EXPECT_TRUE(names.count(want)) << want << ".json is not in " << kScenes;
  for (const auto& f : files) {
    SCOPED_TRACE(f);
    LoadedScene s = load(f);
    ASSERT_NE(s.scene, nullptr);
    EXPECT_EQ(s.name, fs::path(f).stem().string()) << "a shipped scene's name is its file's stem";
    EXPECT_TRUE(spec(s).has_fluid);
    // sized to run on a 2-core machine in about a minute at its default end time
    const double n = particle_estimate(spec(s));
    EXPECT_GT(n, 2000);
    EXPECT_LT(n, 20000);
    EXPECT_GT(s.run.end_time, 0);
    EXPECT_FALSE(s.text.empty());
  }
}

TEST_F(SceneFileTest, EveryShippedSceneMakesASolverThatSteps) {
  // what only the solver checks: a domain that holds every block, boundary and
  // nozzle; particles left once the quiet-start gap is cut out
  for (const auto& f : json_files(kScenes)) {
    SCOPED_TRACE(f);
    LoadedScene s = load(f);
    soak_solver* solver = nullptr;
    ASSERT_EQ(soak_solver_create(ctx_, s.scene, &solver), SOAK_OK) << soak_context_last_error(ctx_);
    soak_step_info info;
    soak_step_info_init(&info);
    EXPECT_EQ(soak_solver_step(solver, &info), SOAK_OK) << soak_context_last_error(ctx_);
    soak_solver_stats stats;
    soak_solver_stats_init(&stats);
    EXPECT_EQ(soak_solver_get_stats(solver, &stats), SOAK_OK);
    EXPECT_GT(stats.boundary_particles, 0u);
    if (!spec(s).blocks.empty()) {
      EXPECT_GT(stats.particles_initial, 1000u);
    }
    soak_solver_destroy(solver);
  }
}

TEST_F(SceneFileTest, EveryGoodTestSceneBuilds) {
  int good = 0;
  for (const auto& f : json_files(kData)) {
    if (is_bad(f)) continue;
    SCOPED_TRACE(f);
    LoadedScene s = load(f);
    EXPECT_NE(s.scene, nullptr);
    ++good;
  }
  EXPECT_GE(good, 4);
}

TEST_F(SceneFileTest, DamBreakScenesHaveTheExperimentsGeometry) {
  const float a = 0.05715f;
  {
    LoadedScene s = load(kScenes + "/dam_break_mm.json");
    const auto& sp = spec(s);
    ASSERT_EQ(sp.blocks.size(), 1u);
    ASSERT_EQ(sp.boundaries.size(), 1u);
    const soak::BlockSpec& b = sp.blocks[0];
    const soak::BoundarySpec& tank = sp.boundaries[0];
    expect_vec(b.min, 0, 0, 0, "column min: against the wall x = 0");
    EXPECT_FLOAT_EQ(b.max[0], a);
    EXPECT_FLOAT_EQ(b.max[2], 2 * a) << "n^2 = 2";
    EXPECT_TRUE(tank.container);
    expect_vec(tank.min, 0, 0, 0, "tank min");
    EXPECT_GE(tank.max[0], 5 * a);
    EXPECT_FLOAT_EQ(tank.max[1], b.max[1]) << "the column spans the slab's depth";
    EXPECT_GT(tank.max[2], b.max[2]);
    EXPECT_FLOAT_EQ(sp.fluid.xsph, 0.1f);
    EXPECT_NEAR(s.run.end_time, 0.4, 0.1);
  }
  {
    LoadedScene s = load(kScenes + "/dam_break_ko.json");
    const auto& sp = spec(s);
    ASSERT_EQ(sp.blocks.size(), 1u);
    ASSERT_EQ(sp.boundaries.size(), 1u);
    expect_vec(sp.blocks[0].min, 0, 0, 0, "column min");
    EXPECT_FLOAT_EQ(sp.blocks[0].max[0], 0.146f);
    EXPECT_FLOAT_EQ(sp.blocks[0].max[2], 0.292f);
    EXPECT_FLOAT_EQ(sp.boundaries[0].max[0], 0.584f);
    EXPECT_TRUE(sp.boundaries[0].container);
  }
  {
    LoadedScene s = load(kScenes + "/dam_break_mesh.json");
    const auto& sp = spec(s);
    ASSERT_EQ(sp.boundaries.size(), 2u);
    const auto& m = sp.boundaries[1];
    ASSERT_EQ(m.shape, soak::Shape::Mesh);
    EXPECT_EQ(m.triangles.size(), 96u);
    EXPECT_EQ(m.vertices.size(), 50u);
    soak::Vec3f lo, hi;
    bounds(m, lo, hi);  // cylinder r = 0.03, h = 0.1, translated to (0.3, 0.1, 0)
    EXPECT_NEAR(lo[0], 0.27f, 1e-6);
    EXPECT_NEAR(hi[0], 0.33f, 1e-6);
    EXPECT_NEAR(lo[2], 0.0f, 1e-6);
    EXPECT_NEAR(hi[2], 0.1f, 1e-6);
  }
  {
    LoadedScene s = load(kScenes + "/jet_obstacle.json");
    const auto& sp = spec(s);
    EXPECT_TRUE(sp.blocks.empty());
    ASSERT_EQ(sp.emitters.size(), 1u);
    for (const auto& b : sp.boundaries) EXPECT_FALSE(b.container) << "the jet's domain is open (outflow)";
    EXPECT_NE(sp.domain_min, sp.domain_max) << "an explicit domain";
  }
}

TEST_F(SceneFileTest, EveryKeyReachesTheSceneSpec) {
  LoadedScene s = load(kData + "/full.json");
  const soak::SceneSpec& sp = spec(s);
  EXPECT_EQ(s.name, "every_key");
  EXPECT_EQ(s.path, kData + "/full.json");
  expect_vec(sp.gravity, 0, -9.81f, 0, "gravity");
  expect_vec(sp.domain_min, -0.5f, -0.5f, -0.5f, "domain min");
  expect_vec(sp.domain_max, 1.5f, 1.5f, 1.5f, "domain max");
  EXPECT_FLOAT_EQ(sp.dt, 0.0008f);
  EXPECT_FLOAT_EQ(sp.cfl, 0.3f);
  EXPECT_DOUBLE_EQ(s.run.end_time, 2.5);
  EXPECT_DOUBLE_EQ(s.run.frame_interval, 1.0 / 50);
  EXPECT_EQ(s.run.checkpoint_every, 10u);

  const soak::FluidSpec& f = sp.fluid;
  EXPECT_FLOAT_EQ(f.radius, 0.01f);
  EXPECT_FLOAT_EQ(f.rest_density, 998);
  EXPECT_FLOAT_EQ(f.density_tolerance, 2e-4f);
  EXPECT_FLOAT_EQ(f.divergence_tolerance, 2e-3f);
  EXPECT_EQ(f.min_iterations, 3u);
  EXPECT_EQ(f.max_iterations, 50u);
  EXPECT_FALSE(f.divergence_solve);
  EXPECT_FALSE(f.warm_start);
  EXPECT_EQ(f.max_unconverged_steps, 7u);
  EXPECT_FLOAT_EQ(f.max_speed, 20);
  EXPECT_FLOAT_EQ(f.xsph, 0.05f);
  EXPECT_FLOAT_EQ(f.boundary_viscosity, 1e-6f);
  EXPECT_FLOAT_EQ(f.surface_tension, 0.2f);
  EXPECT_FLOAT_EQ(f.adhesion, 0.1f);
  EXPECT_FLOAT_EQ(f.boundary_spacing, 0.008f);
  EXPECT_EQ(f.capacity, 100000u);

  ASSERT_EQ(sp.blocks.size(), 2u);
  expect_vec(sp.blocks[0].min, 0, 0, 0, "block 0 min");
  expect_vec(sp.blocks[0].max, 0.5f, 0.4f, 0.3f, "block 0 max");
  expect_vec(sp.blocks[0].velocity, 0, 0, 0, "block 0 velocity (default)");
  expect_vec(sp.blocks[1].velocity, 1, 0, -0.5f, "block 1 velocity");
  EXPECT_EQ(sp.blocks[1].label, "fluid.blocks[1]") << "the key path is the label";

  ASSERT_EQ(sp.emitters.size(), 2u);
  const auto& e = sp.emitters[0];
  expect_vec(e.position, 0.5f, 0.5f, 0.95f, "emitter position");
  expect_vec(e.direction, 0, 0, -1, "emitter direction (normalised by the core)");
  EXPECT_FLOAT_EQ(e.radius, 0.03f);
  EXPECT_FLOAT_EQ(e.speed, 1.5f);
  EXPECT_FLOAT_EQ(e.start, 0.1f);
  EXPECT_FLOAT_EQ(e.end, 0.9f);
  EXPECT_FLOAT_EQ(sp.emitters[1].start, 0);
  EXPECT_FLOAT_EQ(sp.emitters[1].end, 2.5f) << "an emitter without end runs to the run's end";
  EXPECT_EQ(sp.emitters[1].label, "fluid.emitters[1]");

  ASSERT_EQ(sp.boundaries.size(), 5u);
  const auto& box = sp.boundaries[0];
  EXPECT_EQ(box.shape, soak::Shape::Box);
  EXPECT_TRUE(box.container);
  expect_vec(box.max, 1, 1, 1, "box max");
  EXPECT_EQ(box.label, "boundaries[0]");
  const auto& ball = sp.boundaries[1];
  EXPECT_EQ(ball.shape, soak::Shape::Sphere);
  expect_vec(ball.center, 0.5f, 0.5f, 0.5f, "sphere center");
  EXPECT_FLOAT_EQ(ball.radius, 0.1f);
  const auto& plane = sp.boundaries[2];
  EXPECT_EQ(plane.shape, soak::Shape::Plane);
  expect_vec(plane.origin, 0, 0, 0.1f, "plane origin");
  expect_vec(plane.u, 1, 0, 0, "plane u");
  expect_vec(plane.v, 0, 1, 0, "plane v");
  const auto& mesh = sp.boundaries[3];
  EXPECT_EQ(mesh.shape, soak::Shape::Mesh);
  EXPECT_EQ(mesh.triangles.size(), 8u) << "2 triangles + 3 quads, triangulated";
  EXPECT_EQ(mesh.vertices.size(), 6u) << "corners welded";
  soak::Vec3f lo, hi;
  bounds(mesh, lo, hi);  // wedge [0,0.1]x[0,0.1]x[0,0.05], scaled (2,1,1), moved by (0.1,0.2,0.3)
  expect_vec(lo, 0.1f, 0.2f, 0.3f, "mesh min");
  expect_vec(hi, 0.3f, 0.3f, 0.35f, "mesh max");
  EXPECT_FALSE(sp.boundaries[4].container) << "\"container\": false";

  // the effective text is the scene as JSON again
  const auto text = nlohmann::json::parse(s.text);
  EXPECT_EQ(text["fluid"]["particle_radius"], 0.01);
  EXPECT_EQ(text["boundaries"].size(), 5u);
}

TEST_F(SceneFileTest, OmittedKeysTakeTheCApiDefaults) {
  LoadedScene s = load(kData + "/minimal.json");
  const soak::SceneSpec& sp = spec(s);
  EXPECT_EQ(s.name, "minimal") << "no \"name\": the file's stem";
  soak_scene_desc sd;
  soak_scene_desc_init(&sd);
  soak_fluid_desc fd;
  soak_fluid_desc_init(&fd);
  expect_vec(sp.gravity, sd.gravity[0], sd.gravity[1], sd.gravity[2], "gravity");
  EXPECT_EQ(sp.domain_min, sp.domain_max) << "no domain: fitted by the library";
  EXPECT_FLOAT_EQ(sp.dt, sd.time_step);
  EXPECT_FLOAT_EQ(sp.cfl, sd.cfl);
  EXPECT_FLOAT_EQ(sp.fluid.radius, fd.particle_radius);
  EXPECT_FLOAT_EQ(sp.fluid.xsph, fd.xsph);
  EXPECT_EQ(sp.fluid.max_iterations, fd.max_iterations);
  EXPECT_TRUE(sp.fluid.divergence_solve);
  EXPECT_TRUE(sp.fluid.warm_start);
  EXPECT_TRUE(sp.boundaries.empty());
  const soak::io::RunSettings def;
  EXPECT_DOUBLE_EQ(s.run.end_time, def.end_time);
  EXPECT_DOUBLE_EQ(s.run.frame_interval, def.frame_interval);
  EXPECT_EQ(s.run.checkpoint_every, def.checkpoint_every);
}

TEST_F(SceneFileTest, LoadedSceneIsMoveOnlyAndOwnsItsScene) {
  static_assert(!std::is_copy_constructible_v<LoadedScene>, "LoadedScene owns a handle");
  LoadedScene a = load(kData + "/minimal.json");
  soak_scene* raw = a.scene;
  LoadedScene b = std::move(a);
  EXPECT_EQ(a.scene, nullptr);
  EXPECT_EQ(b.scene, raw);
  LoadedScene c = load(kData + "/full.json");
  c = std::move(b);  // c's own scene is destroyed (ASan reports a leak or double free)
  EXPECT_EQ(c.scene, raw);
  EXPECT_EQ(c.name, "minimal");
}

// ---- meshes -----------------------------------------------------------------

TEST_F(SceneFileTest, TheSameMeshReadsAlikeFromObjStlAndPly) {
  size_t n = 0;
  for (const char* file : {"wedge.obj", "wedge.stl", "wedge.ply"}) {
    SCOPED_TRACE(file);
    LoadedScene s = load(kData + "/full.json", {std::string("boundaries[3].file=") + file});
    const auto& m = spec(s).boundaries.at(3);
    EXPECT_EQ(m.triangles.size(), 8u);
    EXPECT_EQ(m.vertices.size(), 6u) << "corners welded whatever the format";
    soak::Vec3f lo, hi;
    bounds(m, lo, hi);
    expect_vec(lo, 0.1f, 0.2f, 0.3f, "mesh min");
    expect_vec(hi, 0.3f, 0.3f, 0.35f, "mesh max");
    ++n;
  }
  EXPECT_EQ(n, 3u);
}

TEST_F(SceneFileTest, MeshNodeTransformsAreAppliedAndMeshesMerged) {
  // two_nodes.gltf: one triangle (0,0,0) (0.1,0,0) (0,0.1,0) instanced by two
  // nodes translated by x + 1 and x + 2 under a root scaled by 2; the scene scales by 0.5
  LoadedScene s = load(kData + "/mesh_gltf.json");
  const auto& m = spec(s).boundaries.at(0);
  ASSERT_EQ(m.triangles.size(), 2u);
  ASSERT_EQ(m.vertices.size(), 6u);
  soak::Vec3f lo, hi;
  bounds(m, lo, hi);
  expect_vec(lo, 1.0f, 0, 0, "min: the first instance's origin, 0.5 * 2 * (0 + 1)");
  expect_vec(hi, 2.1f, 0.1f, 0, "max: the second instance's far corners");
}

TEST_F(SceneFileTest, MeshLoaderReportsMissingGarbageAndEmptyFiles) {
  try {
    soak::io::load_mesh(kData + "/nope.obj");
    ADD_FAILURE() << "no error";
  } catch (const soak::io::MeshError& e) {
    EXPECT_TRUE(e.missing);
    EXPECT_TRUE(contains(e.what(), kData + "/nope.obj")) << e.what();
  }
  for (const char* file : {"garbage.stl", "lines.obj"}) {
    try {
      soak::io::load_mesh(kData + "/" + file);
      ADD_FAILURE() << file << ": no error";
    } catch (const soak::io::MeshError& e) {
      EXPECT_FALSE(e.missing);
      EXPECT_TRUE(contains(e.what(), file)) << e.what();
    }
  }
  const soak::io::Mesh m = soak::io::load_mesh(kData + "/wedge.ply");
  EXPECT_EQ(m.triangle_count(), 8u);
  EXPECT_EQ(m.indices.size(), 24u);
}

// ---- overrides --------------------------------------------------------------

TEST_F(SceneFileTest, OverridesChangeNumbersArraysBoolsAndStrings) {
  LoadedScene s = load(kData + "/minimal.json",
                       {"fluid.particle_radius=0.0025", "fluid.blocks[0].max=[0.1, 0.2, 0.3]",
                        "fluid.solver.warm_start=false", "name=renamed", "time.dt=0.002", "run.fps=25",
                        "boundaries=[{\"type\": \"sphere\", \"center\": [0, 0, 1], \"radius\": 0.1}]",
                        "fluid.particle_radius=0.003"});  // the last one wins
  const soak::SceneSpec& sp = spec(s);
  EXPECT_FLOAT_EQ(sp.fluid.radius, 0.003f);
  expect_vec(sp.blocks.at(0).max, 0.1f, 0.2f, 0.3f, "block max");
  EXPECT_FALSE(sp.fluid.warm_start);
  EXPECT_TRUE(sp.fluid.divergence_solve);
  EXPECT_EQ(s.name, "renamed") << "a value that is not JSON is a string";
  EXPECT_FLOAT_EQ(sp.dt, 0.002f) << "an override may add a key and its objects";
  EXPECT_DOUBLE_EQ(s.run.frame_interval, 1.0 / 25);
  ASSERT_EQ(sp.boundaries.size(), 1u);
  EXPECT_EQ(sp.boundaries[0].shape, soak::Shape::Sphere);
  // the effective text records the overrides
  const auto text = nlohmann::json::parse(s.text);
  EXPECT_EQ(text["fluid"]["particle_radius"], 0.003);
  EXPECT_EQ(text["name"], "renamed");
  EXPECT_EQ(text["time"]["dt"], 0.002);
}

TEST_F(SceneFileTest, AnOverrideWithATypoIsAnUnknownKey) {
  const SceneError e = error_of(kData + "/minimal.json", {"fluid.particle_radiu=0.01"});
  EXPECT_EQ(e.key, "fluid.particle_radiu");
  EXPECT_EQ(e.status, SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(e.what(), "minimal.json: fluid.particle_radiu: unknown key")) << e.what();
  EXPECT_TRUE(contains(e.what(), "override 'fluid.particle_radiu=0.01'")) << e.what();
  const SceneError t = error_of(kData + "/minimal.json", {"fluid.particle_radius=abc"});
  EXPECT_EQ(t.key, "fluid.particle_radius");
  EXPECT_TRUE(contains(t.what(), "expected a number, found the string \"abc\"")) << t.what();
  const SceneError n = error_of(kData + "/minimal.json", {"name="});
  EXPECT_EQ(n.key, "name") << "an empty value is the empty string: no name";
  EXPECT_TRUE(contains(n.what(), "expected a name, found an empty string")) << n.what();
}

TEST_F(SceneFileTest, NumbersBeyondAFloatAreRefused) {
  const SceneError e = error_of(kData + "/minimal.json", {"fluid.particle_radius=1e39"});
  EXPECT_EQ(e.key, "fluid.particle_radius");
  EXPECT_TRUE(contains(e.what(), "out of the range of a float")) << e.what();
  const SceneError j = error_of(kData + "/minimal.json", {"fluid.blocks[0].max=[1, 1, 1e400]"});
  EXPECT_EQ(j.key, "fluid.blocks[0].max") << "1e400 is no JSON number: the value is a string";
  EXPECT_TRUE(contains(j.what(), "expected an array of 3 numbers, found the string")) << j.what();
}

TEST_F(SceneFileTest, BadOverridesAreRefused) {
  struct Case {
    const char* text;
    const char* key;
    const char* says;
  };
  for (const Case& c : std::vector<Case>{
           {"fluid.particle_radius", "", "no '='"},
           {"=1", "", "no key path"},
           {"fluid..particle_radius=1", "fluid..particle_radius", "bad key"},
           {"fluid.blocks[x].max=1", "fluid.blocks[x].max", "bad index"},
           {"fluid.blocks[0.max=1", "fluid.blocks[0.max", "bad index"},
           {"[0]=1", "[0]", "bad index"},
           {"fluid.blocks[0]max=1", "fluid.blocks[0]max", "expected '.' or '['"},
           {"fluid.blocks[3].max=[1, 1, 1]", "fluid.blocks[3]", "missing array element (the array has 1)"},
           {"fluid.blocks[0].min[0][1]=1", "fluid.blocks[0].min[0]", "indexes the number 0, not an array"},
           {"fluid.emitters[0].radius=1", "fluid.emitters", "indexes a missing array (the scene has no fluid.emitters)"},
           {"fluid.blocks[0].max.x=1", "fluid.blocks[0].max", "not an object"},
       }) {
    SCOPED_TRACE(c.text);
    const SceneError e = error_of(kData + "/minimal.json", {c.text});
    EXPECT_EQ(e.key, c.key);
    EXPECT_TRUE(contains(e.what(), "minimal.json: ")) << e.what();
    EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
    EXPECT_TRUE(contains(e.what(), c.text)) << "names the override: " << e.what();
  }
}

// ---- bad scenes -------------------------------------------------------------

TEST_F(SceneFileTest, EveryBadSceneNamesTheFileAndTheKeyPath) {
  struct Case {
    const char* file;
    const char* key;
    const char* says;
    soak_status status;
  };
  const std::vector<Case> cases = {
      {"bad_unknown_key.json", "fluid.blocks[0].maxx", "unknown key (fluid.blocks[0] takes min, max, velocity)",
       SOAK_ERROR_SCENE},
      {"bad_wrong_type.json", "gravity", "expected an array of 3 numbers, found an array of 2", SOAK_ERROR_SCENE},
      {"bad_wrong_type_bool.json", "fluid.solver.warm_start", "expected true or false, found the number 1",
       SOAK_ERROR_SCENE},
      {"bad_wrong_type_number.json", "fluid.particle_radius", "expected a number, found the string \"5 mm\"",
       SOAK_ERROR_SCENE},
      {"bad_wrong_type_object.json", "time", "expected an object, found the number 0.001", SOAK_ERROR_SCENE},
      {"bad_negative_radius.json", "boundaries[1].radius", "must be > 0, found -0.05", SOAK_ERROR_SCENE},
      {"bad_negative_particle_radius.json", "fluid.particle_radius", "must be > 0, found -0.005", SOAK_ERROR_SCENE},
      {"bad_empty_fluid.json", "fluid", "empty fluid: no blocks and no emitters", SOAK_ERROR_SCENE},
      {"bad_domain.json", "fluid.blocks[1]", "domain excludes all fluid of this block", SOAK_ERROR_SCENE},
      {"bad_domain_emitter.json", "fluid.emitters[0].position", "domain excludes all fluid of this emitter",
       SOAK_ERROR_SCENE},
      {"bad_mesh_missing.json", "boundaries[0].file", "no_such_mesh.obj not found", SOAK_ERROR_IO},
      {"bad_mesh_garbage.json", "boundaries[1].file", "cannot read mesh file", SOAK_ERROR_SCENE},
      {"bad_mesh_empty.json", "boundaries[0].file", "lines.obj has no triangles", SOAK_ERROR_SCENE},
      {"bad_mesh_scale.json", "boundaries[0].scale[1]", "must be > 0, found 0", SOAK_ERROR_SCENE},
      {"bad_missing_key.json", "boundaries[0].max", "required key missing", SOAK_ERROR_SCENE},
      {"bad_missing_fluid.json", "fluid", "required key missing", SOAK_ERROR_SCENE},
      {"bad_missing_emitter_speed.json", "fluid.emitters[0].speed", "required key missing", SOAK_ERROR_SCENE},
      {"bad_boundary_type.json", "boundaries[0].type",
       "expected \"box\", \"sphere\", \"plane\" or \"mesh\", found the string \"cone\"", SOAK_ERROR_SCENE},
      // rejected by the core: the desc's label carries the key path into its message
      {"bad_core_thin_block.json", "fluid.blocks[1]", "fluid.blocks[1]: thinner than one particle",
       SOAK_ERROR_INVALID_ARGUMENT},
      {"bad_mesh_degenerate.json", "boundaries[0]", "boundaries[0]: triangle 4 is degenerate",
       SOAK_ERROR_INVALID_ARGUMENT},
      // not JSON: the position instead of a key path
      {"bad_not_json.json", "", "line 4, column 38: not valid JSON", SOAK_ERROR_SCENE},
  };
  std::set<std::string> covered;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    covered.insert(c.file);
    const std::string file = kData + "/" + c.file;
    const size_t logged = log_.errors.size();
    const SceneError e = error_of(file);
    EXPECT_EQ(e.key, c.key);
    EXPECT_EQ(e.file, file);
    EXPECT_EQ(e.status, c.status) << soak_status_name(e.status);
    const std::string prefix = file + ": " + (*c.key ? std::string(c.key) + ": " : "");
    EXPECT_EQ(std::string(e.what()).rfind(prefix, 0), 0u) << "starts with \"" << prefix << "\": " << e.what();
    EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
    // only what the core rejects reaches its log
    EXPECT_EQ(log_.errors.size() - logged, c.status == SOAK_ERROR_INVALID_ARGUMENT ? 1u : 0u);
  }
  expected_errors_ = log_.errors.size();
  for (const auto& f : json_files(kData)) {
    if (!is_bad(f)) continue;
    EXPECT_TRUE(covered.count(fs::path(f).filename().string())) << f << " is not checked";
  }
}

TEST_F(SceneFileTest, CoreRejectionsOfTheFluidAndTimeNameTheirKey) {
  struct Case {
    const char* set;
    const char* key;
    const char* says;
  };
  for (const Case& c : std::vector<Case>{
           {"fluid.viscosity.xsph=2", "fluid.viscosity.xsph", "xsph must be at most 1"},
           {"fluid.boundary_spacing=0.5", "fluid.boundary_spacing", "boundary_spacing must be at most 2 particle radii"},
           {"fluid.solver.max_unconverged_steps=0", "fluid.solver.max_unconverged_steps", "must be >= 1"},
           {"time.cfl=2", "time.cfl", "cfl must be at most 1"},
       }) {
    SCOPED_TRACE(c.set);
    const size_t logged = log_.errors.size();
    const SceneError e = error_of(kData + "/minimal.json", {c.set});
    EXPECT_EQ(e.key, c.key);
    EXPECT_EQ(e.status, SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(e.what(), std::string("minimal.json: ") + c.key + ": ")) << e.what();
    EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
    EXPECT_TRUE(contains(e.what(), std::string("(set by the override '") + c.set + "')")) << e.what();
    EXPECT_EQ(log_.errors.size() - logged, 1u) << "the core logged its rejection";
  }
  expected_errors_ = log_.errors.size();
}

TEST_F(SceneFileTest, GarbageMeshCarriesAssimpsMessage) {
  const SceneError e = error_of(kData + "/bad_mesh_garbage.json");
  // assimp's own words after ours: "cannot read mesh file <path>: <assimp>"
  const std::string what = e.what(), ours = "garbage.stl: ";
  const size_t p = what.find(ours);
  ASSERT_NE(p, std::string::npos) << what;
  EXPECT_GT(what.size(), p + ours.size() + 10) << what;
}

TEST_F(SceneFileTest, MissingSceneFileIsAnIoError) {
  const SceneError e = error_of(kData + "/no_such_scene.json");
  EXPECT_EQ(e.status, SOAK_ERROR_IO);
  EXPECT_TRUE(contains(e.what(), "no_such_scene.json")) << e.what();
  const SceneError d = error_of(kData);
  EXPECT_EQ(d.status, SOAK_ERROR_IO) << "a folder is no scene file";
}

TEST_F(SceneFileTest, TopLevelMustBeAnObject) {
  const std::string file = (fs::temp_directory_path() / "soak_io_scene_array.json").string();
  {
    std::FILE* f = std::fopen(file.c_str(), "w");
    ASSERT_NE(f, nullptr);
    std::fputs("[1, 2, 3]\n", f);
    std::fclose(f);
  }
  const SceneError e = error_of(file);
  fs::remove(file);
  EXPECT_TRUE(contains(e.what(), "expected a JSON object at the top level, found an array of 3")) << e.what();
}
