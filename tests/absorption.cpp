// Absorption of fluid into a porous cloth (stages/absorption.hpp): the
// weights' normalisation, the kernels against a double reference, the
// closed-form rate of a resting particle (and its dt independence), whole
// absorption through the compaction, the two target sides, momentum, and bad
// parameters refused by name.
#include "stages/absorption.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/translate.hpp"
#include "stages/boundary.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>

using namespace soak;

namespace {

class AbsorptionTest : public soak_test::SoakTest {};

constexpr float kR = 0.004f;  // fluid radius; h = 4r
constexpr double kPi = 3.14159265358979323846;

double cubic_w(double r, double h) {
  const double q = r / h, s = 8.0 / (kPi * h * h * h);
  if (q <= 0.5) return s * (6 * q * q * (q - 1) + 1);
  if (q <= 1.0) return s * 2 * (1 - q) * (1 - q) * (1 - q);
  return 0;
}
double cubic_dw(double r, double h) {  // dW/dr
  const double q = r / h, s = 8.0 / (kPi * h * h * h);
  if (q > 1.0) return 0;
  return q <= 0.5 ? s * (18 * q * q - 12 * q) / h : -6 * s * (1 - q) * (1 - q) / h;
}
double lap(double r, double h) { return r < h ? 45.0 / (kPi * std::pow(h, 6)) * (h - r) : 0.0; }

struct V3 {
  double x, y, z;
};
V3 sub(const Point& a, const Point& b) { return {double(a[0]) - b[0], double(a[1]) - b[1], double(a[2]) - b[2]}; }
double norm(const V3& v) { return std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z); }

// Fluid block above a horizontal porous cloth of side `side` at z = 0.2
// (pinned on all edges, 5 kg/m^2: above the coupling's stable ratio).
SceneSpec wet_scene(const Vec3f& lo, const Vec3f& hi, float gravity, float k_a, uint32_t nodes = 21,
                    float side = 0.1f, float r = kR) {
  SceneSpec s;
  s.has_fluid = true;
  s.gravity = {0, 0, gravity};
  s.dt = 1e-3f;
  s.fluid.radius = r;
  BlockSpec b;
  b.min = lo, b.max = hi;
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  ClothSpec c;
  c.integrator = 1;
  c.origin = {-side / 2, -side / 2, 0.2f};
  c.u = {side, 0, 0};
  c.v = {0, side, 0};
  c.nu = c.nv = nodes;
  c.areal_density = 5.0f;
  c.k_stretch = 1000, c.k_shear = 100, c.k_bend = 1;
  c.pin_preset = 4;  // all edges
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.thickness = 0.002f;
  c.porous.k_d = 0, c.porous.drift_speed = 0;  // absorption alone
  c.porous.k_a = k_a;
  s.cloths.push_back(c);
  return s;
}

// The fluid's masses by id (a removed particle is absent).
std::map<uint32_t, double> masses_by_id(const Dfsph& f) {
  std::map<uint32_t, double> out;
  const std::vector<uint32_t> id = f.ids();
  const std::vector<float> m = f.masses();
  for (size_t i = 0; i < id.size(); ++i) out[id[i]] = m[i];
  return out;
}

}  // namespace

// k_a is "the fraction per second at zero saturation" only if the weights of
// a particle one fluid spacing (2r) over a flat sheet sum to 1: the plane
// integrals of the norm, checked against the sum over a sampled sheet.
TEST_F(AbsorptionTest, TheWeightsOfAParticleOverAFlatSheetSumToOne) {
  for (float r : {kR, 0.0025f}) {  // two sizes: the norm is a ratio of plane integrals, whatever the spacing
    const double h = 4 * r, c = absorption_norm(h, 2 * r);
    const float o[3] = {-0.05f, -0.05f, 0}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0};
    const ClothMesh mesh = make_grid_mesh(o, u, v, 21, 21);
    const std::vector<PorousSample> ps = sample_porous(mesh, kPorousSpacing * r);
    std::vector<Point> x;
    for (const PorousSample& s : ps) {
      Point p{0, 0, 0};
      for (int k = 0; k < 3; ++k)
        for (int a = 0; a < 3; ++a) p[a] += s.weight[k] * mesh.vertices[s.corner[k]][a];
      x.push_back(p);
    }
    for (double height : {2.0, 1.5, 2.5}) {
      double sum = 0;
      const Point probe{0.0013f, -0.0021f, float(height * r)};
      for (const Point& p : x) {
        if (norm(sub(probe, p)) >= h) continue;
        double ws = 0;
        for (const Point& q : x) ws += cubic_w(norm(sub(p, q)), h);
        sum += lap(norm(sub(probe, p)), h) / ws / c;
      }
      std::printf("r = %.1f mm: sum of omega at %.1f r over the sheet: %.4f (plane integrals %.4f)\n", 1e3 * r, height,
                  sum, absorption_norm(h, height * r) / c);
      if (height == 2.0) {  // measured 0.9994 (4 mm), 1.0147 (2.5 mm): the sampled lattice
        EXPECT_NEAR(sum, 1.0, 0.045);
      }
    }
  }
}

