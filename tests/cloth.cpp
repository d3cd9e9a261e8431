// Mass-spring cloth: spring forces and a substep against a double-precision
// reference (Eigen), free fall, the static sag of a chain (method.md 4.7:
// 54.0 mm, 108.0 mm with doubled mass) and of a pinned sheet against a Newton
// solve of the same network, the explicit stability bound, bad input.
#include "stages/cloth.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "spring_reference.hpp"
#include "wet_pull.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

using namespace soak;
using Vec = Eigen::Vector3d;

namespace {

class ClothTest : public soak_test::SoakTest {};

Vec vec(const Point& p) { return Vec(p[0], p[1], p[2]); }


// Spring and damping forces on every node, in double.
std::vector<Vec> forces(const std::vector<Vec>& x, const std::vector<Vec>& v, const std::vector<Spring>& springs,
                        const ClothParams& p) {
  std::vector<Vec> f(x.size(), Vec::Zero());
  for (const Spring& s : springs) {
    if (soak_test::spring_k(p, s.kind) == 0) continue;  // no spring, no dashpot
    Vec d = x[s.b] - x[s.a];
    double len = d.norm();
    Vec e = d / len;
    Vec fa = (soak_test::spring_k(p, s.kind) * (len - s.rest) + p.spring_damping * (v[s.b] - v[s.a]).dot(e)) * e;
    f[s.a] += fa;
    f[s.b] -= fa;
  }
  return f;
}

// A vertical chain of n nodes 0.1 m apart, node 0 on top.
ClothMesh chain_mesh(int n) {
  ClothMesh m;
  for (int i = 0; i < n; ++i) m.vertices.push_back({0.0f, 0.0f, -0.1f * i});
  return m;
}
std::vector<Spring> chain_springs(int n) {
  std::vector<Spring> s;
  for (int i = 0; i + 1 < n; ++i) s.push_back({uint32_t(i), uint32_t(i + 1), 0.1f, SpringKind::Stretch});
  return s;
}

}  // namespace

TEST_F(ClothTest, SpringForcesAndOneSubstepMatchDoubleReference) {
  const float o[3] = {0, 0, 0}, u[3] = {0.5f, 0, 0}, v[3] = {0, 0.4f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 6, 5);
  ClothParams p;
  p.k_stretch = 800, p.k_shear = 90, p.k_bend = 7, p.spring_damping = 0.3f, p.air_damping = 0.5f;
  p.substeps = 1;
  const std::vector<uint32_t> pins = {0, 5};
  Cloth c(ctx(), mesh, p, pins);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> jit(-0.01f, 0.01f), vel(-0.5f, 0.5f);
  std::vector<Point> x0 = mesh.vertices, v0(x0.size());
  for (size_t i = 0; i < x0.size(); ++i)
    for (int a = 0; a < 3; ++a) x0[i][a] += jit(rng), v0[i][a] = vel(rng);
  for (uint32_t i : pins) v0[i] = {0, 0, 0};
  c.set_state(x0, v0);
  const float dt = 1e-4f;
  c.step(dt);
  std::vector<Vec> X, V;
  for (size_t i = 0; i < x0.size(); ++i) X.push_back(vec(x0[i])), V.push_back(vec(v0[i]));
  std::vector<Vec> F = forces(X, V, c.springs(), p);
  std::vector<float> m = c.masses();
  std::vector<Point> gx = c.positions(), gv = c.velocities();
  double worst = 0, scale = 0;
  for (size_t i = 0; i < x0.size(); ++i) {
    Vec vn = V[i], xn = X[i];
    if (i != 0 && i != 5) {
      vn = V[i] + dt * (F[i] / m[i] + Vec(0, 0, -9.81) - p.air_damping * V[i]);
      xn = X[i] + dt * vn;
    }
    worst = std::max(worst, (vec(gv[i]) - vn).norm());
    scale = std::max(scale, (vn - V[i]).norm());
    EXPECT_LT((vec(gx[i]) - xn).norm(), 1e-6) << i;
  }
  ASSERT_GT(scale, 0.1) << "the springs changed nothing: not a test";
  EXPECT_LT(worst, 1e-4 * scale);
  // node mass: area x areal density, a third per triangle corner; total exact
  double total = 0;
  for (float mi : m) total += mi;
  EXPECT_NEAR(total, 0.5 * 0.4 * 0.2, 1e-7);
}

TEST_F(ClothTest, FreeFallOfAnUnstretchedSheetIsExact) {
  // every node gets the same acceleration, so no spring ever stretches; the
  // semi-implicit Euler solution after k substeps of h is
  // v = k h g, x = x0 + h^2 g k (k + 1) / 2 (which differs from g t^2 / 2 by g h t / 2)
  const float o[3] = {0, 0, 1}, u[3] = {1, 0, 0}, v[3] = {0, 1, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 9, 9);
  ClothParams p;
  p.substeps = 4;
  p.gravity[2] = -8.0f;  // a power of two: every product below is exact in float
  Cloth c(ctx(), mesh, p, {});
  const float dt = 1.0f / 256;  // h = 2^-10
  for (int s = 0; s < 16; ++s) c.step(dt);
  const double h = 1.0 / 1024, k = 64;
  std::vector<Point> x = c.positions(), vv = c.velocities();
  // to round-off: the rest lengths of the diagonal springs are rounded to
  // float, which leaves forces of k x 1e-8 m; the fall is 0.02 m
  for (size_t i = 0; i < x.size(); ++i) {
    EXPECT_NEAR(vv[i][2], -8.0 * k * h, 1e-5);
    EXPECT_NEAR(x[i][2], mesh.vertices[i][2] - 8.0 * h * h * k * (k + 1) / 2, 2e-7);
    EXPECT_NEAR(x[i][0], mesh.vertices[i][0], 2e-7);
    EXPECT_NEAR(x[i][1], mesh.vertices[i][1], 2e-7);
  }
}

TEST_F(ClothTest, ChainSagsAsTheStaticSolutionAndTwiceWhenWet) {
  // 11 nodes of 0.01 kg, k = 100 N/m, top pinned: the springs stretch by
  // m g (10 + 9 + ... + 1) / k = 53.955 mm in all (method.md 4.7); doubling
  // every node's mass through the liquid it holds doubles it: 107.91 mm
  const int n = 11;
  ClothParams p;
  p.k_stretch = 100;
  p.air_damping = 4.0f;
  p.substeps = 20;
  for (int wet = 0; wet < 2; ++wet) {
    Cloth c(ctx(), chain_mesh(n), p, {0}, std::vector<float>(n, 0.01f), chain_springs(n));
    if (wet) c.set_liquid_mass(std::vector<float>(n, 0.01f));
    EXPECT_NEAR(c.stable_substep(), std::sqrt((wet ? 0.02 : 0.01) / 100.0), 1e-6);  // 2 / sqrt(2 * 2k / m)
    for (int s = 0; s < 600; ++s) c.step(0.01f);  // 6 s: e^-24 of the motion is left
    const double stretch = -(c.positions()[n - 1][2] - (-0.1 * (n - 1)));
    const double expect = (wet ? 0.02 : 0.01) * 9.81 * 55 / 100;
    EXPECT_NEAR(stretch, expect, 1e-3 * expect) << (wet ? "wet" : "dry");
  }
}

