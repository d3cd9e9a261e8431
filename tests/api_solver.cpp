// Scenes and solvers through the public C API only: input checks, the
// pipeline's sampling (quiet start), stepping and its statuses, particles in
// id order, the mass budget, determinism and checkpoints.
#include <soak/soak.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <string>
#include <vector>

namespace {

struct Log {
  std::vector<std::string> errors, warnings;
  int expected = 0;
};

void on_log(void* user, soak_log_level level, const char* msg) {
  Log* log = static_cast<Log*>(user);
  if (level == SOAK_LOG_ERROR) log->errors.push_back(msg);
  if (level == SOAK_LOG_WARNING) log->warnings.push_back(msg);
}

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// One context for the suite; every test fails on a logged error or warning
// unless it opened an Expect scope.
class SolverTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    soak_context_desc d;
    soak_context_desc_init(&d);
    d.log_callback = on_log;
    d.log_user = &log_;
    d.log_level = SOAK_LOG_DEBUG;
    ASSERT_EQ(soak_context_create(&d, &ctx_), SOAK_OK) << soak_context_last_error(ctx_);
  }
  static void TearDownTestSuite() {
    soak_context_destroy(ctx_);
    ctx_ = nullptr;
  }
  void SetUp() override { log_ = Log{}; }
  void TearDown() override {
    for (soak_scene* s : scenes_) soak_scene_destroy(s);
    for (soak_solver* s : solvers_) soak_solver_destroy(s);
    for (const auto& e : log_.errors) ADD_FAILURE() << "the library logged an error: " << e;
    for (const auto& w : log_.warnings) ADD_FAILURE() << "the library logged a warning: " << w;
  }
  struct Expect {  // errors and warnings inside are the test's subject
    ~Expect() { log_ = Log{}; }
  };
  const char* err() const { return soak_context_last_error(ctx_); }

  soak_scene* scene(float dt = 1e-3f, float cfl = 0.4f) {
    soak_scene_desc d;
    soak_scene_desc_init(&d);
    d.time_step = dt;
    d.cfl = cfl;
    soak_scene* s = nullptr;
    EXPECT_EQ(soak_scene_create(ctx_, &d, &s), SOAK_OK) << err();
    scenes_.push_back(s);
    return s;
  }
  soak_fluid_desc fluid(float r = 0.005f) {
    soak_fluid_desc f;
    soak_fluid_desc_init(&f);
    f.particle_radius = r;
    return f;
  }
  void box(soak_scene* s, const float lo[3], const float hi[3], bool container) {
    soak_boundary_desc b;
    soak_boundary_desc_init(&b);
    b.shape = SOAK_SHAPE_BOX;
    b.flags = container ? SOAK_BOUNDARY_CONTAINER : 0;
    std::memcpy(b.min, lo, sizeof b.min);
    std::memcpy(b.max, hi, sizeof b.max);
    ASSERT_EQ(soak_scene_add_boundary(s, &b), SOAK_OK) << err();
  }
  void block(soak_scene* s, const float lo[3], const float hi[3]) {
    soak_fluid_block_desc b;
    soak_fluid_block_desc_init(&b);
    std::memcpy(b.min, lo, sizeof b.min);
    std::memcpy(b.max, hi, sizeof b.max);
    ASSERT_EQ(soak_scene_add_fluid_block(s, &b), SOAK_OK) << err();
  }
  // A tank 0.1 x 0.04 x 0.15 m filled to 0.08 m (r = 5 mm: 400 particles).
  soak_scene* tank(float dt = 1e-3f, float cfl = 0.4f) {
    soak_scene* s = scene(dt, cfl);
    soak_fluid_desc f = fluid();
    EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
    const float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.04f, 0.15f}, top[3] = {0.1f, 0.04f, 0.08f};
    box(s, lo, hi, true);
    block(s, lo, top);
    return s;
  }
  // An 11 x 11 sheet over origin + [0, 1] u + [0, 1] v, hanging from its top corners.
  static soak_cloth_desc sheet_11x11(const float origin[3], const float u[3], const float v[3]) {
    soak_cloth_desc c;
    soak_cloth_desc_init(&c);
    for (int a = 0; a < 3; ++a) c.origin[a] = origin[a], c.u[a] = u[a], c.v[a] = v[a];
    c.grid_nu = 11, c.grid_nv = 11;
    c.k_stretch = 500, c.k_shear = 50, c.k_bend = 5;
    c.air_damping = 1.0f;
    c.substeps = 20;
    c.pin_preset = SOAK_CLOTH_PIN_TOP_CORNERS;
    c.label = "cloths[0]";
    return c;
  }
  // A 0.3 m, 11 x 11 sheet of 2 kg/m^2 pinned on all edges with 8/s of air damping: it settles in 3 s.
  static soak_cloth_desc pinned_sheet(soak_cloth_integrator integrator, uint32_t substeps) {
    const float o[3] = {-0.15f, -0.15f, 0}, u[3] = {0.3f, 0, 0}, v[3] = {0, 0.3f, 0};
    soak_cloth_desc c = sheet_11x11(o, u, v);
    c.integrator = integrator;
    c.pin_preset = SOAK_CLOTH_PIN_ALL_EDGES;
    c.areal_density = 2.0f;
    c.air_damping = 8.0f;
    c.substeps = substeps;
    return c;
  }

  soak_solver* solver(soak_scene* s) {
    soak_solver* v = nullptr;
    EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_OK) << err();
    solvers_.push_back(v);
    return v;
  }
  struct State {
    std::vector<float> x, v, m;
    std::vector<uint32_t> id;
  };
  State state(soak_solver* v) {
    soak_solver_stats st;
    soak_solver_stats_init(&st);
    EXPECT_EQ(soak_solver_get_stats(v, &st), SOAK_OK) << err();
    State s;
    const size_t n = st.particles_active;
    s.x.resize(3 * n), s.v.resize(3 * n), s.m.resize(n), s.id.resize(n);
    soak_particles p;
    soak_particles_init(&p);
    p.capacity = uint32_t(n);
    p.positions = s.x.data(), p.velocities = s.v.data(), p.masses = s.m.data(), p.ids = s.id.data();
    EXPECT_EQ(soak_solver_get_particles(v, &p), SOAK_OK) << err();
    EXPECT_EQ(p.count, n);
    return s;
  }
  soak_solver_stats stats(soak_solver* v) {
    soak_solver_stats st;
    soak_solver_stats_init(&st);
    EXPECT_EQ(soak_solver_get_stats(v, &st), SOAK_OK) << err();
    return st;
  }

  static soak_context* ctx_;
  static Log log_;
  std::vector<soak_scene*> scenes_;
  std::vector<soak_solver*> solvers_;
};
soak_context* SolverTest::ctx_ = nullptr;
Log SolverTest::log_;

}  // namespace

