// Two-way fluid-cloth coupling through the porous particles: the exchange
// against a double reference, momentum closure, a hammock's support, and no
// leak for jets.
#include "stages/coupling.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"
#include "sph_reference.hpp"
#include "spring_reference.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

using namespace soak;

namespace {

class CouplingTest : public soak_test::SoakTest {};

// Areal density of the jet test's sheet: two thirds of one fluid layer at
// r = 3 mm (rho0 2r = 6 kg/m^2), the stable side of the force exchange
// (docs/benchmarks.md, coupling stability).
constexpr float kSheetDensity = 4.0f;

// A fluid scene (r = 4 mm unless changed, CFL 0.4) with one block of water.
SceneSpec water_scene(const Vec3f& lo, const Vec3f& hi, const Vec3f& velocity = {0, 0, 0}) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 1e-3f;
  s.cfl = 0.4f;
  s.fluid.radius = 0.004f;
  BlockSpec b;
  b.min = lo, b.max = hi, b.velocity = velocity;
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  return s;
}

// A horizontal square grid cloth of side 2 half centred on (0, 0, z).
ClothSpec square_cloth(float half, float z, uint32_t nodes, float areal_density, uint32_t integrator,
                       uint32_t pin_preset) {
  ClothSpec c;
  c.integrator = integrator;
  c.origin = {-half, -half, z};
  c.u = {2 * half, 0, 0};
  c.v = {0, 2 * half, 0};
  c.nu = c.nv = nodes;
  c.areal_density = areal_density;
  c.pin_preset = pin_preset;
  c.label = "cloths[0]";
  return c;
}

// Water resting in a square sheet pinned on all four edges.
SceneSpec hammock(float areal_density, uint32_t integrator) {
  SceneSpec s = water_scene({-0.06f, -0.06f, 0.215f}, {0.06f, 0.06f, 0.27f});
  s.fluid.xsph = 0.1f;
  ClothSpec c = square_cloth(0.15f, 0.2f, 31, areal_density, integrator, 4);  // pinned on all edges
  c.k_stretch = 1000, c.k_shear = 100, c.k_bend = 1;
  c.air_damping = 0.5f;
  s.cloths.push_back(c);
  return s;
}

// A 0.1 m sheet of 11 x 11 nodes at z = 0.02 with its porous particles at
// `spacing`, and an empty fluid of r = 5 mm (dt 1 ms) over it in a 0.2 m grid:
// the exchange's parts are tested on it (particles set by the test).
struct SheetUnderWater {
  static constexpr float r = 0.005f;
  NeighborSearch ns;
  Dfsph fluid;
  ClothMesh mesh;
  Cloth cloth;
  ClothPorous porous;
  static Grid grid() {
    const float lo[3] = {-0.05f, -0.05f, -0.05f}, hi[3] = {0.15f, 0.15f, 0.15f};
    return make_grid(lo, hi, 4 * r);
  }
  static DfsphParams params() {
    DfsphParams dp;
    dp.dt = 1e-3f;
    return dp;
  }
  static ClothMesh sheet() {
    const float o[3] = {0, 0, 0.02f}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0};
    return make_grid_mesh(o, u, v, 11, 11);
  }
  SheetUnderWater(Context& ctx, const ClothParams& cp, const std::vector<uint32_t>& pins, float spacing)
      : ns(ctx, grid()),
        fluid(ctx, ns, nullptr, params()),
        mesh(sheet()),
        cloth(ctx, mesh, cp, pins),
        porous(ctx, ns, mesh, spacing, 1000.0f) {}
};

}  // namespace

// The vertical force the pins exert on the cloth (Cloth::pin_force: minus
// everything else on the pinned nodes, their springs, the fluid, gravity).
double pin_support_z(const Pipeline& p) { return p.cloth(0).pin_force()[2]; }


// One step at stage level: the force of the fluid on every porous particle
// (pressure of both solves + friction) against a double-precision sum over
// the pairs, the node forces against the barycentric map of the reference,
// and the friction's reaction against the fluid's own momentum change.
TEST_F(CouplingTest, ExchangeMatchesADoubleReferenceBothWays) {
  const float r = SheetUnderWater::r, h = 4 * r;
  ClothParams cp;
  cp.areal_density = 5.0f;
  SheetUnderWater w(ctx(), cp, {}, r);
  NeighborSearch& ns = w.ns;
  Dfsph& fluid = w.fluid;
  Cloth& cloth = w.cloth;
  ClothPorous& porous = w.porous;
  std::vector<Point> x, vel;
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) {
        x.push_back({0.015f + 2 * r * i, 0.015f + 2 * r * j, 0.02f + 2.2f * r + 2 * r * k});
        vel.push_back({0.1f * (j - 4) / 4, 0.05f, -0.5f});  // falling, and sliding: pressure and friction
      }
  fluid.set_particles(x, vel, {});
  porous.interpolate(cloth.x(), cloth.v());
  CouplingParams p;
  p.friction = 1e-3f;
  Coupling c(ctx(), ns, fluid, cloth, porous, r, p);
  porous.sort();
  DfsphStepStats st = fluid.begin();
  const size_t n = fluid.count(), np = porous.count();
  Dfsph::State s = fluid.state();
  const std::vector<cl_float4> v0 = s.v.to_vector(n);
  // the particles' velocities friction sees (after the divergence solve moved them)
  const std::vector<cl_float4> vp = porous.velocities_sorted().to_vector(porous.count());
  c.begin();
  const std::vector<cl_float4> v1 = s.v.to_vector(n);
  fluid.pressure(st);
  c.exchange();
  const double dt = fluid.dt();
  const std::vector<cl_float4> xs = s.x.to_vector(n);
  const std::vector<float> m = s.m.to_vector(n), rho = s.rho.to_vector(n), kd = s.kappa_sum_div.to_vector(n),
                           kn = s.kappa_sum_den.to_vector(n);
  const PointSet& ps = ns.set(porous.set());
  const std::vector<cl_float4> xp = ps.sorted_pos.to_vector(np);
  const std::vector<float> psi = porous.psi_sorted().to_vector(np);
  const std::vector<cl_uint> perm = ps.perm.to_vector(np);
  auto v4 = [](const cl_float4& q) { return soak_test::Vec(q.s[0], q.s[1], q.s[2]); };
  std::vector<soak_test::Vec> ref(np, soak_test::Vec::Zero());
  soak_test::Vec fluid_friction = soak_test::Vec::Zero();  // sum_i m_i a_i(friction), double reference
  double fmax = 0;
  size_t pairs = 0;
  for (size_t k = 0; k < np; ++k) {
    soak_test::Vec f = soak_test::Vec::Zero();
    for (size_t i = 0; i < n; ++i) {
      const soak_test::Vec d = v4(xs[i]) - v4(xp[k]);
      if (d.norm() >= h) continue;
      ++pairs;
      const soak_test::Vec g = soak_test::grad_w(d, h);
      f += psi[k] * m[i] * (double(kd[i]) + kn[i]) / rho[i] * g;
      const soak_test::Vec a = 10.0 * p.friction * psi[k] / rho[i] * (v4(v0[i]) - v4(vp[k])).dot(d) /
                               (d.squaredNorm() + 0.01 * h * h) * g;
      f -= m[i] * a;
      fluid_friction += m[i] * a;
    }
    ref[perm[k]] = f;
    fmax = std::max(fmax, f.norm());
  }
  ASSERT_GT(pairs, 1000u);
  ASSERT_GT(fmax, 1e-3);
  const std::vector<Point> dev = c.particle_forces();
  double worst = 0;
  soak_test::Vec total_dev = soak_test::Vec::Zero(), total_ref = soak_test::Vec::Zero();
  for (size_t q = 0; q < np; ++q) {
    worst = std::max(worst, (soak_test::vec(dev[q]) - ref[q]).norm());
    total_dev += soak_test::vec(dev[q]);
    total_ref += ref[q];
  }
  EXPECT_LT(worst, 1e-4 * fmax) << "largest particle force " << fmax << " N";
  EXPECT_LT((total_dev - total_ref).norm(), 1e-4 * total_ref.norm());
  // nodes: the barycentric map of the reference
  std::vector<soak_test::Vec> node_ref(cloth.nodes(), soak_test::Vec::Zero());
  for (size_t q = 0; q < np; ++q)
    for (int a = 0; a < 3; ++a) node_ref[porous.samples()[q].corner[a]] += double(porous.samples()[q].weight[a]) * ref[q];
  const std::vector<Point> fn = cloth.external_forces();
  soak_test::Vec node_total = soak_test::Vec::Zero();
  for (size_t i = 0; i < fn.size(); ++i) {
    EXPECT_LT((soak_test::vec(fn[i]) - node_ref[i]).norm(), 1e-4 * fmax) << "node " << i;
    node_total += soak_test::vec(fn[i]);
  }
  EXPECT_LT((node_total - total_ref).norm(), 1e-4 * total_ref.norm());
  // the fluid's momentum change from friction, measured on the device, is minus what the cloth got
  soak_test::Vec dp_fluid = soak_test::Vec::Zero();
  for (size_t i = 0; i < n; ++i) dp_fluid += m[i] * (v4(v1[i]) - v4(v0[i])) / dt;
  ASSERT_GT(fluid_friction.norm(), 1e-4);
  EXPECT_LT((dp_fluid - fluid_friction).norm(), 1e-3 * fluid_friction.norm());
}