// One step of a block resting over a dry sheet in zero gravity: each
// particle's loss and each node's gain against a double reference built from
// the state the kernels saw; the ledger closes exactly.
TEST_F(AbsorptionTest, MatchesTheDoubleReference) {
  const float ka = 10.0f;
  SceneSpec s = wet_scene({-0.016f, -0.016f, 0.2f + 2.2f * kR}, {0.016f, 0.016f, 0.2f + 2.2f * kR + 0.016f}, 0, ka);
  Pipeline p(ctx(), s);
  ASSERT_TRUE(p.plan().has(StageId::Absorption));
  const std::map<uint32_t, double> before = masses_by_id(*p.fluid());
  p.step();
  const Dfsph& f = *p.fluid();
  const std::vector<uint32_t> id = f.ids();
  const std::vector<Point> xf = f.positions();
  ASSERT_EQ(id.size(), before.size()) << "no particle is absorbed whole in one step";
  const ClothPorous& por = *p.porous();
  const size_t np = por.count();
  std::vector<cl_float4> xp4 = por.positions().to_vector(np);
  std::vector<Point> xp(np);
  for (size_t k = 0; k < np; ++k) xp[k] = {xp4[k].s[0], xp4[k].s[1], xp4[k].s[2]};
  const std::vector<float> psi = const_cast<ClothPorous&>(por).psi();
  const double h = 4 * kR, rho0 = s.fluid.rest_density, kp = s.cloths[0].porous.k_p;
  const double c = absorption_norm(h, 2 * kR), smax = s.cloths[0].porous.s_max, dt = 1e-3;
  // flow directions: -k_p sum_i V_i gradW(x_k - x_i) (no gravity, no walls)
  std::vector<V3> flow(np, V3{0, 0, 0});
  for (size_t k = 0; k < np; ++k) {
    V3 a{0, 0, 0};
    for (size_t i = 0; i < xf.size(); ++i) {
      const V3 d = sub(xp[k], xf[i]);
      const double r = norm(d);
      if (r >= h || r == 0) continue;
      const double g = -kp * before.at(id[i]) / rho0 * cubic_dw(r, h) / r;
      a.x += g * d.x, a.y += g * d.y, a.z += g * d.z;
    }
    const double l = norm(a) + 1e-6;
    flow[k] = {a.x / l, a.y / l, a.z / l};
  }
  std::vector<double> gain(np, 0.0);
  double worst = 0, total_take = 0;
  for (size_t i = 0; i < xf.size(); ++i) {
    std::vector<std::pair<size_t, double>> terms;
    double a = 0;
    for (size_t k = 0; k < np; ++k) {
      const V3 d = sub(xf[i], xp[k]);
      const double r = norm(d), fl = norm(flow[k]);
      if (r >= h || psi[k] <= 0) continue;
      const double cs = (r > 0 && fl > 0) ? (d.x * flow[k].x + d.y * flow[k].y + d.z * flow[k].z) / (r * fl) : 0;
      const double t = psi[k] / rho0 * lap(r, h) / c * std::max(0.0, smax + (smax - 1) * cs);
      if (t > 0) terms.push_back({k, t}), a += t;
    }
    const double m0 = before.at(id[i]);
    const double take = a > 0 ? m0 * -std::expm1(-ka * dt * a) : 0;
    for (auto [k, t] : terms) gain[k] += take * t / a;
    const double got = m0 - f.masses()[i];
    worst = std::max(worst, std::fabs(got - take) / m0);
    total_take += take;
  }
  std::printf("worst particle loss error %.3g of its mass; %.4g kg absorbed\n", worst, total_take);
  EXPECT_GT(total_take, 0.001 * s.fluid.rest_density * std::pow(2 * kR, 3) * xf.size());
  EXPECT_LT(worst, 3e-5);
  // the nodes: barycentric parts of each porous particle's gain
  const std::vector<PorousSample>& smp = por.samples();
  std::vector<double> node(p.cloth(0).nodes(), 0.0);
  for (size_t k = 0; k < np; ++k)
    for (int j = 0; j < 3; ++j) node[smp[k].corner[j]] += smp[k].weight[j] * gain[k];
  const std::vector<float> got = p.cloth(0).liquid_mass();
  double top = 0, err = 0;
  for (size_t n = 0; n < node.size(); ++n) top = std::max(top, node[n]), err = std::max(err, std::fabs(got[n] - node[n]));
  // each node's part of a particle's gain is floored to the quantum (corner 2 takes the rest): up to 2 quanta
  // per particle the node shares
  const std::vector<uint32_t>& off = por.map_offsets();
  uint32_t most = 0;
  for (size_t n = 0; n + 1 < off.size(); ++n) most = std::max(most, off[n + 1] - off[n]);
  const double q = p.cloth(0).quantum();
  std::printf("worst node gain error %.3g of the largest gain %.4g kg (%.1f quanta; %u particles per node at most)\n",
              err / top, top, err / q, most);
  EXPECT_GT(top, 0);
  EXPECT_LT(err, 3e-5 * top + 2.0 * most * q);
  EXPECT_TRUE(p.ledger().report().exact);
}