// Spring dashpots (spring_damping c, N s/m, both integrators): one node of
// m = 0.01 kg on a 2 cm spring of k = 100 N/m (omega 100 rad/s), pulled 2 mm
// and let go in zero g, rings down as exp(-c t / 2m): the decay rate the
// dashpot adds to the undamped run's (0 explicit, XPBD's own numerical
// damping, omega^2 h / 2, otherwise) is c / 2m, at damping ratios 0.05 and
// 0.2.  Five times critical, the node creeps back without overshoot.  The
// free node rests at the origin: while XPBD read its velocity back as
// (x - x_prev) / h it was quantized at ulp(x) / h (9e-6 m/s at 0.01 m for
// h = 0.1 ms), and once the ring-down's velocity was 1e-3 m/s a dashpot's 0.4 %
// a substep fell below that and was rounded away (the fit read -3.6 % with the
// node at -0.01 m; the same scheme in double +0.02 %).  XPBD now iterates on
// displacements (cl/cloth.cl), which keep that precision.
TEST_F(ClothTest, SpringDashpotsDampAsTheirCoefficientSays) {
  const double m = 0.01, k = 100, A = 2e-3;
  ClothMesh mesh;
  mesh.vertices = {{0, 0, 0.02f}, {0, 0, 0}};
  const std::vector<Spring> spring = {{0, 1, 0.02f, SpringKind::Stretch}};
  auto decay = [&](ClothIntegrator integ, double c, double* overshoot) {
    ClothParams p;
    p.k_stretch = float(k);
    p.spring_damping = float(c);
    p.gravity[2] = 0;
    p.substeps = 10;
    p.xpbd_iterations = 4;
    p.integrator = integ;
    Cloth cl(ctx(), mesh, p, {0}, std::vector<float>(2, float(m)), spring);
    std::vector<Point> x = mesh.vertices, v(2, Point{0, 0, 0});
    x[1][2] -= float(A);
    cl.set_state(x, v);
    std::vector<double> z;  // from the rest position
    for (int s = 0; s < 600; ++s) cl.step(1e-3f), z.push_back(double(cl.positions()[1][2]));
    if (overshoot) *overshoot = *std::max_element(z.begin(), z.end());
    // the peaks of |z| above 1 % of the pull; a least-squares line through their logs
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (size_t i = 1; i + 1 < z.size(); ++i) {
      const double a = std::fabs(z[i]);
      if (a > std::fabs(z[i - 1]) && a >= std::fabs(z[i + 1]) && a > 0.01 * A) {
        const double t = 1e-3 * double(i + 1), y = std::log(a);
        n += 1, sx += t, sy += y, sxx += t * t, sxy += t * y;
      }
    }
    return n > 2 ? -(n * sxy - sx * sy) / (n * sxx - sx * sx) : 0.0;
  };
  const double crit = 2 * std::sqrt(k * m);  // 2 N s/m
  for (ClothIntegrator integ : {ClothIntegrator::Explicit, ClothIntegrator::Xpbd, ClothIntegrator::Implicit}) {
    const char* name = integ == ClothIntegrator::Xpbd ? "XPBD" : integ == ClothIntegrator::Implicit ? "implicit" : "explicit";
    const double base = decay(integ, 0, nullptr);
    for (double zeta : {0.05, 0.2}) {
      const double c = zeta * crit, got = decay(integ, c, nullptr) - base, want = c / (2 * m);
      std::printf("%s: damping ratio %.2f: decay %.3f /s over the undamped %.3f /s (c / 2m = %.3f, %+.2f %%)\n", name,
                  zeta, got, base, want, 100 * (got / want - 1));
      EXPECT_NEAR(got, want, 0.03 * want) << name;
    }
    double over = 0;
    decay(integ, 5 * crit, &over);
    std::printf("%s: five times critical: the largest excursion past the rest length %.3g m (pulled %.0g m)\n", name,
                over, A);
    EXPECT_LT(over, 1e-4 * A) << name << ": overdamped, it must not overshoot";
  }
}

// XPBD's dashpots are a velocity solve after the spring solve
// (cloth_xpbd_dashpots): they must carry no static load, and the pins must
// count what they carry in motion.  Macklin et al.'s constraint damping
// instead divided each iteration's step by 1 + c / (k h): a light 31 x 31
// sheet at 20 iterations with c = 5 N s/m settled 3.6 times deeper than its
// springs (docs/benchmarks.md).  Here, an 11 x 11 sheet of 0.2 kg/m^2 at 5
// iterations under a force of 7.75 N on its centre: (1) the settled sag with
// c = 5 is the one without; (2) one substep a step, with c = 5 and no air,
// while the sheet falls: the momentum's change over a step is dt times the
// load and the pins' force.
TEST_F(ClothTest, XpbdDashpotsCarryNoStaticLoadAndThePinsCountThem) {
  const float o[3] = {-0.15f, -0.15f, 0}, u[3] = {0.3f, 0, 0}, v[3] = {0, 0.3f, 0};
  const ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  const std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
  std::vector<cl_float4> f(mesh.vertices.size(), cl_float4{{0, 0, 0, 0}});
  size_t loaded = 0;
  for (const Point& q : mesh.vertices) loaded += std::fabs(q[0]) <= 0.06f && std::fabs(q[1]) <= 0.06f;
  double load_z = 0;
  for (size_t i = 0; i < f.size(); ++i)
    if (std::fabs(mesh.vertices[i][0]) <= 0.06f && std::fabs(mesh.vertices[i][1]) <= 0.06f)
      f[i].s[2] = float(-9.81 * 0.79 / double(loaded)), load_z += f[i].s[2];
  auto make = [&](float c, uint32_t substeps, float air) {
    ClothParams p;
    p.integrator = ClothIntegrator::Xpbd;
    p.xpbd_iterations = 5;
    p.areal_density = 0.2f;
    p.k_stretch = 1000, p.k_shear = 100, p.k_bend = 1;
    p.spring_damping = c, p.air_damping = air, p.substeps = substeps;
    auto cl = std::make_unique<Cloth>(ctx(), mesh, p, pins);
    cl->external_force().write(f);
    return cl;
  };
  double sag[2];
  for (int k = 0; k < 2; ++k) {
    auto cl = make(k ? 5.0f : 0.0f, 10, 8.0f);
    for (int s = 0; s < 1500; ++s) cl->step(1e-3f);
    sag[k] = 0;
    for (const Point& q : cl->positions()) sag[k] = std::max(sag[k], -double(q[2]));
  }
  std::printf("settled sag: %.3f mm without dashpots, %.3f mm with c = 5 N s/m (%+.2e)\n", 1e3 * sag[0], 1e3 * sag[1],
              sag[1] / sag[0] - 1);
  EXPECT_NEAR(sag[1] / sag[0], 1.0, 1e-3);

  auto cl = make(5.0f, 1, 0.0f);
  const std::vector<float> m = cl->masses();
  double weight = 0;
  for (float q : m) weight += 9.81 * q;
  auto momentum = [&] {
    double pz = 0;
    const std::vector<Point> vel = cl->velocities();
    for (size_t i = 0; i < m.size(); ++i) pz += double(m[i]) * vel[i][2];
    return pz;
  };
  const float dt = 1e-4f;
  double worst = 0, p0 = momentum(), fastest = 0;
  for (int s = 0; s < 300; ++s) {
    const ClothStepStats st = cl->step(dt);
    const double p1 = momentum(), want = double(dt) * (load_z - weight + cl->pin_force()[2]);
    worst = std::max(worst, std::fabs(p1 - p0 - want) / (double(dt) * (weight - load_z)));
    fastest = std::max(fastest, st.max_speed);
    p0 = p1;
  }
  std::printf("falling with dashpots: momentum change against dt (load + pins) within %.2e of the load; fastest node "
              "%.2f m/s\n", worst, fastest);
  EXPECT_GT(fastest, 0.1);  // it moved: the dashpots worked
  EXPECT_LT(worst, 1e-3);
}