// Water thrown down onto a free cloth in open space, no other body: each
// step the total momentum of water and cloth changes by gravity alone, so
// whatever one got from the other, the other lost.
// The strong coupling's parts against their definitions, on a small light
// sheet under falling water: each porous particle's mobility is
// sum_c w_c W_c / m_c (W_c its node's weight sum over its particles); the
// sorted velocities from the nodes equal those interpolate + sort give; a
// trial step ends with the velocities a real step under the same force
// does, bitwise, and leaves the cloth as it was; a step of the whole strong
// exchange runs (also under oclgrind).
TEST_F(CouplingTest, StrongCouplingsPartsMatchTheirDefinitions) {
  const float r = SheetUnderWater::r;
  ClothParams cp;
  cp.areal_density = 0.1f;
  cp.integrator = ClothIntegrator::Xpbd;
  SheetUnderWater w(ctx(), cp, {0, 10}, 1.5f * r);
  NeighborSearch& ns = w.ns;
  Dfsph& fluid = w.fluid;
  Cloth& cloth = w.cloth;
  ClothPorous& porous = w.porous;
  std::vector<Point> x, vel;
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 6; ++j)
      for (int i = 0; i < 6; ++i) {
        x.push_back({0.025f + 2 * r * i, 0.025f + 2 * r * j, 0.02f + 2.2f * r + 2 * r * k});
        vel.push_back({0, 0, -0.5f});
      }
  fluid.set_particles(x, vel, {});
  porous.interpolate(cloth.x(), cloth.v());
  CouplingParams p;
  p.strong = true;
  p.friction = 1e-3f;  // its force is read by the trials before the first begin() computes it
  Coupling c(ctx(), ns, fluid, cloth, porous, r, p);
  cloth.velocity_buffer().fill(cl_float4{{0.01f, -0.02f, 0.03f, 0.0f}}, cloth.nodes());  // a sheet moving
  porous.interpolate(cloth.x(), cloth.v());
  porous.sort();
  const size_t np = porous.count(), nodes = cloth.nodes();
  {
    // sorted velocities from the nodes, as interpolate + sort (before the solve moves them)
    const std::vector<cl_float4> vs = porous.velocities_sorted().to_vector(np);
    porous.velocities_sorted_from(cloth.v());
    const std::vector<cl_float4> vs2 = porous.velocities_sorted().to_vector(np);
    for (size_t k = 0; k < np; ++k)
      for (int a = 0; a < 3; ++a) ASSERT_EQ(vs[k].s[a], vs2[k].s[a]);
  }
  DfsphStepStats st = fluid.begin();  // the lists' callback computes the mobilities
  c.begin();                          // friction
  // mobility against its definition
  std::vector<double> W(nodes, 0.0);
  for (const PorousSample& q : porous.samples())
    for (int k = 0; k < 3; ++k) W[q.corner[k]] += q.weight[k];
  const std::vector<float> m = cloth.masses();
  const std::vector<cl_uint> perm = ns.set(porous.set()).perm.to_vector(np);
  const std::vector<cl_float> inv = c.porous_inverse_masses().to_vector(np);
  double worst = 0;
  for (size_t k = 0; k < np; ++k) {
    const PorousSample& q = porous.samples()[perm[k]];
    double want = 0;
    for (int a = 0; a < 3; ++a)
      if (!cloth.pinned()[q.corner[a]]) want += q.weight[a] * W[q.corner[a]] / m[q.corner[a]];
    worst = std::max(worst, std::fabs(inv[k] - want) / want);
  }
  EXPECT_LT(worst, 1e-6) << "mobility";
  // the solve with the trial steps inside, the exchange, then a trial against a real step
  fluid.pressure(st);
  EXPECT_TRUE(st.density_converged);
  c.exchange();
  EXPECT_GE(c.take_trials(), 2u);
  const std::vector<Point> x0 = cloth.positions(), v0 = cloth.velocities();
  Buffer<cl_float4> vt(ctx(), nodes, "test.trial_v");
  cloth.trial_velocity(float(fluid.dt()), cloth.external_force(), vt);
  EXPECT_EQ(cloth.positions(), x0) << "a trial leaves the cloth as it was";
  EXPECT_EQ(cloth.velocities(), v0);
  const std::vector<cl_float4> trial = vt.to_vector(nodes);
  cloth.step(float(fluid.dt()));
  const std::vector<Point> stepped = cloth.velocities();
  double moved = 0;
  for (size_t i = 0; i < nodes; ++i)
    for (int a = 0; a < 3; ++a) {
      ASSERT_EQ(trial[i].s[a], stepped[i][a]) << "node " << i;
      moved = std::max(moved, std::fabs(double(stepped[i][a]) - v0[i][a]));
    }
  EXPECT_GT(moved, 0.0) << "the water pushed the sheet";
}