namespace {

// A single particle 2.2 r over a thick (large capacity, so s stays ~0)
// sheet, zero gravity: its mass until time `until`, sampled every `every` s.
std::vector<double> resting_particle(Context& ctx, float dt, double until, double every, double* a0 = nullptr,
                                     uint64_t* removed = nullptr, float r = kR) {
  SceneSpec s = wet_scene({-r, -r, 0.2f + 2.2f * r - r}, {r, r, 0.2f + 2.2f * r + r}, 0, 10.0f, 21, 0.1f, r);
  s.dt = dt;
  s.cloths[0].porous.thickness = 0.5f;  // 300 kg/m^2: the particle fills ~1% of what it touches
  Pipeline p(ctx, s);
  EXPECT_EQ(p.fluid()->count(), 1u);
  std::vector<double> m{p.fluid()->total_mass()};
  const double m0 = m[0];
  double next = every;
  while (p.time() < until - 0.5 * dt) {
    p.step();
    if (a0 && p.totals().steps == 1) *a0 = -std::log(p.fluid()->total_mass() / m0) / (10.0 * dt);
    if (p.time() >= next - 0.25 * dt) m.push_back(p.fluid()->count() ? p.fluid()->total_mass() : 0.0), next += every;
  }
  if (removed) *removed = p.totals().absorbed;
  EXPECT_TRUE(p.ledger().report().exact);
  return m;
}

}  // namespace

// The limiter-free phase of a particle resting on dry cloth: m(t) = m0
// exp(-k_a a t), a the particle's weight sum times its target (1: the side
// the fluid comes from, the paper's), within 2 %; dt and dt/2 agree within 1 %.
TEST_F(AbsorptionTest, ARestingParticleLosesMassAtTheRateKaPredictsWhateverTheStep) {
  for (float r : {kR, 0.0025f}) {  // two sizes
    double a0 = 0;
    const std::vector<double> m = resting_particle(ctx(), 1e-3f, 0.1, 0.02, &a0, nullptr, r);
    const std::vector<double> half = resting_particle(ctx(), 5e-4f, 0.1, 0.02, nullptr, nullptr, r);
    ASSERT_EQ(m.size(), half.size());
    // a0 against the continuum: the plane integrals at the particle's 2.2 r over those at 2 r
    const double h = 4.0 * r, plane = absorption_norm(h, 2.2 * r) / absorption_norm(h, 2.0 * r);
    std::printf("r = %.1f mm: a0 = %.4f (plane integrals %.4f, %+.2f %%)\n", 1e3 * r, a0, plane,
                100 * (a0 / plane - 1));
    EXPECT_NEAR(a0, plane, 0.08 * plane);  // measured -1.2 % (4 mm), -2.7 % (2.5 mm): the sampled lattice
    double worst = 0, worst_dt = 0;
    for (size_t k = 1; k < m.size(); ++k) {
      const double t = 0.02 * k, expect = m[0] * std::exp(-10.0 * a0 * t);
      if (m[k] < 0.3 * m[0]) break;  // near m_min it goes whole
      worst = std::max(worst, std::fabs(m[k] / expect - 1));
      worst_dt = std::max(worst_dt, std::fabs(half[k] / m[k] - 1));
      std::printf("t = %.2f s: m/m0 = %.5f (closed form %.5f), dt/2 %.5f\n", t, m[k] / m[0], expect / m[0],
                  half[k] / m[0]);
    }
    EXPECT_LT(worst, 0.02);
    EXPECT_LT(worst_dt, 0.01);
  }
}

// Below m_min the particle goes whole, through the registry's compaction;
// the cloth then holds all of it, to the quantum.
TEST_F(AbsorptionTest, AParticleBelowTheMinimumMassIsAbsorbedWhole) {
  uint64_t removed = 0;
  const std::vector<double> m = resting_particle(ctx(), 1e-3f, 0.6, 0.1, nullptr, &removed);
  EXPECT_EQ(removed, 1u);
  EXPECT_EQ(m.back(), 0.0);
}

namespace {

// The largest porous-particle saturation (eq. 3) under a single particle
// resting 2.2 r over a thin sheet in zero gravity, after `t` s: the flow at
// every porous particle points straight away from the particle, so every
// pair has cos(theta) = -1.
double under_one_particle(Context& ctx, uint32_t side, double t) {
  SceneSpec s = wet_scene({-kR, -kR, 0.2f + 2.2f * kR - kR}, {kR, kR, 0.2f + 2.2f * kR + kR}, 0, 10.0f);
  s.cloths[0].porous.thickness = 0.0002f;  // 0.12 kg/m^2: a few % of the particle fills what it touches
  s.cloths[0].porous.absorb_side = side;
  Pipeline p(ctx, s);
  while (p.time() < t) p.step();
  EXPECT_TRUE(p.ledger().report().exact);
  EXPECT_EQ(p.fluid()->count(), 1u);
  const std::vector<float> sp = p.absorption()->saturations();
  return *std::max_element(sp.begin(), sp.end());
}

}  // namespace

// The target's side (eq. 7; docs/porous.md): on the paper's reading a
// particle the flow points away from fills the cloth only to 1 ("it cannot
// pass through"); on the inflow reading to 2 s_max - 1 = 1.36.
TEST_F(AbsorptionTest, TheTargetIsOneAgainstTheFlowOnThePapersSideAndBeyondOnTheInflowSide) {
  const double literal = under_one_particle(ctx(), 0, 0.3);
  const double inflow = under_one_particle(ctx(), 1, 0.3);
  std::printf("largest porous saturation under one particle after 0.3 s: %.5f (literal), %.5f (inflow)\n", literal,
              inflow);
  EXPECT_GT(literal, 0.99);
  EXPECT_LE(literal, 1.0 + 1e-4);
  EXPECT_GT(inflow, 1.3);
  EXPECT_LE(inflow, 1.36 + 1e-4);
}

