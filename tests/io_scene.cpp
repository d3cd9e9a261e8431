// Scene files (lib/io/scene_file.*, lib/io/mesh.*): every shipped scene and
// test scene builds; the built SceneSpec holds what the file says; overrides;
// meshes through assimp in several formats; cloths (grids and mesh files,
// pins, with or without a fluid); and each kind of bad scene gives a
// SceneError naming the file and the exact key path.
//
// The scene is built through the shared library's C API; its SceneSpec is
// read through api/handles.hpp (the handle's layout, no internal symbols).
#include "api/handles.hpp"
#include "io/mesh.hpp"
#include "io/scene_file.hpp"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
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

// Cloth nodes a scene simulates.
size_t cloth_nodes(const soak::SceneSpec& s) {
  size_t n = 0;
  for (const auto& c : s.cloths) n += c.grid ? size_t(c.nu) * c.nv : c.vertices.size();
  return n;
}

// The explicit integrator's stable substep for a grid cloth, as
// Cloth::stable_substep() computes it (lib/stages/cloth.cpp): 2 / omega_max
// with omega_max^2 = max_i 2 sum_j k_ij / m_i, node masses a third of each
// triangle's areal mass (each quad split along one diagonal), the springs of
// build_springs (stretch along rows and columns, shear on both diagonals,
// bend two nodes apart).  Computed here from the spec alone, independently.
double explicit_bound(const soak::ClothSpec& c) {
  const uint32_t nu = c.nu, nv = c.nv;
  std::vector<double> m(size_t(nu) * nv, 0.0), k(m.size(), 0.0);
  auto at = [&](uint32_t i, uint32_t j) { return size_t(j) * nu + i; };
  const soak::Vec3f du{c.u[0] / (nu - 1), c.u[1] / (nu - 1), c.u[2] / (nu - 1)};
  const soak::Vec3f dv{c.v[0] / (nv - 1), c.v[1] / (nv - 1), c.v[2] / (nv - 1)};
  const double cx = double(du[1]) * dv[2] - double(du[2]) * dv[1], cy = double(du[2]) * dv[0] - double(du[0]) * dv[2],
               cz = double(du[0]) * dv[1] - double(du[1]) * dv[0];
  const double third = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz) * c.areal_density / 3;  // per triangle corner
  auto spring = [&](size_t a, size_t b, double ks) { k[a] += ks, k[b] += ks; };
  for (uint32_t j = 0; j < nv; ++j)
    for (uint32_t i = 0; i < nu; ++i) {
      if (i + 1 < nu && j + 1 < nv) {
        const size_t p = at(i, j);
        for (size_t q : {p, p + 1, p + nu + 1, p, p + nu + 1, p + nu}) m[q] += third;
        spring(at(i, j), at(i + 1, j + 1), c.k_shear);
        spring(at(i + 1, j), at(i, j + 1), c.k_shear);
      }
      if (i + 1 < nu) spring(at(i, j), at(i + 1, j), c.k_stretch);
      if (j + 1 < nv) spring(at(i, j), at(i, j + 1), c.k_stretch);
      if (i + 2 < nu) spring(at(i, j), at(i + 2, j), c.k_bend);
      if (j + 2 < nv) spring(at(i, j), at(i, j + 2), c.k_bend);
    }
  double w2 = 0;
  for (size_t i = 0; i < m.size(); ++i) w2 = std::max(w2, 2 * k[i] / m[i]);
  return 2 / std::sqrt(w2);
}

}  // namespace

// ---- good scenes ------------------------------------------------------------

TEST_F(SceneFileTest, EveryShippedSceneBuildsAtAFewThousandParticlesOrNodes) {
  const auto files = json_files(kScenes);
  std::set<std::string> names;
  for (const auto& f : files) names.insert(fs::path(f).stem().string());
  for (const char* want : {"hydrostatic_tank", "dam_break_mm", "dam_break_ko", "jet_obstacle", "dam_break_mesh",
                           "cloth_hanging", "cloth_sphere", "cloth_hammock", "cloth_side_jet", "coupling_hammock"})
    EXPECT_TRUE(names.count(want)) << want << ".json is not in " << kScenes;
  for (const auto& f : files) {
    SCOPED_TRACE(f);
    LoadedScene s = load(f);
    ASSERT_NE(s.scene, nullptr);
    EXPECT_EQ(s.name, fs::path(f).stem().string()) << "a shipped scene's name is its file's stem";
    EXPECT_TRUE(spec(s).has_fluid || !spec(s).cloths.empty());
    // sized to run on a 2-core machine in about a minute at its default end time
    if (spec(s).has_fluid) {
      const double n = particle_estimate(spec(s));
      EXPECT_GT(n, 1000);
      EXPECT_LT(n, 20000);
    }
    if (!spec(s).cloths.empty()) {
      const size_t n = cloth_nodes(spec(s));
      EXPECT_GE(n, 100u);
      EXPECT_LE(n, 5000u);
    }
    EXPECT_GT(s.run.end_time, 0);
    EXPECT_FALSE(s.text.empty());
  }
}