TEST_F(CouplingTest, MomentumIsExchangedEqualAndOppositeEveryStep) {
  // a 5 kg/m^2 explicit sheet (the weak exchange), and a 0.2 kg/m^2 implicit one with dashpots (the strong
  // coupling and its trial steps)
  struct Sheet { float density; uint32_t integrator; float c; };
  for (const Sheet& sh : {Sheet{5.0f, 0, 0.0f}, Sheet{0.2f, 2, 5.0f}}) {
  SceneSpec s = water_scene({-0.04f, -0.04f, 0.0095f}, {0.04f, 0.04f, 0.04f}, {0.2f, 0, -1.0f});
  s.fluid.xsph = 0;  // XSPH moves momentum between unequal densities
  ClothSpec cs = square_cloth(0.1f, 0, 21, sh.density, sh.integrator, 0);  // free
  cs.spring_damping = sh.c;
  if (sh.integrator == 2) cs.substeps = 1;
  s.cloths.push_back(cs);
  Pipeline p(ctx(), s);
  auto momentum = [&] {
    soak_test::Vec P = soak_test::Vec::Zero();
    std::vector<Point> v = p.fluid()->velocities();
    std::vector<float> m = p.fluid()->masses();
    for (size_t i = 0; i < v.size(); ++i) P += double(m[i]) * soak_test::vec(v[i]);
    std::vector<Point> vc = p.cloth(0).velocities();
    std::vector<float> mc = p.cloth(0).masses();
    for (size_t i = 0; i < vc.size(); ++i) P += double(mc[i]) * soak_test::vec(vc[i]);
    return P;
  };
  double mass = p.fluid()->total_mass();
  for (float q : p.cloth(0).masses()) mass += q;
  const soak_test::Vec g(0, 0, -9.81f);
  soak_test::Vec P0 = momentum();
  double exchanged = 0, worst = 0;
  for (int k = 0; k < 40; ++k) {
    StepReport r = p.step();
    ASSERT_EQ(r.crossed, 0u) << "step " << k;
    ASSERT_EQ(r.removed, 0u);
    const soak_test::Vec P1 = momentum();
    soak_test::Vec F = soak_test::Vec::Zero();
    for (const Point& f : p.cloth(0).external_forces()) F += soak_test::vec(f);
    const double J = F.norm() * r.fluid.dt;  // what the water gave the cloth this step
    const double residual = (P1 - P0 - mass * g * r.fluid.dt).norm();
    if (J > 0) worst = std::max(worst, residual / J);
    exchanged += J;
    // measured: at most 1.22e-5 of the exchange (pocl); 3x that (the light sheet's steps exchange less:
    // 8.5e-5 of theirs, within the 1e-7 N s floor)
    EXPECT_LT(residual, 4e-5 * J + 1e-7) << "step " << k << ": exchanged " << J << " N s";
    P0 = P1;
  }
  // the heavy sheet stops the water (about its momentum, 0.5 kg m/s); the light one is carried along and
  // takes less (measured 0.074 and 0.0072 N s)
  EXPECT_GT(exchanged, sh.density > 1.0f ? 0.01 : 0.003);
  std::printf("%.1f kg/m^2 (%s): momentum exchanged %.4f N s over 40 steps, worst step residual / exchange %.2e\n",
              double(sh.density), p.totals().strong_coupling ? "strong" : "weak", exchanged, worst);
  }
}

// Water resting in a hammock pinned on all four edges: once it settles the
// pins carry the weight of the cloth and the water (measured from the
// springs at the pinned nodes, explicit integrator).
TEST_F(CouplingTest, HammockPinsCarryClothAndWater) {
  // 0.5 kg of water in a flat layer on a 0.3 m sheet of 4 kg/m^2 (half a
  // fluid layer's 8 kg/m^2: the stable side of the force exchange)
  SceneSpec s = hammock(4.0f, 0);
  s.blocks[0].min = {-0.09f, -0.09f, 0.2f + 2.2f * 0.004f};  // resting on the sheet, well inside its edges
  s.blocks[0].max = {0.09f, 0.09f, 0.2f + 2.2f * 0.004f + 0.02f};
  s.cloths[0].k_stretch = 300, s.cloths[0].k_shear = 30;  // a deep bowl: the water stays in
  s.cloths[0].air_damping = 10.0f;   // settles within the run; the equilibrium is the same
  s.cloths[0].spring_damping = 0.5f;
  Pipeline p(ctx(), s);
  double mc = 0;
  for (float q : p.cloth(0).masses()) mc += q;
  const double weight = (mc + p.fluid()->total_mass()) * 9.81;
  double sum = 0, t_sum = 0;
  uint64_t crossed = 0;
  const double t_end = 1.4;
  while (p.time() < t_end) {
    StepReport r = p.step();
    crossed += r.crossed;
    if (p.time() > t_end - 0.2) sum += pin_support_z(p) * r.fluid.dt, t_sum += r.fluid.dt;
  }
  const double support = sum / t_sum;
  std::printf("hammock: weight %.4f N (cloth %.4f kg, water %.4f kg), pins carry %.4f N (%.2f %%) over the last 0.2 s; "
              "%llu no-leak corrections\n",
              weight, mc, p.fluid()->total_mass(), support, 100 * (support / weight - 1), (unsigned long long)crossed);
  // measured: -0.32 % (all), -0.55 % (the water's share) at 1.4 s on pocl, the pins' dashpots counted
  // (at 1 s the bowl still sagged a little, which its dashpots carried: +0.82 / +1.42 %)
  EXPECT_NEAR(support / weight, 1.0, 0.015);
  // and the water's part alone: what the pins carry beyond the cloth's weight
  const double water = p.fluid()->total_mass() * 9.81;
  EXPECT_NEAR((support - mc * 9.81) / water, 1.0, 0.026);
  EXPECT_EQ(p.totals().removed, 0u);  // no water spilled
}

// The light cloth the weak exchange shakes apart within 0.1 s
// (CouplingTest.LightCloth...: 0.2 kg/m^2 under 5.5 cm of water, 1/40 of a
// fluid layer at r = 4 mm) holds under the strong coupling, which auto picks
// for it: no failure, no warning, and no node faster than the water falls.
TEST_F(CouplingTest, TheLightClothHoldsUnderTheStrongCoupling) {
  Pipeline p(ctx(), hammock(0.2f, 1));
  EXPECT_TRUE(soak_test::shared_log().warnings.empty()) << "auto couples a light cloth strongly: nothing to warn";
  double cloth_max = 0, fluid_max = 0;
  uint64_t crossed = 0;
  while (p.time() < 0.3) {
    const StepReport r = p.step();
    cloth_max = std::max(cloth_max, r.cloth_max_speed);
    fluid_max = std::max(fluid_max, r.fluid.max_speed);
    crossed += r.crossed;
  }
  std::printf("0.2 kg/m^2 hammock, strong, 0.3 s: fastest node %.3f m/s, fastest water %.3f m/s, %llu no-leak "
              "corrections, %.2f density iterations a step\n",
              cloth_max, fluid_max, (unsigned long long)crossed,
              double(p.totals().density_iterations_sum) / double(p.totals().steps));
  // measured 1.69 against 1.87 m/s on pocl (weak: beyond 60 m/s within 0.1 s, then the step failed)
  EXPECT_LT(cloth_max, 2 * fluid_max);
  EXPECT_EQ(p.totals().strong_coupling, 1u);
  EXPECT_GE(p.totals().coupling_trials, 2 * p.totals().steps) << "a trial cloth step in each solve at least";
  EXPECT_TRUE(p.ledger().report().exact);
}

