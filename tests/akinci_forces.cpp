// Akinci non-pressure forces (surface tension, adhesion, boundary friction)
// against a double-precision CPU reference (Eigen) on a jittered block with
// per-particle masses beside a box of Akinci walls, the inputs (sorted state,
// lists, densities, psi) from the real neighbour search, boundary and DFSPH
// stages; plus momentum, the friction's sign and bad parameters.
#include "stages/akinci_forces.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "sph_reference.hpp"
#include "stages/boundary.hpp"
#include "stages/dfsph.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>

using namespace soak;
using Vec = Eigen::Vector3d;
using soak_test::grad_w;
using soak_test::vec;
using soak_test::w;

namespace {

class AkinciForcesTest : public soak_test::SoakTest {};

// Akinci et al. 2013, in the paper's own form (h^9, h^3.25).
double cohesion_c(double r, double h) {
  const double k = 32.0 / (M_PI * std::pow(h, 9)), s = std::pow(h - r, 3) * std::pow(r, 3);
  if (r > h) return 0.0;
  return 2 * r > h ? k * s : k * (2 * s - std::pow(h, 6) / 64);
}
double adhesion_a(double r, double h) {
  if (2 * r <= h || r > h) return 0.0;
  return 0.007 / std::pow(h, 3.25) * std::pow(std::max(0.0, -4 * r * r / h + 6 * r - 2 * h), 0.25);
}

struct Scene {
  float h = 0.02f;
  std::vector<Point> x, v, xb;
  std::vector<float> m;
  float dlo[3], dhi[3];
};

// A jittered 10^3 block (spacing h/2) with masses 0.8-1.2 m0 and random
// velocities in the corner of a box of walls, 1.8 r (0.45 h, +-0.05 h) from
// three of them: wall particles on both sides of h/2, where adhesion starts.
Scene block_in_box(bool per_particle_masses) {
  Scene s;
  const float r = s.h / 4, dx = 2 * r, gap = 1.8f * r, m0 = 1000.0f * dx * dx * dx;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> jit(-0.1f, 0.1f), vel(-0.3f, 0.3f), mass(0.8f, 1.2f);
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 10; ++j)
      for (int i = 0; i < 10; ++i) {
        s.x.push_back({gap + dx * (i + jit(rng)), gap + dx * (j + jit(rng)), gap + dx * (k + jit(rng))});
        s.v.push_back({vel(rng), vel(rng), vel(rng)});
        s.m.push_back(per_particle_masses ? m0 * mass(rng) : m0);
      }
  const float lo[3] = {0, 0, 0}, hi[3] = {0.12f, 0.12f, 0.14f};
  s.xb = sample_box(lo, hi, r);
  for (int a = 0; a < 3; ++a) s.dlo[a] = lo[a] - 1.5f * s.h, s.dhi[a] = hi[a] + 1.5f * s.h;
  return s;
}

// The scene on the device: the DFSPH stage sorts, lists and computes rho;
// velocities and masses are gathered into its sorted order here.
struct Device {
  NeighborSearch ns;
  Boundary walls;
  Dfsph fluid;
  size_t n;
  std::vector<cl_uint> perm;  // sorted -> caller index
  Buffer<cl_float4> v, v_out;
  Buffer<cl_float> m;
  Device(Context& ctx, const Scene& s)
      : ns(ctx, make_grid(s.dlo, s.dhi, s.h)), walls(ctx, ns, 1000.0f), fluid(ctx, ns, &walls, DfsphParams{}),
        n(s.x.size()), v(ctx, n, "test.v"), v_out(ctx, n, "test.v_out"), m(ctx, n, "test.m") {
    walls.set_points(s.xb);
    fluid.set_particles(s.x, s.v, s.m);
    fluid.sort_and_list();
    fluid.density_alpha();
    perm = ns.set(fluid.set()).perm.to_vector(n);
    std::vector<cl_float4> hv(n);
    std::vector<cl_float> hm(n);
    for (size_t i = 0; i < n; ++i) {
      const Point& p = s.v[perm[i]];
      hv[i] = cl_float4{{p[0], p[1], p[2], 0.0f}};
      hm[i] = s.m[perm[i]];
    }
    v.write(hv);
    m.write(hm);
  }
  FluidView view() {
    const NeighborLists& fb = ns.lists(fluid.set(), walls.set());
    return FluidView{&ns.set(fluid.set()).sorted_pos, &v, &m, &fluid.rho(), n, &ns.lists(fluid.set(), fluid.set()),
                     &ns.set(walls.set()).sorted_pos, &walls.psi(), &fb.offsets, &fb.indices, ns.grid().cell};
  }
  std::vector<Vec> by_caller(const Buffer<cl_float4>& b) const {
    std::vector<cl_float4> s = b.to_vector(n);
    std::vector<Vec> out(n);
    for (size_t i = 0; i < n; ++i) out[perm[i]] = Vec(s[i].s[0], s[i].s[1], s[i].s[2]);
    return out;
  }
};