// The Chebyshev-accelerated XPBD iterations (Cloth::integrate): a light
// 11 x 11 sheet (0.2 kg/m^2, k = 1000 / 100 / 1) pinned on all edges, 7.75 N on
// its central 0.12 m square, 20 iterations, settles within 1 % of its spring
// network's static solution (double, Newton).  Measured +0.3 %; plain Jacobi
// read +8.0 % (docs/benchmarks.md).
TEST_F(ClothTest, LightXpbdSheetSettlesAtItsStaticSolutionIn20Iterations) {
  const float o[3] = {-0.15f, -0.15f, 0}, u[3] = {0.3f, 0, 0}, v[3] = {0, 0.3f, 0};
  const ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  const std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
  ClothParams p;
  p.integrator = ClothIntegrator::Xpbd;
  p.xpbd_iterations = 20;
  p.areal_density = 0.2f;
  p.k_stretch = 1000, p.k_shear = 100, p.k_bend = 1;
  p.air_damping = 8.0f, p.substeps = 10;
  Cloth c(ctx(), mesh, p, pins);
  std::vector<cl_float4> f(mesh.vertices.size(), cl_float4{{0, 0, 0, 0}});
  std::vector<Vec> load(f.size());
  std::vector<size_t> in;
  for (size_t i = 0; i < f.size(); ++i)
    if (std::fabs(mesh.vertices[i][0]) <= 0.06f && std::fabs(mesh.vertices[i][1]) <= 0.06f) in.push_back(i);
  for (size_t i : in) f[i].s[2] = float(-9.81 * 0.79 / double(in.size()));
  c.external_force().write(f);
  for (int s = 0; s < 2000; ++s) c.step(1e-3f);
  const std::vector<Point> x = c.positions();
  const std::vector<float> m = c.masses();
  std::vector<bool> pinned(x.size());
  std::vector<Vec> X(x.size());
  for (size_t i = 0; i < x.size(); ++i) {
    pinned[i] = c.pinned()[i] != 0;
    X[i] = vec(x[i]);
    load[i] = Vec(0, 0, -9.81 * m[i] + f[i].s[2]);
  }
  const soak_test::StaticSolution st = soak_test::static_equilibrium(c.springs(), p, pinned, X, load);
  double sag = 0, sag_static = 0;
  for (size_t i = 0; i < x.size(); ++i) sag = std::max(sag, -X[i].z()), sag_static = std::max(sag_static, -st.x[i].z());
  std::printf("light sheet, 20 XPBD iterations: sag %.3f mm, static %.3f mm (%+.2f %%)\n", 1e3 * sag, 1e3 * sag_static,
              100 * (sag / sag_static - 1));
  EXPECT_NEAR(sag / sag_static, 1.0, 0.01);
}