// Runs p to t_end and time-averages over its last `window` s what a settled
// cloth is judged by: the pins' vertical force, the node positions and the
// fluid's forces on the nodes (dt-weighted), and the fastest node there.
struct SettledCloth {
  double cloth_mass = 0, pins = 0, fastest_node = 0;
  std::vector<Eigen::Vector3d> x, f;
};
SettledCloth run_and_average(Pipeline& p, double t_end, double window) {
  const Cloth& cloth = p.cloth(0);
  const size_t n = cloth.nodes();
  SettledCloth out;
  for (float q : cloth.masses()) out.cloth_mass += q;
  out.x.assign(n, Eigen::Vector3d::Zero()), out.f.assign(n, Eigen::Vector3d::Zero());
  double tsum = 0;
  while (p.time() < t_end) {
    const StepReport rep = p.step();
    if (p.time() <= t_end - window) continue;
    const double dt = rep.fluid.dt;
    out.pins += cloth.pin_force()[2] * dt, tsum += dt;
    out.fastest_node = std::max(out.fastest_node, rep.cloth_max_speed);
    const std::vector<Point> x = cloth.positions(), fe = cloth.external_forces();
    for (size_t i = 0; i < n; ++i)
      out.x[i] += dt * Eigen::Vector3d(x[i][0], x[i][1], x[i][2]), out.f[i] += dt * Eigen::Vector3d(fe[i][0], fe[i][1], fe[i][2]);
  }
  out.pins /= tsum;
  for (size_t i = 0; i < n; ++i) out.x[i] /= tsum, out.f[i] /= tsum;
  return out;
}

// A shirt-weight hammock catching water (issue 11): 0.2 kg/m^2 (1/40 of a
// fluid layer at r = 4 mm, strongly coupled) of soft fabric (k = 100 N/m: it
// sags 4 cm, a bowl that keeps the water; a taut k = 1000 sheet throws a
// dropped load off over its edges, docs/benchmarks.md), with spring dashpots.
// 0.15 kg of water dropped 1 cm.  Settled, the pins carry cloth + water, and
// the sheet's mean shape is the static solution of its own spring network
// under the mean load it carries (the fluid's node forces + gravity, solved
// in double, tests/spring_reference.hpp).
struct HammockRun {
  double pins = 0, sag = 0, fastest_node = 0;  // pins / weight, sag / static sag, m/s over the window
  size_t off = 0;
  bool exact = false;
};
HammockRun light_hammock(Context& ctx, uint32_t integrator, uint32_t iterations, uint32_t substeps) {
  const float r = 0.004f;
  SceneSpec s = water_scene({-0.04f, -0.04f, 0.01f}, {0.04f, 0.04f, 0.04f});
  s.fluid.xsph = 0.1f;
  ClothSpec c = square_cloth(0.1f, 0, 21, 0.2f, integrator, 4);  // pinned on all edges
  c.k_stretch = 100, c.k_shear = 10, c.k_bend = 0.1f;
  c.air_damping = 0.5f;
  c.spring_damping = 3;  // N s/m: the sheet + water mode is damped within ~0.5 s
  c.xpbd_iterations = iterations;
  c.substeps = substeps;
  s.cloths.push_back(c);
  Pipeline p(ctx, s);
  const Cloth& cloth = p.cloth(0);
  const size_t n = cloth.nodes();
  const double window = 0.2;
  const SettledCloth avg = run_and_average(p, 1.0, window);
  const double mc = avg.cloth_mass, water = p.fluid()->total_mass(), weight = (mc + water) * 9.81, pins = avg.pins;
  const std::vector<Eigen::Vector3d>& xm = avg.x;
  std::vector<bool> pinned(n);
  std::vector<Eigen::Vector3d> load(n);
  const std::vector<float> m = cloth.masses();
  for (size_t i = 0; i < n; ++i) {
    pinned[i] = cloth.pinned()[i] != 0;
    load[i] = avg.f[i] + m[i] * Eigen::Vector3d(0, 0, -9.81);
  }
  const soak_test::StaticSolution st = soak_test::static_equilibrium(cloth.springs(), cloth.params(), pinned, xm, load);
  double sag = 0, sag_static = 0;
  for (size_t i = 0; i < n; ++i) sag = std::max(sag, -xm[i].z()), sag_static = std::max(sag_static, -st.x[i].z());
  size_t off = 0;
  for (const Point& q : p.fluid()->positions()) off += std::fabs(q[0]) > 0.1f || std::fabs(q[1]) > 0.1f || q[2] < -sag - 2 * r;
  std::printf("light hammock (%s %u x %u): cloth %.4f kg, water %.4f kg (%zu particles, %zu off the sheet): pins %.4f N of %.4f N "
              "(%+.3f %%) over the last %.1f s; sag %.2f mm, static %.2f mm (%+.2f %%, residual %.1e N); fastest node "
              "over the window %.3f m/s; %llu steps, %.1f density iterations and %.1f trial cloth steps a step\n",
              integrator == 2 ? "implicit" : "XPBD", substeps, iterations, mc, water, p.fluid()->positions().size(), off, pins, weight, 100 * (pins / weight - 1), window, 1e3 * sag,
              1e3 * sag_static, 100 * (sag / sag_static - 1), st.residual, avg.fastest_node,
              (unsigned long long)p.totals().steps, double(p.totals().density_iterations_sum) / double(p.totals().steps),
              double(p.totals().coupling_trials) / double(p.totals().steps));
  HammockRun out;
  out.pins = pins / weight, out.sag = sag / sag_static, out.fastest_node = avg.fastest_node, out.off = off;
  out.exact = p.ledger().report().exact;
  return out;
}

TEST_F(CouplingTest, ALightHammockCatchesWaterSettlesAndCarriesIt) {
  const HammockRun h = light_hammock(ctx(), 1, 20, 5);
  // measured on pocl: pins -0.06 %, sag +1.24 % (20 XPBD iterations; +0.01 % at 40), all 300 particles on it
  EXPECT_EQ(h.off, 0u);
  EXPECT_NEAR(h.pins, 1.0, 0.01);  // issue 11's bound
  EXPECT_NEAR(h.sag, 1.0, 0.03);   // issue 11's bound
  EXPECT_TRUE(h.exact);
}