TEST_F(SolverTest, SceneInputIsCheckedFieldByField) {
  Expect e;
  soak_scene_desc sd;
  soak_scene_desc_init(&sd);
  sd.time_step = -1;
  soak_scene* bad = nullptr;
  EXPECT_EQ(soak_scene_create(ctx_, &sd, &bad), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "time_step")) << err();
  EXPECT_EQ(bad, nullptr);

  soak_scene* s = scene();
  soak_fluid_block_desc b;
  soak_fluid_block_desc_init(&b);
  b.max[0] = b.max[1] = b.max[2] = 0.1f;
  EXPECT_EQ(soak_scene_add_fluid_block(s, &b), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "no fluid yet")) << err();

  soak_fluid_desc f = fluid(-0.01f);
  EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "particle_radius")) << err();
  f = fluid();
  f.divergence_rate = -1.0f;
  EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "divergence_rate")) << err();
  f = fluid();
  f.projected_jacobi = 1.5f;
  EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "projected_jacobi must be in [0, 1]")) << err();
  f = fluid();
  f.warm_start_scale = -0.1f;
  EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "warm_start_scale must be in [0, 1]")) << err();
  f = fluid();
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();

  b.label = "fluid.blocks[3]";
  b.max[2] = 0.005f;  // thinner than 2r
  EXPECT_EQ(soak_scene_add_fluid_block(s, &b), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "fluid.blocks[3]") && contains(err(), "thinner")) << err();

  soak_boundary_desc sphere;
  soak_boundary_desc_init(&sphere);
  sphere.shape = SOAK_SHAPE_SPHERE;
  sphere.flags = SOAK_BOUNDARY_CONTAINER;
  sphere.radius = 0.1f;
  EXPECT_EQ(soak_scene_add_boundary(s, &sphere), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "only a box")) << err();

  const float v[] = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1, 0};  // triangle 1 is a line
  const uint32_t t[] = {0, 1, 3, 0, 1, 2};
  soak_boundary_desc mesh;
  soak_boundary_desc_init(&mesh);
  mesh.shape = SOAK_SHAPE_MESH;
  mesh.vertex_count = 4, mesh.triangle_count = 2, mesh.vertices = v, mesh.indices = t;
  mesh.label = "boundaries[1]";
  EXPECT_EQ(soak_scene_add_boundary(s, &mesh), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "boundaries[1]") && contains(err(), "triangle 1 is degenerate")) << err();
  const uint32_t t2[] = {0, 1, 7};
  mesh.triangle_count = 1, mesh.indices = t2;
  EXPECT_EQ(soak_scene_add_boundary(s, &mesh), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "names vertex 7")) << err();

  soak_emitter_desc em;
  soak_emitter_desc_init(&em);
  em.direction[0] = 1, em.radius = 0.001f, em.speed = 1, em.end_time = 1;
  EXPECT_EQ(soak_scene_add_emitter(s, &em), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "at least the particle radius")) << err();

  // a scene whose one block lies inside an obstacle has no fluid: the solver says so
  const float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.1f, 0.1f};
  box(s, lo, hi, false);
  block(s, lo, hi);
  soak_solver* none = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, s, &none), SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(err(), "no particle is left")) << err();
  EXPECT_EQ(none, nullptr);
}

TEST_F(SolverTest, TankStartsQuietAndKeepsMassBitIdentical) {
  soak_solver* v = solver(tank());
  const soak_solver_stats st0 = stats(v);
  EXPECT_EQ(st0.particles_initial, 10u * 4u * 8u);  // the lattice fills the block's volume exactly
  EXPECT_GT(st0.boundary_particles, 0u);
  soak_step_info info;
  soak_step_info_init(&info);
  ASSERT_EQ(soak_solver_step(v, &info), SOAK_OK) << err();
  // the quiet start: 2.2r from the walls the fluid begins at rest density
  EXPECT_LT(info.max_speed, 0.05) << "first step";
  for (int i = 0; i < 50; ++i) ASSERT_EQ(soak_solver_step(v, &info), SOAK_OK) << err();
  const soak_solver_stats st = stats(v);
  EXPECT_EQ(st.mass_active, st.mass_initial);
  EXPECT_EQ(st.particles_active, st.particles_initial);
  EXPECT_EQ(st.steps, 51u);
  EXPECT_NEAR(st.time, info.time, 1e-12);
  EXPECT_LE(st.density_error_avg, 1e-4);
  EXPECT_GT(st.stage_seconds[SOAK_STAGE_NEIGHBORS], 0);
  EXPECT_GT(st.stage_seconds[SOAK_STAGE_PRESSURE], 0);
  EXPECT_EQ(st.stage_seconds[SOAK_STAGE_LIFECYCLE], 0);  // a closed tank builds no lifecycle stage
}

TEST_F(SolverTest, ParticlesComeInIdOrderAndTruncationIsAWarning) {
  soak_solver* v = solver(tank());
  for (int i = 0; i < 5; ++i) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  State s = state(v);
  for (size_t i = 0; i < s.id.size(); ++i) ASSERT_EQ(s.id[i], i);
  // the initial lattice is x fastest: particle 1 is beside particle 0 in x
  EXPECT_NEAR(s.x[3] - s.x[0], 0.01f, 0.002f);
  Expect e;
  std::vector<uint32_t> few(3);
  soak_particles p;
  soak_particles_init(&p);
  p.capacity = 3, p.ids = few.data();
  EXPECT_EQ(soak_solver_get_particles(v, &p), SOAK_TRUNCATED);
  EXPECT_EQ(p.count, s.id.size());
  EXPECT_EQ(few[2], 2u);
  EXPECT_EQ(log_.warnings.size(), 1u) << "a short array is a warning";
}

// Asking for the count alone (capacity 0) is the idiom, not a mistake: SOAK_TRUNCATED with the
// count, logged at debug, not as a warning (the fixture fails on one).  The CLI, which now shows
// the library's warnings, asked so and printed three per run.
TEST_F(SolverTest, ACountQueryIsNotAWarning) {
  soak_solver* v = solver(tank());
  soak_particles p;
  soak_particles_init(&p);
  EXPECT_EQ(soak_solver_get_particles(v, &p), SOAK_TRUNCATED);
  EXPECT_GT(p.count, 0u);
  uint32_t count = 0;
  EXPECT_EQ(soak_solver_get_boundary(v, nullptr, 0, &count), SOAK_TRUNCATED);
  EXPECT_GT(count, 0u);
  EXPECT_TRUE(contains(err(), "soak_solver_get_boundary: capacity 0 < ")) << err();
}

// Radii for a renderer: r (m / m0)^(1/3), so r for the tank's full particles;
// a caller of the layout before radii (a smaller struct_size) still works.
TEST_F(SolverTest, EachParticleHasTheRadiusOfItsMass) {
  soak_solver* v = solver(tank());
  ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  const size_t n = state(v).id.size();
  std::vector<float> r(n, -1.0f), m(n);
  soak_particles p;
  soak_particles_init(&p);
  p.capacity = uint32_t(n), p.radii = r.data(), p.masses = m.data();
  ASSERT_EQ(soak_solver_get_particles(v, &p), SOAK_OK) << err();
  const double r0 = 0.005, m0 = 1000.0 * std::pow(2 * r0, 3);
  for (size_t i = 0; i < n; ++i) ASSERT_NEAR(r[i], r0 * std::cbrt(m[i] / m0), 1e-6 * r0) << "particle " << i;
  soak_particles old;
  soak_particles_init(&old);
  old.struct_size = uint32_t(offsetof(soak_particles, radii));
  old.capacity = uint32_t(n), old.masses = m.data();
  EXPECT_EQ(soak_solver_get_particles(v, &old), SOAK_OK) << err();
}

TEST_F(SolverTest, SameSceneTwiceIsBitwiseIdentical) {
  soak_solver* a = solver(tank());
  soak_solver* b = solver(tank());
  for (int i = 0; i < 20; ++i) {
    ASSERT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();
    ASSERT_EQ(soak_solver_step(b, nullptr), SOAK_OK) << err();
  }
  State sa = state(a), sb = state(b);
  ASSERT_EQ(sa.x.size(), sb.x.size());
  EXPECT_EQ(std::memcmp(sa.x.data(), sb.x.data(), sa.x.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(sa.v.data(), sb.v.data(), sa.v.size() * sizeof(float)), 0);
}

TEST_F(SolverTest, CheckpointContinuesBitwise) {
  soak_scene* s = tank();
  soak_solver* a = solver(s);
  for (int i = 0; i < 10; ++i) ASSERT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();
  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(a, &size), SOAK_OK) << err();
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(a, blob.data(), size), SOAK_OK) << err();
  for (int i = 0; i < 15; ++i) ASSERT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();

  soak_solver* b = solver(s);
  ASSERT_EQ(soak_solver_load_checkpoint(b, blob.data(), size), SOAK_OK) << err();
  EXPECT_EQ(stats(b).steps, 10u);
  for (int i = 0; i < 15; ++i) ASSERT_EQ(soak_solver_step(b, nullptr), SOAK_OK) << err();
  State sa = state(a), sb = state(b);
  EXPECT_EQ(std::memcmp(sa.x.data(), sb.x.data(), sa.x.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(sa.v.data(), sb.v.data(), sa.v.size() * sizeof(float)), 0);
  EXPECT_EQ(stats(a).time, stats(b).time);

  Expect e;
  EXPECT_EQ(soak_solver_load_checkpoint(b, blob.data(), size / 2), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "truncated")) << err();
  // a failed load changed nothing: b still steps on from where it was, as a does
  std::vector<uint8_t> longer(blob);
  longer.push_back(0);
  EXPECT_EQ(soak_solver_load_checkpoint(b, longer.data(), longer.size()), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "trailing")) << err();
  EXPECT_EQ(stats(b).steps, 25u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();
    EXPECT_EQ(soak_solver_step(b, nullptr), SOAK_OK) << err();
  }
  sa = state(a), sb = state(b);
  EXPECT_EQ(std::memcmp(sa.x.data(), sb.x.data(), sa.x.size() * sizeof(float)), 0) << "a failed load left a trace";
  soak_solver* other = solver(tank(2e-3f));
  EXPECT_EQ(soak_solver_load_checkpoint(other, blob.data(), size), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "different scene")) << err();
  std::vector<uint8_t> junk(64, 7);
  EXPECT_EQ(soak_solver_load_checkpoint(other, junk.data(), junk.size()), SOAK_ERROR_INVALID_ARGUMENT);
}