// The pore-flow direction (eqs. 5-6): under a pool resting on a horizontal
// sheet, away from the fluid (down through the cloth) at every porous
// particle that has fluid near; beside and below it gravity alone, down too.
TEST_F(AbsorptionTest, ThePoreFlowPointsAwayFromThePoolThroughTheCloth) {
  SceneSpec s = wet_scene({-0.016f, -0.016f, 0.2f + 2.2f * kR}, {0.016f, 0.016f, 0.2f + 2.2f * kR + 0.016f}, -9.81f,
                          10.0f);
  Pipeline p(ctx(), s);
  for (int k = 0; k < 5; ++k) p.step();
  const std::vector<Point> v = p.absorption()->flow_directions();
  std::vector<cl_float4> x4 = p.porous()->positions().to_vector(v.size());
  double worst = 1;
  size_t under = 0;
  for (size_t k = 0; k < v.size(); ++k) {
    if (std::fabs(x4[k].s[0]) > 0.012f || std::fabs(x4[k].s[1]) > 0.012f) continue;  // well under the pool
    const double len = std::sqrt(double(v[k][0]) * v[k][0] + double(v[k][1]) * v[k][1] + double(v[k][2]) * v[k][2]);
    worst = std::min(worst, -v[k][2] / len);
    ++under;
  }
  std::printf("%zu porous particles under the pool: flow . (-z) >= %.4f\n", under, worst);
  EXPECT_GT(under, 20u);
  EXPECT_GT(worst, 0.9985);  // measured 0.9995
}

// Momentum through absorption: water thrown at a free cloth in zero gravity;
// each absorption pass moves momentum from the fluid into the nodes with the
// liquid (perfectly inelastic): the total changes only by float32 rounding,
// well below the 1e-5 of what a pass moves.  Two sizes.
TEST_F(AbsorptionTest, AbsorbedLiquidCarriesItsMomentumIntoTheCloth) {
  for (float r : {kR, 0.0025f}) {
    const float w = 4 * r, z = 0.2f + 3 * r;
    SceneSpec s = wet_scene({-w, -w, z}, {w, w, z + w}, 0, 10.0f, 21, 0.1f, r);
    s.blocks[0].velocity = {0.1f, 0.05f, -0.4f};
    s.cloths[0].pin_preset = 0;  // free
    Pipeline p(ctx(), s);
    // the masses exact, from the ledger's whole quanta: the float masses' own
    // rounding (~3e-8 of a particle's momentum) is larger than what is measured
    const double q = p.fluid()->quantum();
    const std::vector<float> dry = p.cloth(0).solid_mass().to_vector(p.cloth(0).nodes());
    auto momentum = [&](V3& fluid, V3& cloth) {
      const std::vector<cl_uint> qf = p.fluid()->quanta_by_id();
      const std::vector<Point> vf = p.fluid()->velocities();
      fluid = {0, 0, 0};
      for (size_t i = 0; i < qf.size(); ++i) {
        const double m = double(qf[i]) * q;
        fluid.x += m * vf[i][0], fluid.y += m * vf[i][1], fluid.z += m * vf[i][2];
      }
      const std::vector<cl_uint> qc = p.cloth(0).liquid_quanta().to_vector(p.cloth(0).nodes());
      const std::vector<Point> vc = p.cloth(0).velocities();
      cloth = {0, 0, 0};
      for (size_t i = 0; i < qc.size(); ++i) {
        const double m = double(dry[i]) + double(qc[i]) * q;
        cloth.x += m * vc[i][0], cloth.y += m * vc[i][1], cloth.z += m * vc[i][2];
      }
    };
    double worst = 0, worst_total = 0, moved_sum = 0;
    int passes = 0;
    for (int k = 0; k < 40; ++k) {
      p.step();
      V3 f0, c0, f1, c1;
      momentum(f0, c0);
      const AbsorptionStepStats st = p.absorption_stage()->step(float(p.fluid()->dt()));
      momentum(f1, c1);
      if (st.quanta == 0) continue;
      const V3 moved{f0.x - f1.x, f0.y - f1.y, f0.z - f1.z};
      const V3 change{f1.x + c1.x - f0.x - c0.x, f1.y + c1.y - f0.y - c0.y, f1.z + c1.z - f0.z - c0.z};
      worst = std::max(worst, norm(change) / norm(moved));
      const V3 total{f0.x + c0.x, f0.y + c0.y, f0.z + c0.z};
      worst_total = std::max(worst_total, norm(change) / norm(total));
      moved_sum += norm(moved);
      ++passes;
    }
    std::printf("r = %.1f mm: %d absorption passes moved %.3g kg m/s in all; worst change of the total %.3g of what "
                "a pass moved, %.3g of the total\n",
                1e3 * r, passes, moved_sum, worst, worst_total);
    EXPECT_GT(passes, 10);
    // what is left is the rounding of the absorbing nodes' new velocities
    // (v + dv: half an ulp of v): measured 2.95e-6 (4 mm) and 2.6e-6 (2.5 mm)
    // of what a pass moved, ~3e-9 of the total
    EXPECT_LT(worst, 1e-5);
    EXPECT_LT(worst_total, 3e-8);
    p.step();  // the extra passes moved liquid between owners: the books still close
    EXPECT_TRUE(p.ledger().report().exact);
  }
}