// Each term per particle with unit coefficient, in double.
struct Reference {
  std::vector<double> rho;
  std::vector<Vec> normal, cohesion, curvature, adhesion, friction;
  std::vector<int> wall_neighbours;
  std::vector<double> closest_wall;
  std::vector<Vec> accel(const AkinciForceParams& p) const {
    std::vector<Vec> a(rho.size());
    for (size_t i = 0; i < a.size(); ++i)
      a[i] = p.surface_tension * (cohesion[i] + curvature[i]) + p.adhesion * adhesion[i] +
             p.boundary_viscosity * friction[i];
    return a;
  }
};

// Pairs closer than h (squared distances first: plain loops stay fast).
std::vector<std::vector<size_t>> pairs(const std::vector<Point>& q, const std::vector<Point>& t, double h) {
  std::vector<std::vector<size_t>> out(q.size());
  for (size_t i = 0; i < q.size(); ++i)
    for (size_t j = 0; j < t.size(); ++j) {
      double d0 = double(q[i][0]) - t[j][0], d1 = double(q[i][1]) - t[j][1], d2 = double(q[i][2]) - t[j][2];
      if (d0 * d0 + d1 * d1 + d2 * d2 < h * h) out[i].push_back(j);
    }
  return out;
}

// rho_i = sum_j m_j W_ij + sum_k psi_k W_ik, psi_k = rho0 / sum_l W_kl;
// n_i = h sum_j m_j / rho_j gW_ij; K_ij = 2 rho0 / (rho_i + rho_j);
// cohesion_i = -sum_j K_ij m_j C(r) x_ij / r; curvature_i = -sum_j K_ij (n_i - n_j);
// adhesion_i = -sum_k psi_k A(r) x_ik / r;
// friction_i = 10 sum_k psi_k / rho_i (v_i . x_ik) / (r^2 + 0.01 h^2) gW_ik.
Reference reference(const Scene& s) {
  const double h = s.h, rho0 = 1000.0;
  const size_t n = s.x.size();
  auto bb = pairs(s.xb, s.xb, h), ff = pairs(s.x, s.x, h), fb = pairs(s.x, s.xb, h);
  std::vector<double> psi(s.xb.size());
  for (size_t b = 0; b < psi.size(); ++b) {
    double sum = 0;
    for (size_t k : bb[b]) sum += w((vec(s.xb[b]) - vec(s.xb[k])).norm(), h);
    psi[b] = rho0 / sum;
  }
  Reference ref;
  ref.rho.assign(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j : ff[i]) ref.rho[i] += s.m[j] * w((vec(s.x[i]) - vec(s.x[j])).norm(), h);
    for (size_t k : fb[i]) ref.rho[i] += psi[k] * w((vec(s.x[i]) - vec(s.xb[k])).norm(), h);
  }
  ref.normal.assign(n, Vec::Zero());
  for (size_t i = 0; i < n; ++i)
    for (size_t j : ff[i]) ref.normal[i] += h * s.m[j] / ref.rho[j] * grad_w(vec(s.x[i]) - vec(s.x[j]), h);
  for (size_t i = 0; i < n; ++i) {
    Vec coh = Vec::Zero(), curv = Vec::Zero(), adh = Vec::Zero(), fr = Vec::Zero();
    for (size_t j : ff[i]) {
      const Vec d = vec(s.x[i]) - vec(s.x[j]);
      const double r = d.norm(), K = 2 * rho0 / (ref.rho[i] + ref.rho[j]);
      if (r > 1e-6 * h) coh -= K * s.m[j] * cohesion_c(r, h) * d / r;
      curv -= K * (ref.normal[i] - ref.normal[j]);
    }
    for (size_t k : fb[i]) {
      const Vec d = vec(s.x[i]) - vec(s.xb[k]);
      const double r = d.norm();
      if (r > 1e-6 * h) adh -= psi[k] * adhesion_a(r, h) * d / r;
      fr += 10 * psi[k] / ref.rho[i] * vec(s.v[i]).dot(d) / (r * r + 0.01 * h * h) * grad_w(d, h);
    }
    ref.cohesion.push_back(coh);
    ref.curvature.push_back(curv);
    ref.adhesion.push_back(adh);
    ref.friction.push_back(fr);
    ref.wall_neighbours.push_back(int(fb[i].size()));
    double closest = h;
    for (size_t k : fb[i]) closest = std::min(closest, (vec(s.x[i]) - vec(s.xb[k])).norm());
    ref.closest_wall.push_back(closest);
  }
  return ref;
}