namespace {
// CRC-64/XZ, as the library seals each checkpoint section and the whole blob
uint64_t crc64(const uint8_t* p, size_t n) {
  uint64_t c = ~0ull;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = c & 1 ? (c >> 1) ^ 0xC96C5795D7870F42ull : c >> 1;
  }
  return ~c;
}
// The payload offset of section `tag` (4 bytes tag, 4 version, 8 length, then the payload).
size_t section(const std::vector<uint8_t>& b, const char* tag) {
  for (size_t at = 28; at + 16 <= b.size();) {
    uint64_t len = 0;
    std::memcpy(&len, &b[at + 8], 8);
    if (std::memcmp(&b[at], tag, 4) == 0) return at + 16;
    at += 16 + len + 8;
  }
  ADD_FAILURE() << "no section " << tag;
  return 0;
}
// Seals a section and the whole blob again after a test changed them.
void reseal(std::vector<uint8_t>& b, size_t payload) {
  uint64_t len = 0;
  std::memcpy(&len, &b[payload - 8], 8);
  const uint64_t c = crc64(&b[payload], len);
  std::memcpy(&b[payload + len], &c, 8);
  const uint64_t all = crc64(b.data(), b.size() - 8);
  std::memcpy(&b[b.size() - 8], &all, 8);
}
}  // namespace

TEST_F(SolverTest, DamagedCheckpointsAreRefused) {
  soak_solver* a = solver(tank());
  for (int i = 0; i < 10; ++i) ASSERT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();
  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(a, &size), SOAK_OK) << err();
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(a, blob.data(), size), SOAK_OK) << err();
  soak_solver* b = solver(tank());
  Expect e;
  int loaded = 0;
  for (size_t i = 0; i < 150; ++i) {  // one flipped bit each, spread over the blob
    std::vector<uint8_t> bad(blob);
    bad[(i * 7919) % size] ^= uint8_t(1u << (i % 8));
    const soak_status r = soak_solver_load_checkpoint(b, bad.data(), bad.size());
    loaded += r == SOAK_OK;
    if (r != SOAK_OK && i % 8 == 7) {
      EXPECT_TRUE(contains(err(), "checkpoint:")) << err();
    }
  }
  EXPECT_EQ(loaded, 0) << "of 150 damaged blobs";
  EXPECT_EQ(stats(b).steps, 0u) << "a refused blob left a trace";

  // sealed again after the change, values that cannot be are refused by name
  // (this part knows the fluid section's layout: lib/stages/dfsph.cpp save())
  const size_t fluid = section(blob, "DFSP"), pipe = section(blob, "PIPE");
  uint64_t n = 0;
  std::memcpy(&n, &blob[fluid], 8);
  ASSERT_EQ(n, 320u);
  const size_t masses = fluid + 44 + 32 * n, ids = fluid + 44 + 48 * n;
  auto refused = [&](size_t at, const void* value, size_t bytes, size_t payload, const char* what) {
    std::vector<uint8_t> bad(blob);
    std::memcpy(&bad[at], value, bytes);
    reseal(bad, payload);
    EXPECT_EQ(soak_solver_load_checkpoint(b, bad.data(), bad.size()), SOAK_ERROR_INVALID_ARGUMENT) << what;
    EXPECT_TRUE(contains(err(), what)) << err();
  };
  const float minus = -1.0f, nan = std::nanf("");
  const double inf = INFINITY;
  refused(masses + 4 * 7, &minus, 4, fluid, "fluid.mass of particle 7");
  refused(masses, &nan, 4, fluid, "fluid.mass of particle 0");
  refused(fluid + 44 + 16 * 3, &nan, 4, fluid, "fluid.position of particle 3");
  refused(ids + 4, &blob[ids], 4, fluid, "not unique");
  refused(pipe, &inf, 8, pipe, "time");
  // an unchanged blob resealed still loads: the edits above were each the only fault
  std::vector<uint8_t> same(blob);
  reseal(same, fluid);
  EXPECT_EQ(soak_solver_load_checkpoint(b, same.data(), same.size()), SOAK_OK) << err();
}

TEST_F(SolverTest, ACheckpointWithoutFluidParticlesContinues) {
  // a jet that starts at 0.1 s: the checkpoint at 0.05 s holds 0 fluid particles
  // (UBSan: memcpy from a null pointer in the loader, before the fix)
  auto late_jet = [&] {
    soak_scene* s = scene(2e-3f, 0.4f);
    soak_fluid_desc f = fluid();
    EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
    soak_emitter_desc em;
    soak_emitter_desc_init(&em);
    em.position[2] = 0.3f, em.direction[2] = -1, em.radius = 0.02f, em.speed = 2, em.start_time = 0.1f, em.end_time = 0.3f;
    EXPECT_EQ(soak_scene_add_emitter(s, &em), SOAK_OK) << err();
    return s;
  };
  soak_solver* a = solver(late_jet());
  soak_step_info info;
  soak_step_info_init(&info);
  while (info.time < 0.05) ASSERT_EQ(soak_solver_step(a, &info), SOAK_OK) << err();
  ASSERT_EQ(stats(a).particles_active, 0u);
  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(a, &size), SOAK_OK) << err();
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(a, blob.data(), size), SOAK_OK) << err();
  soak_solver* b = solver(late_jet());
  ASSERT_EQ(soak_solver_load_checkpoint(b, blob.data(), size), SOAK_OK) << err();
  for (int i = 0; i < 40; ++i) {
    ASSERT_EQ(soak_solver_step(a, nullptr), SOAK_OK) << err();
    ASSERT_EQ(soak_solver_step(b, nullptr), SOAK_OK) << err();
  }
  State sa = state(a), sb = state(b);
  ASSERT_GT(sa.id.size(), 0u) << "the jet has not started";
  ASSERT_EQ(sa.x.size(), sb.x.size());
  EXPECT_EQ(std::memcmp(sa.x.data(), sb.x.data(), sa.x.size() * sizeof(float)), 0);
}

TEST_F(SolverTest, CappedSolvesWarnThenFailNamingTheSetting) {
  soak_scene* s = scene(2e-3f, 0.0f);
  soak_fluid_desc f = fluid();
  f.max_iterations = 1;
  f.min_iterations = 1;
  f.density_tolerance = 1e-9f;  // unreachable in one iteration
  f.max_unconverged_steps = 3;
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
  const float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.04f, 0.15f}, top[3] = {0.1f, 0.04f, 0.08f};
  box(s, lo, hi, true);
  block(s, lo, top);
  soak_solver* v = solver(s);
  Expect e;
  EXPECT_EQ(soak_solver_step(v, nullptr), SOAK_NOT_CONVERGED);
  EXPECT_TRUE(contains(err(), "cap")) << err();
  EXPECT_EQ(soak_solver_step(v, nullptr), SOAK_NOT_CONVERGED);
  EXPECT_EQ(soak_solver_step(v, nullptr), SOAK_ERROR_NUMERICAL);
  EXPECT_TRUE(contains(err(), "3 steps in a row") && contains(err(), "dt = ")) << err();
  EXPECT_EQ(stats(v).unconverged_steps, 2u);  // the failed step is not counted: it did not complete
  EXPECT_EQ(soak_solver_step(v, nullptr), SOAK_ERROR_NUMERICAL);
  EXPECT_TRUE(contains(err(), "earlier step")) << err();
}