// Wet weight, absorbed: a ribbon of two 11-node chains (5 cm apart, 5 cm
// rows, top row pinned, springs only along the columns and the rungs) hangs
// still; a layer of water one particle thick resting against it is absorbed
// in the first steps and diffused evenly (eta_d = 0).  Its columns stretch by
// the static solution, sum over the 10 levels of the weight below / (2 k),
// dry and wet, and since every node's mass grows by the same factor
// 1 + M_liquid / M_dry (about 2: the felt's areal density is the layer's),
// the stretch grows by it.  The 11-node chain of the issue has no triangles
// to sample porous particles on; the ribbon is two of them joined by rungs.
// Two sizes: r = 4 and 3 mm (the layer, and so the felt, 8 and 6 kg/m^2).
TEST_F(AbsorptionTest, ARibbonSagsByItsAbsorbedWeight) {
  const int rows = 11;
  const double k = 100, g = 9.81;
  for (float r : {kR, 0.003f}) {
    auto ribbon = [&](bool wet) {
      SceneSpec s;
      s.gravity = {0, 0, -float(g)};
      s.dt = 2e-3f;
      s.fluid.radius = r;
      ClothSpec c;
      c.integrator = 0;
      c.origin = {0, -0.025f, 0.1f};
      c.u = {0, 0.05f, 0};
      c.v = {0, 0, 0.5f};
      c.nu = 2, c.nv = rows;
      c.areal_density = 7.5f * r / kR;  // about the layer's 2 r rho0
      c.k_stretch = float(k), c.k_shear = 0, c.k_bend = 0;  // columns and rungs: linear under a vertical load
      c.air_damping = 4.0f;  // e^-24 of the motion is left after 6 s
      c.substeps = 10;
      c.pin_preset = 3;  // the top row
      c.label = "cloths[0]";
      c.porous.on = true;
      c.porous.thickness = 0.01f, c.porous.pore_fraction = 0.9f;  // 9 kg/m^2 of room
      c.porous.k_d = 0.02f, c.porous.drift_speed = 0;  // spreads over the ribbon within a second
      c.porous.k_a = 1e4f;  // taken whole in the first steps, before it can run down
      s.cloths.push_back(c);
      if (wet) {
        s.has_fluid = true;
        BlockSpec b;
        b.min = {1.3f * r, -0.024f, 0.1f + r};  // one layer at x = 2.3 r, beyond the seeding gap of 2.2 r
        b.max = {3.3f * r, 0.024f, 0.6f - r};
        b.label = "fluid.blocks[0]";
        s.blocks.push_back(b);
      }
      return s;
    };
    // node (row j from the bottom, column c) is 2 j + c
    auto static_stretch = [&](const std::vector<double>& m) {
      double sum = 0, below = 0;
      for (int j = 0; j < rows - 1; ++j) below += g * (m[2 * j] + m[2 * j + 1]), sum += below;
      return sum / (2 * k);
    };
    double stretch[2] = {0, 0}, expect[2] = {0, 0}, dry_mass = 0, liquid_mass = 0, worst_even = 0;
    for (int wet = 0; wet < 2; ++wet) {
      Pipeline p(ctx(), ribbon(wet));
      const std::vector<float> dry = p.cloth(0).solid_mass().to_vector(p.cloth(0).nodes());
      while (p.time() < 6.0) p.step();
      const std::vector<Point> x = p.cloth(0).positions();
      stretch[wet] = 0.5 * ((0.1 - x[0][2]) + (0.1 - x[1][2]));  // the bottom row's mean
      const std::vector<float> liquid = p.cloth(0).liquid_mass();
      std::vector<double> m(dry.size());
      for (size_t i = 0; i < dry.size(); ++i) m[i] = double(dry[i]) + liquid[i];
      expect[wet] = static_stretch(m);
      if (!wet) continue;
      ASSERT_EQ(p.fluid()->count(), 0u) << "every particle absorbed";
      EXPECT_TRUE(p.ledger().report().exact);
      for (size_t i = 0; i < dry.size(); ++i) dry_mass += dry[i], liquid_mass += liquid[i];
      for (size_t i = 0; i < dry.size(); ++i)
        worst_even = std::max(worst_even, std::fabs(liquid[i] / dry[i] / (liquid_mass / dry_mass) - 1));
    }
    const double factor = 1 + liquid_mass / dry_mass;
    std::printf("r = %.0f mm ribbon: dry %.4f kg, absorbed %.4f kg (liquid / dry even within %.2g); stretch dry %.3f "
                "mm (static %+.3f %%), wet %.3f mm (static %+.3f %%): x %.5f against x %.5f (%+.4f %%)\n",
                1e3 * r, dry_mass, liquid_mass, worst_even, 1e3 * stretch[0], 100 * (stretch[0] / expect[0] - 1),
                1e3 * stretch[1], 100 * (stretch[1] / expect[1] - 1), stretch[1] / stretch[0], factor,
                100 * (stretch[1] / stretch[0] / factor - 1));
    EXPECT_GT(liquid_mass, 0.9 * dry_mass);
    EXPECT_LT(worst_even, 1e-3);
    // measured on pocl: static within 1e-5 dry and wet, the factor within 4.0e-5 (4 mm) and 2.6e-5 (3 mm)
    for (int wet = 0; wet < 2; ++wet) EXPECT_NEAR(stretch[wet], expect[wet], 5e-5 * expect[wet]);
    EXPECT_NEAR(stretch[1] / stretch[0], factor, 1.2e-4 * factor);
  }
}