// max that keeps a NaN once met (std::max(m, NaN) would drop it and pass the test)
double worse(double m, double e) { return std::isnan(m) || e <= m ? m : e; }
double max_norm(const std::vector<Vec>& a) {
  double m = 0;
  for (const Vec& x : a) m = worse(m, x.norm());
  return m;
}

// One apply against the reference; dt scales the largest change to 1 m/s
// (far above float rounding of v ~ 0.3 m/s).  Returns max |dv - dv_ref| / max |dv_ref|.
double check_against_reference(Context& ctx, const Scene& s, const Reference& ref, const AkinciForceParams& p) {
  Device dev(ctx, s);
  AkinciForces forces(ctx, p);
  EXPECT_TRUE(forces.active());
  const std::vector<Vec> a = ref.accel(p);
  const double amax = max_norm(a);
  EXPECT_GT(amax, 0.0) << "nothing to compare: not a test";
  const float dt = float(1.0 / amax);
  forces.apply(dev.view(), dt, dev.v_out);
  const std::vector<Vec> got = dev.by_caller(dev.v_out);
  double worst = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    const Vec want = vec(s.v[i]) + double(dt) * a[i];
    worst = worse(worst, (got[i] - want).norm());
  }
  worst /= double(dt) * amax;
  if (p.surface_tension > 0) {  // the normals too
    const std::vector<Vec> nrm = dev.by_caller(forces.normals());
    double en = 0;
    for (size_t i = 0; i < s.x.size(); ++i) en = worse(en, (nrm[i] - ref.normal[i]).norm());
    en /= max_norm(ref.normal);
    std::printf("normals: max error %.2e of the largest (|n| up to %.3f)\n", en, max_norm(ref.normal));
    EXPECT_LT(en, 1e-5);
  }
  std::printf("gamma %g beta %g nu %g: max |a| %.4g m/s^2, max error %.2e of it\n", double(p.surface_tension),
              double(p.adhesion), double(p.boundary_viscosity), amax, worst);
  return worst;
}

const Scene& shared_scene() {
  static const Scene s = block_in_box(true);
  return s;
}
const Reference& shared_reference() {
  static const Reference r = reference(shared_scene());
  return r;
}

}  // namespace