TEST_F(SolverTest, JetOutflowBudgetClosesAndTunnellingIsCaught) {
  auto jet = [&](float dt, float cfl, float speed) {
    soak_scene_desc d;
    soak_scene_desc_init(&d);
    d.time_step = dt, d.cfl = cfl;
    const float dlo[3] = {-0.05f, -0.06f, -0.02f}, dhi[3] = {0.2f, 0.06f, 0.2f};
    std::memcpy(d.domain_min, dlo, sizeof dlo);
    std::memcpy(d.domain_max, dhi, sizeof dhi);
    soak_scene* s = nullptr;
    EXPECT_EQ(soak_scene_create(ctx_, &d, &s), SOAK_OK) << err();
    scenes_.push_back(s);
    soak_fluid_desc f = fluid(0.003f);
    EXPECT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
    soak_emitter_desc em;
    soak_emitter_desc_init(&em);
    em.position[2] = 0.1f, em.direction[0] = 1, em.radius = 0.01f, em.speed = speed, em.end_time = 0.15f;
    EXPECT_EQ(soak_scene_add_emitter(s, &em), SOAK_OK) << err();
    const float lo[3] = {0.08f, -0.04f, 0.0f}, hi[3] = {0.11f, 0.04f, 0.16f};
    box(s, lo, hi, false);
    return s;
  };
  soak_solver* v = solver(jet(2e-3f, 0.4f, 1.5f));
  soak_step_info info;
  soak_step_info_init(&info);
  while (info.time < 0.25) ASSERT_EQ(soak_solver_step(v, &info), SOAK_OK) << err();
  soak_solver_stats st = stats(v);
  EXPECT_GT(st.particles_emitted, 100u);
  EXPECT_GT(st.particles_removed, 10u);  // the splash leaves the open domain
  EXPECT_EQ(st.particles_active, st.particles_emitted - st.particles_removed);
  // equal masses summed in double: the budget closes exactly
  EXPECT_EQ(st.mass_active + st.mass_left_domain, st.mass_initial + st.mass_from_nozzles);
  State s = state(v);
  for (size_t i = 1; i < s.id.size(); ++i) ASSERT_LT(s.id[i - 1], s.id[i]);

  // the same jet at 6 m/s with a fixed 4 ms step jumps into the obstacle
  soak_solver* fast = solver(jet(4e-3f, 0.0f, 6.0f));
  Expect e;
  soak_status r = SOAK_OK;
  for (int i = 0; i < 50 && r >= 0; ++i) r = soak_solver_step(fast, nullptr);
  EXPECT_EQ(r, SOAK_ERROR_NUMERICAL);
  EXPECT_TRUE(contains(err(), "enter an obstacle") && contains(err(), "CFL number")) << err();
}

TEST_F(SolverTest, ASceneBuildsOnlyTheProgramsItNeeds) {
  // a fresh context counts every program it builds or loads
  soak_context_desc d;
  soak_context_desc_init(&d);
  d.log_callback = on_log;
  d.log_user = &log_;
  soak_context* mine = nullptr;
  ASSERT_EQ(soak_context_create(&d, &mine), SOAK_OK);
  std::swap(mine, ctx_);  // the helpers build on ctx_
  auto programs = [&] {
    soak_context_stats st;
    soak_context_stats_init(&st);
    EXPECT_EQ(soak_context_get_stats(ctx_, &st), SOAK_OK);
    return st.programs_built + st.programs_from_cache;
  };
  soak_solver* closed = solver(tank());
  const uint32_t fluid_only = programs();
  ASSERT_EQ(soak_solver_step(closed, nullptr), SOAK_OK) << err();
  EXPECT_EQ(programs(), fluid_only);  // nothing built later either
  // scan, sort, neighbour search, boundary, dfsph: no lifecycle, no Akinci 2013 forces
  EXPECT_EQ(fluid_only, 5u);

  soak_scene* s = scene();
  soak_fluid_desc f = fluid();
  f.surface_tension = 0.5f;
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
  const float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.04f, 0.15f}, top[3] = {0.1f, 0.04f, 0.08f};
  box(s, lo, hi, true);
  block(s, lo, top);
  soak_solver* wet = solver(s);
  ASSERT_EQ(soak_solver_step(wet, nullptr), SOAK_OK) << err();
  EXPECT_EQ(programs(), fluid_only + 1);  // + akinci_forces

  soak_scene* open = scene();
  f.surface_tension = 0;
  ASSERT_EQ(soak_scene_set_fluid(open, &f), SOAK_OK) << err();
  block(open, lo, top);  // no container: the domain is open, outflow needs the lifecycle stage
  solver(open);
  EXPECT_EQ(programs(), fluid_only + 2);
  for (soak_solver* v : solvers_) soak_solver_destroy(v);
  for (soak_scene* x : scenes_) soak_scene_destroy(x);
  solvers_.clear(), scenes_.clear();
  std::swap(mine, ctx_);
  soak_context_destroy(mine);
}

TEST_F(SolverTest, ClothOnlySceneHangsFromItsPinsAndCheckpoints) {
  soak_scene* s = scene(1.0f / 200, 0.0f);  // no fluid: the cloth steps at the scene's dt
  const float lo[3] = {-0.1f, -0.1f, -0.5f}, hi[3] = {0.1f, 0.1f, -0.3f};
  box(s, lo, hi, false);  // an obstacle the sheet falls onto
  const float o[3] = {-0.25f, 0, 0}, u[3] = {0.5f, 0, 0}, vv[3] = {0, 0.5f, 0};
  soak_cloth_desc c = sheet_11x11(o, u, vv);
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_solver* v = solver(s);
  uint32_t count = 0;
  ASSERT_EQ(soak_solver_cloth_count(v, &count), SOAK_OK);
  ASSERT_EQ(count, 1u);
  auto nodes = [&](soak_solver* sv) {
    std::vector<float> x(3 * 121), m(121);
    std::vector<uint32_t> t(3 * 200);
    soak_cloth_state cs;
    soak_cloth_state_init(&cs);
    cs.capacity = 121, cs.positions = x.data(), cs.masses = m.data();
    cs.triangle_capacity = 200, cs.triangles = t.data();
    EXPECT_EQ(soak_solver_get_cloth(sv, 0, &cs), SOAK_OK) << err();
    EXPECT_EQ(cs.node_count, 121u);
    EXPECT_EQ(cs.triangle_count, 200u);
    double total = 0;
    for (float mi : m) total += mi;
    EXPECT_NEAR(total, 0.25 * 0.2, 1e-6);  // area x areal density
    return x;
  };
  const std::vector<float> x0 = nodes(v);
  for (int i = 0; i < 100; ++i) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(v, &size), SOAK_OK);
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(v, blob.data(), size), SOAK_OK);
  for (int i = 0; i < 100; ++i) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  const std::vector<float> x1 = nodes(v);
  // the pinned corners (nodes 110 and 120) stay, the free corner 0 falls
  for (int k : {110, 120})
    for (int a = 0; a < 3; ++a) EXPECT_EQ(x1[3 * k + a], x0[3 * k + a]);
  EXPECT_LT(x1[2], x0[2] - 0.2f);
  // nothing inside the obstacle (grown by the 5 mm thickness)
  for (int k = 0; k < 121; ++k) {
    const float* q = &x1[3 * k];
    const bool inside = q[0] > lo[0] - 0.0049f && q[0] < hi[0] + 0.0049f && q[1] > lo[1] - 0.0049f &&
                        q[1] < hi[1] + 0.0049f && q[2] > lo[2] - 0.0049f && q[2] < hi[2] + 0.0049f;
    EXPECT_FALSE(inside) << "node " << k;
  }
  soak_solver_stats st = stats(v);
  EXPECT_EQ(st.particles_active, 0u);
  EXPECT_GT(st.stage_seconds[SOAK_STAGE_CLOTH], 0);
  EXPECT_NEAR(st.time, 1.0, 1e-5);
  // a checkpoint continues bitwise
  soak_solver* w = solver(s);
  ASSERT_EQ(soak_solver_load_checkpoint(w, blob.data(), size), SOAK_OK) << err();
  for (int i = 0; i < 100; ++i) ASSERT_EQ(soak_solver_step(w, nullptr), SOAK_OK) << err();
  const std::vector<float> x2 = nodes(w);
  EXPECT_EQ(std::memcmp(x1.data(), x2.data(), x1.size() * sizeof(float)), 0);

  Expect e;
  soak_cloth_desc bad = c;
  bad.grid_nu = 1;
  EXPECT_EQ(soak_scene_add_cloth(s, &bad), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "cloths[0]") && contains(err(), "grid_nu")) << err();
  bad = c;
  const uint32_t far[1] = {500};
  bad.pin_count = 1, bad.pin_indices = far;
  ASSERT_EQ(soak_scene_add_cloth(s, &bad), SOAK_OK);
  soak_solver* none = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, s, &none), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "cloths[0]") && contains(err(), "node 500 does not exist")) << err();
}