namespace {

// A column (8 x 8 x 12 at r = 5 mm, 2.2 r from the walls of a closed box)
// whose particles have masses `frac` x m0, settled for 0.6 s: the column's
// height above its lowest particle centre (twice the mean height), the mean
// density of the particles more than h below its top, and the largest speed
// at the end.
struct Column {
  double top = 0, density = 0, vmax = 0, volume = 0;
};
Column settle(Context& ctx, const std::vector<float>& frac) {
  const float r = 0.005f, h = 4 * r, dx = 2 * r, gap = 2.2f * r;
  const int nxy = 8, nz = 12;
  const float L = 2 * gap + (nxy - 1) * dx, top = gap + (nz - 1) * dx;
  float lo[3] = {0, 0, 0}, hi[3] = {L, L, 2 * top}, dlo[3] = {-h, -h, -h}, dhi[3] = {L + h, L + h, 2 * top + h};
  NeighborSearch ns(ctx, make_grid(dlo, dhi, h));
  Boundary b(ctx, ns, 1000.0f);
  b.set_points(sample_box(lo, hi, r));
  DfsphParams p;
  p.dt = 1e-3f;
  p.xsph = 0.1f;
  p.has_container = true;
  std::copy(lo, lo + 3, p.container_min);
  std::copy(hi, hi + 3, p.container_max);
  Dfsph f(ctx, ns, &b, p);
  std::vector<Point> x;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < nxy; ++j)
      for (int i = 0; i < nxy; ++i) x.push_back({gap + i * dx, gap + j * dx, gap + k * dx});
  const float m0 = 1000.0f * dx * dx * dx;
  std::vector<float> m(x.size());
  for (size_t i = 0; i < x.size(); ++i) m[i] = frac[i % frac.size()] * m0;
  f.set_particles(x, {}, m);
  for (int s = 0; s < 600; ++s) f.step();
  Column c;
  std::vector<Point> xs = f.positions();
  std::vector<float> rho = f.densities();
  std::vector<float> mm = f.masses();
  std::vector<double> z;
  for (const Point& q : xs) z.push_back(q[2]);
  // a uniform column from its lowest centre z_b has mean height z_b + H / 2
  double mean = 0;
  for (double q : z) mean += q / double(z.size());
  const double zb = *std::min_element(z.begin(), z.end());
  c.top = 2 * (mean - zb);
  double rs = 0;
  size_t nr = 0;
  for (size_t i = 0; i < xs.size(); ++i)
    if (xs[i][2] < zb + c.top - h) rs += rho[i], ++nr;
  c.density = rs / double(nr);
  for (const Point& v : f.velocities()) c.vmax = std::max(c.vmax, std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]));
  for (float q : mm) c.volume += q / 1000.0;
  return c;
}

}  // namespace

// h stays fixed when a particle loses mass (docs/porous.md): its volume
// m/rho0 shrinks and the density solve packs the fluid closer, so a column of
// particles lightened as absorption leaves them (0.25-1 m0) settles stable,
// at rest density, to the height its volume gives.
TEST_F(AbsorptionTest, LighterParticlesPackCloserAndTheColumnKeepsItsVolume) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.25f, 1.0f);
  std::vector<float> mixed(97);
  for (float& f : mixed) f = u(rng);
  const Column full = settle(ctx(), {1.0f}), light = settle(ctx(), mixed);
  const double ratio = light.top / full.top, expect = light.volume / full.volume;
  std::printf("full: height %.4f m, interior density %.1f, vmax %.3f m/s; lightened (volume x %.3f): height %.4f m "
              "(x %.3f), density %.1f, vmax %.3f\n",
              full.top, full.density, full.vmax, expect, light.top, ratio, light.density, light.vmax);
  // mixed masses read a little low in the summation density (measured -1.4 %), so the column stands that much
  // taller; the height follows the volume within 3.1 % beyond that (a column that did not pack closer would stand
  // at x 1)
  EXPECT_NEAR(light.density, 1000.0, 45.0);
  EXPECT_NEAR(ratio, expect * 1000.0 / light.density, 0.09 * expect);
  EXPECT_LT(light.vmax, 3 * std::max(full.vmax, 0.02));
}