TEST_F(ClothTest, PinnedSheetSettlesAtTheNewtonEquilibrium) {
  // a 0.5 m sheet of 11 x 11 nodes pinned on all edges sags under its weight;
  // the same spring network solved statically in double (Newton, from the
  // device's answer) must agree within 1 % of the sag
  const float o[3] = {0, 0, 0}, u[3] = {0.5f, 0, 0}, v[3] = {0, 0.5f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  ClothParams p;
  p.areal_density = 5.0f;
  p.k_stretch = 200, p.k_shear = 20, p.k_bend = 2;
  p.air_damping = 8.0f;
  p.substeps = 10;
  std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
  Cloth c(ctx(), mesh, p, pins);
  ASSERT_GT(c.stable_substep(), 1e-3);
  for (int s = 0; s < 400; ++s) c.step(0.01f);
  std::vector<Point> got = c.positions();
  // Newton on F(x) = spring forces + m g = 0 over the free nodes
  const size_t N = got.size();
  std::vector<bool> pinned(N, false);
  for (uint32_t i : pins) pinned[i] = true;
  std::vector<Vec> X, load;
  const std::vector<float> m = c.masses();
  for (size_t i = 0; i < N; ++i) X.push_back(vec(got[i])), load.push_back(m[i] * Vec(0, 0, -9.81));
  const soak_test::StaticSolution st = soak_test::static_equilibrium(c.springs(), p, pinned, X, load);
  ASSERT_LT(st.residual, 1e-9);
  X = st.x;
  double sag = 0, worst = 0;
  for (size_t i = 0; i < N; ++i) {
    sag = std::max(sag, -X[i].z());
    worst = std::max(worst, (vec(got[i]) - X[i]).norm());
  }
  ASSERT_GT(sag, 0.01) << "the sheet does not sag: not a test";
  EXPECT_LT(worst, 0.01 * sag) << "sag " << sag;
}

// Moving pins (ClothParams::pin_motion): two overlapping windows move the
// pins of a sagging sheet by exactly velocity x window, though the steps
// (1.7 ms) straddle the windows' edges; the pinned nodes move at the windows'
// velocity inside them; settled, the sheet is its unmoved twin translated.
// Every integrator.
TEST_F(ClothTest, MovingPinsCarryTheSheetByTheirWindowsWhateverTheStep) {
  const float o[3] = {0, 0, 0}, u[3] = {0.5f, 0, 0}, v[3] = {0, 0.5f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  const std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
  const double D[3] = {0.2 * 0.15, 0, 0.4 * 0.1};  // the windows below
  for (ClothIntegrator integ : {ClothIntegrator::Explicit, ClothIntegrator::Xpbd, ClothIntegrator::Implicit}) {
    ClothParams p;
    p.integrator = integ;
    p.areal_density = 1.0f;
    p.k_stretch = 200, p.k_shear = 20, p.k_bend = 2;
    p.air_damping = 8.0f;
    p.substeps = 10;
    Cloth still(ctx(), mesh, p, pins);
    ClothParams::PinWindow up, side;
    up.start = 0.05, up.end = 0.15, up.v[2] = 0.4f;
    side.start = 0.1, side.end = 0.25, side.v[0] = 0.2f;
    p.pin_motion = {up, side};
    Cloth moving(ctx(), mesh, p, pins);
    const std::vector<Point> x0 = moving.positions();
    const float dt = 1.7e-3f;
    double t = 0, worst_v = 0;
    for (int s = 0; s < 700; ++s) {  // 1.19 s
      moving.set_time(t);
      moving.step(dt);
      still.step(dt);
      t += dt;
      if (s == 45) {  // t in [0.0765, 0.078]: inside `up` only
        const std::vector<Point> vel = moving.velocities();
        for (uint32_t i : pins)
          worst_v = std::max({worst_v, std::fabs(vel[i][2] - 0.4), std::fabs(double(vel[i][0])), std::fabs(double(vel[i][1]))});
      }
    }
    const std::vector<Point> x = moving.positions(), xs = still.positions();
    double pin_err = 0, shape_err = 0, sag = 0, mean[3] = {0, 0, 0};
    for (uint32_t i : pins)
      for (int a = 0; a < 3; ++a) pin_err = std::max(pin_err, std::fabs(x[i][a] - x0[i][a] - D[a]));
    for (size_t i = 0; i < x.size(); ++i) {
      sag = std::max(sag, -double(xs[i][2]));
      for (int a = 0; a < 3; ++a)
        shape_err = std::max(shape_err, std::fabs(x[i][a] - D[a] - xs[i][a])), mean[a] += (x[i][a] - xs[i][a]) / x.size();
    }
    const double mean_err = std::sqrt(std::pow(mean[0] - D[0], 2) + std::pow(mean[1] - D[1], 2) + std::pow(mean[2] - D[2], 2));
    std::printf("integrator %d: pins off their displacement by %.2e m, pin speed off by %.2e m/s; settled, the sheet "
                "off its still twin moved by D: %.2e m at worst, %.2e m on average (sag %.4f m)\n",
                int(integ), pin_err, worst_v, shape_err, mean_err, sag);
    EXPECT_LT(pin_err, 2e-5);  // placed from where they were built: a sum of substeps' moves drifted 2.2e-5 m here
    EXPECT_LT(worst_v, 2e-8);  // 6.0e-9 with each integrator (XPBD 2.4e-6 while it read a moving pin's v back as d / h)
    ASSERT_GT(sag, 0.01) << "the sheet does not sag: not a test";
    // measured (natively and with pocl's SSE2 kernels): 0.60 % (explicit), 0.46 % (XPBD), 0.47 %
    // (implicit) at worst, 1.7e-4 / 7.8e-5 / 8.6e-5 of the sag on average.  XPBD's moved sheet stayed
    // 1.5-2.4 mm (up to 5 % of the sag) off the still one from 1 s to 4 s while its iterations moved
    // float positions, whose rounding ate their small late corrections; on displacements it settles
    // as the others do
    EXPECT_LT(shape_err, 0.02 * sag);
    EXPECT_LT(mean_err, 5e-4 * sag);
  }
}

// The pins' force (Cloth::pin_force) on a settled sheet pinned on all
// edges is its weight, with either integrator and however few XPBD
// iterations: XPBD's multipliers are what moved the free nodes, so they
// balance the load even where the under-iterated sheet is softer than the
// spring network (its k * stretch at the pins is printed beside it).
TEST_F(ClothTest, PinsCarryTheWeightHoweverFewTheXpbdIterations) {
  const float o[3] = {0, 0, 0}, u[3] = {0.5f, 0, 0}, v[3] = {0, 0.5f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  const std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
  struct Case { ClothIntegrator integ; uint32_t iterations; };
  for (const Case& k : {Case{ClothIntegrator::Explicit, 0}, Case{ClothIntegrator::Xpbd, 2}, Case{ClothIntegrator::Xpbd, 5},
                        Case{ClothIntegrator::Xpbd, 40}, Case{ClothIntegrator::Implicit, 5}}) {
    ClothParams p;
    p.areal_density = 5.0f;
    p.k_stretch = 200, p.k_shear = 20, p.k_bend = 2;
    p.air_damping = 8.0f;
    p.substeps = 10;
    p.integrator = k.integ;
    if (k.iterations) p.xpbd_iterations = k.iterations;
    Cloth c(ctx(), mesh, p, pins);
    double weight = 0;
    for (float q : c.masses()) weight += 9.81 * q;
    std::array<double, 3> f{0, 0, 0};  // averaged over the last 1 s
    const int steps = 400, averaged = 100;
    for (int s = 0; s < steps; ++s) {
      c.step(0.01f);
      if (s < steps - averaged) continue;
      const std::array<double, 3> now = c.pin_force();
      for (int a = 0; a < 3; ++a) f[a] += now[a] / averaged;
    }

    // k * stretch at the pins, for comparison
    double ks = 0;
    const std::vector<Point> x = c.positions();
    for (const Spring& s : c.springs()) {
      const bool pa = c.pinned()[s.a], pb = c.pinned()[s.b];
      if (pa == pb) continue;
      const Vec d = vec(x[pa ? s.b : s.a]) - vec(x[pa ? s.a : s.b]);  // from the pin
      ks -= soak_test::spring_k(p, s.kind) * (d.norm() - s.rest) * d.z() / d.norm();
    }
    for (size_t i = 0; i < x.size(); ++i)
      if (c.pinned()[i]) ks += 9.81 * c.masses()[i];
    std::printf("%s %u iterations: pins carry %.6f N of %.6f N (%+.2e; sideways %.1e, %.1e); k * stretch says "
                "%+.2f %%\n",
                k.integ == ClothIntegrator::Xpbd ? "XPBD" : k.integ == ClothIntegrator::Implicit ? "implicit" : "explicit",
                k.iterations, f[2], weight,
                f[2] / weight - 1, f[0] / weight, f[1] / weight, 100 * (ks / weight - 1));
    // On pocl, natively and with pocl's SSE2 kernels (POCL_LLVM_CPU_NAME=x86-64, a second CPU's
    // rounding): every integrator within 9.3e-7 of the weight (z) and 9e-7 (x, y).  XPBD's were
    // +5.0e-4 at 40 iterations (x, y up to 2.5e-3) while it iterated on the float positions; on the
    // substep's displacements (cloth_xpbd_predict) the rounding no longer builds up.  Held at
    // about 3x what is measured.
    EXPECT_NEAR(f[2] / weight, 1.0, 3e-6);
    EXPECT_NEAR(f[0], 0.0, 3e-6 * weight);
    EXPECT_NEAR(f[1], 0.0, 3e-6 * weight);
  }
}

TEST_F(ClothTest, ExplicitStepsFailBeyondTwoOverOmegaMaxAndSaySo) {
  // the chain's Gershgorin bound 2 / sqrt(2 * 2k / m) = sqrt(m / k) is tight:
  // substeps below it stay bounded, above it the library reports the blow-up
  const int n = 11;
  for (float k : {100.0f, 1000.0f}) {
    ClothParams p;
    p.k_stretch = k;
    p.substeps = 1;
    const double bound = std::sqrt(0.01 / k);
    for (double factor : {0.9, 1.2}) {
      Cloth c(ctx(), chain_mesh(n), p, {0}, std::vector<float>(n, 0.01f), chain_springs(n));
      EXPECT_NEAR(c.stable_substep(), bound, 1e-9);
      bool failed = false;
      std::string msg;
      try {
        for (int s = 0; s < 3000; ++s) c.step(float(factor * bound));
      } catch (const Error& e) {
        failed = true;
        msg = e.what();
      }
      EXPECT_EQ(failed, factor > 1) << "k " << k << ", dt = " << factor << " x bound";
      if (failed) {
        EXPECT_NE(msg.find("2/omega_max"), std::string::npos) << msg;
      }
    }
  }
}

TEST_F(ClothTest, StabilityMapExplicitFailsWhereTheBoundSaysXpbdStaysBounded) {
  // stiffness x substep over the chain (11 nodes of 0.01 kg, top pinned,
  // released from rest length): the explicit integrator must fail exactly
  // beyond dt = 2/omega_max = sqrt(m/k) and say so; XPBD (10 Jacobi
  // iterations) must stay bounded (finite, strain below 50 %) everywhere, up
  // to 30x the bound
  const int n = 11;
  const char* csv = std::getenv("SOAK_CLOTH_STABILITY_CSV");
  FILE* out = csv ? std::fopen(csv, "w") : nullptr;
  if (out) std::fprintf(out, "integrator,k,dt_over_bound,dt,failed,max_strain\n");
  for (float k : {100.0f, 1000.0f, 10000.0f, 100000.0f})
    for (double dt : {1e-4, 3e-4, 1.5e-3, 5e-3, 1.5e-2})  // none within 5 % of a bound
      for (ClothIntegrator integ : {ClothIntegrator::Explicit, ClothIntegrator::Xpbd}) {
        ClothParams p;
        p.k_stretch = k;
        p.substeps = 1;
        p.integrator = integ;
        p.xpbd_iterations = 10;
        const double bound = std::sqrt(0.01 / k), factor = dt / bound;
        Cloth c(ctx(), chain_mesh(n), p, {0}, std::vector<float>(n, 0.01f), chain_springs(n));
        bool failed = false;
        double strain = 0;
        const int steps = int(std::min(3000.0, 1.0 / dt) + 10);  // a second of motion or 3000 steps
        try {
          for (int s = 0; s < steps; ++s) strain = std::max(strain, c.step(float(dt)).max_strain);
        } catch (const Error& e) {
          failed = true;
          EXPECT_NE(std::string(e.what()).find("2/omega_max"), std::string::npos) << e.what();
        }
        const bool xpbd = integ == ClothIntegrator::Xpbd;
        if (out) std::fprintf(out, "%s,%g,%g,%g,%d,%g\n", xpbd ? "xpbd" : "explicit", k, factor, dt, failed, strain);
        if (xpbd) {
          EXPECT_FALSE(failed) << "XPBD, k " << k << ", dt " << factor << " x bound";
          EXPECT_LT(strain, 0.5) << "XPBD, k " << k << ", dt " << factor << " x bound";
        } else {
          EXPECT_EQ(failed, factor > 1) << "explicit, k " << k << ", dt " << factor << " x bound";
        }
      }
  if (out) std::fclose(out);
}

TEST_F(ClothTest, XpbdChainSettlesNearTheStaticSag) {
  // converged XPBD has the spring network's equilibrium; with a finite
  // iteration count it is softer.  Measured and bounded here.
  const int n = 11;
  ClothParams p;
  p.k_stretch = 100;
  p.air_damping = 4.0f;
  p.substeps = 10;
  p.xpbd_iterations = 40;
  p.integrator = ClothIntegrator::Xpbd;
  Cloth c(ctx(), chain_mesh(n), p, {0}, std::vector<float>(n, 0.01f), chain_springs(n));
  for (int s = 0; s < 600; ++s) c.step(0.01f);
  const double stretch = -(c.positions()[n - 1][2] - (-0.1 * (n - 1)));
  const double expect = 0.01 * 9.81 * 55 / 100;
  std::printf("XPBD chain: stretch %.3f mm (static %.3f mm)\n", 1e3 * stretch, 1e3 * expect);
  EXPECT_NEAR(stretch, expect, 0.02 * expect);  // measured 0.69 % (54.328 / 53.955 mm) on pocl; 3x that
}

TEST_F(ClothTest, LiquidQuantaOnTheDeviceMakeBothIntegratorsHeavier) {
  // the liquid a node holds is device quanta (written here as a porous stage
  // would, then liquid_changed()); both integrators' node mass is dry + liquid:
  // the chain holding its own dry mass again sags twice (107.91 mm)
  const int n = 11;
  for (ClothIntegrator integ : {ClothIntegrator::Explicit, ClothIntegrator::Xpbd}) {
    ClothParams p;
    p.k_stretch = 100;
    p.air_damping = 4.0f;
    p.substeps = integ == ClothIntegrator::Xpbd ? 10 : 20;
    p.xpbd_iterations = 60;
    p.integrator = integ;
    Cloth c(ctx(), chain_mesh(n), p, {0}, std::vector<float>(n, 0.01f), chain_springs(n));
    c.set_quantum(0.01 / (1u << 20));
    c.liquid_quanta().fill(cl_uint(1u << 20), n);
    c.liquid_changed();
    EXPECT_EQ(c.total_liquid_quanta(), uint64_t(n) << 20);
    EXPECT_NEAR(c.masses()[3], 0.02f, 1e-7f);
    for (int s = 0; s < 600; ++s) c.step(0.01f);
    const double stretch = -(c.positions()[n - 1][2] - (-0.1 * (n - 1)));
    const double expect = 0.02 * 9.81 * 55 / 100;
    std::printf("%s chain holding its dry mass: stretch %.3f mm (static %.3f mm)\n",
                integ == ClothIntegrator::Xpbd ? "XPBD" : "explicit", 1e3 * stretch, 1e3 * expect);
    // measured on pocl: explicit 107.908 mm (2e-5), XPBD 108.190 mm (0.26 %); about 3x those
    EXPECT_NEAR(stretch, expect, (integ == ClothIntegrator::Xpbd ? 0.008 : 1e-4) * expect);
  }
}

TEST_F(ClothTest, SheetDrapesOverASphereWithoutEnteringIt) {
  // the seed paper's Fig. 4 set-up, reduced: a 1 m sheet (21 x 21 nodes)
  // dropped from 0.2 m above a sphere of radius 0.3 m onto a floor; both
  // integrators: no node ever inside the sphere or below the floor by more
  // than the cloth's thickness, the centre comes to rest on the top
  for (ClothIntegrator integ : {ClothIntegrator::Explicit, ClothIntegrator::Xpbd}) {
    const float o[3] = {-0.5f, -0.5f, 0.5f}, u[3] = {1, 0, 0}, v[3] = {0, 1, 0};
    ClothMesh mesh = make_grid_mesh(o, u, v, 21, 21);
    ClothParams p;
    p.integrator = integ;
    p.k_stretch = 500, p.k_shear = 50, p.k_bend = 1;
    p.air_damping = 1.0f;
    p.substeps = 20;
    p.thickness = 0.01f;
    p.friction = 0.5f;
    p.shapes = {cl_float4{{0, 0, 0, 2.0f}}, cl_float4{{0.3f, 0, 0, 0}},  // sphere at the origin
                cl_float4{{0, 0, -0.3f, 3.0f}}, cl_float4{{0, 0, 1, 0}}};  // floor z = -0.3
    Cloth c(ctx(), mesh, p, {});
    ASSERT_GT(c.stable_substep(), 1e-3 / 20 * 1.1);
    double deepest = 0;
    for (int s = 0; s < 150; ++s) {  // 1.5 s
      c.step(0.01f);
      for (const Point& q : c.positions()) {
        const double r = std::sqrt(double(q[0]) * q[0] + double(q[1]) * q[1] + double(q[2]) * q[2]);
        deepest = std::max({deepest, 0.3 - r, -0.3 - double(q[2])});
      }
    }
    const char* name = integ == ClothIntegrator::Xpbd ? "XPBD" : "explicit";
    EXPECT_LE(deepest, 1e-4) << name << ": a node entered the sphere or the floor";
    const Point top = c.positions()[10 * 21 + 10];
    EXPECT_NEAR(top[2], 0.31f, 2e-3) << name << ": the centre rests on the sphere at R + thickness";
    EXPECT_LT(std::fabs(c.velocities()[10 * 21 + 10][2]), 0.05f) << name;
    // the rim hangs below the sphere's equator: the sheet draped
    EXPECT_LT(c.positions()[0][2], 0.0f) << name;
  }
}

TEST_F(ClothTest, SheetRestsOnAPlaneAndDrapesAMeshOfTriangles) {
  // collision triangles (a two-sided shell): a plane given as two triangles,
  // then a closed cube of 12; no node may come closer than the thickness
  // (less round-off), and the sheet's centre rests at the thickness above
  const float th = 0.01f;
  auto run = [&](const std::vector<std::array<Point, 3>>& tris, float z0, auto&& inside, float rest_z) {
    const float o[3] = {-0.5f, -0.5f, z0}, u[3] = {1, 0, 0}, v[3] = {0, 1, 0};
    ClothMesh mesh = make_grid_mesh(o, u, v, 21, 21);
    ClothParams p;
    p.integrator = ClothIntegrator::Xpbd;
    p.k_stretch = 500, p.k_shear = 50, p.k_bend = 1;
    p.air_damping = 1.0f;
    p.thickness = th;
    p.friction = 0.5f;
    p.triangles = tris;
    Cloth c(ctx(), mesh, p, {});
    int bad = 0;
    for (int s = 0; s < 120; ++s) {
      c.step(0.01f);
      for (const Point& q : c.positions()) bad += inside(q) ? 1 : 0;
    }
    EXPECT_EQ(bad, 0) << "node-steps inside the shell";
    EXPECT_NEAR(c.positions()[10 * 21 + 10][2], rest_z, 2e-3);
    EXPECT_LT(std::fabs(c.velocities()[10 * 21 + 10][2]), 0.05f);
    return c.positions();
  };
  // the plane z = 0, [-1, 1]^2
  const Point p00{-1, -1, 0}, p10{1, -1, 0}, p11{1, 1, 0}, p01{-1, 1, 0};
  std::vector<Point> flat = run({{p00, p10, p11}, {p00, p11, p01}}, 0.2f,
                                [&](const Point& q) { return q[2] < th - 1e-4f; }, th);
  for (const Point& q : flat) EXPECT_NEAR(q[2], th, 2e-3);
  // a cube [-0.2, 0.2]^3 from 8 corners and 12 triangles
  const float a = 0.2f;
  std::vector<Point> V;
  for (int k = 0; k < 8; ++k) V.push_back({k & 1 ? a : -a, k & 2 ? a : -a, k & 4 ? a : -a});
  const int F[12][3] = {{0, 1, 3}, {0, 3, 2}, {4, 6, 7}, {4, 7, 5}, {0, 4, 5}, {0, 5, 1},
                        {2, 3, 7}, {2, 7, 6}, {0, 2, 6}, {0, 6, 4}, {1, 5, 7}, {1, 7, 3}};
  std::vector<std::array<Point, 3>> cube;
  for (const auto& f : F) cube.push_back({V[f[0]], V[f[1]], V[f[2]]});
  std::vector<Point> draped = run(cube, 0.4f, [&](const Point& q) {
    double d2 = 0;  // squared distance from the (solid) cube
    for (int k = 0; k < 3; ++k) d2 += std::pow(std::max(0.0, std::fabs(double(q[k])) - a), 2);
    return std::sqrt(d2) < th - 1e-4;
  }, a + th);
  EXPECT_LT(draped[0][2], 0.0f);  // the corners hang down the sides
}

TEST_F(ClothTest, FrictionHoldsASheetOnAnInclineOnlyBelowItsAngle) {
  // a small sheet on a 20 degree incline: it stays with mu = 0.5 > tan 20 = 0.36
  // and slides with mu = 0.2
  const double th = 20 * M_PI / 180;
  for (float mu : {0.5f, 0.2f}) {
    const float o[3] = {-0.05f, -0.05f, 0.011f}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0};
    ClothMesh mesh = make_grid_mesh(o, u, v, 5, 5);
    // rotate the sheet onto the incline (about y), the plane through the origin
    for (Point& q : mesh.vertices) {
      const double x = q[0], z = q[2];
      q[0] = float(x * std::cos(th) + z * std::sin(th));
      q[2] = float(-x * std::sin(th) + z * std::cos(th));
    }
    ClothParams p;
    p.k_stretch = 200, p.k_shear = 20, p.k_bend = 1;
    p.substeps = 20;
    p.thickness = 0.01f;
    p.friction = mu;
    p.shapes = {cl_float4{{0, 0, 0, 3.0f}}, cl_float4{{float(std::sin(th)), 0, float(std::cos(th)), 0}}};
    Cloth c(ctx(), mesh, p, {});
    const Point start = c.positions()[12];
    for (int s = 0; s < 50; ++s) c.step(0.01f);  // 0.5 s: sliding at g (sin - mu cos) covers > 0.1 m
    const Point end = c.positions()[12];
    const double moved = std::hypot(end[0] - start[0], end[2] - start[2]);
    if (mu > std::tan(th))
      EXPECT_LT(moved, 0.01) << "mu " << mu << ": the sheet slid";  // it settles by ~3 mm
    else
      EXPECT_GT(moved, 0.1) << "mu " << mu << ": the sheet stuck";  // g (sin - mu cos) t^2 / 2 = 0.19 m
  }
}

TEST_F(ClothTest, SelfCollisionKeepsALayerFromPassingThroughAnother) {
  // one cloth of two sheets (9 x 9 nodes, 0.04 m apart in the grid): the
  // lower one lies on a floor, the upper one, offset by half a cell, falls on
  // it from 0.1 m.  With self-collision at d = 0.75 x spacing the upper sheet
  // comes to rest on the lower one; without it, it falls through to the floor.
  const float sp = 0.04f;
  auto two_sheets = [&] {
    ClothMesh m;
    for (int layer = 0; layer < 2; ++layer) {
      const float o[3] = {layer ? sp / 2 : 0.0f, layer ? sp / 2 : 0.0f, layer ? 0.1f : 0.0051f};
      const float u[3] = {8 * sp, 0, 0}, v[3] = {0, 8 * sp, 0};
      ClothMesh g = make_grid_mesh(o, u, v, 9, 9);
      const uint32_t base = uint32_t(m.vertices.size());
      m.vertices.insert(m.vertices.end(), g.vertices.begin(), g.vertices.end());
      for (auto t : g.triangles) m.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
    }
    return m;
  };
  for (float d : {0.0f, 0.75f * sp}) {
    ClothParams p;
    p.integrator = ClothIntegrator::Xpbd;
    p.k_stretch = 200, p.k_shear = 20, p.k_bend = 2;
    p.air_damping = 2.0f;
    p.substeps = 10;
    p.thickness = 0.005f;
    p.shapes = {cl_float4{{0, 0, 0, 3.0f}}, cl_float4{{0, 0, 1, 0}}};  // the floor z = 0
    p.self_distance = d;
    Cloth c(ctx(), two_sheets(), p, {});
    for (int s = 0; s < 100; ++s) c.step(0.01f);  // 1 s
    std::vector<Point> x = c.positions();
    double upper_min = 1e9, lower_max = -1e9, gap = 1e9;
    for (size_t j = 0; j < 81; ++j) lower_max = std::max<double>(lower_max, x[j][2]);
    for (size_t i = 81; i < 162; ++i) {
      upper_min = std::min<double>(upper_min, x[i][2]);
      for (size_t j = 0; j < 81; ++j)
        gap = std::min(gap, std::sqrt(double(x[i][0] - x[j][0]) * (x[i][0] - x[j][0]) +
                                      double(x[i][1] - x[j][1]) * (x[i][1] - x[j][1]) +
                                      double(x[i][2] - x[j][2]) * (x[i][2] - x[j][2])));
    }
    // offset by half a cell, the upper nodes settle in the lower sheet's
    // holes, d from their four lower neighbours: sqrt(d^2 - (sp/sqrt 2)^2) =
    // 9.6 mm above them
    if (d > 0) {
      EXPECT_GT(upper_min, lower_max + 0.005) << "the upper sheet passed through the lower one";
      EXPECT_GT(gap, 0.9 * d) << "nodes of the two layers closer than the self-collision distance";
    } else {
      EXPECT_LT(upper_min, lower_max + 0.002) << "without self-collision the sheet should fall through (not a test)";
    }
  }
}

TEST_F(ClothTest, SmallXpbdRunWithEveryShapeAndSelfCollision) {
  // every cloth kernel in a few steps, small enough for the oclgrind run:
  // XPBD with its dashpots, the four shape kinds, self-collision, wet; nodes stay finite and outside
  const float o[3] = {-0.1f, -0.1f, 0.3f}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 5, 5);
  ClothParams p;
  p.integrator = ClothIntegrator::Xpbd;
  p.spring_damping = 0.1f;
  p.substeps = 2;
  p.xpbd_iterations = 4;  // past kXpbdChebyshevStart: the extrapolation's branches run too
  p.self_distance = 0.04f;
  p.adhesion = 3.0f;  // wet: the shapes' and the layers' adhesion paths too
  p.shapes = {cl_float4{{0, 0, 0.1f, 2.0f}}, cl_float4{{0.15f, 0, 0, 0}},         // sphere
              cl_float4{{0.3f, 0.3f, 0, 1.0f}}, cl_float4{{0.4f, 0.4f, 0.1f, 0}},  // box obstacle
              cl_float4{{0, 0, -0.05f, 3.0f}}, cl_float4{{0, 0, 1, 0}},            // floor
              cl_float4{{-1, -1, -1, 4.0f}}, cl_float4{{1, 1, 1, 0}}};             // container
  Cloth c(ctx(), mesh, p, {0});  // one pin: the pinned branches of predict and velocity
  c.set_capacity(std::vector<float>(c.nodes(), 0.004f));
  c.set_liquid_mass(std::vector<float>(c.nodes(), 0.003f));
  for (int s = 0; s < 5; ++s) c.step(0.02f);
  for (const Point& q : c.positions()) {
    for (int a = 0; a < 3; ++a) ASSERT_TRUE(std::isfinite(q[a]));
    const double r = std::sqrt(double(q[0]) * q[0] + double(q[1]) * q[1] + double(q[2] - 0.1f) * (q[2] - 0.1f));
    EXPECT_GE(r, 0.15 + p.thickness - 1e-4);
    EXPECT_GE(q[2], -0.05f + p.thickness - 1e-4f);
  }
}

TEST_F(ClothTest, BadMeshesAndPinsAreClearErrors) {
  auto message = [&](auto&& f) {
    try {
      f();
    } catch (const Error& e) {
      EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT);
      return std::string(e.what());
    }
    return std::string("no error");
  };
  ClothMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}, {0, 0, 1}, {0, 0, -1}};
  m.triangles = {{0, 1, 2}, {0, 1, 3}};  // triangle 1 is a line
  EXPECT_NE(message([&] { check_cloth_mesh(m); }).find("triangle 1 is degenerate"), std::string::npos);
  m.triangles = {{0, 1, 2}, {0, 1, 4}, {1, 0, 5}};  // edge (0, 1) in three triangles
  EXPECT_NE(message([&] { check_cloth_mesh(m); }).find("triangle 2 shares edge (1, 0)"), std::string::npos);
  m.triangles = {{0, 1, 9}};
  EXPECT_NE(message([&] { check_cloth_mesh(m); }).find("triangle 0 names vertex 9"), std::string::npos);
  const float o[3] = {0, 0, 0}, u[3] = {1, 0, 0}, v[3] = {0, 1, 0};
  ClothMesh g = make_grid_mesh(o, u, v, 4, 4);
  EXPECT_NE(message([&] { Cloth(ctx(), g, ClothParams{}, {16}); }).find("node 16 does not exist"), std::string::npos);
  EXPECT_NE(message([&] { pin_preset(g, "left"); }).find("unknown preset 'left'"), std::string::npos);
  EXPECT_EQ(pin_preset(g, "corners"), (std::vector<uint32_t>{0, 3, 12, 15}));
  EXPECT_EQ(pin_preset(g, "all_edges").size(), 12u);
  const float lo[3] = {-1, -1, -1}, hi[3] = {0.1f, 2, 1};
  EXPECT_EQ(pin_box(g, lo, hi), (std::vector<uint32_t>{0, 4, 8, 12}));
  ClothParams bad;
  bad.k_stretch = -1;
  EXPECT_NE(message([&] { Cloth(ctx(), g, bad, {}); }).find("stiffness"), std::string::npos);
  // springs of a grid: 2 x 4 x 3 stretch, 2 x 9 shear, 2 x 4 x 2 bend
  size_t count[3] = {0, 0, 0};
  for (const Spring& s : build_springs(g)) ++count[size_t(s.kind)];
  EXPECT_EQ(count[0], 24u);
  EXPECT_EQ(count[1], 18u);
  EXPECT_EQ(count[2], 16u);
}

