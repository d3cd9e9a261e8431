// Lifecycle stage: nozzle discs (count, spacing, ids, velocity) and outflow
// compaction (exactly the particles that left, the rest untouched and in id
// order, their mass booked exactly).
#include "stages/lifecycle.hpp"

#include "core/error.hpp"
#include "fixture.hpp"

#include <cmath>
#include <cstdio>
#include <string>

using namespace soak;

namespace {

class LifecycleTest : public soak_test::SoakTest {};

struct Rig {
  NeighborSearch ns;
  Dfsph fluid;
  Rig(Context& ctx, const float lo[3], const float hi[3], float r, DfsphParams p)
      : ns(ctx, make_grid(lo, hi, 4 * r)), fluid(ctx, ns, nullptr, p) {}
};

DfsphParams free_flight(float dt) {
  DfsphParams p;
  p.dt = dt;
  p.gravity[2] = 0;
  p.outflow = true;
  p.divergence_solve = false;
  return p;
}

}  // namespace

TEST_F(LifecycleTest, OutflowRemovesExactlyTheParticlesThatLeft) {
  // particles 3h apart never interact: each flies ballistically, so the
  // survivors' positions are known by id after any compaction
  const float r = 0.005f, h = 4 * r, lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
  DfsphParams p = free_flight(0.01f);
  p.gravity[2] = -9.81f;
  Rig rig(ctx(), lo, hi, r, p);
  std::vector<Point> x, v;
  for (int k = 0; k < 8; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) {
        x.push_back({0.2f + 3 * h * i, 0.2f + 3 * h * j, 0.2f + 3 * h * k});
        v.push_back({0.4f * (i - 3.5f), 0.3f * (j - 3.5f), 0.2f * (k - 3.5f)});
      }
  // distinct masses: an isolated particle's density is its own m W(0), so a
  // density left behind by the compaction shows as another particle's
  std::vector<float> m(x.size());
  for (size_t i = 0; i < m.size(); ++i) m[i] = 0.001f * (1.0f + float(i) / 1024.0f);
  rig.fluid.set_particles(x, v, m);
  Lifecycle life(ctx(), rig.fluid, {}, r, 0.001f, lo, hi);
  double gone_mass = 0;
  uint32_t gone = 0;
  double t = 0;
  const float w0 = 8.0f / (float(M_PI) * h * h * h);
  int checked = 0;
  for (int s = 0; s < 40; ++s) {
    DfsphStepStats st = rig.fluid.step();
    t += st.dt;
    if (!st.leaving_domain) continue;
    const uint32_t now_gone = life.remove_outside(gone_mass);
    gone += now_gone;
    if (!now_gone) continue;
    // right after a compaction every survivor still carries its own density
    std::vector<float> rho = rig.fluid.densities(), mass = rig.fluid.masses();
    for (size_t k = 0; k < rho.size(); ++k) ASSERT_NEAR(rho[k], mass[k] * w0, 1e-5f * rho[k]) << "step " << s;
    ++checked;
  }
  EXPECT_GT(checked, 3);
  // the host's ballistic twin, with the same float steps
  std::vector<uint32_t> expect_ids;
  for (size_t i = 0; i < x.size(); ++i) {
    float px[3] = {x[i][0], x[i][1], x[i][2]}, pv[3] = {v[i][0], v[i][1], v[i][2]};
    bool out = false;
    for (int s = 0; s < 40 && !out; ++s) {
      pv[2] += 0.01f * -9.81f;
      for (int a = 0; a < 3; ++a) px[a] += 0.01f * pv[a];
      for (int a = 0; a < 3; ++a) out = out || px[a] < lo[a] || px[a] > hi[a];
    }
    if (!out) expect_ids.push_back(uint32_t(i));
  }
  ASSERT_GT(gone, 50u);
  ASSERT_GT(expect_ids.size(), 10u);
  EXPECT_EQ(rig.fluid.ids(), expect_ids);
  EXPECT_EQ(gone, x.size() - expect_ids.size());
  double removed_mass = 0;
  for (size_t i = 0, k = 0; i < x.size(); ++i) {
    if (k < expect_ids.size() && expect_ids[k] == i) {
      ++k;
      continue;
    }
    removed_mass += m[i];
  }
  EXPECT_NEAR(gone_mass, removed_mass, 1e-12 * removed_mass);
  std::vector<float> mass = rig.fluid.masses();
  for (size_t k = 0; k < expect_ids.size(); ++k) EXPECT_EQ(mass[k], m[expect_ids[k]]) << "particle " << expect_ids[k];
  std::vector<Point> now = rig.fluid.positions();
  for (size_t k = 0; k < expect_ids.size(); ++k) {
    const size_t i = expect_ids[k];
    const double tt = 0.4;
    for (int a = 0; a < 3; ++a) {
      double analytic = x[i][a] + v[i][a] * tt + (a == 2 ? -9.81 * 0.01 * 0.01 * 40 * 41 / 2 : 0.0);
      ASSERT_NEAR(now[k][a], analytic, 1e-4) << "particle " << i;
    }
  }
}