TEST_F(AkinciForcesTest, SurfaceTensionMatchesDoubleReference) {
  const Reference& ref = shared_reference();
  // both parts of the term matter here, so both are checked
  const double coh = max_norm(ref.cohesion), curv = max_norm(ref.curvature);
  std::printf("unit gamma: max |cohesion| %.4g, max |curvature| %.4g m/s^2\n", coh, curv);
  ASSERT_GT(std::min(coh, curv), 0.05 * std::max(coh, curv));
  AkinciForceParams p;
  p.surface_tension = 0.7f;
  EXPECT_LT(check_against_reference(ctx(), shared_scene(), ref, p), 1e-4);
}

TEST_F(AkinciForcesTest, AdhesionMatchesDoubleReference) {
  const Reference& ref = shared_reference();
  int touched = 0, inner = 0;  // particles with a boundary particle in (h/2, h], and within h/2
  for (const Vec& a : ref.adhesion) touched += a.norm() > 0;
  for (double d : ref.closest_wall) inner += d <= 0.5 * shared_scene().h;
  ASSERT_GT(touched, 100);
  ASSERT_GT(inner, 20) << "the zero of A below h/2 is not exercised";
  AkinciForceParams p;
  p.adhesion = 3.0f;
  EXPECT_LT(check_against_reference(ctx(), shared_scene(), ref, p), 1e-4);
}

TEST_F(AkinciForcesTest, BoundaryViscosityMatchesDoubleReference) {
  AkinciForceParams p;
  p.boundary_viscosity = 0.02f;
  EXPECT_LT(check_against_reference(ctx(), shared_scene(), shared_reference(), p), 1e-4);
}

TEST_F(AkinciForcesTest, AllTermsTogetherMatchDoubleReference) {
  AkinciForceParams p;
  p.surface_tension = 0.7f;
  p.adhesion = 3.0f;
  p.boundary_viscosity = 0.02f;
  EXPECT_LT(check_against_reference(ctx(), shared_scene(), shared_reference(), p), 1e-4);
}

TEST_F(AkinciForcesTest, SurfaceTensionConservesMomentumWithEqualMasses) {
  // F_ij = -gamma m^2 K_ij [C x_ij / r + (n_i - n_j) / m] is antisymmetric in
  // i, j for equal masses (K_ij symmetric, lists symmetric): sum_i m_i a_i = 0.
  // With unequal masses the paper's curvature term leaves
  // -gamma sum_{i<j} K_ij (m_i - m_j)(n_i - n_j): printed, not asserted.
  for (bool unequal : {false, true}) {
    Scene s = block_in_box(unequal);
    Device dev(ctx(), s);
    AkinciForceParams p;
    p.surface_tension = 1.0f;
    AkinciForces forces(ctx(), p);
    dev.v.fill(cl_float4{{0, 0, 0, 0}}, dev.n);
    forces.apply(dev.view(), 1.0f, dev.v_out);  // v_out = a
    const std::vector<Vec> a = dev.by_caller(dev.v_out);
    Vec total = Vec::Zero();
    double scale = 0;
    for (size_t i = 0; i < s.x.size(); ++i) {
      total += double(s.m[i]) * a[i];
      scale += double(s.m[i]) * a[i].norm();
    }
    std::printf("%s masses: |sum m a| / sum m |a| = %.2e\n", unequal ? "unequal" : "equal", total.norm() / scale);
    ASSERT_GT(scale, 0.0);
    if (!unequal) {
      EXPECT_LT(total.norm(), 1e-5 * scale);
    }
  }
}