// Moving pins through the ABI: a sheet hung from its top corners is carried
// by two windows (soak_scene_add_cloth_pin_motion), its pins end exactly
// velocity x window away however the steps fall, a checkpoint taken inside a
// window continues bitwise, and bad windows or a cloth without pins are
// refused by name.
TEST_F(SolverTest, MovingPinsCarryAClothAndACheckpointResumesMidMotion) {
  soak_scene* s = scene(1.0f / 300, 0.0f);
  const float o[3] = {-0.25f, 0, 0}, u[3] = {0.5f, 0, 0}, vv[3] = {0, 0.5f, 0};
  soak_cloth_desc c = sheet_11x11(o, u, vv);
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_pin_motion_desc m;
  soak_pin_motion_desc_init(&m);
  m.start = 0.1f, m.end = 0.35f, m.velocity[2] = 0.4f;  // lift 0.1 m
  ASSERT_EQ(soak_scene_add_cloth_pin_motion(s, 0, &m), SOAK_OK) << err();
  m.start = 0.2f, m.end = 0.3f, m.velocity[2] = 0, m.velocity[0] = -0.5f;  // and 0.05 m aside
  ASSERT_EQ(soak_scene_add_cloth_pin_motion(s, 0, &m), SOAK_OK) << err();
  auto nodes = [&](soak_solver* sv) {
    std::vector<float> x(3 * 121);
    soak_cloth_state cs;
    soak_cloth_state_init(&cs);
    cs.capacity = 121, cs.positions = x.data();
    EXPECT_EQ(soak_solver_get_cloth(sv, 0, &cs), SOAK_OK) << err();
    return x;
  };
  soak_solver* v = solver(s);
  const std::vector<float> x0 = nodes(v);
  for (int i = 0; i < 75; ++i) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();  // t = 0.25: inside both
  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(v, &size), SOAK_OK);
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(v, blob.data(), size), SOAK_OK);
  for (int i = 0; i < 75; ++i) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();  // t = 0.5
  const std::vector<float> x1 = nodes(v);
  for (int k : {110, 120}) {  // the pinned top corners (sheet_11x11)
    EXPECT_NEAR(x1[3 * k + 0] - x0[3 * k + 0], -0.05, 1e-6);
    EXPECT_NEAR(x1[3 * k + 1] - x0[3 * k + 1], 0.0, 1e-6);
    EXPECT_NEAR(x1[3 * k + 2] - x0[3 * k + 2], 0.1, 1e-6);
  }
  soak_solver* w = solver(s);
  ASSERT_EQ(soak_solver_load_checkpoint(w, blob.data(), size), SOAK_OK) << err();
  for (int i = 0; i < 75; ++i) ASSERT_EQ(soak_solver_step(w, nullptr), SOAK_OK) << err();
  const std::vector<float> x2 = nodes(w);
  EXPECT_EQ(std::memcmp(x1.data(), x2.data(), x1.size() * sizeof(float)), 0) << "the resumed run differs";

  Expect e;
  soak_pin_motion_desc bad = m;
  bad.end = bad.start;
  EXPECT_EQ(soak_scene_add_cloth_pin_motion(s, 0, &bad), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "cloths[0].pin_motion[2]: end must be finite and after start")) << err();
  bad = m;
  bad.velocity[1] = NAN;
  EXPECT_EQ(soak_scene_add_cloth_pin_motion(s, 0, &bad), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "velocity must be finite")) << err();
  EXPECT_EQ(soak_scene_add_cloth_pin_motion(s, 1, &m), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "no such cloth")) << err();
  soak_scene* t = scene(1.0f / 300, 0.0f);
  soak_cloth_desc loose = c;
  loose.pin_preset = SOAK_CLOTH_PIN_NONE;
  ASSERT_EQ(soak_scene_add_cloth(t, &loose), SOAK_OK) << err();
  ASSERT_EQ(soak_scene_add_cloth_pin_motion(t, 0, &m), SOAK_OK) << err();
  soak_solver* none = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, t, &none), SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(err(), "cloths[0].pin_motion: moving pins need pinned nodes")) << err();
}

// A caller compiled against the first published soak_scene_desc (0.1, before
// max_particles) keeps working: its smaller struct_size is accepted and the
// later field takes its default (10 000 000, which then refuses a block of
// 1.6e7 particles at once, before sampling it).  Smaller still is refused.
TEST_F(SolverTest, ACallerOfTheFirstSceneLayoutGetsTheDefaultsOfLaterFields) {
  struct scene_desc_0_1 {  // include/soak/soak.h of 0.1.0
    uint32_t struct_size;
    float gravity[3], domain_min[3], domain_max[3];
    float time_step, cfl;
  };
  static_assert(sizeof(scene_desc_0_1) == 48, "0.1's layout");
  static_assert(sizeof(soak_scene_desc) > sizeof(scene_desc_0_1), "this header's is larger");
  Expect e;
  scene_desc_0_1 old;
  std::memset(&old, 0, sizeof old);
  old.struct_size = sizeof old;
  old.gravity[2] = -9.81f;
  old.time_step = 1e-3f;
  soak_scene* s = nullptr;
  ASSERT_EQ(soak_scene_create(ctx_, reinterpret_cast<const soak_scene_desc*>(&old), &s), SOAK_OK) << err();
  scenes_.push_back(s);
  soak_fluid_desc f = fluid();
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
  const float lo[3] = {0, 0, 0}, hi[3] = {4, 2, 2};  // 400 x 200 x 200 particles
  block(s, lo, hi);
  soak_solver* v = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_ERROR_SCENE);
  EXPECT_EQ(v, nullptr);
  EXPECT_TRUE(contains(err(), "fluid block 0: 16000000 particles bring the scene to 16000000 particles, samples and "
                              "nodes, above the limit of 10000000 (max_particles)"))
      << err();

  old.struct_size = sizeof old - 4;
  soak_scene* t = nullptr;
  EXPECT_EQ(soak_scene_create(ctx_, reinterpret_cast<const soak_scene_desc*>(&old), &t), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "desc->struct_size is 44, expected 48 to " + std::to_string(sizeof(soak_scene_desc))))
      << err();
}