namespace {

// A falling-head permeameter: a square tube of inner side 2a, its floor a
// porous cloth pinned everywhere (1 mm thick, Darcy's rate with permeability
// K), water H0 deep in it; what passes falls out of the domain below.
SceneSpec falling_head(float a, float r, float h0, float k) {
  SceneSpec s;
  s.has_fluid = true;
  s.gravity = {0, 0, -9.81f};
  s.dt = 1e-3f;
  s.cfl = 0.4f;
  s.fluid.radius = r;
  const float z = 0.1f, wall = 0.012f, top = z + h0 + 0.03f;
  BlockSpec b;
  b.min = {-a, -a, z}, b.max = {a, a, z + h0};
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  const Vec3f lo[4] = {{a, -a - wall, z + 0.5f * r}, {-a - wall, -a - wall, z + 0.5f * r}, {-a, a, z + 0.5f * r},
                       {-a, -a - wall, z + 0.5f * r}};
  const Vec3f hi[4] = {{a + wall, a + wall, top}, {-a, a + wall, top}, {a, a + wall, top}, {a, -a, top}};  // from just above the cloth: nothing in the outflow cone
  for (int w = 0; w < 4; ++w) {
    BoundarySpec bs;
    bs.shape = Shape::Box;
    bs.min = lo[w], bs.max = hi[w];
    bs.label = "boundaries[" + std::to_string(w) + "]";
    s.boundaries.push_back(bs);
  }
  ClothSpec c;
  c.integrator = 1;
  const float side = 2 * a + 2 * wall;
  c.origin = {-a - wall, -a - wall, z};
  c.u = {side, 0, 0};
  c.v = {0, side, 0};
  c.nu = c.nv = uint32_t(std::lround(side / (2 * r))) + 1;
  c.areal_density = 0.2f;
  c.pin_box = true;
  c.pin_box_min = {-1, -1, -1}, c.pin_box_max = {1, 1, 1};
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.thickness = 1e-3f;
  c.porous.k_d = 0, c.porous.drift_speed = 0;
  c.porous.emission = true;
  c.porous.permeability = k;
  s.cloths.push_back(c);
  s.domain_min = {-a - 0.03f, -a - 0.03f, z - 0.03f};
  s.domain_max = {a + 0.03f, a + 0.03f, top + 0.02f};
  return s;
}

}  // namespace

// Darcy's rate (docs/porous.md "Darcy"): the column above the cloth drains as
// H + L ~ exp(-t / tau), tau = mu L / (K rho g) (the falling-head
// permeameter), at two tube sizes and resolutions.
TEST_F(AbsorptionTest, DarcysRateDrainsAFallingHeadColumnWithItsTimeConstant) {
  const float k = 1e-10f, L = 1e-3f, mu = 1e-3f;
  const double tau = double(mu) * L / (double(k) * 1000.0 * 9.81);
  for (auto [a, r] : {std::pair<float, float>{0.02f, 0.0025f}, {0.025f, 0.002f}}) {
    const SceneSpec s = falling_head(a, r, 0.1f, k);
    Pipeline p(ctx(), s);
    const double area = 4.0 * double(a) * a, z = 0.1;
    std::vector<double> t, y;
    double t_now = 0;
    for (int step = 0; t_now < 0.6; ++step) {
      const StepReport rep = p.step();
      t_now = rep.time;
      double m = 0;
      const std::vector<Point> x = p.fluid()->positions();
      const std::vector<float> ms = p.fluid()->masses();
      for (size_t i = 0; i < x.size(); ++i)
        if (x[i][2] > z) m += ms[i];
      const double hh = m / (1000.0 * area);
      t.push_back(t_now), y.push_back(std::log(hh + L));
      ASSERT_TRUE(p.ledger().report().exact);
    }
    // least squares of ln(H + L) against t over [0.1 s, end]
    double st = 0, sy = 0, stt = 0, sty = 0, nn = 0;
    for (size_t i = 0; i < t.size(); ++i)
      if (t[i] >= 0.1) st += t[i], sy += y[i], stt += t[i] * t[i], sty += t[i] * y[i], nn += 1;
    const double slope = (nn * sty - st * sy) / (nn * stt - st * st);
    std::printf("a %.3f m, r %.1f mm: tau %.4f s fitted, %.4f s Darcy (%+.2f %%)\n", a, 1e3 * r, -1.0 / slope, tau,
                100.0 * (-1.0 / slope / tau - 1.0));
    EXPECT_NEAR(-1.0 / slope, tau, 0.05 * tau);
  }
}

// Darcy's rate: a run resumed from a checkpoint (with the debt of whole
// particles, section ABSD) continues bitwise; a cloth the fluid is not
// coupled to, or one without a porous description, is refused by name.
TEST_F(AbsorptionTest, DarcysRateResumesBitwiseAndNeedsTheCoupledPorousCloth) {
  const SceneSpec s = falling_head(0.015f, 0.0025f, 0.04f, 1e-10f);
  Pipeline a(ctx(), s);
  for (int k = 0; k < 120; ++k) a.step();
  const std::vector<uint8_t> blob = a.save();
  for (int k = 0; k < 40; ++k) a.step();
  Pipeline b(ctx(), s);
  b.load(blob.data(), blob.size());
  for (int k = 0; k < 40; ++k) b.step();
  ASSERT_GT(a.totals().absorbed_quanta, 0u);
  EXPECT_EQ(a.totals().absorbed_quanta, b.totals().absorbed_quanta);
  EXPECT_EQ(a.cloth(0).liquid_quanta().to_vector(a.cloth(0).nodes()),
            b.cloth(0).liquid_quanta().to_vector(b.cloth(0).nodes()));
  const std::vector<Point> xa = a.fluid()->positions(), xb = b.fluid()->positions();
  ASSERT_EQ(xa.size(), xb.size());
  EXPECT_EQ(std::memcmp(xa.data(), xb.data(), xa.size() * sizeof(Point)), 0);
  EXPECT_TRUE(b.ledger().report().exact);
  for (int variant = 0; variant < 2; ++variant) {
    SceneSpec bad = s;
    if (variant == 0) bad.cloths[0].porous.on = false, bad.cloths[0].porous.emission = false;
    if (variant == 1) bad.has_fluid = false, bad.blocks.clear(), bad.cloths[0].porous.emission = false;
    try {
      Pipeline p(ctx(), bad);
      ADD_FAILURE() << "variant " << variant << " was built";
    } catch (const Error& e) {
      EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
      EXPECT_NE(std::string(e.what()).find("cloths[0].porous.darcy"), std::string::npos) << e.what();
    }
  }
}