TEST_F(AkinciForcesTest, BoundaryFrictionSlowsABlockSlidingAlongAFloor) {
  // An 8 x 8 x 3 block 2.2 r above a wide floor, all sliding at (0.4, 0.2, 0).
  Scene s;
  const float r = s.h / 4, dx = 2 * r, gap = 2.2f * r, m0 = 1000.0f * dx * dx * dx;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) {
        s.x.push_back({0.03f + i * dx, 0.03f + j * dx, gap + k * dx});
        s.v.push_back({0.4f, 0.2f, 0.0f});
        s.m.push_back(m0);
      }
  const float o[3] = {0, 0, 0}, u[3] = {0.16f, 0, 0}, vv[3] = {0, 0.16f, 0};
  s.xb = sample_plane(o, u, vv, r);
  for (int a = 0; a < 3; ++a) s.dlo[a] = -s.h, s.dhi[a] = 0.16f + s.h;
  Device dev(ctx(), s);
  AkinciForceParams p;
  p.boundary_viscosity = 0.01f;
  AkinciForces forces(ctx(), p);
  const float dt = 1e-3f;
  forces.apply(dev.view(), dt, dev.v_out);
  const std::vector<Vec> vout = dev.by_caller(dev.v_out);
  const std::vector<int> walls = reference(s).wall_neighbours;
  double power = 0;
  int near = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    const Vec v0 = vec(s.v[i]), a = (vout[i] - v0) / dt;
    power += a.dot(v0);
    if (walls[i] == 0) {
      EXPECT_EQ(a.norm(), 0.0) << "particle " << i << " feels a floor it does not reach";
      continue;
    }
    ++near;
    EXPECT_LT(a.dot(v0), 0.0) << "particle " << i << " is not slowed";
    // tangential speed lost, and the push along the floor opposes the motion
    EXPECT_LT(std::hypot(vout[i][0], vout[i][1]), std::hypot(v0[0], v0[1])) << "particle " << i;
    EXPECT_LT(a[0] * v0[0] + a[1] * v0[1], 0.0) << "particle " << i;
  }
  EXPECT_EQ(near, 64) << "the bottom layer (and only it) is within h of the floor";
  EXPECT_LT(power, 0.0);
}

TEST_F(AkinciForcesTest, InactiveForcesCopyTheVelocities) {
  const Scene& s = shared_scene();
  Device dev(ctx(), s);
  AkinciForces forces(ctx(), AkinciForceParams{});
  EXPECT_FALSE(forces.active());
  forces.apply(dev.view(), 1e-3f, dev.v_out);
  const std::vector<Vec> got = dev.by_caller(dev.v_out);
  for (size_t i = 0; i < s.x.size(); ++i) ASSERT_EQ(got[i], vec(s.v[i])) << "particle " << i;
  EXPECT_EQ(max_norm(dev.by_caller(forces.normals())), 0.0);
}

TEST_F(AkinciForcesTest, BadParametersAreRejected) {
  const float bad[] = {-1.0f, std::nanf(""), INFINITY};
  auto expect_invalid = [&](const AkinciForceParams& p, const char* what) {
    try {
      AkinciForces f(ctx(), p);
      ADD_FAILURE() << what << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT) << what << ": " << e.what();
    }
  };
  for (float b : bad) {
    AkinciForceParams p;
    p.surface_tension = b;
    expect_invalid(p, "surface tension");
    p = AkinciForceParams{};
    p.adhesion = b;
    expect_invalid(p, "adhesion");
    p = AkinciForceParams{};
    p.boundary_viscosity = b;
    expect_invalid(p, "boundary viscosity");
    p = AkinciForceParams{};
    p.rest_density = b;
    expect_invalid(p, "rest density");
  }
  AkinciForceParams zero_density;
  zero_density.rest_density = 0.0f;
  expect_invalid(zero_density, "rest density 0");
  // a bad step, and the output aliasing the input
  Scene s = block_in_box(true);
  Device dev(ctx(), s);
  AkinciForceParams p;
  p.adhesion = 1.0f;
  AkinciForces f(ctx(), p);
  for (float dt : bad) {
    try {
      f.apply(dev.view(), dt, dev.v_out);
      ADD_FAILURE() << "dt " << dt << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT) << e.what();
    }
  }
  EXPECT_THROW(f.apply(dev.view(), 1e-3f, dev.v), Error);
}