// max_particles bounds the cloth's nodes and the porous particles too.
TEST_F(SolverTest, APorousClothHoldsItsLiquidAndLetsItDrift) {
  // a hanging porous sheet (0.3 m, 11 x 11 nodes, capacity 1000 x 0.6 x 1 mm
  // = 0.6 kg/m^2) starts half saturated; liquid drifts down, the books close,
  // and the nodes are as heavy as dry + liquid
  soak_scene* s = scene(1e-3f, 0.0f);
  const float o[3] = {-0.15f, 0, 0}, u[3] = {0.3f, 0, 0}, vv[3] = {0, 0, 0.3f};  // row 10 on top, pinned
  soak_cloth_desc c = sheet_11x11(o, u, vv);
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_porous_desc p;
  soak_porous_desc_init(&p);
  p.thickness = 1e-3f, p.pore_fraction = 0.6f, p.diffusivity = 1e-4f, p.drift_speed = 5e-3f, p.initial_saturation = 0.5f;
  {
    Expect e;
    soak_porous_desc bad = p;
    bad.pore_fraction = 1.5f;
    EXPECT_EQ(soak_scene_set_cloth_porous(s, 0, &bad), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "cloths[0].porous") && contains(err(), "pore_fraction")) << err();
    EXPECT_EQ(soak_scene_set_cloth_porous(s, 3, &p), SOAK_ERROR_INVALID_ARGUMENT);
    // the absorption's numbers, each refused by name
    struct {
      void (*set)(soak_porous_desc&);
      const char* name;
    } cases[] = {{[](soak_porous_desc& d) { d.absorption_rate = -1; }, "absorption_rate"},
                 {[](soak_porous_desc& d) { d.s_max = 0.9f; }, "s_max"},
                 {[](soak_porous_desc& d) { d.s_max = NAN; }, "s_max"},
                 {[](soak_porous_desc& d) { d.pressure_coefficient = -2; }, "pressure_coefficient"},
                 {[](soak_porous_desc& d) { d.min_mass_fraction = 0; }, "min_mass_fraction"},
                 {[](soak_porous_desc& d) { d.absorb_side = 7; }, "absorb_side"}};
    for (const auto& c : cases) {
      soak_porous_desc b = p;
      c.set(b);
      EXPECT_EQ(soak_scene_set_cloth_porous(s, 0, &b), SOAK_ERROR_INVALID_ARGUMENT) << c.name;
      EXPECT_TRUE(contains(err(), c.name)) << err();
    }
  }
  {
    // a caller built before the absorption fields: its struct ends at reserved1,
    // and what lies past its struct_size is not read (the defaults apply)
    soak_porous_desc old = p;
    old.struct_size = uint32_t(offsetof(soak_porous_desc, absorption_rate));
    old.absorption_rate = -1, old.absorb_side = 99;
    EXPECT_EQ(soak_scene_set_cloth_porous(s, 0, &old), SOAK_OK) << err();
  }
  ASSERT_EQ(soak_scene_set_cloth_porous(s, 0, &p), SOAK_OK) << err();
  soak_solver* v = solver(s);
  const double liquid = 1000.0 * 0.6 * 1e-3 * 0.3 * 0.3 * 0.5;  // kg: half of the sheet's capacity
  soak_solver_stats st = stats(v);
  EXPECT_NEAR(st.mass_in_cloth, liquid, 1e-6 * liquid);
  const uint64_t held = st.ledger_in_cloth;
  for (int k = 0; k < 500; ++k) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  st = stats(v);
  EXPECT_EQ(st.ledger_exact, 1u);
  EXPECT_EQ(st.ledger_in_cloth, held) << "the liquid stays in the cloth, to the quantum";
  std::vector<float> m(121), liq(121), sat(121);
  soak_cloth_state cs;
  soak_cloth_state_init(&cs);
  cs.capacity = 121, cs.masses = m.data(), cs.liquid_masses = liq.data(), cs.saturations = sat.data();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &cs), SOAK_OK) << err();
  double top = 0, bottom = 0;  // rows 9 and 1: second from the top and from the bottom
  for (int i = 0; i < 11; ++i) top += sat[9 * 11 + i], bottom += sat[11 + i];
  std::printf("porous sheet after 0.5 s: saturation 2nd row from the top %.4f, from the bottom %.4f (mean)\n", top / 11,
              bottom / 11);
  EXPECT_GT(bottom, top) << "liquid drifts down";
  EXPECT_EQ(st.porous_nodes, 121u);
  EXPECT_NEAR(st.saturation_avg, 0.5, 0.01);  // the drift moves liquid, not the mean over equal-area nodes much
  EXPECT_GT(st.saturation_max, st.saturation_avg);
  const float dry = 0.2f * 0.03f * 0.03f;  // an interior node: areal density x its area
  EXPECT_NEAR(m[60], dry + liq[60], 1e-6f);
  EXPECT_GT(liq[60], 0.0f);
}

// A dry sheet pinned on all edges, settled: soak_cloth_state.pin_force is
// its weight (XPBD, its multipliers; NaN before the first step); a caller
// built before the field (struct_size up to the arrays) gets the rest
// written, not that.
TEST_F(SolverTest, TheClothStateSaysWhatThePinsCarry) {
  soak_scene* s = scene(1e-2f, 0.0f);
  soak_cloth_desc c = pinned_sheet(SOAK_CLOTH_XPBD, 5);
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_solver* v = solver(s);
  std::vector<float> m(121);
  soak_cloth_state cs;
  soak_cloth_state_init(&cs);
  cs.capacity = 121, cs.masses = m.data();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &cs), SOAK_OK) << err();
  EXPECT_TRUE(std::isnan(cs.pin_force[2])) << "XPBD before its first step: no multipliers to read";
  for (int k = 0; k < 300; ++k) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &cs), SOAK_OK) << err();
  double weight = 0;
  for (float q : m) weight += 9.81 * q;
  EXPECT_NEAR(weight, 9.81 * 2.0 * 0.3 * 0.3, 1e-5);
  std::printf("pins carry %.6f N of %.6f N\n", cs.pin_force[2], weight);
  EXPECT_NEAR(cs.pin_force[2], weight, 1e-4 * weight);  // measured 2e-5 (1, 5 and 10 substeps) on pocl
  EXPECT_NEAR(cs.pin_force[0], 0.0, 7e-3 * weight);
  EXPECT_NEAR(cs.pin_force[1], 0.0, 7e-3 * weight);
  soak_cloth_state old;
  soak_cloth_state_init(&old);
  old.struct_size = uint32_t(offsetof(soak_cloth_state, pin_force));
  old.pin_force[2] = -12345.0;
  old.capacity = 121, old.masses = m.data();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &old), SOAK_OK) << err();
  EXPECT_EQ(old.pin_force[2], -12345.0) << "beyond the caller's struct_size";
  EXPECT_EQ(old.node_count, 121u);
}

// The implicit integrator through the ABI: the same settled sheet's pins
// carry its weight (the springs and dashpots at the state after the step);
// an integrator value beyond the enum is refused, naming the cloth.
TEST_F(SolverTest, TheImplicitIntegratorThroughTheAbi) {
  soak_scene* s = scene(1e-2f, 0.0f);
  soak_cloth_desc c = pinned_sheet(SOAK_CLOTH_IMPLICIT + 1, 1);
  {
    Expect e;
    EXPECT_EQ(soak_scene_add_cloth(s, &c), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(err()).find("unknown integrator 3"), std::string::npos) << err();
  }
  c.integrator = SOAK_CLOTH_IMPLICIT;
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_solver* v = solver(s);
  std::vector<float> m(121);
  soak_cloth_state cs;
  soak_cloth_state_init(&cs);
  cs.capacity = 121, cs.masses = m.data();
  for (int k = 0; k < 300; ++k) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &cs), SOAK_OK) << err();
  double weight = 0;
  for (float q : m) weight += 9.81 * q;
  std::printf("implicit: pins carry %.6f N of %.6f N\n", cs.pin_force[2], weight);
  EXPECT_NEAR(cs.pin_force[2], weight, 1e-4 * weight);
}

// The coupling mode of a cloth: _init() gives AUTO; a value outside the enum
// is refused by name.
TEST_F(SolverTest, ACouplingModeOutsideTheEnumIsRefused) {
  soak_scene* s = scene(1e-3f, 0.0f);
  const float o[3] = {-0.15f, 0, 0}, u[3] = {0.3f, 0, 0}, vv[3] = {0, 0, 0.3f};
  soak_cloth_desc c = sheet_11x11(o, u, vv);
  EXPECT_EQ(c.coupling, SOAK_CLOTH_COUPLING_AUTO);
  Expect e;
  c.coupling = 3;
  EXPECT_EQ(soak_scene_add_cloth(s, &c), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "cloths[0]: coupling must be SOAK_CLOTH_COUPLING_WEAK (0), _STRONG (1) or _AUTO (2) "
                              "(got 3)"))
      << err();
}