TEST_F(SceneFileTest, PaperSizeScenesHaveThePapersSizes) {
  // bench/scenes/paper: Figs. 3-5 of the seed paper at its node and particle
  // counts (grids of 121^2 and 135^2 for its 14,569 and 18,199 nodes)
  const std::string dir = kScenes + "/paper";
  std::set<std::string> names;
  for (const auto& f : json_files(dir)) names.insert(fs::path(f).stem().string());
  EXPECT_EQ(names, (std::set<std::string>{"cloth_drip_hammock", "cloth_hammock", "cloth_side_jet", "cloth_sphere",
                                          "cloth_wet_hammock", "cloth_wet_side_jet", "cloth_wet_sphere"}));
  EXPECT_EQ(cloth_nodes(spec(load(dir + "/cloth_sphere.json"))), 14641u);
  EXPECT_EQ(cloth_nodes(spec(load(dir + "/cloth_wet_sphere.json"))), 14641u);
  LoadedScene wet3 = load(dir + "/cloth_wet_hammock.json");
  EXPECT_EQ(cloth_nodes(spec(wet3)), 14641u);
  EXPECT_TRUE(spec(wet3).cloths[0].porous.on);
  LoadedScene jet = load(dir + "/cloth_side_jet.json");
  EXPECT_EQ(cloth_nodes(spec(jet)), 18225u);
  EXPECT_NEAR(particle_estimate(spec(jet)), 405224, 0.02 * 405224);
  LoadedScene drip = load(dir + "/cloth_drip_hammock.json"), wet5 = load(dir + "/cloth_wet_side_jet.json");
  EXPECT_EQ(cloth_nodes(spec(drip)), 14641u);
  EXPECT_TRUE(spec(drip).cloths[0].porous.emission);
  EXPECT_EQ(spec(drip).blocks.size(), 1u);
  EXPECT_EQ(cloth_nodes(spec(wet5)), 18225u);
  EXPECT_NEAR(particle_estimate(spec(wet5)), 405224, 0.02 * 405224);
  EXPECT_TRUE(spec(wet5).cloths[0].porous.emission);
  LoadedScene fig3 = load(dir + "/cloth_hammock.json");
  EXPECT_EQ(cloth_nodes(spec(fig3)), 14641u);
  soak_solver* solver = nullptr;
  ASSERT_EQ(soak_solver_create(ctx_, fig3.scene, &solver), SOAK_OK) << soak_context_last_error(ctx_);
  soak_solver_stats stats;
  soak_solver_stats_init(&stats);
  EXPECT_EQ(soak_solver_get_stats(solver, &stats), SOAK_OK);
  EXPECT_EQ(stats.particles_initial, 74088u);  // 42^3, the paper's
  soak_solver_destroy(solver);
}