// The same hammock with the implicit integrator (1 substep x 20 CG
// iterations): its dashpots act on the whole sheet, so it settles on the
// static solution of what it carries and is still by the last 0.2 s.
// Measured on pocl: pins +0.003 %, sag -0.07 %, fastest node 5 mm/s over the
// window (25 s; XPBD's 5 x 20: +1.24 %, 61 s).
TEST_F(CouplingTest, ALightHammockSettlesOnItsStaticSolutionWithTheImplicitIntegrator) {
  const HammockRun h = light_hammock(ctx(), 2, 20, 1);
  EXPECT_EQ(h.off, 0u);
  EXPECT_NEAR(h.pins, 1.0, 0.01);   // issue 11's bound
  EXPECT_NEAR(h.sag, 1.0, 0.005);
  EXPECT_LT(h.fastest_node, 0.015);
  EXPECT_TRUE(h.exact);
}

// A light membrane as the floor of a water column (issue 11): a 0.1 m square
// tank of four walls (planes) whose floor is a 0.2 kg/m^2 sheet pinned on
// the walls, 5 cm of water on it, strongly coupled.  Settled, the pins carry
// cloth + water (the walls, through the membrane's level, carry no vertical
// load), and the sheet's deflection is the static solution of its network
// under the hydrostatic pressure rho0 g (H - z) on each node's dual area,
// along its normal (follower load, iterated in double), with H from the
// water's volume over the deflected floor.
struct MembraneRun {
  double pins = 0, sag = 0;  // against the weight and the hydrostatic static solution
  double sag_own = 0;        // against the static solution under the mean load the fluid put on the nodes
  uint64_t removed = 0;
  bool exact = false;
};
MembraneRun membrane_under_a_column(Context& ctx, uint32_t nodes, float k, uint32_t integrator, uint32_t iterations,
                                    uint32_t substeps) {
  const float r = 0.004f, half = 0.05f, depth = 0.05f;
  SceneSpec s = water_scene({-half + 1.2f * r, -half + 1.2f * r, 1.2f * r}, {half - 1.2f * r, half - 1.2f * r, depth});
  s.fluid.xsph = 0.1f;
  const float zlo = -0.04f, zhi = depth + 0.03f;
  auto wall = [&](Vec3f o, Vec3f u) {
    BoundarySpec b;
    b.shape = Shape::Plane;
    b.origin = o, b.u = u, b.v = {0, 0, zhi - zlo};
    b.label = "boundaries[" + std::to_string(s.boundaries.size()) + "]";
    s.boundaries.push_back(b);
  };
  wall({-half, -half, zlo}, {2 * half, 0, 0});
  wall({-half, half, zlo}, {2 * half, 0, 0});
  wall({-half, -half, zlo}, {0, 2 * half, 0});
  wall({half, -half, zlo}, {0, 2 * half, 0});
  ClothSpec c = square_cloth(half, 0, nodes, 0.2f, integrator, 4);  // pinned on all edges, on the walls
  c.k_stretch = k, c.k_shear = 0.1f * c.k_stretch, c.k_bend = 0.1f;
  c.air_damping = 0.5f;
  c.spring_damping = 3;
  c.xpbd_iterations = iterations;
  c.substeps = substeps;
  c.thickness = 0.002f;
  s.cloths.push_back(c);
  Pipeline p(ctx, s);
  const Cloth& cloth = p.cloth(0);
  const size_t n = cloth.nodes();
  const double window = 0.3;
  const SettledCloth avg = run_and_average(p, 1.1, window);
  const std::vector<Eigen::Vector3d>& xm = avg.x;
  const double rho0 = 1000, g = 9.81, mc = avg.cloth_mass, water = p.fluid()->total_mass(), weight = (mc + water) * g,
               pins = avg.pins;
  std::vector<bool> pinned(n);
  const std::vector<float> m = cloth.masses();
  for (size_t i = 0; i < n; ++i) pinned[i] = cloth.pinned()[i] != 0;
  // the hydrostatic load on a shape x: H from V = m / rho0 = sum over the floor of (H - z) dA (trapezoidal),
  // each free node's dual area vector from central differences of the grid, pressure along it (downward)
  const double h = 2 * half / (nodes - 1);
  auto at = [&](const std::vector<Eigen::Vector3d>& x, int i, int j) { return x[size_t(j) * nodes + size_t(i)]; };
  auto hydrostatic = [&](const std::vector<Eigen::Vector3d>& x) {
    double zint = 0;
    for (int j = 0; j < int(nodes); ++j)
      for (int i = 0; i < int(nodes); ++i)
        zint += at(x, i, j).z() * h * h * (i == 0 || i == int(nodes) - 1 ? 0.5 : 1) * (j == 0 || j == int(nodes) - 1 ? 0.5 : 1);
    const double area = 4.0 * half * half, H = (water / rho0 + zint) / area;
    std::vector<Eigen::Vector3d> load(n, Eigen::Vector3d::Zero());
    for (int j = 1; j + 1 < int(nodes); ++j)
      for (int i = 1; i + 1 < int(nodes); ++i) {
        const Eigen::Vector3d a = (at(x, i + 1, j) - at(x, i - 1, j)).cross(at(x, i, j + 1) - at(x, i, j - 1)) / 4;
        const size_t k = size_t(j) * nodes + size_t(i);
        load[k] = -rho0 * g * (H - x[k].z()) * a + m[k] * Eigen::Vector3d(0, 0, -g);
      }
    return load;
  };
  std::vector<Eigen::Vector3d> xs = xm;
  soak_test::StaticSolution st;
  for (int it = 0; it < 30; ++it) {
    st = soak_test::static_equilibrium(cloth.springs(), cloth.params(), pinned, xs, hydrostatic(xs));
    double move = 0;
    for (size_t i = 0; i < n; ++i) move = std::max(move, (st.x[i] - xs[i]).norm());
    xs = st.x;
    if (move < 1e-9) break;
  }
  const size_t centre = size_t(nodes / 2) * nodes + nodes / 2;
  const double sag = -xm[centre].z(), sag_static = -xs[centre].z();
  std::vector<Eigen::Vector3d> own(n);
  for (size_t i = 0; i < n; ++i) own[i] = avg.f[i] + m[i] * Eigen::Vector3d(0, 0, -g);
  const double sag_own = -soak_test::static_equilibrium(cloth.springs(), cloth.params(), pinned, xm, own).x[centre].z();
  std::printf("membrane (%u x %u, k = %.0f, %s %u x %u) under %.0f mm of water: cloth %.4f kg, water %.4f kg (%zu particles): pins %.4f N of %.4f N "
              "(%+.3f %%) over the last %.1f s; centre deflection %.2f mm, hydrostatic static %.2f mm (%+.2f %%), static under "
              "the fluid's own mean load %.2f mm (%+.2f %%); "
              "%llu steps, %.1f density iterations and %.1f trial cloth steps a step\n",
              nodes, nodes, double(k), integrator == 2 ? "implicit" : "XPBD", substeps, iterations, 1e3 * depth, mc, water, p.fluid()->positions().size(), pins, weight, 100 * (pins / weight - 1), window,
              1e3 * sag, 1e3 * sag_static, 100 * (sag / sag_static - 1), 1e3 * sag_own, 100 * (sag / sag_own - 1),
              (unsigned long long)p.totals().steps,
              double(p.totals().density_iterations_sum) / double(p.totals().steps),
              double(p.totals().coupling_trials) / double(p.totals().steps));
  MembraneRun out;
  out.pins = pins / weight, out.sag = sag / sag_static, out.sag_own = sag / sag_own, out.removed = p.totals().removed;
  out.exact = p.ledger().report().exact;
  return out;
}