// A zero stiffness is no constraint.  (It was compliance 1e30: below a
// substep of ~54 us, 1e30 / h^2 overflowed to inf and inf * 0 made the chain
// NaN, blamed on the collision shapes or the pins.)  A horizontal chain at
// z = 0 (where float resolves the tiny moves of 50 us substeps), held at one
// end, falls freely for 20 ms: its springs, soft at such substeps, barely act.
TEST_F(ClothTest, XpbdZeroStiffnessIsNoConstraintAtTinySubsteps) {
  const int n = 11;
  ClothParams p;
  p.k_stretch = 100;
  p.k_bend = 0;
  p.substeps = 20;  // h = 50 us: 1e30 / h^2 = 4e38 is beyond a float
  p.xpbd_iterations = 10;
  p.integrator = ClothIntegrator::Xpbd;
  ClothMesh m;
  for (int i = 0; i < n; ++i) m.vertices.push_back({0.1f * i, 0.0f, 0.0f});
  std::vector<Spring> springs;
  for (int i = 0; i + 1 < n; ++i) springs.push_back({uint32_t(i), uint32_t(i + 1), 0.1f, SpringKind::Stretch});
  for (int i = 0; i + 2 < n; ++i) springs.push_back({uint32_t(i), uint32_t(i + 2), 0.2f, SpringKind::Bend});
  Cloth c(ctx(), m, p, {0}, std::vector<float>(n, 0.01f), springs);
  for (int s = 0; s < 20; ++s) ASSERT_NO_THROW(c.step(1e-3f)) << "step " << s;
  for (const Point& q : c.positions())
    for (float v : q) ASSERT_TRUE(std::isfinite(v));
  const double free_fall = 0.5 * 9.81 * 0.02 * 0.02;  // 1.96 mm
  const double drop = -c.positions()[n - 1][2];
  std::printf("zero bend stiffness, h = 50 us: the free end fell %.3f mm (free fall %.3f mm)\n", 1e3 * drop,
              1e3 * free_fall);
  EXPECT_NEAR(drop, free_fall, 0.01 * free_fall);  // measured 0.25 %
}