// Darcy's flux per porous particle (absorption_darcy) against a double
// reference from the same step's inputs: the face normal from the nodes, the
// coupling's force on the particle, its rest area, the fluid on each side
// (no walls: f = 1 where fluid lies on gravity's side).
TEST_F(AbsorptionTest, DarcysFluxMatchesTheDoubleReference) {
  // the first layer 2.2 r over the sheet, within h of it (a small pool: the oclgrind run)
  SceneSpec s = wet_scene({-0.02f, -0.02f, 0.2048f}, {0.02f, 0.02f, 0.2208f}, -9.81f, 10.0f);
  const double k = 1e-10, mu = 1e-3, L = 0.002;
  s.cloths[0].porous.permeability = float(k);
  s.cloths[0].porous.s_max = 1.5f;
  s.cloths[0].porous.emission = true;
  s.blocks[0].velocity = {0, 0, -0.3f};
  // under oclgrind (small inputs) a 9 x 9 sheet and 3 steps: the kernel's paths, gravity's flux alone
  const bool small = soak_test::small_inputs();
  if (small) s.cloths[0].nu = s.cloths[0].nv = 9, s.blocks[0].min = {-0.012f, -0.012f, 0.2048f},
             s.blocks[0].max = {0.012f, 0.012f, 0.2128f};
  Pipeline p(ctx(), s);
  for (int step = 0; step < (small ? 3 : 14); ++step) p.step();
  const double h = p.fluid()->support(), rho0 = 1000.0;
  const std::vector<Point> nodes = p.cloth(0).positions(), x = p.fluid()->positions();
  const std::vector<float> m = p.fluid()->masses();
  const std::vector<cl_float4> xp = p.porous()->positions().to_vector(p.porous()->count());
  const std::vector<Point> force = p.coupling()->particle_forces();
  const std::vector<float>& area = p.porous()->rest_areas();
  const std::vector<float> u = p.absorption()->darcy_speeds();
  double worst = 0, largest = 0;
  size_t flowing = 0, edge = 0;
  for (size_t q = 0; q < xp.size(); ++q) {
    const PorousSample& ps = p.porous()->samples()[q];
    const Point xq{xp[q].s[0], xp[q].s[1], xp[q].s[2]};
    const V3 e1 = sub(nodes[ps.corner[1]], nodes[ps.corner[0]]), e2 = sub(nodes[ps.corner[2]], nodes[ps.corner[0]]);
    V3 n{e1.y * e2.z - e1.z * e2.y, e1.z * e2.x - e1.x * e2.z, e1.x * e2.y - e1.y * e2.x};
    const double nl = norm(n);
    n = {n.x / nl, n.y / nl, n.z / nl};
    double w_plus = 0, w_minus = 0;
    for (size_t i = 0; i < x.size(); ++i) {
      const V3 d = sub(x[i], xq);
      const double w = cubic_w(norm(d), h) * m[i];
      if (w <= 0) continue;
      (d.x * n.x + d.y * n.y + d.z * n.z >= 0 ? w_plus : w_minus) += w;
    }
    const double gn = -9.81 * n.z, fn = force[q][0] * n.x + force[q][1] * n.y + force[q][2] * n.z;
    // fluid only in the kernel's outer 1/16 (W < 1e-3 W(0)): the step's lists, built at its start, may
    // not hold a particle that moved in during it (<= 1 mm at these speeds), and f jumps from 0 to 1
    const double wg = gn < 0 ? w_plus : w_minus, edge_w = 1e-3 * cubic_w(0, h) * m[0];
    if ((wg > 0 && wg < edge_w) || (w_plus > 0 && w_plus < edge_w) || (w_minus > 0 && w_minus < edge_w)) {
      ++edge;
      continue;
    }
    const double f = wg > 0 ? 1 : 0;
    const double ur = k / mu * (-fn / area[q] / L - f * rho0 * gn);
    const double ref = (ur > 0 ? w_plus : w_minus) > 0 ? ur : 0.0;
    worst = std::max(worst, std::fabs(ref - u[q]));
    largest = std::max(largest, std::fabs(ref));
    flowing += ref != 0;
  }
  std::printf("Darcy's flux of %zu porous particles (%zu flowing, %zu with fluid only at the kernel's edge not "
              "compared): largest %.4g m/s, worst difference %.3g m/s\n", xp.size(), flowing, edge, largest, worst);
  ASSERT_GT(flowing, small ? 5u : 20u);
  if (!small) {
    ASSERT_GT(largest, 2 * k / mu * rho0 * 9.81) << "the pool does not press on the cloth yet";
  }
  EXPECT_LT(edge, small ? xp.size() / 4 : xp.size() / 10);  // most are compared
  EXPECT_LE(worst, 1e-4 * largest);
}