TEST_F(CouplingTest, ALightMembraneUnderAWaterColumnTakesTheHydrostaticLoad) {
  // 1 cm nodes: k h^2 / m = 0.2 per substep (5 mm nodes, 4x lighter, leave XPBD unconverged)
  const MembraneRun m = membrane_under_a_column(ctx(), 11, 100.0f, 1, 30, 5);
  // measured on pocl (1.1 s, the last 0.3): pins +0.03 %, deflection +0.96 % (+2.05 % at 20 iterations, +21 %
  // with k = 1000: under-iterated XPBD is soft where k h^2 / m >> 1, docs/benchmarks.md)
  EXPECT_EQ(m.removed, 0u);
  EXPECT_NEAR(m.pins, 1.0, 0.02);  // issue 11's bound
  EXPECT_NEAR(m.sag, 1.0, 0.02);   // issue 11's bound
  EXPECT_TRUE(m.exact);
}

// The fine membranes XPBD could not hold to their springs (21 x 21 nodes,
// 5 mm: at k = 100 N/m +8.9 %, at k = 1000 +60 % at 5 x 20 iterations) with
// the implicit integrator, one substep of 20 CG iterations a step.  Both
// settle on the static solution of their springs under the load the fluid
// puts on them (within 0.5 %; measured -0.04 % and +0.00 %).  The soft one
// is within issue 11's 2 % of the hydrostatic load (measured +1.19 %); the
// taut one (10 mm deep) reads +4.6 % there, as the 11 x 11 sheet does
// (+4.4 %): the SPH water's load on a shallow floor is not the hydrostatic
// pressure near the walls, at either resolution (docs/benchmarks.md).
TEST_F(CouplingTest, FineMembranesUnderAWaterColumnWithTheImplicitIntegrator) {
  for (float k : {100.0f, 1000.0f}) {
    const MembraneRun m = membrane_under_a_column(ctx(), 21, k, 2, 20, 1);
    EXPECT_EQ(m.removed, 0u) << k;
    EXPECT_NEAR(m.pins, 1.0, 0.01) << k;     // measured -0.01 %
    EXPECT_NEAR(m.sag_own, 1.0, 0.005) << k;
    if (k == 100.0f) {
      EXPECT_NEAR(m.sag, 1.0, 0.02) << k;  // issue 11's bound
    }
    EXPECT_TRUE(m.exact) << k;
  }
}

// The hammock of CouplingTest.HammockPinsCarryClothAndWater, porous and
// absorbing: the pins carry the dry cloth, the
// liquid it soaked up (node mass = dry + liquid, in the integrator) and the
// water still on it; the liquid's share is large enough that leaving it out
// would miss by far more than the tolerance.
TEST_F(CouplingTest, AWetHammocksPinsCarryItsLiquidToo) {
  SceneSpec s = hammock(4.0f, 0);
  s.blocks[0].min = {-0.09f, -0.09f, 0.2f + 2.2f * 0.004f};
  s.blocks[0].max = {0.09f, 0.09f, 0.2f + 2.2f * 0.004f + 0.02f};
  s.cloths[0].k_stretch = 300, s.cloths[0].k_shear = 30;
  s.cloths[0].air_damping = 10.0f;
  s.cloths[0].spring_damping = 0.5f;
  s.cloths[0].porous.on = true;
  s.cloths[0].porous.thickness = 0.004f;  // 2.4 kg/m^2: 0.22 kg over the sheet at s = 1
  s.cloths[0].porous.k_d = 1e-4f, s.cloths[0].porous.drift_speed = 0;
  s.cloths[0].porous.k_a = 20.0f;
  Pipeline p(ctx(), s);
  double dry = 0;
  for (float q : p.cloth(0).masses()) dry += q;
  double sum = 0, t_sum = 0;
  const double t_end = 1.0;
  while (p.time() < t_end) {
    StepReport r = p.step();
    if (p.time() > t_end - 0.2) sum += pin_support_z(p) * r.fluid.dt, t_sum += r.fluid.dt;
  }
  const double support = sum / t_sum, liquid = p.ledger().report().in_cloth, water = p.fluid()->total_mass();
  const double weight = (dry + liquid + water) * 9.81;
  std::printf("wet hammock: dry cloth %.4f kg, liquid in it %.4f kg, water on it %.4f kg: weight %.4f N, pins carry "
              "%.4f N (%.2f %%); without the liquid %.2f %%\n",
              dry, liquid, water, weight, support, 100 * (support / weight - 1),
              100 * (support / ((dry + water) * 9.81) - 1));
  EXPECT_GT(liquid, 0.1 * (liquid + water)) << "the cloth soaked up a good share";
  EXPECT_NEAR(support / weight, 1.0, 0.015);  // measured 0.56 % on pocl (dashpots counted); without the liquid 17 %
  EXPECT_EQ(p.totals().removed, 0u);
  EXPECT_TRUE(p.ledger().report().exact);
}