namespace {

// A 0.2 m sheet (11 x 11 nodes, 0.2 kg/m^2, XPBD) resting on a static shape,
// porous (capacity 0.3 kg/m^2, s = 1 or dry) with wet contact; the centre
// node's path after `t` s (docs/porous.md "Wet contact").
struct WetRun {
  double moved;  // m, the centre node's displacement
};
WetRun wet_run(soak::Context& ctx, const float o[3], const float u[3], const float v[3], std::vector<cl_float4> shapes,
               float mu_dry, float mu_wet, float adhesion, float saturation, double t,
               std::vector<std::array<Point, 3>> triangles = {}) {
  ClothMesh mesh = make_grid_mesh(o, u, v, 11, 11);
  ClothParams p;
  p.integrator = ClothIntegrator::Xpbd;
  p.k_stretch = 500, p.k_shear = 50, p.k_bend = 1;
  p.substeps = 10;
  p.thickness = 0.005f;
  p.friction = mu_dry, p.friction_wet = mu_wet, p.adhesion = adhesion;
  p.shapes = std::move(shapes);
  p.triangles = std::move(triangles);
  Cloth c(ctx, mesh, p, {});
  std::vector<float> cap(c.nodes(), 0.0f);
  for (const auto& tri : mesh.triangles) {
    const Point &a = mesh.vertices[tri[0]], &b = mesh.vertices[tri[1]], &d = mesh.vertices[tri[2]];
    const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
    const double e2[3] = {double(d[0]) - a[0], double(d[1]) - a[1], double(d[2]) - a[2]};
    const double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
    for (uint32_t k : tri) cap[k] += float(0.3 * 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz) / 3.0);
  }
  c.set_capacity(cap);
  std::vector<float> liquid(cap);
  for (float& l : liquid) l *= saturation;
  c.set_liquid_mass(liquid);
  const Point start = c.positions()[60];
  for (int s = 0; s < int(std::lround(t / 1e-3)); ++s) c.step(1e-3f);
  const Point end = c.positions()[60];
  return {std::sqrt(std::pow(double(end[0]) - start[0], 2) + std::pow(double(end[1]) - start[1], 2) +
                    std::pow(double(end[2]) - start[2], 2))};
}

}  // namespace