TEST_F(SceneFileTest, ShippedExplicitClothsSubstepBelowTheirStabilityBound) {
  // an explicit cloth is only stable with dt / substeps below 2 / omega_max
  // (docs/scene-format.md); the shipped ones keep a margin
  int checked = 0;
  for (const auto& f : json_files(kScenes)) {
    LoadedScene s = load(f);
    for (const auto& c : spec(s).cloths) {
      if (c.integrator != SOAK_CLOTH_EXPLICIT || !c.grid) continue;  // XPBD: stable at any substep
      SCOPED_TRACE(f + ": " + c.label);
      const double h = double(spec(s).dt) / c.substeps, bound = explicit_bound(c);
      EXPECT_LT(h, 0.8 * bound) << "substep " << h << " s, bound " << bound << " s";
      ++checked;
    }
  }
  EXPECT_GE(checked, 1) << "cloth_hanging is explicit";
  // the bound as computed: a 3 x 3 grid over 2 m x 2 m at 0.5 kg/m^2, only stretch springs of
  // 100 N/m: the lightest node, a corner in one triangle, has 1/6 of 0.5 kg and 2 springs
  soak::ClothSpec c;
  c.u = {2, 0, 0}, c.v = {0, 2, 0}, c.nu = c.nv = 3;
  c.areal_density = 0.5f, c.k_stretch = 100, c.k_shear = 0, c.k_bend = 0;
  EXPECT_NEAR(explicit_bound(c), 2 / std::sqrt(2 * 200 / (0.5 / 6)), 1e-9);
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
    if (spec(s).has_fluid && !spec(s).boundaries.empty()) {
      EXPECT_GT(stats.boundary_particles, 0u);  // boundaries are sampled for the fluid only
    }
    if (!spec(s).blocks.empty()) {
      // most of the blocks' lattice is left once the gap along walls and cloths is cut out
      EXPECT_GT(stats.particles_initial, 1000u);
      EXPECT_GT(double(stats.particles_initial), 0.4 * particle_estimate(spec(s)));
    }
    uint32_t cloths = 0;
    EXPECT_EQ(soak_solver_cloth_count(solver, &cloths), SOAK_OK) << soak_context_last_error(ctx_);
    EXPECT_EQ(cloths, spec(s).cloths.size());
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
  EXPECT_FLOAT_EQ(f.divergence_rate, 0.5f);
  EXPECT_FLOAT_EQ(f.projected_jacobi, 0.5f);
  EXPECT_FLOAT_EQ(f.warm_start_scale, 0.7f);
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

// ---- cloths -----------------------------------------------------------------

TEST_F(SceneFileTest, EveryClothKeyReachesTheSceneSpec) {
  LoadedScene s = load(kData + "/cloth_full.json");
  const soak::SceneSpec& sp = spec(s);
  EXPECT_TRUE(sp.has_fluid) << "cloth beside a fluid";
  EXPECT_EQ(sp.blocks.size(), 1u);
  ASSERT_EQ(sp.cloths.size(), 2u);

  const soak::ClothSpec& g = sp.cloths[0];
  EXPECT_EQ(g.label, "cloths[0]") << "the key path is the label";
  EXPECT_EQ(g.integrator, uint32_t(SOAK_CLOTH_XPBD));
  EXPECT_TRUE(g.grid);
  expect_vec(g.origin, -0.5f, -0.4f, 1.0f, "grid origin");
  expect_vec(g.u, 1, 0, 0, "grid u");
  expect_vec(g.v, 0, 0.8f, 0, "grid v");
  EXPECT_EQ(g.nu, 11u);
  EXPECT_EQ(g.nv, 9u);
  EXPECT_FLOAT_EQ(g.areal_density, 0.3f);
  EXPECT_FLOAT_EQ(g.k_stretch, 2000);
  EXPECT_FLOAT_EQ(g.k_shear, 150);
  EXPECT_FLOAT_EQ(g.k_bend, 5);
  EXPECT_FLOAT_EQ(g.spring_damping, 0.01f);
  EXPECT_FLOAT_EQ(g.air_damping, 0.25f);
  EXPECT_EQ(g.substeps, 7u);
  EXPECT_EQ(g.xpbd_iterations, 33u);
  EXPECT_FLOAT_EQ(g.thickness, 0.002f);
  EXPECT_FLOAT_EQ(g.friction, 0.6f);
  EXPECT_EQ(g.pin_preset, uint32_t(SOAK_CLOTH_PIN_TOP_EDGE));
  EXPECT_EQ(g.pins, (std::vector<uint32_t>{0, 5, 98}));
  EXPECT_TRUE(g.pin_box);
  expect_vec(g.pin_box_min, -0.6f, -0.5f, 0.9f, "pin box min");
  expect_vec(g.pin_box_max, -0.45f, 0.5f, 1.1f, "pin box max");
  ASSERT_EQ(g.pin_motion.size(), 2u);
  EXPECT_FLOAT_EQ(g.pin_motion[0].start, 0.5f);
  EXPECT_FLOAT_EQ(g.pin_motion[0].end, 1.5f);
  expect_vec(g.pin_motion[0].velocity, 0, 0, 0.1f, "pin motion 0");
  EXPECT_FLOAT_EQ(g.pin_motion[1].start, 1.0f);
  EXPECT_FLOAT_EQ(g.pin_motion[1].end, 2.0f);
  expect_vec(g.pin_motion[1].velocity, 0.2f, -0.1f, 0, "pin motion 1");

  const soak::ClothSpec& m = sp.cloths[1];
  EXPECT_EQ(m.label, "cloths[1]");
  EXPECT_EQ(m.integrator, uint32_t(SOAK_CLOTH_EXPLICIT)) << "the default integrator";
  EXPECT_FALSE(m.grid);
  EXPECT_EQ(m.triangles.size(), 8u) << "4 quads, triangulated";
  EXPECT_EQ(m.vertices.size(), 9u) << "corners welded";
  soak::Vec3f lo = m.vertices.at(0), hi = lo;
  for (const auto& v : m.vertices)
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
  // cloth_sheet.obj [0, 0.2]^2 at z = 0, scaled (2, 1, 1), moved by (0.1, 0.2, 0.3)
  expect_vec(lo, 0.1f, 0.2f, 0.3f, "mesh cloth min");
  expect_vec(hi, 0.5f, 0.4f, 0.3f, "mesh cloth max");
  for (const auto& t : m.triangles)
    for (uint32_t k : t) EXPECT_LT(k, m.vertices.size());
  EXPECT_EQ(m.pin_preset, uint32_t(SOAK_CLOTH_PIN_NONE));
  EXPECT_EQ(m.pins, (std::vector<uint32_t>{0}));
  EXPECT_TRUE(m.pin_box);
  EXPECT_TRUE(m.pin_motion.empty());

  const auto text = nlohmann::json::parse(s.text);
  EXPECT_EQ(text["cloths"].size(), 2u);
  EXPECT_EQ(text["cloths"][0]["integrator"], "xpbd");
}

TEST_F(SceneFileTest, AClothAloneIsAScene) {
  LoadedScene s = load(kData + "/cloth_only.json");
  const soak::SceneSpec& sp = spec(s);
  EXPECT_FALSE(sp.has_fluid) << "no \"fluid\": a cloth-only scene";
  EXPECT_TRUE(sp.blocks.empty());
  ASSERT_EQ(sp.cloths.size(), 1u);
  // omitted keys take soak_cloth_desc_init()'s values
  soak_cloth_desc d;
  soak_cloth_desc_init(&d);
  const soak::ClothSpec& c = sp.cloths[0];
  EXPECT_EQ(c.integrator, d.integrator);
  EXPECT_EQ(c.nu, 5u);
  EXPECT_EQ(c.nv, 4u);
  EXPECT_FLOAT_EQ(c.areal_density, d.areal_density);
  EXPECT_FLOAT_EQ(c.k_stretch, d.k_stretch);
  EXPECT_FLOAT_EQ(c.k_shear, d.k_shear);
  EXPECT_FLOAT_EQ(c.k_bend, d.k_bend);
  EXPECT_FLOAT_EQ(c.spring_damping, d.spring_damping);
  EXPECT_FLOAT_EQ(c.air_damping, d.air_damping);
  EXPECT_EQ(c.substeps, d.substeps);
  EXPECT_EQ(c.xpbd_iterations, d.xpbd_iterations);
  EXPECT_FLOAT_EQ(c.thickness, d.thickness);
  EXPECT_FLOAT_EQ(c.friction, d.friction);
  EXPECT_EQ(c.pin_preset, uint32_t(SOAK_CLOTH_PIN_NONE));
  EXPECT_TRUE(c.pins.empty());
  EXPECT_FALSE(c.pin_box);
  // every preset name maps to its enum value
  const std::vector<std::pair<const char*, soak_cloth_pins>> presets = {
      {"none", SOAK_CLOTH_PIN_NONE},         {"corners", SOAK_CLOTH_PIN_CORNERS},
      {"top_corners", SOAK_CLOTH_PIN_TOP_CORNERS}, {"top_edge", SOAK_CLOTH_PIN_TOP_EDGE},
      {"all_edges", SOAK_CLOTH_PIN_ALL_EDGES}};
  for (const auto& [name, value] : presets) {
    LoadedScene p = load(kData + "/cloth_only.json", {std::string("cloths[0].pins.preset=\"") + name + "\""});
    EXPECT_EQ(spec(p).cloths.at(0).pin_preset, uint32_t(value)) << name;
  }
  LoadedScene x = load(kData + "/cloth_only.json", {"cloths[0].integrator=xpbd"});
  EXPECT_EQ(spec(x).cloths.at(0).integrator, uint32_t(SOAK_CLOTH_XPBD)) << "a bare word is a string";
}

TEST_F(SceneFileTest, ShippedClothScenesHaveTheirGeometry) {
  {
    LoadedScene s = load(kScenes + "/cloth_hanging.json");
    const auto& sp = spec(s);
    EXPECT_FALSE(sp.has_fluid);
    ASSERT_EQ(sp.cloths.size(), 1u);
    const auto& c = sp.cloths[0];
    EXPECT_EQ(c.integrator, uint32_t(SOAK_CLOTH_EXPLICIT));
    EXPECT_EQ(c.pin_preset, uint32_t(SOAK_CLOTH_PIN_TOP_CORNERS));
    EXPECT_TRUE(c.grid);
    EXPECT_EQ(c.nu, 21u);
    EXPECT_EQ(c.nv, 21u);
    const double lu = std::hypot(c.u[0], c.u[1], c.u[2]), lv = std::hypot(c.v[0], c.v[1], c.v[2]);
    EXPECT_NEAR(lu, 1.0, 1e-3) << "1 m x 1 m";
    EXPECT_NEAR(lv, 1.0, 1e-3);
    EXPECT_GT(c.v[2], 0.9 * lv) << "v runs up: the last row (the pinned top) is above the first";
    EXPECT_FLOAT_EQ(c.k_stretch, 1000);
    EXPECT_FLOAT_EQ(c.air_damping, 0.5f);
    EXPECT_DOUBLE_EQ(s.run.end_time, 3.0);
    EXPECT_DOUBLE_EQ(s.run.frame_interval, 1.0 / 30);
    EXPECT_NEAR(sp.dt, 1.0 / 300, 1e-9);
  }
  {
    LoadedScene s = load(kScenes + "/cloth_sphere.json");
    const auto& sp = spec(s);
    EXPECT_FALSE(sp.has_fluid);
    ASSERT_EQ(sp.cloths.size(), 1u);
    const auto& c = sp.cloths[0];
    EXPECT_EQ(c.integrator, uint32_t(SOAK_CLOTH_XPBD));
    EXPECT_EQ(c.nu, 41u);
    EXPECT_EQ(c.nv, 41u);
    EXPECT_FLOAT_EQ(c.u[0], 1.5f);
    EXPECT_FLOAT_EQ(c.v[1], 1.5f);
    EXPECT_EQ(c.pin_preset, uint32_t(SOAK_CLOTH_PIN_NONE));
    EXPECT_TRUE(c.pins.empty());
    ASSERT_EQ(sp.boundaries.size(), 2u);
    const auto& ball = sp.boundaries[0];
    ASSERT_EQ(ball.shape, soak::Shape::Sphere);
    EXPECT_FLOAT_EQ(ball.radius, 0.5f);
    // centred under the sheet, 0.3 m below it
    EXPECT_FLOAT_EQ(ball.center[0], c.origin[0] + 0.5f * c.u[0]);
    EXPECT_FLOAT_EQ(ball.center[1], c.origin[1] + 0.5f * c.v[1]);
    EXPECT_NEAR(c.origin[2] - (ball.center[2] + ball.radius), 0.3, 1e-6);
    const auto& floor = sp.boundaries[1];
    ASSERT_EQ(floor.shape, soak::Shape::Box);
    EXPECT_FALSE(floor.container);
    EXPECT_LE(floor.max[2], ball.center[2] - ball.radius) << "the floor is below the sphere";
    EXPECT_DOUBLE_EQ(s.run.end_time, 2.0);
    // the paper's size through an override
    LoadedScene big = load(kScenes + "/cloth_sphere.json", {"cloths[0].grid.nodes=[121,121]"});
    EXPECT_EQ(spec(big).cloths.at(0).nu * spec(big).cloths.at(0).nv, 14641u);
    EXPECT_TRUE(contains(nlohmann::json::parse(s.text)["description"].get<std::string>(),
                         "bench/scenes/paper/cloth_sphere.json"));
  }
}

TEST_F(SceneFileTest, BadClothValuesNameTheirKey) {
  struct Case {
    const char* set;
    const char* key;
    const char* says;
  };
  for (const Case& c : std::vector<Case>{
           {"cloths[0].grid.nodes=[5]", "cloths[0].grid.nodes",
            "expected an array of 2 whole numbers >= 2: nodes along u, nodes along v, found an array of 1"},
           {"cloths[0].grid.nodes=[5, 4, 3]", "cloths[0].grid.nodes", "found an array of 3"},
           {"cloths[0].grid.nodes=12", "cloths[0].grid.nodes", "found the number 12"},
           {"cloths[0].grid.nodes=[0, 4]", "cloths[0].grid.nodes[0]", "expected a whole number >= 2"},
           {"cloths[0].grid.nodes=[5, 2.5]", "cloths[0].grid.nodes[1]", "found the number 2.5"},
           {"cloths[0].grid.nodes=[-3, 4]", "cloths[0].grid.nodes[0]", "found the number -3"},
           {"cloths[0].grid.nodes=[\"5\", 4]", "cloths[0].grid.nodes[0]", "found the string \"5\""},
           {"cloths[0].grid.nodes=[10000, 10000]", "cloths[0].grid.nodes", "more than 2^26 nodes (10000 x 10000)"},
           {"cloths[0].grid.u=[0, 0, 0]", "cloths[0].grid.u", "must be non-zero"},
           {"cloths[0].grid.v=[2, 0, 0]", "cloths[0].grid", "are parallel: the grid has no area"},
           {"cloths[0].integrator=1", "cloths[0].integrator", "expected \"explicit\", \"xpbd\" or \"implicit\", found the number 1"},
           {"cloths[0].coupling=tight", "cloths[0].coupling",
            "expected \"weak\", \"strong\" or \"auto\", found the string \"tight\""},
           {"cloths[0].areal_density=0", "cloths[0].areal_density", "must be > 0, found 0"},
           {"cloths[0].stiffness.stretch=-1", "cloths[0].stiffness.stretch", "must be >= 0, found -1"},
           {"cloths[0].damping.air=-0.5", "cloths[0].damping.air", "must be >= 0, found -0.5"},
           {"cloths[0].damping.drag=1", "cloths[0].damping.drag", "unknown key (cloths[0].damping takes spring, air)"},
           {"cloths[0].friction=-1", "cloths[0].friction", "must be >= 0"},
           {"cloths[0].substeps=0", "cloths[0].substeps", "expected a whole number >= 1, found the number 0"},
           {"cloths[0].xpbd_iterations=1.5", "cloths[0].xpbd_iterations", "expected a whole number >= 1"},
           {"cloths[0].grid.origin=[0, 0]", "cloths[0].grid.origin", "expected an array of 3 numbers"},
           {"cloths[0].grid={\"u\": [1, 0, 0], \"v\": [0, 1, 0], \"nodes\": [2, 2]}", "cloths[0].grid.origin",
            "required key missing"},
           {"cloths[0].pins.box={\"min\": [0, 0, 0], \"max\": [1, -1, 1]}", "cloths[0].pins.box",
            "min must not exceed max on any axis (axis 1: 0 > -1)"},
           {"cloths[0].pins.box={\"min\": [0, 0, 1], \"max\": [0, 0, 1]}", "cloths[0].pins.box",
            "the box is empty"},
           {"cloths[0].pins.nodes=[1, -1]", "cloths[0].pins.nodes[1]", "expected a whole number >= 0"},
           {"cloths[0].pins.nodes=3", "cloths[0].pins.nodes", "expected an array, found the number 3"},
           {"cloths[0].pin_motion={}", "cloths[0].pin_motion", "expected an array, found an object"},
           {"cloths[0].pin_motion=[{\"start\": 0, \"end\": 1}]", "cloths[0].pin_motion[0].velocity",
            "required key missing"},
           {"cloths[0].pin_motion=[{\"start\": 0, \"end\": 1, \"velocity\": [0, 0, 1], \"speed\": 1}]",
            "cloths[0].pin_motion[0].speed", "unknown key (cloths[0].pin_motion[0] takes start, end, velocity)"},
           {"cloths={}", "cloths", "expected an array, found an object"},
           {"cloths=[]", "fluid", "the scene has neither fluid nor cloth"},
           {"cloths[0].porous={\"thickness\": 0}", "cloths[0].porous.thickness", "must be > 0, found 0"},
           {"cloths[0].porous={\"drift_speed\": -1}", "cloths[0].porous.drift_speed", "must be >= 0, found -1"},
           {"cloths[0].porous={\"wick\": 1}", "cloths[0].porous.wick",
            "unknown key (cloths[0].porous takes thickness, pore_fraction, diffusivity, drift_speed, initial_saturation, "
            "absorption_rate, s_max, pressure_coefficient, min_mass_fraction, absorb_side, capacity, reservoirs, "
            "emission, wet_contact, darcy)"},
           {"cloths[0].porous={\"darcy\": {}}", "cloths[0].porous.darcy.permeability", "required key missing"},
           {"cloths[0].porous={\"darcy\": {\"permeability\": 0}}", "cloths[0].porous.darcy.permeability",
            "must be > 0, found 0"},
           {"cloths[0].porous={\"darcy\": {\"permeability\": 1e-11, \"mu\": 1}}", "cloths[0].porous.darcy.mu",
            "unknown key (cloths[0].porous.darcy takes permeability, viscosity)"},
           {"cloths[0].porous={\"wet_contact\": {\"saturation_half\": 1}}", "cloths[0].porous.wet_contact.saturation_half",
            "must be < 1, found 1"},
           {"cloths[0].porous={\"wet_contact\": {\"adhesion_pressure\": -1}}",
            "cloths[0].porous.wet_contact.adhesion_pressure", "must be >= 0, found -1"},
           {"cloths[0].porous={\"emission\": {\"cone\": 1}}", "cloths[0].porous.emission.cone",
            "unknown key (cloths[0].porous.emission takes cone_angle, max_mass_fraction, fresh_steps)"},
           {"cloths[0].porous={\"emission\": {\"cone_angle\": 95}}", "cloths[0].porous.emission.cone_angle",
            "must be < 90 degrees, found 95"},
           {"cloths[0].porous={\"emission\": {\"max_mass_fraction\": 1.5}}",
            "cloths[0].porous.emission.max_mass_fraction", "must be <= 1, found 1.5"},
           {"cloths[0].porous={\"reservoirs\": {}}", "cloths[0].porous.reservoirs", "expected an array, found an object"},
           {"cloths[0].porous={\"reservoirs\": [{\"saturation\": 1}]}", "cloths[0].porous.reservoirs[0].box",
            "required key missing"},
           {"cloths[0].porous={\"reservoirs\": [{\"box\": {\"min\": [0, 0, 0], \"max\": [1, 1, 1]}, \"level\": 1}]}",
            "cloths[0].porous.reservoirs[0].level", "unknown key (cloths[0].porous.reservoirs[0] takes box, saturation)"},
           {"cloths[0].porous={\"reservoirs\": [{\"box\": {\"min\": [0, 0, 0], \"max\": [1, 1, 1]}, \"saturation\": -1}]}",
            "cloths[0].porous.reservoirs[0].saturation", "must be >= 0, found -1"},
           {"cloths[0].porous={\"capacity\": \"sponge\"}", "cloths[0].porous.capacity",
            "must be \"physical\" or \"paper\", found \"sponge\""},
           {"cloths[0].porous={\"absorb_side\": \"sideways\"}", "cloths[0].porous.absorb_side",
            "must be \"literal\" or \"inflow\", found \"sideways\""},
           {"cloths[0].porous={\"absorption_rate\": -1}", "cloths[0].porous.absorption_rate", "must be >= 0, found -1"},
           {"cloth_contact={}", "cloth_contact.distance", "required key missing"},
           {"cloth_contact={\"distance\": 0}", "cloth_contact.distance", "must be > 0, found 0"},
           {"cloth_contact={\"distance\": 0.01, \"gap\": 1}", "cloth_contact.gap",
            "unknown key (cloth_contact takes distance)"},
           {"cloth_contact=0.01", "cloth_contact", "expected an object"},
       }) {
    SCOPED_TRACE(c.set);
    const SceneError e = error_of(kData + "/cloth_only.json", {c.set});
    EXPECT_EQ(e.key, c.key);
    EXPECT_EQ(e.status, SOAK_ERROR_SCENE) << soak_status_name(e.status);
    EXPECT_EQ(std::string(e.what()).rfind(kData + "/cloth_only.json: " + c.key + ": ", 0), 0u) << e.what();
    EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
  }
}

TEST_F(SceneFileTest, CoreRejectionsOfAClothNameTheirKey) {
  struct Case {
    const char* set;
    const char* key;
    const char* says;
  };
  for (const Case& c : std::vector<Case>{
           {"cloths[0].substeps=200000", "cloths[0].substeps", "cloths[0]: substeps must be in [1, 100000]"},
           {"cloths[0].xpbd_iterations=20000", "cloths[0].xpbd_iterations",
            "cloths[0]: xpbd_iterations must be in [1, 10000]"},
       }) {
    SCOPED_TRACE(c.set);
    const size_t logged = log_.errors.size();
    const SceneError e = error_of(kData + "/cloth_only.json", {c.set});
    EXPECT_EQ(e.key, c.key);
    EXPECT_EQ(e.status, SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(e.what(), std::string("cloth_only.json: ") + c.key + ": soak_scene_add_cloth: ")) << e.what();
    EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
    EXPECT_TRUE(contains(e.what(), std::string("(set by the override '") + c.set + "')")) << e.what();
    EXPECT_EQ(log_.errors.size() - logged, 1u) << "the core logged its rejection";
  }
  // a pin motion's window the core refuses names its key
  {
    const SceneError e = error_of(kData + "/cloth_only.json",
                                  {"cloths[0].pin_motion=[{\"start\": 1, \"end\": 0.5, \"velocity\": [0, 0, 1]}]"});
    EXPECT_EQ(e.key, "cloths[0].pin_motion[0].end") << e.what();
    EXPECT_TRUE(contains(e.what(), "soak_scene_add_cloth_pin_motion: cloths[0].pin_motion[0]: end must be finite and "
                                   "after start"))
        << e.what();
  }
  // a porous cloth's numbers the core refuses name their key too
  const SceneError e = error_of(kData + "/cloth_only.json", {"cloths[0].porous={\"pore_fraction\": 2}"});
  EXPECT_EQ(e.key, "cloths[0].porous.pore_fraction") << e.what();
  EXPECT_TRUE(contains(e.what(), "soak_scene_set_cloth_porous: cloths[0].porous: pore_fraction must be at most 1"))
      << e.what();
  // and so do the absorption's
  const SceneError e2 = error_of(kData + "/cloth_only.json", {"cloths[0].porous={\"s_max\": 0.5}"});
  EXPECT_EQ(e2.key, "cloths[0].porous.s_max") << e2.what();
  EXPECT_TRUE(contains(e2.what(), "s_max must be in [1, 2]")) << e2.what();
  const SceneError e3 = error_of(kData + "/cloth_only.json", {"cloths[0].porous={\"min_mass_fraction\": 1}"});
  EXPECT_EQ(e3.key, "cloths[0].porous.min_mass_fraction") << e3.what();
  // and a reservoir's
  const SceneError e4 = error_of(
      kData + "/cloth_only.json",
      {"cloths[0].porous={\"reservoirs\": [{\"box\": {\"min\": [0, 0, 0], \"max\": [1, -1, 1]}}]}"});
  EXPECT_EQ(e4.key, "cloths[0].porous.reservoirs[0].box.min") << e4.what();
  EXPECT_TRUE(contains(e4.what(), "soak_scene_add_cloth_reservoir: cloths[0].porous.reservoirs[0]: box_min must not "
                                  "exceed box_max on any axis (axis 1)"))
      << e4.what();
  const SceneError e5 = error_of(
      kData + "/cloth_only.json",
      {"cloths[0].porous={\"reservoirs\": [{\"box\": {\"min\": [0, 0, 0], \"max\": [1, 1, 1]}, \"saturation\": 3}]}"});
  EXPECT_EQ(e5.key, "cloths[0].porous.reservoirs[0].saturation") << e5.what();
  EXPECT_TRUE(contains(e5.what(), "saturation must be in [0, 2] (got 3")) << e5.what();
  expected_errors_ = log_.errors.size();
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
  EXPECT_EQ(j.key, "fluid.blocks[0].max");
  EXPECT_EQ(j.status, SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(j.what(), "the number 1e400 is beyond the range of a double")) << j.what();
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
      {"bad_missing_fluid.json", "fluid", "required key missing: the scene has neither fluid nor cloth",
       SOAK_ERROR_SCENE},
      {"bad_missing_emitter_speed.json", "fluid.emitters[0].speed", "required key missing", SOAK_ERROR_SCENE},
      {"bad_boundary_type.json", "boundaries[0].type",
       "expected \"box\", \"sphere\", \"plane\" or \"mesh\", found the string \"cone\"", SOAK_ERROR_SCENE},
      {"bad_cloth_integrator.json", "cloths[0].integrator",
       "expected \"explicit\", \"xpbd\" or \"implicit\", found the string \"verlet\"", SOAK_ERROR_SCENE},
      {"bad_cloth_nodes.json", "cloths[0].grid.nodes[1]",
       "expected a whole number >= 2 (a side has at least 2 nodes), found the number 1", SOAK_ERROR_SCENE},
      {"bad_cloth_grid_and_mesh.json", "cloths[1]", "has both \"grid\" and \"mesh\": give exactly one",
       SOAK_ERROR_SCENE},
      {"bad_cloth_no_sheet.json", "cloths[0]", "has neither \"grid\" nor \"mesh\": give exactly one",
       SOAK_ERROR_SCENE},
      {"bad_cloth_pin_preset.json", "cloths[0].pins.preset",
       "expected \"none\", \"corners\", \"top_corners\", \"top_edge\" or \"all_edges\", found the string "
       "\"bottom_edge\"",
       SOAK_ERROR_SCENE},
      {"bad_cloth_unknown_key.json", "cloths[1].stiffness.shaer",
       "unknown key (cloths[1].stiffness takes stretch, shear, bend)", SOAK_ERROR_SCENE},
      {"bad_cloth_pin_node.json", "cloths[0].pins.nodes[2]",
       "node 25 does not exist (the cloth has 25 nodes, 0 to 24)", SOAK_ERROR_SCENE},
      {"bad_cloth_mesh_preset.json", "cloths[0].pins.preset",
       "the preset \"corners\" needs a generated grid", SOAK_ERROR_SCENE},
      {"bad_cloth_pin_box.json", "cloths[0].pins.box", "holds no node of the cloth", SOAK_ERROR_SCENE},
      {"bad_cloth_parallel.json", "cloths[0].grid", "are parallel: the grid has no area", SOAK_ERROR_SCENE},
      // rejected by the core: the desc's label carries the key path into its message
      {"bad_core_thin_block.json", "fluid.blocks[1]", "fluid.blocks[1]: thinner than one particle",
       SOAK_ERROR_INVALID_ARGUMENT},
      {"bad_mesh_degenerate.json", "boundaries[0]", "boundaries[0]: triangle 4 is degenerate",
       SOAK_ERROR_INVALID_ARGUMENT},
      {"bad_cloth_core_substeps.json", "cloths[0].substeps", "cloths[0]: substeps must be in [1, 100000]",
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

// ---- bounded work for every input (issue 9, section 4) ----------------------

namespace {

// Writes `text` to a file of the temp folder; its path.
std::string temp_file(const std::string& name, const std::string& text) {
  const fs::path p = fs::temp_directory_path() / ("soak_io_scene_" + std::to_string(::getpid()) + "_" + name);
  std::FILE* f = std::fopen(p.string().c_str(), "wb");
  if (f) {
    std::fwrite(text.data(), 1, text.size(), f);
    std::fclose(f);
  }
  return p.string();
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

TEST_F(SceneFileTest, DuplicateKeysAreRefusedWithTheirKeyPath) {
  const std::string f = temp_file("dup.json",
                                  "{\"fluid\": {\"particle_radius\": 0.005,\n"
                                  "  \"blocks\": [{\"min\": [0, 0, 0], \"max\": [0.1, 0.1, 0.1], \"max\": [1, 1, 1]}],\n"
                                  "  \"particle_radius\": 0.004}}");
  const SceneError e = error_of(f);
  fs::remove(f);
  EXPECT_EQ(e.status, SOAK_ERROR_SCENE);
  EXPECT_EQ(e.key, "fluid.blocks[0].max");
  EXPECT_TRUE(contains(e.what(), "dup.json: fluid.blocks[0].max: duplicate key")) << e.what();
  const SceneError o = error_of(kData + "/minimal.json", {"fluid.blocks[0]={\"min\": [0,0,0], \"min\": [1,1,1]}"});
  EXPECT_TRUE(contains(o.what(), "the value: min: duplicate key")) << o.what();
}

TEST_F(SceneFileTest, DeepNestingAndLongOverridePathsAreRefusedAtOnce) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::string deep = "time=" + std::string(50000, '[') + std::string(50000, ']');
  const SceneError v = error_of(kData + "/minimal.json", {deep});
  EXPECT_EQ(v.status, SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(v.what(), "nested deeper than 64 arrays and objects")) << v.what();
  EXPECT_LT(std::string(v.what()).size(), 600u) << "the override is clipped in the message";

  std::string segs = "a";
  for (int i = 1; i < 50000; ++i) segs += ".a";
  const SceneError p = error_of(kData + "/minimal.json", {segs + "=1"});
  EXPECT_TRUE(contains(p.what(), "the key path has 99999 characters, more than 256")) << p.what();
  std::string many = "a";
  for (int i = 1; i < 40; ++i) many += ".a";
  const SceneError m = error_of(kData + "/minimal.json", {many + "=1"});
  EXPECT_TRUE(contains(m.what(), "more than 32 keys and indices")) << m.what();

  const std::string f = temp_file("deep.json", "{\"name\": " + std::string(100, '[') + std::string(100, ']') + "}");
  const SceneError d = error_of(f);
  fs::remove(f);
  EXPECT_EQ(d.status, SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(d.what(), "nested deeper than 64")) << d.what();
  EXPECT_LT(seconds_since(t0), 2.0);
}

TEST_F(SceneFileTest, ANumberBeyondADoubleHasItsLineAndColumn) {
  const std::string f = temp_file("e400.json", "{\"fluid\": {\n  \"particle_radius\": 1e400,\n  \"blocks\": []}}");
  const SceneError e = error_of(f);
  EXPECT_EQ(e.status, SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(e.what(), "e400.json: line 2, column 22: the number 1e400 is beyond the range of a double"))
      << e.what();
  const std::string g = temp_file("long.json", "{\"gravity\": [0, 0, -1" + std::string(400, '0') + "]}");
  const SceneError l = error_of(g);
  fs::remove(f), fs::remove(g);
  EXPECT_TRUE(contains(l.what(), "line 1, column 20: the number -10000")) << l.what();
  EXPECT_LT(std::string(l.what()).size(), 300u) << "the literal is clipped";
}

TEST_F(SceneFileTest, AnEndlessOrHugeSceneFileIsRefusedUnread) {
  const auto t0 = std::chrono::steady_clock::now();
  const SceneError z = error_of("/dev/zero");
  EXPECT_EQ(z.status, SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(z.what(), "/dev/zero: larger than 16 MiB")) << z.what();
  EXPECT_LT(seconds_since(t0), 5.0);
}

// Each scene that issue 9 found eating all memory is refused before anything
// is sampled, naming the element, the count, the limit and the key.
TEST_F(SceneFileTest, ScenesBeyondTheParticleLimitAreRefusedBeforeSampling) {
  const std::string dir = fs::temp_directory_path().string();
  const std::string obj = temp_file("big_triangle.obj", "v -500 -500 0\nv 500 -500 0\nv 0 500 0\nf 1 2 3\n");
  const std::string B = "\"fluid\": {\"particle_radius\": 0.005, \"blocks\": [{\"min\": [0,0,0], \"max\": [0.05,0.05,0.05]}]}";
  struct Case {
    std::string name, text, key, says;
  };
  const std::vector<Case> cases = {
      {"box_60m.json",
       "{" + B + ", \"boundaries\": [{\"type\": \"box\", \"min\": [-30,-30,-30], \"max\": [30,30,30], \"container\": true}]}",
       "boundaries[0]", "boundary samples bring the scene to"},
      {"sphere_r50.json", "{" + B + ", \"boundaries\": [{\"type\": \"sphere\", \"center\": [0,0,-100], \"radius\": 50}]}",
       "boundaries[0]", "fluid.boundary_spacing"},
      {"mesh_1000m.json",
       "{" + B + ", \"boundaries\": [{\"type\": \"mesh\", \"file\": \"" + obj + "\", \"translate\": [0,0,-1]}]}",
       "boundaries[0]", "boundary samples"},
      {"emitter_r100.json",
       "{\"fluid\": {\"particle_radius\": 0.005, \"emitters\": [{\"position\": [0,0,0.3], \"direction\": [0,0,-1], "
       "\"radius\": 100, \"speed\": 2}]}}",
       "fluid.emitters[0]", "particles emitted over its window"},
      {"emitter_r1e9.json",
       "{\"fluid\": {\"particle_radius\": 0.005, \"emitters\": [{\"position\": [0,0,0.3], \"direction\": [0,0,-1], "
       "\"radius\": 1e9, \"speed\": 2}]}}",
       "fluid.emitters[0]", "shrink its radius"},
      {"cloth_8192.json",
       "{\"cloths\": [{\"grid\": {\"origin\": [0,0,1], \"u\": [1,0,0], \"v\": [0,1,0], \"nodes\": [8192, 8192]}}]}",
       "cloths[0]", "67108864 nodes bring the scene to 67108864 particles, samples and nodes, above the limit of "
                    "10000000 (max_particles)"},
      {"small_cap.json", "{\"max_particles\": 100, " + B + "}", "fluid.blocks[0]",
       "125 particles bring the scene to 125 particles, samples and nodes, above the limit of 100 (max_particles)"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string f = temp_file(c.name, c.text);
    const auto t0 = std::chrono::steady_clock::now();
    LoadedScene s = load(f);
    try {
      soak_solver_destroy(soak::io::create_solver(ctx_, s));
      ADD_FAILURE() << "the solver was built";
    } catch (const SceneError& e) {
      EXPECT_EQ(e.status, SOAK_ERROR_SCENE);
      EXPECT_EQ(e.key, c.key);
      EXPECT_TRUE(contains(e.what(), f + ": " + c.key + ": ")) << e.what();
      EXPECT_TRUE(contains(e.what(), c.says)) << e.what();
      EXPECT_TRUE(contains(e.what(), "(max_particles)")) << e.what();
    }
    EXPECT_LT(seconds_since(t0), 2.0);
    fs::remove(f);
  }
  // dam_break_ko at fluid.boundary_spacing 1e-6
  {
    LoadedScene s = load(kScenes + "/dam_break_ko.json", {"fluid.boundary_spacing=1e-6"});
    EXPECT_THROW(soak_solver_destroy(soak::io::create_solver(ctx_, s)), SceneError);
  }
  // the limit is what refuses: raised, a scene a little past the default builds
  {
    LoadedScene s = load(kData + "/minimal.json", {"max_particles=125"});
    soak_solver* v = soak::io::create_solver(ctx_, s);
    EXPECT_NE(v, nullptr);
    soak_solver_destroy(v);
  }
  fs::remove(obj);
  expected_errors_ = log_.errors.size();
}

TEST_F(SceneFileTest, SolverCreationErrorsNameTheFileAndTheKey) {
  // a boundary outside an explicit domain: which one
  {
    LoadedScene s = load(kData + "/minimal.json",
                         {"domain={\"min\": [-1, -1, -1], \"max\": [1, 1, 1]}",
                          "boundaries=[{\"type\": \"plane\", \"origin\": [0,0,-0.5], \"u\": [0.1,0,0], \"v\": [0,0.1,0]}, "
                          "{\"type\": \"sphere\", \"center\": [0, 0, 5], \"radius\": 0.1}]"});
    try {
      soak_solver_destroy(soak::io::create_solver(ctx_, s));
      ADD_FAILURE() << "the solver was built";
    } catch (const SceneError& e) {
      EXPECT_EQ(e.key, "boundaries[1]");
      EXPECT_TRUE(contains(e.what(), "minimal.json: boundaries[1]: the boundary reaches outside the domain")) << e.what();
    }
  }
  // a mass that underflows a float: the key, not "fluid particle 0"
  LoadedScene s = load(kData + "/minimal.json", {"fluid.rest_density=1e-40"});
  try {
    soak_solver_destroy(soak::io::create_solver(ctx_, s));
    ADD_FAILURE() << "the solver was built";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.key, "fluid.particle_radius");
    EXPECT_TRUE(contains(e.what(), "minimal.json: fluid.particle_radius: a particle's mass")) << e.what();
    EXPECT_TRUE(contains(e.what(), "fluid.rest_density")) << e.what();
  }
  expected_errors_ = log_.errors.size();
}

// A file that is not UTF-8 (a UTF-16 scene, flipped bytes): the message
// shows the bytes as \xNN, so it stays valid UTF-8 (soak run --json prints it).
TEST_F(SceneFileTest, TheMessageOfANonUtf8FileIsValidUtf8) {
  const std::string f = temp_file("utf16.json", std::string("\xff\xfe{\0\"\0", 6));
  const SceneError e = error_of(f);
  fs::remove(f);
  EXPECT_TRUE(contains(e.what(), "line 1, column 1: not valid JSON")) << e.what();
  EXPECT_TRUE(contains(e.what(), "\\xff")) << e.what();
  for (unsigned char c : std::string(e.what())) EXPECT_LT(c, 0x80) << e.what();
  const SceneError o = error_of(kData + "/minimal.json", {std::string("name\xff=1")});
  for (unsigned char c : std::string(o.what())) EXPECT_LT(c, 0x80) << o.what();
}

// A self-collision distance far beyond the node spacing makes the node pairs
// quadratic (0.03 m on a 0.67 mm mesh ate 3 GB): refused, naming it.
TEST_F(SceneFileTest, ASelfCollisionDistanceOfManyNodeSpacingsIsRefused) {
  const std::string f = temp_file("self.json",
                                  "{\"cloths\": [{\"grid\": {\"origin\": [0,0,1], \"u\": [1,0,0], \"v\": [0,1,0], "
                                  "\"nodes\": [101, 101]}, \"self_collision\": 0.3}]}");
  LoadedScene s = load(f);
  try {
    soak_solver_destroy(soak::io::create_solver(ctx_, s));
    ADD_FAILURE() << "the solver was built";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.key, "cloths[0]");
    EXPECT_TRUE(contains(e.what(), "cloths[0]: self_collision 0.3 m is 30 node spacings (0.0099 m): each node would "
                                   "test about 6490 others (at most 1000)"))
        << e.what();
  }
  LoadedScene ok = load(f, {"cloths[0].self_collision=0.008"});
  soak_solver* v = soak::io::create_solver(ctx_, ok);
  EXPECT_NE(v, nullptr);
  soak_solver_destroy(v);
  fs::remove(f);
  expected_errors_ = log_.errors.size();
}

// A PLY header that claims more elements than its file holds is refused
// before assimp reserves memory for them (2e9 vertices in 251 bytes took 4 GB).
TEST_F(SceneFileTest, APlyHeaderClaimingMoreThanItsFileHoldsIsRefused) {
  const std::string ply = temp_file("huge.ply",
                                    "ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\n"
                                    "property float x\nproperty float y\nproperty float z\nelement face 2000000000\n"
                                    "property list uchar int vertex_indices\nend_header\n");
  const std::string f = temp_file("huge_ply.json", "{\"cloths\": [{\"mesh\": {\"file\": \"" + ply + "\"}}]}");
  const auto t0 = std::chrono::steady_clock::now();
  const SceneError e = error_of(f);
  EXPECT_LT(seconds_since(t0), 2.0);
  fs::remove(f), fs::remove(ply);
  EXPECT_EQ(e.key, "cloths[0].mesh.file");
  EXPECT_TRUE(contains(e.what(), "its PLY header claims 4000000000 elements, more than its")) << e.what();
}