// Jets into a sheet pinned on all edges, at increasing speed: no water ends
// up below the sheet (the porous stages are off: it is a wall).
TEST_F(CouplingTest, JetsDoNotLeakThroughThePinnedSheet) {
  // with the CFL step (0.4); beyond the no-leak check's reach a step fails
  // and says so (CouplingTest.StepsBeyondTheNoLeakReachAreRefused), and the
  // check itself is tested alone (CouplingTest.NoLeakCheckPutsCrossersBack);
  // at the sheet's weight and at a shirt's 0.2 kg/m^2 (1/30 of a fluid layer
  // at r = 3 mm: auto couples it strongly), with XPBD and with the implicit
  // integrator and dashpots (the shipped coupled scenes' cloth)
  struct Sheet { float density; uint32_t integrator; float c; };
  for (const Sheet& sh : {Sheet{kSheetDensity, 1, 0.0f}, Sheet{0.2f, 1, 0.0f}, Sheet{0.2f, 2, 5.0f}})
  for (float speed : {1.0f, 2.0f, 3.5f, 5.0f}) {
    const float density = sh.density;
    SceneSpec s;
    s.has_fluid = true;
    s.dt = 2e-3f;
    s.cfl = 0.4f;
    const float r = 0.003f;
    s.fluid.radius = r;
    s.fluid.xsph = 0.1f;
    EmitterSpec e;
    e.position = {0, 0, 0.05f};
    e.direction = {0, 0, -1};
    e.radius = 0.012f;
    e.speed = speed;
    e.start = 0;
    e.end = 0.04f;
    e.label = "fluid.emitters[0]";
    s.emitters.push_back(e);
    ClothSpec c = square_cloth(0.1f, 0, 21, density, sh.integrator, 4);  // pinned on all edges
    c.air_damping = 0.5f;
    c.spring_damping = sh.c;
    if (sh.integrator == 2) c.substeps = 1;
    s.cloths.push_back(c);
    Pipeline p(ctx(), s);
    uint64_t crossed = 0;
    double node_max = 0;
    while (p.time() < 0.05f / speed + 0.06f) {
      const StepReport r = p.step();
      crossed += r.crossed;
      node_max = std::max(node_max, r.cloth_max_speed);
    }
    // below the sheet: under the bilinear surface of the nodes at the particle's (x, y)
    std::vector<Point> nodes = p.cloth(0).positions(), x = p.fluid()->positions();
    size_t below = 0, over = 0, edge = 0, edge_up = 0;
    for (const Point& q : x) {
      const float gx = (q[0] + 0.1f) / 0.01f, gy = (q[1] + 0.1f) / 0.01f;
      // beside the sheet, or within 2 cm of its edges (what spills over an
      // edge may drift back under it as it falls)
      if (gx < 2 || gy < 2 || gx >= 18 || gy >= 18) { ++edge; if (q[2] > 0.03f) ++edge_up; continue; }
      const int i = int(gx), j = int(gy);
      const float a = gx - i, b = gy - j;
      auto z = [&](int ii, int jj) { return nodes[size_t(jj) * 21 + ii][2]; };
      const float zs = (1 - a) * (1 - b) * z(i, j) + a * (1 - b) * z(i + 1, j) + (1 - a) * b * z(i, j + 1) + a * b * z(i + 1, j + 1);
      if (q[2] < zs - 0.5f * r) ++below;
      else ++over;
    }
    std::printf("jet %.1f m/s into %.1f kg/m^2 (%s, %s, c = %g): %zu particles on the sheet, %zu below it, %llu put "
                "back by the no-leak check, fastest node %.2f m/s\n",
                speed, density, p.totals().strong_coupling ? "strong" : "weak", sh.integrator == 2 ? "implicit" : "XPBD",
                double(sh.c), over, below,
                (unsigned long long)crossed, node_max);
    std::printf("  of %zu: %zu near the edges or beyond, %zu of them above 3 cm (thrown back up)\n", x.size(), edge,
                edge_up);
    // the jet reached the sheet (the light sheet, on air damping alone, throws a share of a fast jet back
    // up like a trampoline: at 5 m/s 142 of 297 particles on it, 119 above 3 cm, measured on pocl)
    EXPECT_GT(over, density < 1.0f ? x.size() / 3 : x.size() / 2) << speed << " m/s";
    EXPECT_EQ(below, 0u) << speed << " m/s";
    EXPECT_EQ(p.totals().strong_coupling, density < 1.0f ? 1u : 0u);
  }
}

// The no-leak check alone: particles moved across a sheet that itself moved
// up are put back on their side at r from it, their approach stopped;
// particles that moved without crossing are left as they were.
TEST_F(CouplingTest, NoLeakCheckPutsCrossersBack) {
  const float r = 0.003f, h = 4 * r;
  const float lo[3] = {-0.05f, -0.05f, -0.05f}, hi[3] = {0.15f, 0.15f, 0.15f};
  NeighborSearch ns(ctx(), make_grid(lo, hi, h));
  DfsphParams dp;
  dp.dt = 1e-3f;
  dp.gravity[2] = 0;
  Dfsph fluid(ctx(), ns, nullptr, dp);
  const float o[3] = {0, 0, 0.05f}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  ClothParams cp;
  cp.areal_density = 5.0f;
  Cloth cloth(ctx(), mesh, cp, {});
  ClothPorous porous(ctx(), ns, mesh, 1.5f * r, 1000.0f);
  std::vector<Point> x;
  for (int j = 0; j < 5; ++j)
    for (int i = 0; i < 5; ++i) x.push_back({0.03f + 0.01f * i, 0.03f + 0.01f * j, 0.05f + 1.2f * r});
  fluid.set_particles(x, std::vector<Point>(x.size(), Point{0, 0, -1}), {});
  porous.interpolate(cloth.x(), cloth.v());
  Coupling c(ctx(), ns, fluid, cloth, porous, r, {});
  porous.sort();
  DfsphStepStats st = fluid.begin();
  c.begin();
  fluid.pressure(st);
  c.exchange();  // keeps the start positions
  // the sheet moves up 1 mm at 1 m/s; even particles go 7 mm down (across
  // it), odd ones 2 mm (not across)
  std::vector<Point> nx = cloth.positions(), nv(nx.size(), Point{0, 0, 1.0f});
  for (Point& q : nx) q[2] += 0.001f;
  cloth.set_state(nx, nv);
  Dfsph::State s = fluid.state();
  std::vector<cl_float4> xs = s.x.to_vector(fluid.count()), vs = s.v.to_vector(fluid.count());
  std::vector<cl_uint> id = s.id.to_vector(fluid.count());
  for (size_t k = 0; k < xs.size(); ++k) {
    xs[k].s[2] -= id[k] % 2 == 0 ? 0.007f : 0.002f;
    vs[k] = cl_float4{{0.3f, 0, -7.0f, 0}};
  }
  s.x.write(xs);
  s.v.write(vs);
  const CouplingStepStats cs = c.resolve();
  EXPECT_EQ(cs.crossed, 13u);
  xs = s.x.to_vector(fluid.count());
  vs = s.v.to_vector(fluid.count());
  for (size_t k = 0; k < xs.size(); ++k) {
    if (id[k] % 2 == 0) {
      EXPECT_NEAR(xs[k].s[2], 0.051f + r, 1e-5f) << "particle " << id[k] << " back above the moved sheet at r";
      EXPECT_NEAR(vs[k].s[2], 1.0f, 1e-5f) << "moves with the sheet, not into it";
      EXPECT_NEAR(vs[k].s[0], 0.3f, 1e-6f) << "keeps its tangential velocity";
    } else {
      EXPECT_NEAR(xs[k].s[2], 0.05f + 1.2f * r - 0.002f, 1e-6f) << "particle " << id[k] << " did not cross";
      EXPECT_NEAR(vs[k].s[2], -7.0f, 1e-6f);
    }
  }
}

// A step that moves the fluid further against the cloth than the no-leak
// check can see (h less the porous spacing) is refused, not leaked through.
TEST_F(CouplingTest, StepsBeyondTheNoLeakReachAreRefused) {
  SceneSpec s = hammock(8.0f, 1);
  s.cfl = 0;  // a fixed 2 ms step at 6 m/s: 12 mm, beyond h less the face-to-sample margin (16 - ~5 mm at r = 4 mm)
  s.dt = 2e-3f;
  s.blocks[0].velocity = {0, 0, -6.0f};
  soak_test::ExpectErrors quiet;
  Pipeline p(ctx(), s);
  try {
    for (int k = 0; k < 50; ++k) p.step();
    FAIL() << "a 12 mm step against the sheet went through";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_NUMERICAL);
    EXPECT_NE(std::string(e.what()).find("no-leak check"), std::string::npos) << e.what();
    // a fixed step is not redone, but the failure names a dt that holds
    EXPECT_NE(std::string(e.what()).find("would have held this step"), std::string::npos) << e.what();
    EXPECT_EQ(p.totals().retried_steps, 0u);
  }
}