// A reservoir through the ABI: the top row of a hanging porous sheet held at
// s = 1 feeds it (liquid drifts down); the stats carry the reservoir's in and
// out and the books close; bad reservoirs are refused by name.
TEST_F(SolverTest, AReservoirFeedsAPorousClothAndTheLedgerBooksIt) {
  soak_scene* s = scene(1e-3f, 0.0f);
  const float o[3] = {-0.15f, 0, 0}, u[3] = {0.3f, 0, 0}, vv[3] = {0, 0, 0.3f};  // row 10 on top
  soak_cloth_desc c = sheet_11x11(o, u, vv);
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_reservoir_desc r;
  soak_reservoir_desc_init(&r);
  EXPECT_EQ(r.saturation, 1.0f);
  const float lo[3] = {-1, -1, 0.29f}, hi[3] = {1, 1, 1};
  for (int a = 0; a < 3; ++a) r.box_min[a] = lo[a], r.box_max[a] = hi[a];
  {
    Expect e;
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 0, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "soak_scene_add_cloth_reservoir: desc is NULL")) << err();
    soak_reservoir_desc b = r;
    b.struct_size = 8;
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 0, &b), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "desc->struct_size is 8")) << err();
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 4, &r), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "cloth 4: no such cloth")) << err();
    b = r, b.box_min[2] = NAN;
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 0, &b), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "cloths[0].porous.reservoirs[0]") && contains(err(), "box_min")) << err();
    b = r, b.box_max[0] = -2;
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 0, &b), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "box_min must not exceed box_max on any axis (axis 0)")) << err();
    b = r, b.saturation = 2.5f;
    EXPECT_EQ(soak_scene_add_cloth_reservoir(s, 0, &b), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_TRUE(contains(err(), "saturation must be in [0, 2]")) << err();
    // a reservoir needs a porous cloth: refused at solver creation, by name
    ASSERT_EQ(soak_scene_add_cloth_reservoir(s, 0, &r), SOAK_OK) << err();
    soak_solver* v = nullptr;
    EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_ERROR_SCENE);
    EXPECT_TRUE(contains(err(), "cloths[0].porous.reservoirs[0]: a reservoir holds liquid in a porous cloth")) << err();
  }
  soak_porous_desc p;
  soak_porous_desc_init(&p);
  p.thickness = 1e-3f, p.diffusivity = 1e-4f, p.drift_speed = 5e-3f;
  ASSERT_EQ(soak_scene_set_cloth_porous(s, 0, &p), SOAK_OK) << err();
  {
    Expect e;  // a second box that holds no node
    soak_reservoir_desc b = r;
    b.box_min[2] = 5, b.box_max[2] = 6;
    ASSERT_EQ(soak_scene_add_cloth_reservoir(s, 0, &b), SOAK_OK) << err();
    soak_solver* v = nullptr;
    EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_ERROR_SCENE);
    EXPECT_TRUE(contains(err(), "cloths[0].porous.reservoirs[1]: the box holds no node of cloths[0]")) << err();
  }
  soak_scene* s2 = scene(1e-3f, 0.0f);  // the same, without the empty box
  ASSERT_EQ(soak_scene_add_cloth(s2, &c), SOAK_OK) << err();
  ASSERT_EQ(soak_scene_set_cloth_porous(s2, 0, &p), SOAK_OK) << err();
  ASSERT_EQ(soak_scene_add_cloth_reservoir(s2, 0, &r), SOAK_OK) << err();
  soak_solver* v = solver(s2);
  soak_solver_stats st = stats(v);
  const uint64_t initial = st.ledger_initial;
  EXPECT_GT(initial, 0u) << "the held row starts full";
  for (int k = 0; k < 300; ++k) ASSERT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << err();
  st = stats(v);
  EXPECT_EQ(st.ledger_exact, 1u);
  EXPECT_GT(st.ledger_reservoir_in, 0u) << "liquid leaves the held row: the reservoir refills it";
  EXPECT_EQ(st.ledger_in_cloth + st.ledger_reservoir_out, initial + st.ledger_reservoir_in);
  EXPECT_DOUBLE_EQ(st.mass_from_reservoirs,
                   (double(st.ledger_reservoir_in) - double(st.ledger_reservoir_out)) * st.ledger_quantum);
  std::vector<float> sat(121);
  soak_cloth_state cs;
  soak_cloth_state_init(&cs);
  cs.capacity = 121, cs.saturations = sat.data();
  ASSERT_EQ(soak_solver_get_cloth(v, 0, &cs), SOAK_OK) << err();
  for (int i = 0; i < 11; ++i) EXPECT_NEAR(sat[10 * 11 + i], 1.0f, 1e-5f) << "the top row is held";
  EXPECT_GT(sat[9 * 11 + 5], 0.0f);
}

TEST_F(SolverTest, MaxParticlesBoundsClothNodes) {
  Expect e;
  soak_scene_desc d;
  soak_scene_desc_init(&d);
  d.max_particles = 99;
  soak_scene* s = nullptr;
  ASSERT_EQ(soak_scene_create(ctx_, &d, &s), SOAK_OK) << err();
  scenes_.push_back(s);
  soak_cloth_desc c;
  soak_cloth_desc_init(&c);
  c.u[0] = 1, c.v[1] = 1;
  c.grid_nu = c.grid_nv = 10;
  c.label = "sheet";
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << err();
  soak_solver* v = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(err(), "sheet: 100 nodes bring the scene to 100")) << err();
}

// As sqlite3_close returns SQLITE_BUSY: a context refuses to be destroyed
// while a scene or solver made with it lives, and stays usable.
TEST_F(SolverTest, AContextWithLiveScenesOrSolversRefusesToBeDestroyed) {
  soak_context_desc d;
  soak_context_desc_init(&d);
  soak_context* mine = nullptr;
  ASSERT_EQ(soak_context_create(&d, &mine), SOAK_OK);
  soak_scene_desc sd;
  soak_scene_desc_init(&sd);
  soak_scene* s = nullptr;
  ASSERT_EQ(soak_scene_create(mine, &sd, &s), SOAK_OK) << soak_context_last_error(mine);
  soak_cloth_desc c;
  soak_cloth_desc_init(&c);
  c.u[0] = 0.1f, c.v[1] = 0.1f;
  c.grid_nu = c.grid_nv = 3;
  ASSERT_EQ(soak_scene_add_cloth(s, &c), SOAK_OK) << soak_context_last_error(mine);
  soak_solver* v = nullptr;
  ASSERT_EQ(soak_solver_create(mine, s, &v), SOAK_OK) << soak_context_last_error(mine);

  EXPECT_EQ(soak_context_destroy(mine), SOAK_ERROR_BUSY);
  EXPECT_TRUE(contains(soak_context_last_error(mine), "1 scenes and 1 solvers of this context still live"))
      << soak_context_last_error(mine);
  EXPECT_STREQ(soak_status_name(SOAK_ERROR_BUSY), "SOAK_ERROR_BUSY");
  soak_scene_destroy(s);  // a solver does not need its scene
  EXPECT_EQ(soak_solver_step(v, nullptr), SOAK_OK) << soak_context_last_error(mine);
  EXPECT_EQ(soak_context_destroy(mine), SOAK_ERROR_BUSY);
  EXPECT_TRUE(contains(soak_context_last_error(mine), "0 scenes and 1 solvers")) << soak_context_last_error(mine);
  soak_solver_destroy(v);
  EXPECT_EQ(soak_context_destroy(mine), SOAK_OK);
}

// Getters take const handles; the stage count is a call, not an enum value.
TEST_F(SolverTest, GettersTakeConstHandlesAndTheStageCountIsAGetter) {
  const soak_solver* v = solver(tank());
  soak_solver_stats st = stats(const_cast<soak_solver*>(v));
  EXPECT_EQ(soak_solver_get_stats(v, &st), SOAK_OK) << err();
  uint32_t n = 0;
  EXPECT_EQ(soak_solver_cloth_count(v, &n), SOAK_OK);
  size_t bytes = 0;
  EXPECT_EQ(soak_solver_checkpoint_size(v, &bytes), SOAK_OK);
  EXPECT_GT(bytes, 0u);
  EXPECT_EQ(soak_stage_count(), 10u);
  EXPECT_LE(soak_stage_count(), uint32_t(SOAK_STAGE_SLOTS));
  EXPECT_STREQ(soak_stage_name(soak_stage_count() - 1), "porous");
  EXPECT_EQ(soak_stage_name(soak_stage_count()), nullptr);
}