TEST_F(LifecycleTest, NozzleEmitsDiscsEvery2rOfJet) {
  const float r = 0.005f, lo[3] = {-0.2f, -0.2f, -0.2f}, hi[3] = {0.5f, 0.2f, 0.2f};
  Rig rig(ctx(), lo, hi, r, free_flight(0.001f));
  EmitterSpec e;
  e.position = {0, 0, 0};
  e.direction = {1, 0, 0};
  e.radius = 0.021f;  // particle centres within 0.016 m of the axis, on a 1 cm lattice
  e.speed = 2.0f;
  e.start = 0;
  e.end = 0.05f;
  e.label = "nozzle";
  const std::vector<Point> disc = Lifecycle::disc(e, r);
  EXPECT_EQ(disc.size(), 9u);  // (0,0), 4 at 1 cm, 4 at 1.41 cm; 2 cm is beyond 0.016 m
  for (const Point& p : disc) EXPECT_NEAR(p[0], 0.0f, 1e-7f);
  const uint64_t cap = Lifecycle::max_emitted({e}, r, 0.001);
  rig.fluid.set_particles({}, {}, {}, size_t(cap));
  Lifecycle life(ctx(), rig.fluid, {e}, r, 0.001f, lo, hi);
  rig.fluid.raise_speed(e.speed);  // as the pipeline does for an active nozzle
  double t = 0;
  uint32_t total = 0;
  for (int s = 0; s < 60; ++s) {
    const double dt = rig.fluid.count() ? rig.fluid.step().dt : rig.fluid.step_size();
    total += life.emit(t, dt);
    t += dt;
  }
  // 2 m/s x 1 ms = 2 mm a step: a disc every 5 steps, the first at once, none
  // from 50 ms on: 10 cm of jet, 10 discs of 2r
  EXPECT_EQ(total, 10u * 9u);
  EXPECT_LE(total, cap);
  std::vector<Point> x = rig.fluid.positions(), v = rig.fluid.velocities();
  std::vector<uint32_t> id = rig.fluid.ids();
  ASSERT_EQ(x.size(), total);
  for (uint32_t i = 0; i < total; ++i) EXPECT_EQ(id[i], i);
  for (const Point& u : v) EXPECT_NEAR(u[0], 2.0f, 0.05f);
  // disc centres (every 9th particle) 2r apart along the jet
  for (uint32_t d = 1; d < 10; ++d) EXPECT_NEAR(x[9 * (d - 1)][0] - x[9 * d][0], 2 * r, 2e-4) << "disc " << d;
  soak_test::ExpectErrors errs;
  Rig small(ctx(), lo, hi, r, free_flight(0.001f));
  small.fluid.set_particles({}, {}, {}, 10);
  Lifecycle full(ctx(), small.fluid, {e}, r, 0.001f, lo, hi);
  full.emit(0, 0.001);
  try {
    for (int s = 0; s < 10; ++s) full.emit(0.001 * s, 0.001);
    FAIL() << "capacity was not enforced";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("nozzle: the fluid's capacity of 10"), std::string::npos) << err.what();
  }
}

// A nozzle's disc is counted before it is made (an upper bound, within 1.5x
// of the lattice beyond a few particles), and a radius past 1e5 particle
// diameters is refused instead of overflowing the lattice index.
TEST_F(LifecycleTest, DiscsAreCountedBeforeTheyAreMadeAndHugeOnesRefused) {
  const float r = 0.005f;
  EmitterSpec e;
  e.direction = {0, 0, 1};
  e.label = "nozzle";
  for (float radius : {0.005f, 0.021f, 0.1f, 0.5f}) {
    e.radius = radius;
    const double n = double(Lifecycle::disc(e, r).size()), bound = Lifecycle::disc_count(e, r);
    EXPECT_GE(bound, n) << radius;
    if (n > 50) {
      EXPECT_LE(bound, 1.5 * n) << radius;
    }
    std::printf("nozzle radius %g: disc of %.0f, counted %.0f\n", radius, n, bound);
  }
  e.radius = 1e9f;
  try {
    Lifecycle::disc(e, r);
    ADD_FAILURE() << "a 1e9 m nozzle was made";
  } catch (const Error& x) {
    EXPECT_EQ(x.status(), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(x.what()).find("nozzle: the nozzle radius"), std::string::npos) << x.what();
  }
}