// With the CFL limit the same impact is redone with half the dt where the
// no-leak check cannot see far enough (the cloth, hit, speeds up within the
// step: the CFL step saw only its last speed), and the run goes on, no
// particle below the sheet.
TEST_F(CouplingTest, StepsBeyondTheNoLeakReachAreRedoneWithTheCflLimit) {
  SceneSpec s = hammock(8.0f, 1);
  s.cfl = 1.0f;  // the largest CFL factor: the reach, not the CFL limit, binds
  s.dt = 2e-3f;
  s.blocks[0].velocity = {0, 0, -6.0f};
  Pipeline p(ctx(), s);
  // after a redone step the dt that held is a ceiling that grows back by 2 % a step
  double ceiling = 0;
  std::vector<uint8_t> saved;  // right after the first redone step
  std::vector<double> next_dts;
  while (p.time() < 0.06) {
    const StepReport r = p.step();
    if (ceiling > 0) {
      EXPECT_LE(r.fluid.dt, ceiling * (1 + 1e-6)) << "step " << p.totals().steps;
    }
    if (saved.size() && next_dts.size() < 5) next_dts.push_back(r.fluid.dt);
    if (r.redos) {
      ceiling = r.fluid.dt * Pipeline::kDtRegrowth;
      if (saved.empty()) saved = p.save();
    } else if (ceiling > 0) {
      ceiling *= Pipeline::kDtRegrowth;
    }
  }
  const RunTotals& t = p.totals();
  std::printf("%llu steps, %llu redone (%llu redos), smallest dt %.3g s\n", (unsigned long long)t.steps,
              (unsigned long long)t.retried_steps, (unsigned long long)t.step_redos, t.dt_min);
  EXPECT_GT(t.retried_steps, 0u);
  EXPECT_GE(t.step_redos, t.retried_steps);
  // the ceiling is in the checkpoint: a run resumed there takes the same steps
  ASSERT_FALSE(saved.empty());
  ASSERT_EQ(next_dts.size(), 5u);
  Pipeline q(ctx(), s);
  q.load(saved.data(), saved.size());
  for (double want : next_dts) EXPECT_EQ(q.step().fluid.dt, want);
  // nothing below the sheet (the nodes' lowest point less r)
  double lowest = 1e9;
  for (const Point& q : p.cloth(0).positions()) lowest = std::min<double>(lowest, q[2]);
  for (const Point& q : p.fluid()->positions()) EXPECT_GT(q[2], lowest - 0.004);
}

// A cloth far lighter than a layer of the water (0.2 kg/m^2 against 8),
// coupled weakly on request, is warned about when the solver is built, and
// when the exchange shakes it apart the failure says why (the strong
// coupling, which auto picks for it, holds it:
// CouplingTest.AFabricWeightHammock...).
TEST_F(CouplingTest, LightClothIsWarnedAndItsFailureNamed) {
  soak_test::ExpectErrors quiet;
  SceneSpec s = hammock(0.2f, 1);
  s.cloths[0].coupling = 0;  // weak, asked for
  Pipeline p(ctx(), s);
  bool warned = false;
  for (const std::string& w : soak_test::shared_log().warnings)
    warned = warned || w.find("of one fluid layer") != std::string::npos;
  EXPECT_TRUE(warned);
  try {
    for (int k = 0; k < 1000; ++k) p.step();
    FAIL() << "the light cloth held";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_NUMERICAL);
    EXPECT_NE(std::string(e.what()).find("raise areal_density"), std::string::npos) << e.what();
    std::printf("failed at t = %.3f s: %s\n", p.time(), e.what());
  }
}

// A coupled run loaded from its checkpoint continues bitwise as the run
// that saved it (the cloth's last speed, which sets the next CFL step, is in
// the checkpoint).
TEST_F(CouplingTest, CheckpointedCoupledRunContinuesBitwise) {
  // water at rest in a tank, a free cloth falling towards it: the cloth's
  // speed sets the CFL step
  SceneSpec s = water_scene({-0.05f, -0.05f, 0}, {0.05f, 0.05f, 0.03f});
  s.dt = 5e-3f;
  BoundarySpec tank;
  tank.container = true;
  tank.min = {-0.05f, -0.05f, 0};
  tank.max = {0.05f, 0.05f, 0.2f};
  tank.label = "boundaries[0]";
  s.boundaries.push_back(tank);
  // an 8 kg/m^2 XPBD sheet (weak), and a 0.2 kg/m^2 implicit one (strong, its trial steps in each solve)
  for (int light = 0; light < 2; ++light) {
  s.cloths.assign(1, square_cloth(0.03f, 0.15f, 7, light ? 0.2f : 8.0f, light ? 2 : 1, 0));  // free
  if (light) s.cloths[0].substeps = 1, s.cloths[0].spring_damping = 1;
  Pipeline a(ctx(), s);
  double cloth_speed = 0;
  for (int k = 0; k < 25; ++k) cloth_speed = a.step().cloth_max_speed;
  ASSERT_GT(cloth_speed, 0.4 * 2 * 0.004 / s.dt) << "the cloth's speed does not limit the step yet";
  const std::vector<uint8_t> blob = a.save();
  for (int k = 0; k < 10; ++k) a.step();
  Pipeline b(ctx(), s);
  b.load(blob.data(), blob.size());
  for (int k = 0; k < 10; ++k) b.step();
  EXPECT_EQ(a.time(), b.time());
  const std::vector<Point> xa = a.fluid()->positions(), xb = b.fluid()->positions();
  ASSERT_EQ(xa.size(), xb.size());
  EXPECT_EQ(0, std::memcmp(xa.data(), xb.data(), xa.size() * sizeof(Point)));
  const std::vector<Point> ca = a.cloth(0).positions(), cb = b.cloth(0).positions();
  EXPECT_EQ(0, std::memcmp(ca.data(), cb.data(), ca.size() * sizeof(Point))) << (light ? "implicit" : "XPBD");
  EXPECT_EQ(a.totals().strong_coupling, light ? 1u : 0u);
  }
}

// With a given domain, a cloth reaching outside it is refused by name.
TEST_F(CouplingTest, ClothOutsideAGivenDomainIsRefused) {
  SceneSpec s = hammock(8.0f, 1);
  s.domain_min = {-0.1f, -0.1f, 0.0f};
  s.domain_max = {0.1f, 0.1f, 0.4f};  // the cloth spans +-0.15
  soak_test::ExpectErrors quiet;
  try {
    Pipeline p(ctx(), s);
    FAIL() << "accepted a cloth outside the domain";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_NE(std::string(e.what()).find("cloths[0]: the cloth reaches outside the domain"), std::string::npos)
        << e.what();
  }
}

// A scene with fluid couples one cloth; a second is refused by name.
TEST_F(CouplingTest, SecondCoupledClothIsRefused) {
  SceneSpec s = hammock(5.0f, 0);
  s.cloths.push_back(s.cloths[0]);
  s.cloths[1].label = "cloths[1]";
  soak_test::ExpectErrors quiet;
  try {
    Pipeline p(ctx(), s);
    FAIL() << "accepted two cloths with fluid";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_NE(std::string(e.what()).find("cloths[1]"), std::string::npos) << e.what();
  }
}