// Wet friction: on a 20-degree slope (tan = 0.364) a sheet with mu = 0.2
// slides (Coulomb: a = g (sin - mu cos) = 1.51 m/s^2, 0.19 m in 0.5 s); wet
// (s = 1, friction_wet 0.6) it holds; wet with friction_wet unset (the dry
// one) it slides as dry.
TEST_F(ClothTest, AWetSheetHoldsOnASlopeWhereTheDryOneSlides) {
  const double al = 20.0 * 3.14159265358979323846 / 180.0, ca = std::cos(al), sa = std::sin(al);
  // the plane through the origin with outward normal (-sin, 0, cos); the sheet on it at the thickness
  const float n[3] = {float(-sa), 0.0f, float(ca)};
  const float o[3] = {float(-0.1 * ca + 0.005 * n[0]), -0.1f, float(-0.1 * sa + 0.005 * n[2])};
  const float u[3] = {float(0.2 * ca), 0, float(0.2 * sa)}, v[3] = {0, 0.2f, 0};
  const std::vector<cl_float4> plane = {cl_float4{{0, 0, 0, 3.0f}}, cl_float4{{n[0], 0, n[2], 0}}};
  const WetRun dry = wet_run(ctx(), o, u, v, plane, 0.2f, 0.6f, 0.0f, 0.0f, 0.5);
  const WetRun wet = wet_run(ctx(), o, u, v, plane, 0.2f, 0.6f, 0.0f, 1.0f, 0.5);
  const WetRun unset = wet_run(ctx(), o, u, v, plane, 0.2f, -1.0f, 0.0f, 1.0f, 0.5);
  const double coulomb = 0.5 * 9.81 * (sa - 0.2 * ca) * 0.25;
  std::printf("on the slope for 0.5 s: dry %.4f m (Coulomb %.4f), wet %.5f m, wet without friction_wet %.4f m\n",
              dry.moved, coulomb, wet.moved, unset.moved);
  EXPECT_NEAR(dry.moved, coulomb, 0.15 * coulomb);  // measured +4.9 %
  EXPECT_LT(wet.moved, 0.01 * coulomb);
  EXPECT_NEAR(unset.moved, dry.moved, 0.05 * dry.moved);
}

// Capillary adhesion: a sheet under a ceiling (the half-space above z = 0.5)
// is held where adhesion x s exceeds its weight per area, (0.2 + 0.3 s)
// kg/m^2 x g = 4.9 Pa at s = 1: at 6 Pa it stays, at 4 Pa and dry it falls.
TEST_F(ClothTest, AWetSheetClingsToACeilingWhenAdhesionBeatsItsWeight) {
  const float o[3] = {-0.1f, -0.1f, 0.495f}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  const std::vector<cl_float4> ceiling = {cl_float4{{0, 0, 0.5f, 3.0f}}, cl_float4{{0, 0, -1, 0}}};
  const WetRun holds = wet_run(ctx(), o, u, v, ceiling, 0.3f, -1.0f, 6.0f, 1.0f, 0.3);
  const WetRun weak = wet_run(ctx(), o, u, v, ceiling, 0.3f, -1.0f, 4.0f, 1.0f, 0.3);
  const WetRun dry = wet_run(ctx(), o, u, v, ceiling, 0.3f, -1.0f, 6.0f, 0.0f, 0.3);
  std::printf("under the ceiling for 0.3 s: 6 Pa wet %.5f m, 4 Pa wet %.4f m, 6 Pa dry %.4f m (free fall 0.441)\n",
              holds.moved, weak.moved, dry.moved);
  EXPECT_LT(holds.moved, 1e-3);
  EXPECT_GT(weak.moved, 0.05);
  EXPECT_GT(dry.moved, 0.3);
}