// Within max_particles, a scene whose device memory (a lower bound from the
// counts) exceeds the device's is refused before sampling too.
TEST_F(SolverTest, ASceneBeyondTheDevicesMemoryIsRefusedBeforeSampling) {
  Expect e;
  soak_scene_desc d;
  soak_scene_desc_init(&d);
  d.max_particles = 4294967295u;
  soak_scene* s = nullptr;
  ASSERT_EQ(soak_scene_create(ctx_, &d, &s), SOAK_OK) << err();
  scenes_.push_back(s);
  soak_fluid_desc f = fluid();
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
  const float lo[3] = {0, 0, 0}, hi[3] = {16, 16, 15.6f};  // 1600 x 1600 x 1560 = 4e9 particles: > 1.6 TB
  block(s, lo, hi);
  soak_solver* v = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, s, &v), SOAK_ERROR_OUT_OF_DEVICE_MEMORY);
  EXPECT_TRUE(contains(err(), "the scene needs at least 1.56e+03 GiB of device memory (3993600000 fluid particles"))
      << err();
}

// Overlapping blocks are refused: their particles would coincide (1000 copies
// of one block made neighbour lists of 3e9 pairs and ate 4 GB).
TEST_F(SolverTest, OverlappingBlocksAreRefused) {
  Expect e;
  soak_scene* s = scene();
  soak_fluid_desc f = fluid();
  ASSERT_EQ(soak_scene_set_fluid(s, &f), SOAK_OK) << err();
  const float lo[3] = {0, 0, 0}, hi[3] = {0.05f, 0.05f, 0.05f}, lo2[3] = {0.04f, 0.04f, 0.04f},
              hi2[3] = {0.1f, 0.1f, 0.1f}, lo3[3] = {0.05f, 0, 0}, hi3[3] = {0.1f, 0.05f, 0.05f};
  block(s, lo, hi);
  block(s, lo3, hi3);  // touching a face is no overlap
  soak_fluid_block_desc b;
  soak_fluid_block_desc_init(&b);
  std::memcpy(b.min, lo2, sizeof b.min);
  std::memcpy(b.max, hi2, sizeof b.max);
  b.label = "third";
  EXPECT_EQ(soak_scene_add_fluid_block(s, &b), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "third: overlaps fluid block 0: two blocks would put particles on top of each other"))
      << err();
}

// Contact between separate cloths through the ABI: a free sheet dropped on
// one pinned on its edges rests on it with soak_scene_set_cloth_contact and
// falls through without; bad descs, one cloth, and a distance a node would
// slip through are refused by name; a checkpoint of a scene without contact
// is not one of the scene with it.
TEST_F(SolverTest, SeparateClothsCollideWithClothContact) {
  const float lo[3] = {-0.25f, -0.25f, 0}, U[3] = {0.5f, 0, 0}, V[3] = {0, 0.5f, 0};
  const float up[3] = {-0.1f, -0.1f, 0.05f}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  auto two = [&](bool contact, float distance = 0.04f) {
    soak_scene* s = scene(1e-3f, 0.4f);
    soak_cloth_desc a = pinned_sheet(SOAK_CLOTH_IMPLICIT, 1);  // 3 cm spacing: circumradius 2.1 cm
    for (int k = 0; k < 3; ++k) a.origin[k] = lo[k], a.u[k] = U[k], a.v[k] = V[k];
    a.grid_nu = a.grid_nv = 17;
    soak_cloth_desc b = sheet_11x11(up, u, v);  // 2 cm spacing, free
    b.integrator = SOAK_CLOTH_IMPLICIT, b.substeps = 1;
    b.pin_preset = SOAK_CLOTH_PIN_NONE;
    b.label = "cloths[1]";
    EXPECT_EQ(soak_scene_add_cloth(s, &a), SOAK_OK) << err();
    EXPECT_EQ(soak_scene_add_cloth(s, &b), SOAK_OK) << err();
    if (contact) {
      soak_cloth_contact_desc d;
      soak_cloth_contact_desc_init(&d);
      d.distance = distance;
      EXPECT_EQ(soak_scene_set_cloth_contact(s, &d), SOAK_OK) << err();
    }
    return s;
  };
  auto centre_gap = [&](soak_solver* sv) {
    std::vector<float> xa(3 * 289), xb(3 * 121);
    soak_cloth_state cs;
    soak_cloth_state_init(&cs);
    cs.capacity = 289, cs.positions = xa.data();
    EXPECT_EQ(soak_solver_get_cloth(sv, 0, &cs), SOAK_OK) << err();
    cs.capacity = 121, cs.positions = xb.data();
    EXPECT_EQ(soak_solver_get_cloth(sv, 1, &cs), SOAK_OK) << err();
    return double(xb[3 * 60 + 2]) - xa[3 * 144 + 2];
  };
  soak_solver* on = solver(two(true));
  soak_solver* off = solver(two(false));
  for (int i = 0; i < 400; ++i) {
    ASSERT_EQ(soak_solver_step(on, nullptr), SOAK_OK) << err();
    ASSERT_EQ(soak_solver_step(off, nullptr), SOAK_OK) << err();
  }
  EXPECT_NEAR(centre_gap(on), 0.04, 0.008) << "the upper sheet does not rest on the lower one";
  EXPECT_LT(centre_gap(off), -0.2) << "without contact the sheets pass through each other";

  size_t size = 0;
  ASSERT_EQ(soak_solver_checkpoint_size(off, &size), SOAK_OK);
  std::vector<uint8_t> blob(size);
  ASSERT_EQ(soak_solver_save_checkpoint(off, blob.data(), size), SOAK_OK);
  Expect e;
  EXPECT_EQ(soak_solver_load_checkpoint(on, blob.data(), size), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "made from a different scene")) << err();

  soak_scene* s = two(false);
  soak_cloth_contact_desc d;
  soak_cloth_contact_desc_init(&d);
  EXPECT_EQ(soak_scene_set_cloth_contact(s, &d), SOAK_ERROR_INVALID_ARGUMENT);  // the init's 0
  EXPECT_TRUE(contains(err(), "cloth_contact: distance must be > 0")) << err();
  d.distance = NAN;
  EXPECT_EQ(soak_scene_set_cloth_contact(s, &d), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_EQ(soak_scene_set_cloth_contact(s, nullptr), SOAK_ERROR_INVALID_ARGUMENT);
  d.distance = 0.04f, d.struct_size = 2;
  EXPECT_EQ(soak_scene_set_cloth_contact(s, &d), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "struct_size")) << err();
  soak_solver* none = nullptr;
  EXPECT_EQ(soak_solver_create(ctx_, two(true, 0.015f), &none), SOAK_ERROR_INVALID_ARGUMENT);
  EXPECT_TRUE(contains(err(), "cloth_contact: distance 0.015 m is below the 0.0221 m circumradius of cloths[0]")) << err();
  EXPECT_EQ(soak_solver_create(ctx_, two(true, 1.0f), &none), SOAK_ERROR_SCENE);  // a distance of 33 spacings
  EXPECT_TRUE(contains(err(), "cloth_contact: distance 1 m") && contains(err(), "each node would test about")) << err();
  soak_scene* one = scene(1e-3f, 0.4f);
  soak_cloth_desc c = sheet_11x11(up, u, v);
  ASSERT_EQ(soak_scene_add_cloth(one, &c), SOAK_OK) << err();
  d.struct_size = sizeof d;
  ASSERT_EQ(soak_scene_set_cloth_contact(one, &d), SOAK_OK) << err();
  EXPECT_EQ(soak_solver_create(ctx_, one, &none), SOAK_ERROR_SCENE);
  EXPECT_TRUE(contains(err(), "cloth_contact: contact between separate cloths needs two cloths or more")) << err();
}