// The same under a ceiling of mesh triangles (z = 0.5, 8 x 8 quads of 5 cm:
// the sheet's nodes lie under edges and corners shared by up to six
// triangles, and each is pulled once, toward the nearest).
TEST_F(ClothTest, AWetSheetClingsToAMeshCeilingWhenAdhesionBeatsItsWeight) {
  const float o[3] = {-0.1f, -0.1f, 0.495f}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  std::vector<std::array<Point, 3>> ceiling;
  for (int j = 0; j < 8; ++j)
    for (int i = 0; i < 8; ++i) {
      const float x0 = -0.2f + 0.05f * i, y0 = -0.2f + 0.05f * j, x1 = x0 + 0.05f, y1 = y0 + 0.05f;
      ceiling.push_back({Point{x0, y0, 0.5f}, Point{x1, y0, 0.5f}, Point{x1, y1, 0.5f}});
      ceiling.push_back({Point{x0, y0, 0.5f}, Point{x1, y1, 0.5f}, Point{x0, y1, 0.5f}});
    }
  const WetRun holds = wet_run(ctx(), o, u, v, {}, 0.3f, -1.0f, 6.0f, 1.0f, 0.3, ceiling);
  const WetRun weak = wet_run(ctx(), o, u, v, {}, 0.3f, -1.0f, 4.0f, 1.0f, 0.3, ceiling);
  const WetRun dry = wet_run(ctx(), o, u, v, {}, 0.3f, -1.0f, 6.0f, 0.0f, 0.3, ceiling);
  std::printf("under the mesh ceiling for 0.3 s: 6 Pa wet %.5f m, 4 Pa wet %.4f m, 6 Pa dry %.4f m (free fall 0.441)\n",
              holds.moved, weak.moved, dry.moved);
  EXPECT_LT(holds.moved, 1e-3);
  EXPECT_GT(weak.moved, 0.05);
  EXPECT_GT(dry.moved, 0.3);
}

namespace {

// soak_test::press_and_pull (wet_pull.hpp) on two layers of one mesh: the
// upper pinned, the lower 3d below it (so no node pair counts as fabric
// neighbours), self-collision at d = 1.5 cm.
double pull_apart(soak::Context& ctx, float adhesion, float saturation, bool lift = false) {
  const float d = soak_test::kWetPullDistance, a = 0.02f;
  const float u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  const float top[3] = {-0.1f, -0.1f, 0.5f}, low[3] = {-0.1f, -0.1f, 0.5f - 3 * d};
  ClothMesh up = make_grid_mesh(top, u, v, 11, 11), down = make_grid_mesh(low, u, v, 11, 11);
  ClothMesh mesh = up;
  const uint32_t n0 = uint32_t(up.vertices.size());
  mesh.vertices.insert(mesh.vertices.end(), down.vertices.begin(), down.vertices.end());
  for (auto t : down.triangles) mesh.triangles.push_back({t[0] + n0, t[1] + n0, t[2] + n0});
  mesh.nu = mesh.nv = 0;
  ClothParams p = soak_test::wet_pull_params(adhesion, lift, true);
  p.self_distance = d;
  std::vector<uint32_t> pins(n0);
  for (uint32_t k = 0; k < n0; ++k) pins[k] = k;
  Cloth c(ctx, mesh, p, pins);
  std::vector<float> cap(c.nodes(), 0.0f), area(c.nodes(), 0.0f);
  for (const auto& tri : mesh.triangles)
    for (uint32_t k : tri) area[k] += a * a / 2 / 3;
  for (size_t k = 0; k < cap.size(); ++k) cap[k] = 0.3f * area[k];
  c.set_capacity(cap);
  std::vector<float> liquid(cap);
  for (float& l : liquid) l *= saturation;
  c.set_liquid_mass(liquid);
  auto push = [&](float sign) {
    std::vector<cl_float4> f(c.nodes(), cl_float4{{0, 0, 0, 0}});
    for (size_t k = n0; k < f.size(); ++k) f[k].s[2] = sign * (0.2f + 0.3f * saturation) * area[k] * 9.81f;
    c.external_force().write(f);
  };
  double t = 0;
  auto run = [&](int steps) {
    for (int s = 0; s < steps; ++s, t += 1e-3) c.set_time(t), c.step(1e-3f);
  };
  auto centres = [&] {
    const std::vector<Point> x = c.positions();
    return std::pair<double, double>(x[60][2], x[n0 + 60][2]);
  };
  return soak_test::press_and_pull(push, run, centres, lift);
}

}  // namespace

// Cloth-cloth wet adhesion: pulled by its own wet weight (4.9 Pa), a wet
// sheet pressed under another stays with 6 Pa of adhesion, comes off with
// 4 Pa or none; dry, it comes off even with 6 Pa (docs/porous.md "Wet contact").
TEST_F(ClothTest, TwoWetSheetsStayTogetherWhereAdhesionBeatsTheirPull) {
  soak_test::expect_pulled([&](float adhesion, float s, bool lift) { return pull_apart(ctx(), adhesion, s, lift); });
}

// The form of it: the upper sheet's pins lift it slowly (1.5 cm at
// 5 cm/s, pin_motion) under gravity; the wet lower sheet (4.9 Pa of weight)
// pressed under it rises with it at 6 Pa of adhesion and is left behind
// without; dry, it is left behind at 6 Pa too.
TEST_F(ClothTest, AWetSheetLiftedSlowlyCarriesTheOneStuckUnderIt) {
  soak_test::expect_lifted([&](float adhesion, float s, bool lift) { return pull_apart(ctx(), adhesion, s, lift); });
}

// XPBD iterates on each substep's displacement (cloth_xpbd_predict), so its
// velocities keep their precision far from the origin.  A 17 x 17, 0.2 kg/m^2
// sheet of k = 20000 N/m pinned on its edges, 10 substeps of 0.1 ms, 40
// iterations, settled for 0.6 s: while it iterated on the float positions
// (v = (x - x_prev) / h) its pins read 5.9x its weight at z = 0.5 m, where a
// substep's fall under gravity is 1.6 float32 steps of the coordinates, and its
// centre sagged 3.66 mm against 1.93 mm at z = 0.
TEST_F(ClothTest, XpbdKeepsItsPrecisionFarFromTheOrigin) {
  struct Out {
    double pins, sag;
  };
  auto settle = [&](float z) {
    const float o[3] = {-0.1f, -0.1f, z}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
    const ClothMesh mesh = make_grid_mesh(o, u, v, 17, 17);
    ClothParams p;
    p.areal_density = 0.2f;
    p.k_stretch = 20000, p.k_shear = 2000, p.k_bend = 200;
    p.air_damping = 8.0f;
    p.substeps = 10, p.xpbd_iterations = 40;
    p.integrator = ClothIntegrator::Xpbd;
    Cloth c(ctx(), mesh, p, pin_preset(mesh, "all_edges"));
    double weight = 0;
    for (float q : c.masses()) weight += 9.81 * q;
    Out out{0, 0};
    const int steps = 600, averaged = 200;
    for (int s = 0; s < steps; ++s) {
      c.step(1e-3f);
      if (s < steps - averaged) continue;
      out.pins += c.pin_force()[2] / weight / averaged;
      out.sag += (z - c.positions()[8 * 17 + 8][2]) / averaged;
    }
    std::printf("z = %.1f m: pins carry %.5f x the weight, the centre sags %.4f mm\n", z, out.pins, 1e3 * out.sag);
    return out;
  };
  const Out origin = settle(0.0f);
  for (float z : {0.5f, 5.0f}) {
    const Out far = settle(z);
    // measured: the pins within 1.5e-4 of the sheet's at the origin, the sag within 5.7e-4 of its
    EXPECT_NEAR(far.pins, origin.pins, 5e-4) << z;
    EXPECT_NEAR(far.sag / origin.sag, 1.0, 2e-3) << z;
  }
  EXPECT_NEAR(origin.pins, 1.0, 5e-3);  // 0.9983: still settling (0.9999 after 1 s)
}
