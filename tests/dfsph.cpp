// DFSPH kernels against a double-precision CPU reference (Eigen) on a small
// block next to Akinci walls, plus mass, determinism and bad input.
#include "stages/dfsph.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/seeding.hpp"
#include "sph_reference.hpp"

#include <Eigen/Dense>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <random>

using namespace soak;
using Vec = Eigen::Vector3d;
using soak_test::grad_w;
using soak_test::vec;
using soak_test::w;

namespace {

class DfsphTest : public soak_test::SoakTest {};


// A jittered block of fluid with per-particle masses beside a box of walls.
struct Scene {
  float r = 0.005f, h = 0.02f;
  std::vector<Point> x, v, xb;
  std::vector<float> m;
  float lo[3] = {0, 0, 0}, hi[3] = {0.12f, 0.12f, 0.2f};
  float dlo[3] = {-0.03f, -0.03f, -0.03f}, dhi[3] = {0.15f, 0.15f, 0.23f};
  explicit Scene(int n_side = 10) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> jit(-0.1f, 0.1f), vel(-0.3f, 0.3f), mass(0.8f, 1.2f);
    const float dx = 2 * r, gap = 2.2f * r, m0 = 1000.0f * dx * dx * dx;
    for (int k = 0; k < n_side; ++k)
      for (int j = 0; j < n_side; ++j)
        for (int i = 0; i < n_side; ++i) {
          x.push_back({gap + dx * (i + jit(rng)), gap + dx * (j + jit(rng)), gap + dx * (k + jit(rng))});
          v.push_back({vel(rng), vel(rng), vel(rng)});
          m.push_back(m0 * mass(rng));
        }
    xb = sample_box(lo, hi, r);
  }
};

// A Scene on the device: search, walls and solver.
struct Solver {
  NeighborSearch ns;
  Boundary walls;
  Dfsph fluid;
  Solver(Context& ctx, const Scene& s, const DfsphParams& p, bool with_velocities)
      : ns(ctx, make_grid(s.dlo, s.dhi, s.h)), walls(ctx, ns, 1000.0f), fluid(ctx, ns, &walls, p) {
    walls.set_points(s.xb);
    fluid.set_particles(s.x, with_velocities ? s.v : std::vector<Point>{}, s.m);
  }
};

struct Reference {
  std::vector<double> rho, alpha, psi;
};

// rho_i = sum_j m_j W_ij + sum_k psi_k W_ik; alpha_i = rho_i / (|G|^2 + m_i sum_j m_j |gW_ij|^2)
Reference reference(const Scene& s) {
  Reference ref;
  const double h = s.h;
  for (size_t b = 0; b < s.xb.size(); ++b) {
    double sum = 0;
    for (const Point& k : s.xb) sum += w((vec(s.xb[b]) - vec(k)).norm(), h);
    ref.psi.push_back(1000.0 / sum);
  }
  for (size_t i = 0; i < s.x.size(); ++i) {
    double rho = 0, sq = 0;
    Vec g = Vec::Zero();
    for (size_t j = 0; j < s.x.size(); ++j) {
      Vec d = vec(s.x[i]) - vec(s.x[j]);
      if (d.norm() >= h) continue;
      rho += s.m[j] * w(d.norm(), h);
      Vec gw = s.m[j] * grad_w(d, h);
      g += gw;
      sq += s.m[i] / s.m[j] * gw.squaredNorm();
    }
    for (size_t k = 0; k < s.xb.size(); ++k) {
      Vec d = vec(s.x[i]) - vec(s.xb[k]);
      if (d.norm() >= h) continue;
      rho += ref.psi[k] * w(d.norm(), h);
      g += ref.psi[k] * grad_w(d, h);
    }
    ref.rho.push_back(rho);
    ref.alpha.push_back(rho / (g.squaredNorm() + sq));
  }
  return ref;
}

template <class T>
std::vector<T> user_order(NeighborSearch& ns, size_t set, const Buffer<T>& sorted, size_t n) {
  // the first sort_and_list() maps sorted -> caller index through perm
  std::vector<T> s = sorted.to_vector(n);
  std::vector<cl_uint> perm = ns.set(set).perm.to_vector(n);
  std::vector<T> out(n);
  for (size_t i = 0; i < n; ++i) out[perm[i]] = s[i];
  return out;
}

}  // namespace

TEST_F(DfsphTest, DensityAndAlphaMatchDoubleReference) {
  Scene s;
  NeighborSearch ns(ctx(), make_grid(s.dlo, s.dhi, s.h));
  Boundary b(ctx(), ns, 1000.0f);
  b.set_points(s.xb);
  Dfsph f(ctx(), ns, &b, DfsphParams{});
  f.set_particles(s.x, s.v, s.m);
  f.sort_and_list();
  f.density_alpha();
  Reference ref = reference(s);
  std::vector<float> rho = user_order(ns, f.set(), f.rho(), s.x.size());
  std::vector<float> alpha = user_order(ns, f.set(), f.alpha(), s.x.size());
  double er = 0, ea = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    er = std::max(er, std::fabs(rho[i] - ref.rho[i]) / ref.rho[i]);
    ea = std::max(ea, std::fabs(alpha[i] - ref.alpha[i]) / ref.alpha[i]);
  }
  EXPECT_LT(er, 1e-5);
  EXPECT_LT(ea, 1e-4);  // alpha divides by a sum of squares of gradient sums
}

namespace {

// One iteration of solve(mode) from random velocities against the reference;
// with omega > 0 (the density solve's projected Jacobi), two, so the second
// may lower a pressure the first set.
void check_one_iteration(Context& ctx, uint32_t mode, bool cache_gradients = true, float omega = 0.0f) {
  Scene s;
  NeighborSearch ns(ctx, make_grid(s.dlo, s.dhi, s.h));
  Boundary b(ctx, ns, 1000.0f);
  b.set_points(s.xb);
  DfsphParams p;
  p.dt = 1e-3f;
  p.min_iterations = 1;
  const uint32_t iterations = omega > 0.0f ? 2 : 1;
  p.max_iterations = iterations;
  p.warm_start = false;
  p.cache_gradients = cache_gradients;
  p.projected_jacobi = omega;
  Dfsph f(ctx, ns, &b, p);
  f.set_particles(s.x, s.v, s.m);
  f.sort_and_list();
  f.density_alpha();
  DfsphStepStats st = f.solve(mode);
  EXPECT_EQ(mode ? st.density_iterations : st.divergence_iterations, iterations);
  EXPECT_FALSE(mode ? st.density_converged : st.divergence_converged);  // random velocities: far beyond tolerance
  // reference: kappa_i = e_i alpha_i / dt^2 with e_i = max(rho_i + dt Drho_i/Dt - rho0, 0)
  // (density) or max(Drho_i/Dt, 0) dt for particles with >= 20 neighbours (divergence), then
  // v_i -= dt [sum_j m_j (k_i/rho_i + k_j/rho_j) gW_ij + (k_i/rho_i) sum_k psi_k gW_ik];
  // projected: kappa_i = max(K_i + omega e_i alpha_i / dt^2, 0) - K_i with the signed e_i
  // and K_i the kappa applied so far
  Reference ref = reference(s);
  const double dt = p.dt, h = s.h;
  const size_t n = s.x.size();
  std::vector<Vec> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = vec(s.v[i]);
  std::vector<double> K(n, 0.0);
  double scale = 0;
  size_t lowered = 0;  // the second iteration's negative increments: the projection at work
  for (uint32_t it = 0; it < iterations; ++it) {
    std::vector<double> kappa(n);
    for (size_t i = 0; i < n; ++i) {
      double rate = 0;
      int neighbours = -1;  // i itself is not counted
      for (size_t j = 0; j < n; ++j) {
        Vec d = vec(s.x[i]) - vec(s.x[j]);
        if (d.norm() < h) rate += s.m[j] * (v[i] - v[j]).dot(grad_w(d, h)), ++neighbours;
      }
      for (size_t k = 0; k < s.xb.size(); ++k) {
        Vec d = vec(s.x[i]) - vec(s.xb[k]);
        if (d.norm() < h) rate += ref.psi[k] * v[i].dot(grad_w(d, h)), ++neighbours;
      }
      const double raw = ref.rho[i] + dt * rate - 1000.0;
      double e = mode ? std::max(raw, 0.0) : (neighbours >= 20 ? std::max(rate, 0.0) * dt : 0);
      kappa[i] = e * ref.alpha[i] / (dt * dt);
      if (omega > 0) kappa[i] = std::max(K[i] + omega * raw * ref.alpha[i] / (dt * dt), 0.0) - K[i];
      lowered += kappa[i] < 0;
    }
    std::vector<Vec> next = v;
    for (size_t i = 0; i < n; ++i) {
      Vec a = Vec::Zero(), gb = Vec::Zero();
      for (size_t j = 0; j < n; ++j) {
        Vec d = vec(s.x[i]) - vec(s.x[j]);
        if (d.norm() < h) a += s.m[j] * (kappa[i] / ref.rho[i] + kappa[j] / ref.rho[j]) * grad_w(d, h);
      }
      for (size_t k = 0; k < s.xb.size(); ++k) {
        Vec d = vec(s.x[i]) - vec(s.xb[k]);
        if (d.norm() < h) gb += ref.psi[k] * grad_w(d, h);
      }
      a += kappa[i] / ref.rho[i] * gb;
      next[i] = v[i] - dt * a;
      scale = std::max(scale, (dt * a).norm());
      K[i] += kappa[i];
    }
    v = next;
  }
  std::vector<Point> got = f.velocities();
  double worst = 0;
  for (size_t i = 0; i < n; ++i) worst = std::max(worst, (vec(got[i]) - v[i]).norm());
  if (omega > 0) {
    std::printf("projected (%.2f): the second iteration lowered %zu of %zu pressures\n", double(omega), lowered, n);
    EXPECT_GT(lowered, 0u) << "the projection was not exercised";
  }
  ASSERT_GT(scale, 0.01) << "the iteration changed nothing: not a test";
  EXPECT_LT(worst, 1e-3 * scale) << "mode " << mode;  // float32 over ~40-term sums of large kappas
}

}  // namespace

TEST_F(DfsphTest, OneDensityIterationMatchesDoubleReference) { check_one_iteration(ctx(), 1); }
// two iterations of the projected solve (fluid.solver.projected_jacobi), cached and not
TEST_F(DfsphTest, ProjectedDensityIterationsMatchDoubleReference) {
  check_one_iteration(ctx(), 1, true, 0.5f);
  check_one_iteration(ctx(), 1, false, 0.5f);
}

TEST_F(DfsphTest, XsphAndGravityMatchDoubleReference) {
  // v_i' = v_i + c sum_j (m_j / rho_j) W_ij (v_j - v_i) + dt g (XSPH over the
  // fluid only: walls add no velocity to blend with)
  Scene s;
  NeighborSearch ns(ctx(), make_grid(s.dlo, s.dhi, s.h));
  Boundary b(ctx(), ns, 1000.0f);
  b.set_points(s.xb);
  DfsphParams p;
  p.dt = 1e-3f;
  p.xsph = 0.1f;
  Dfsph f(ctx(), ns, &b, p);
  f.set_particles(s.x, s.v, s.m);
  f.sort_and_list();
  f.density_alpha();
  f.nonpressure();
  Reference ref = reference(s);
  std::vector<Point> got = f.velocities();
  double worst = 0, scale = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    Vec dv = Vec::Zero();
    for (size_t j = 0; j < s.x.size(); ++j) {
      double r = (vec(s.x[i]) - vec(s.x[j])).norm();
      if (r < s.h) dv += s.m[j] / ref.rho[j] * w(r, s.h) * (vec(s.v[j]) - vec(s.v[i]));
    }
    Vec want = vec(s.v[i]) + 0.1 * dv + 1e-3 * Vec(0, 0, -9.81);
    worst = std::max(worst, (vec(got[i]) - want).norm());
    scale = std::max(scale, (want - vec(s.v[i])).norm());
  }
  ASSERT_GT(scale, 0.01) << "nothing changed: not a test";
  EXPECT_LT(worst, 1e-4 * scale);
}
TEST_F(DfsphTest, OneDivergenceIterationMatchesDoubleReference) { check_one_iteration(ctx(), 0); }
// the same iterations evaluating the kernel gradient in every pass (no per-pair cache)
TEST_F(DfsphTest, UncachedIterationsMatchDoubleReference) {
  check_one_iteration(ctx(), 0, false);
  check_one_iteration(ctx(), 1, false);
}

TEST_F(DfsphTest, ClosedBoxKeepsMassBitIdenticalAndRunsAreReproducible) {
  Scene s(8);
  std::vector<Point> last;
  for (int rep = 0; rep < 2; ++rep) {
    DfsphParams p;
    p.dt = 5e-4f;
    Solver sv(ctx(), s, p, false);
    Dfsph& f = sv.fluid;
    const double m0 = f.total_mass();
    for (int k = 0; k < 20; ++k) f.step();
    EXPECT_EQ(f.total_mass(), m0);  // bit for bit: masses only move with their particles
    std::vector<Point> x = f.positions();
    if (rep == 1) {
      ASSERT_EQ(x.size(), last.size());
      EXPECT_EQ(0, std::memcmp(x.data(), last.data(), x.size() * sizeof(Point))) << "two runs differ";
    }
    last = x;
  }
}

TEST_F(DfsphTest, BadParametersAndParticlesAreRejected) {
  Scene s(3);
  NeighborSearch ns(ctx(), make_grid(s.dlo, s.dhi, s.h));
  for (float dt : {0.0f, -1.0f, std::nanf("")}) {
    DfsphParams p;
    p.dt = dt;
    EXPECT_THROW(Dfsph(ctx(), ns, nullptr, p), Error);
  }
  DfsphParams p;
  p.min_iterations = 5;
  p.max_iterations = 2;
  EXPECT_THROW(Dfsph(ctx(), ns, nullptr, p), Error);
  Dfsph f(ctx(), ns, nullptr, DfsphParams{});
  std::vector<Point> x = s.x;
  x[3][1] = std::nanf("");
  EXPECT_THROW(f.set_particles(x, {}, {}), Error);
  EXPECT_THROW(f.set_particles(s.x, {Point{0, 0, 0}}, {}), Error);
  std::vector<float> m(s.x.size(), 1.0f);
  m[0] = -1.0f;
  EXPECT_THROW(f.set_particles(s.x, {}, m), Error);
  x = s.x;
  x[0][2] = 5.0f;  // outside the domain
  EXPECT_THROW(f.set_particles(x, {}, {}), Error);
  DfsphParams q;
  q.max_unconverged_steps = 0;
  EXPECT_THROW(Dfsph(ctx(), ns, nullptr, q), Error);
  // a boundary that was never given points
  Boundary empty(ctx(), ns, 1000.0f);
  Dfsph g(ctx(), ns, &empty, DfsphParams{});
  g.set_particles(s.x, {}, {});
  try {
    g.step();
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT) << e.what();
  }
}

TEST_F(DfsphTest, HydrostaticTankSettlesWithTheHydrostaticPressure) {
  // A 12 x 12 x 16 column (2,304 particles, r = 5 mm) placed 2.2 r from the
  // walls of a closed Akinci box, dt = 1 ms, XSPH c = 0.1, 1 s of settling.
  const float r = 0.005f, h = 4 * r, dx = 2 * r, gap = 2.2f * r;
  const int nxy = 12, nz = 16;
  const float L = 2 * gap + (nxy - 1) * dx, top = gap + (nz - 1) * dx, Hc = top + r;
  float lo[3] = {0, 0, 0}, hi[3] = {L, L, 2 * top}, dlo[3] = {-h, -h, -h}, dhi[3] = {L + h, L + h, 2 * top + h};
  NeighborSearch ns(ctx(), make_grid(dlo, dhi, h));
  Boundary b(ctx(), ns, 1000.0f);
  b.set_points(sample_box(lo, hi, r));
  DfsphParams p;
  p.dt = 1e-3f;
  p.xsph = 0.1f;
  p.has_container = true;
  std::copy(lo, lo + 3, p.container_min);
  std::copy(hi, hi + 3, p.container_max);
  Dfsph f(ctx(), ns, &b, p);
  std::vector<Point> x;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < nxy; ++j)
      for (int i = 0; i < nxy; ++i) x.push_back({gap + i * dx, gap + j * dx, gap + k * dx});
  f.set_particles(x, {}, {});
  const double m0 = f.total_mass(), sqrt_gh = std::sqrt(9.81 * Hc);
  auto speeds = [&](double& vmax, double& vmean) {
    vmax = vmean = 0;
    for (const Point& v : f.velocities()) {
      double s = vec(v).norm();
      vmax = std::max(vmax, s);
      vmean += s;
    }
    vmean /= double(x.size());
  };
  const int steps = 1000, average_from = 800;
  std::vector<double> p_avg(x.size(), 0.0);
  int not_converged = 0;
  double worst_density_error = 0;
  for (int s = 1; s <= steps; ++s) {
    DfsphStepStats st = f.step();
    not_converged += !st.density_converged;
    worst_density_error = std::max(worst_density_error, st.density_error);
    if (s == 1) {
      double vmax, vmean;
      speeds(vmax, vmean);
      EXPECT_LT(vmax, 0.05) << "quiet start: the first step throws particles";
    }
    if (s > average_from) {
      std::vector<float> pr = f.pressures();
      for (size_t i = 0; i < pr.size(); ++i) p_avg[i] += pr[i] / double(steps - average_from);
    }
  }
  EXPECT_EQ(not_converged, 0);
  EXPECT_LE(worst_density_error, p.density_tolerance);
  double vmax, vmean;
  speeds(vmax, vmean);
  EXPECT_LT(vmean, 0.01 * sqrt_gh) << "mean speed after 1 s";
  EXPECT_LT(vmax, 0.05 * sqrt_gh) << "max speed after 1 s";
  EXPECT_EQ(f.total_mass(), m0);
  // no particle left the box; pressure slope against depth away from walls and surface
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  std::vector<Point> pos = f.positions();
  for (size_t i = 0; i < pos.size(); ++i) {
    for (int a = 0; a < 3; ++a) ASSERT_TRUE(pos[i][a] > lo[a] && pos[i][a] < hi[a]) << "particle " << i << " escaped";
    const float px = pos[i][0], py = pos[i][1], pz = pos[i][2];
    if (px < gap + 3 * dx || px > L - gap - 3 * dx || py < gap + 3 * dx || py > L - gap - 3 * dx) continue;
    if (pz < gap + 3 * dx || pz > top - 3 * dx) continue;
    const double depth = top - pz;
    sx += depth;
    sy += p_avg[i];
    sxx += depth * depth;
    sxy += depth * p_avg[i];
    ++n;
  }
  ASSERT_GT(n, 100);
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  EXPECT_NEAR(slope / (1000.0 * 9.81), 1.0, 0.02) << "pressure slope " << slope << " Pa/m";
}

namespace {

// Dam break of Martin & Moyce (1952), n^2 = 2: a column a = 57.15 mm wide and
// 2a high in a 40 mm wide slab tank; returns the front Z = x_f / a at T =
// t sqrt(2g/a), every 10 steps.  The front is the 99.9th percentile of x, so
// a few splashed particles do not lead it.
struct DamBreak {
  static constexpr float a = 0.05715f;
  float r, box_hi[3];
  std::unique_ptr<NeighborSearch> ns;
  std::unique_ptr<Boundary> walls;
  std::unique_ptr<Dfsph> fluid;
  DamBreak(Context& ctx, float r_, DfsphParams p) : r(r_) {
    const float h = 4 * r, dx = 2 * r, gap = 2.2f * r, Hc = 2 * a, W = 0.04f;
    const int nx = int(std::floor((a - 2 * gap) / dx)) + 1, nz = int(std::floor((Hc - gap) / dx)) + 1,
              ny = int(std::floor((W - 2 * gap) / dx)) + 1;
    float lo[3] = {0, 0, 0}, hi[3] = {8 * a, W, 1.5f * Hc}, dlo[3] = {-h, -h, -h},
          dhi[3] = {hi[0] + h, hi[1] + h, hi[2] + h};
    std::copy(hi, hi + 3, box_hi);
    ns = std::make_unique<NeighborSearch>(ctx, make_grid(dlo, dhi, h));
    walls = std::make_unique<Boundary>(ctx, *ns, 1000.0f);
    walls->set_points(sample_box(lo, hi, r));
    p.xsph = 0.1f;  // the hydrostatic tank's setting
    p.has_container = true;  // leaving the tank is tunnelling through its walls
    std::copy(lo, lo + 3, p.container_min);
    std::copy(hi, hi + 3, p.container_max);
    fluid = std::make_unique<Dfsph>(ctx, *ns, walls.get(), p);
    std::vector<Point> x;
    for (int k = 0; k < nz; ++k)
      for (int j = 0; j < ny; ++j)
        for (int i = 0; i < nx; ++i) x.push_back({gap + i * dx, gap + j * dx, gap + k * dx});
    fluid->set_particles(x, {}, {});
  }
};

// `tail`: the fraction of particles ahead of the front (1/1000 leaves out a
// few splashed ones; 1/100 is less noisy at 1,320 particles)
// div_rate > 0: the divergence solve's tolerance as a rate (DfsphParams::divergence_rate, 1/s).
std::vector<std::pair<double, double>> dam_break_front(Context& ctx, float r, float dt, double tail = 1e-3,
                                                       float div_rate = 0) {
  DfsphParams p;
  p.dt = dt;
  p.divergence_rate = div_rate;
  DamBreak db(ctx, r, p);
  Dfsph& f = *db.fluid;
  const float a = DamBreak::a;
  const double Tscale = std::sqrt(2 * 9.81 / a);
  std::vector<std::pair<double, double>> front;
  int steps = 0;
  for (double t = 0; t * Tscale < 3.2; t += dt) {
    EXPECT_TRUE(f.step().density_converged) << "step " << steps;
    if (++steps % 10) continue;
    std::vector<float> xs;
    for (const Point& q : f.positions()) xs.push_back(q[0]);
    std::sort(xs.begin(), xs.end());
    front.push_back({(t + dt) * Tscale, xs[xs.size() - 1 - size_t(double(xs.size()) * tail)] / a});
  }
  return front;
}

double z_at(const std::vector<std::pair<double, double>>& f, double T) {
  for (size_t i = 1; i < f.size(); ++i)
    if (f[i].first >= T) {
      double u = (T - f[i - 1].first) / (f[i].first - f[i - 1].first);
      return f[i - 1].second + u * (f[i].second - f[i - 1].second);
    }
  return f.back().second;
}

}  // namespace

TEST_F(DfsphTest, DamBreakFrontFollowsMartinAndMoyce) {
  // Martin & Moyce 1952, n^2 = 2, Tables 2 and 6 (method.md section 4).
  const double mm[][2] = {{0.84, 1.22}, {1.19, 1.44}, {1.43, 1.67}, {1.63, 1.89}, {1.83, 2.11},
                          {1.98, 2.33}, {2.20, 2.56}, {2.32, 2.78}, {2.51, 3.00}, {2.65, 3.22},
                          {2.83, 3.44}, {2.98, 3.67}};
  auto coarse = dam_break_front(ctx(), 0.0025f, 5e-4f);  // 1,320 particles
  auto fine = dam_break_front(ctx(), 0.0018f, 3.5e-4f);  // 3,906 particles
  // one start delay dT in [0, 0.5] fitted for the finer run (the experiment's
  // gate opens over a finite time); report the error without it too
  double best_dt = 0, best_mean = 1e9, best_max = 0, mean0 = 0, max0 = 0;
  for (double dT = 0; dT <= 0.5 + 1e-9; dT += 0.01) {
    double mean = 0, mx = 0;
    for (const auto& e : mm) {
      double err = std::fabs(z_at(fine, e[0] - dT) - e[1]) / e[1];
      mean += err / std::size(mm);
      mx = std::max(mx, err);
    }
    if (dT == 0) mean0 = mean, max0 = mx;
    if (mean < best_mean) best_dt = dT, best_mean = mean, best_max = mx;
  }
  std::printf("dam break: without delay mean %.1f %% max %.1f %%; fitted dT = %.2f: mean %.1f %% max %.1f %%\n",
              100 * mean0, 100 * max0, best_dt, 100 * best_mean, 100 * best_max);
  EXPECT_LE(best_mean, 0.05);
  EXPECT_LE(best_max, 0.10);
  // convergence: the two resolutions' fronts agree within 3 % over T in [0.5, 3]
  double worst = 0;
  for (double T = 0.5; T <= 3.0 + 1e-9; T += 0.05)
    worst = std::max(worst, std::fabs(z_at(fine, T) - z_at(coarse, T)) / z_at(fine, T));
  std::printf("dam break: coarse and fine fronts differ by at most %.1f %%\n", 100 * worst);
  EXPECT_LE(worst, 0.03);
}

TEST_F(DfsphTest, TooLargeStepsAreReportedNeverSilent) {
  // dt from stable to clearly unstable (CFL numbers up to ~3): every run
  // either ends with every particle finite and inside the tank, or stops with
  // SOAK_ERROR_NUMERICAL naming the step and the setting.
  int failures = 0;
  for (float dt : {5e-4f, 2e-3f, 8e-3f, 16e-3f}) {
    DfsphParams p;
    p.dt = dt;
    DamBreak db(ctx(), 0.0025f, p);
    try {
      for (double t = 0; t < 0.3; t += db.fluid->step().dt) {
      }
      for (const Point& q : db.fluid->positions())
        for (int a = 0; a < 3; ++a) ASSERT_TRUE(q[a] >= 0 && q[a] <= db.box_hi[a]) << "dt " << dt << ": silent escape";
    } catch (const Error& e) {
      ++failures;
      EXPECT_EQ(e.status(), SOAK_ERROR_NUMERICAL);
      std::string msg = e.what();
      EXPECT_NE(msg.find("step "), std::string::npos) << msg;
      EXPECT_NE(msg.find("dt = "), std::string::npos) << msg;
      EXPECT_GE(dt, 8e-3f) << "a stable step was reported: " << msg;
    }
  }
  EXPECT_EQ(failures, 2) << "16 ms (CFL ~3) and 8 ms (CFL ~2) must be caught";
  // the same 16 ms cap with the CFL limit runs through
  DfsphParams p;
  p.dt = 16e-3f;
  p.cfl = 0.2f;
  DamBreak db(ctx(), 0.0025f, p);
  double t = 0, worst_cfl = 0;
  while (t < 0.3) {
    DfsphStepStats st = db.fluid->step();
    t += st.dt;
    worst_cfl = std::max(worst_cfl, st.cfl_number);
  }
  EXPECT_LT(worst_cfl, 0.5);
}

TEST_F(DfsphTest, StateStaysConsistentThroughReSorts) {
  // After steps that re-sort the fluid, densities from the device (by id)
  // equal a reference built from the positions and masses it reports.
  Scene s;
  DfsphParams p;
  p.dt = 5e-4f;
  Solver sv(ctx(), s, p, true);
  Dfsph& f = sv.fluid;
  for (int k = 0; k < 3; ++k) f.step();
  Scene moved = s;
  moved.x = f.positions();
  f.sort_and_list();
  f.density_alpha();
  std::vector<float> rho = f.densities();
  Reference ref = reference(moved);  // masses in the caller's order, as given
  double worst = 0;
  for (size_t i = 0; i < rho.size(); ++i) worst = std::max(worst, std::fabs(rho[i] - ref.rho[i]) / ref.rho[i]);
  EXPECT_LT(worst, 1e-5) << "positions, masses or ids lost their pairing in a re-sort";
}

TEST_F(DfsphTest, DensityFarBeyondRestIsAFailure) {
  // a block squeezed to 0.85 of its spacing starts at ~1.6 rho0: a failure
  // against a limit of 1.5, never a silent state
  Scene s;
  for (Point& p : s.x)
    for (int a = 0; a < 3; ++a) p[a] = 0.06f + 0.85f * (p[a] - 0.06f);
  DfsphParams p;
  p.max_density_ratio = 1.5f;
  Solver sv(ctx(), s, p, false);
  try {
    sv.fluid.step();
    FAIL() << "no failure";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_NUMERICAL);
    EXPECT_NE(std::string(e.what()).find("x rest density, beyond the limit of 1.5"), std::string::npos) << e.what();
  }
}

namespace {

// The first mode of a slab tank sloshing (L = 0.2 m, depth ~7 cm, r = 4 mm,
// XSPH 0.1 per ms), started from a stepped surface: the period and the
// amplitude ratio of successive swings of the centre of mass, from its
// crossings of the mean.
struct Slosh {
  double period = 0, decay = 0;
  int crossings = 0;
};

Slosh slosh(Context& ctx, float dt, float xsph, double end) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = dt;
  s.cfl = 0.4f;
  s.fluid.radius = 0.004f;
  s.fluid.xsph = xsph;
  BoundarySpec box;
  box.container = true;
  box.min = {0, 0, 0}, box.max = {0.2f, 0.024f, 0.2f};
  box.label = "boundaries[0]";
  s.boundaries.push_back(box);
  BlockSpec hi, lo;
  hi.min = {0, 0, 0}, hi.max = {0.1f, 0.024f, 0.085f}, hi.label = "fluid.blocks[0]";
  lo.min = {0.1f, 0, 0}, lo.max = {0.2f, 0.024f, 0.055f}, lo.label = "fluid.blocks[1]";
  s.blocks = {hi, lo};
  Pipeline p(ctx, s);
  std::vector<double> t, xc;
  while (p.time() < end) {
    p.step();
    double sx = 0;
    std::vector<Point> x = p.fluid()->positions();
    for (const Point& q : x) sx += q[0];
    t.push_back(p.time());
    xc.push_back(sx / double(x.size()) - 0.1);
  }
  // upward and downward crossings of the tank's middle, interpolated, and
  // the extreme between each pair
  std::vector<double> cross, peak;
  double extreme = 0;
  for (size_t i = 1; i < xc.size(); ++i) {
    extreme = std::max(extreme, std::fabs(xc[i]));
    if ((xc[i - 1] < 0) != (xc[i] < 0)) {
      cross.push_back(t[i - 1] + (t[i] - t[i - 1]) * xc[i - 1] / (xc[i - 1] - xc[i]));
      peak.push_back(extreme);
      extreme = 0;
    }
  }
  Slosh out;
  out.crossings = int(cross.size());
  if (cross.size() >= 3) {
    out.period = 2 * (cross.back() - cross.front()) / double(cross.size() - 1);
    out.decay = peak.size() >= 3 ? peak[2] / peak[1] : 0;  // a half period apart
  }
  return out;
}

}  // namespace

// XSPH is a rate (per ms), not a blend per step: the sloshing period and its
// damping, and the dam-break front, agree between dt and dt / 2 (the CFL
// limit 0.4 held fixed; with XSPH per step the period moved by several %).
TEST_F(DfsphTest, SloshingAndDamBreakConvergeAsDtHalves) {
  // three steps, each half the last: the finer pair within 1 %, and closer
  // than the coarser pair (first-order convergence, not a plateau)
  const Slosh a = slosh(ctx(), 1e-3f, 0.1f, 1.3), b = slosh(ctx(), 5e-4f, 0.1f, 1.3), c = slosh(ctx(), 2.5e-4f, 0.1f, 1.3);
  // first mode: omega^2 = g k tanh(k H), k = pi / L (H = 7 cm mean depth)
  const double k = M_PI / 0.2, T0 = 2 * M_PI / std::sqrt(9.81 * k * std::tanh(k * 0.07));
  std::printf("slosh: period %.4f / %.4f / %.4f s at dt 1 / 0.5 / 0.25 ms (linear theory %.4f s); amplitude kept "
              "per half period %.3f / %.3f / %.3f; %d / %d / %d crossings\n",
              a.period, b.period, c.period, T0, a.decay, b.decay, c.decay, a.crossings, b.crossings, c.crossings);
  ASSERT_GE(std::min({a.crossings, b.crossings, c.crossings}), 3);
  EXPECT_LT(std::fabs(b.period - c.period) / c.period, 0.01);
  EXPECT_LT(std::fabs(b.period - c.period), std::fabs(a.period - b.period));
  EXPECT_NEAR(c.period / T0, 1.0, 0.1);  // the first mode, not some other motion
  // the divergence solve's tolerance as a rate (divergence_rate 0.1 / s: 1e-4 a step at 1 ms): per
  // step (the default 1e-3) it is a looser rate at each halving, and the front moved 1.07 % / 1.01 %
  // forward per halving, not converging; ten times tighter per step did not help at the finer dt,
  // nor did a rate of 1 / s (docs/architecture.md)
  auto differ = [](const auto& f, const auto& g) {
    double worst = 0;
    for (double T = 0.5; T <= 3.0 + 1e-9; T += 0.05)
      worst = std::max(worst, std::fabs(z_at(f, T) - z_at(g, T)) / z_at(g, T));
    return worst;
  };
  // two sizes, each at dt0, dt0 / 2, dt0 / 4; measured 0.55 % / 0.44 % (r = 2.5 mm, 1,320 particles,
  // 0.5 ms; the mean of the leading 5 %: 0.36 % / 0.26 %) and 0.41 % / 0.30 % (r = 1.8 mm, 3,906
  // particles, 0.35 ms; per step: 0.97 % / 0.66 %): within the 1 %, the finer pair closer
  for (const auto& [r, dt0] : {std::pair{0.0025f, 5e-4f}, std::pair{0.0018f, 3.5e-4f}}) {
    auto fa = dam_break_front(ctx(), r, dt0, 0.01, 0.1f), fb = dam_break_front(ctx(), r, dt0 / 2, 0.01, 0.1f),
         fc = dam_break_front(ctx(), r, dt0 / 4, 0.01, 0.1f);
    const double ab = differ(fa, fb), bc = differ(fb, fc);
    std::printf("dam break (99th percentile of x), r = %.1f mm: fronts at dt %.3g / %.3g ms differ by at most %.2f %%, "
                "at %.3g / %.3g ms by %.2f %%\n",
                1e3 * r, 1e3 * dt0, 5e2 * dt0, 100 * ab, 5e2 * dt0, 2.5e2 * dt0, 100 * bc);
    EXPECT_LT(ab, 0.01) << r;
    EXPECT_LT(bc, 0.01) << r;
    EXPECT_LT(bc, ab) << r;
  }
}

// A tiny fixed step stays quiet: the compression a step starts with is
// removed over max(dt, 1 ms), not turned into a velocity e / dt (before: a
// 2.1e-5 m correction gave 210 m/s at dt = 1e-7 s).
TEST_F(DfsphTest, TinyFixedStepsStayQuiet) {
  for (float dt : {1e-7f, 1e-10f}) {
    SceneSpec s;
    s.has_fluid = true;
    s.dt = dt;
    s.fluid.radius = 0.005f;
    BoundarySpec box;
    box.container = true;
    box.min = {0, 0, 0}, box.max = {0.08f, 0.08f, 0.2f};
    box.label = "boundaries[0]";
    s.boundaries.push_back(box);
    BlockSpec b;
    b.min = {0, 0, 0}, b.max = {0.08f, 0.08f, 0.1f}, b.label = "fluid.blocks[0]";
    s.blocks.push_back(b);
    Pipeline p(ctx(), s);
    double vmax = 0;
    for (int k = 0; k < 20; ++k) vmax = std::max(vmax, p.step().fluid.max_speed);
    std::printf("dt = %.0e s: max speed over 20 steps %.3g m/s\n", double(dt), vmax);
    EXPECT_LT(vmax, 0.05) << dt;
  }
}



namespace {

// A tank settled for 1 s through the pipeline, as `soak run` fills it (the
// first layer 2.2r from the wall samples), at dt = 1 ms with CFL 0.4 and
// XSPH 0.1; over its last 0.2 s (every step): the largest speed, the 99th
// percentile of the speeds, and the part of the motion above ~30 Hz (minus
// each particle's 33-step moving average) as a share of its kinetic power.
// Where the fluid settled (every 10th step of that window): the free surface
// (the top layer's mean z + r, away from the walls) below the fill, in r; the
// bulk's number density x (2r)^3 (the fill's lattice: 1), counted with
// smooth windows so that the layers' positions do not alias into the count;
// and the first layer on the floor and along the side walls from their wall
// samples, in r.
struct Settled {
  double max, p99, hf_share, density_iterations;
  double surface_deficit, bulk_number_density, floor_layer, side_layer;
};

// 1 on [a + T, b - T], 0 outside (a, b), cos^2 tapers of width T between:
// its integral is b - a - T, and a lattice of spacing s = T / 2 sums, times s,
// to that within about s / (15 L) (the taper's transform at 1 / s is 1/15 of
// its value at 0), so the layers' positions do not alias into the count.
double smooth_window(double u, double a, double b, double T) {
  if (u <= a || u >= b) return 0.0;
  const double e = std::min(u - a, b - u);
  if (e >= T) return 1.0;
  const double c = std::sin(M_PI / 2 * e / T);
  return c * c;
}

// The settled-position measures of one frame (see Settled), added to `out`.
void add_settled_frame(const std::vector<Point>& x, float r, float side, float fill, Settled& out) {
  const double wall = double(kWallOffset) * r;  // the samples sit this far outside the box
  auto from_sides = [&](const Point& q) {
    return std::min({double(q[0]), side - double(q[0]), double(q[1]), side - double(q[1])});
  };
  // the top layer's height: the median over 2r columns of each column's highest particle (a few
  // particles thrown up do not move it)
  const int cols = int(std::ceil(side / (2 * r)));
  std::vector<double> col_top(size_t(cols) * cols, -1);
  for (const Point& q : x) {
    if (from_sides(q) <= 3 * r) continue;
    const int i = std::clamp(int(q[0] / (2 * r)), 0, cols - 1), j = std::clamp(int(q[1] / (2 * r)), 0, cols - 1);
    double& t = col_top[size_t(i) * cols + j];
    t = std::max(t, double(q[2]));
  }
  col_top.erase(std::remove(col_top.begin(), col_top.end(), -1.0), col_top.end());
  std::nth_element(col_top.begin(), col_top.begin() + col_top.size() / 2, col_top.end());
  const double top = col_top[col_top.size() / 2];
  double zs = 0, fl = 0, sl = 0;
  int ns = 0, nf = 0, nl = 0;
  for (const Point& q : x) {
    const double e = from_sides(q);
    if (e > 3 * r && q[2] > top - r) zs += q[2], ++ns;
    if (e > 4 * r && q[2] < 2 * r) fl += q[2], ++nf;
    if (q[2] > 8 * r && q[2] < fill - 10 * r && e < 2 * r) sl += e, ++nl;
  }
  const double surface = zs / ns + r, T = 4.0 * r, lo = 4.0 * r, hi = side - 4.0 * r, zlo = 4.0 * r,
               zhi = surface - 10.0 * r;
  double n = 0;
  for (const Point& q : x)
    n += smooth_window(q[0], lo, hi, T) * smooth_window(q[1], lo, hi, T) * smooth_window(q[2], zlo, zhi, T);
  out.surface_deficit += (fill - surface) / r;
  out.bulk_number_density += n * std::pow(2.0 * r, 3) / ((hi - lo - T) * (hi - lo - T) * (zhi - zlo - T));
  out.floor_layer += (fl / nf + wall) / r;
  out.side_layer += (sl / nl + wall) / r;
}
Settled settle(Context& ctx, float r, float side, float fill, float height, float omega, float warm) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 1e-3f, s.cfl = 0.4f;
  s.fluid.radius = r;
  s.fluid.xsph = 0.1f;
  s.fluid.projected_jacobi = omega, s.fluid.warm_start_scale = warm;
  BoundarySpec box;
  box.container = true;
  box.min = {0, 0, 0}, box.max = {side, side, height};
  box.label = "boundaries[0]";
  s.boundaries.push_back(box);
  BlockSpec b;
  b.min = {0, 0, 0}, b.max = {side, side, fill}, b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  Pipeline p(ctx, s);
  const int steps = 1000, from = 800, window = 33;
  std::vector<std::vector<Vec>> v;  // the last 0.2 s, by id
  double iterations = 0;
  Settled out{0, 0, 0, 0, 0, 0, 0, 0};
  int frames = 0;
  for (int k = 1; k <= steps; ++k) {
    const StepReport rep = p.step();
    iterations += rep.fluid.density_iterations;
    if (k <= from) continue;
    if (k % 10 == 0) add_settled_frame(p.fluid()->positions(), r, side, fill, out), ++frames;
    std::vector<Vec> row;
    for (const Point& q : p.fluid()->velocities()) row.push_back(vec(q));
    v.push_back(row);
  }
  const double sq = std::sqrt(9.81 * fill);
  out.density_iterations = iterations / steps;
  out.surface_deficit /= frames, out.bulk_number_density /= frames, out.floor_layer /= frames,
      out.side_layer /= frames;
  std::vector<double> speeds;
  double hf = 0, all = 0;
  const size_t T = v.size(), N = v.front().size();
  for (size_t t = 0; t < T; ++t)
    for (size_t i = 0; i < N; ++i) {
      speeds.push_back(v[t][i].norm());
      out.max = std::max(out.max, v[t][i].norm() / sq);
      if (t < size_t(window / 2) || t + window / 2 >= T) continue;
      Vec mean = Vec::Zero();
      for (size_t u = t - window / 2; u <= t + window / 2; ++u) mean += v[u][i];
      mean /= window;
      hf += (v[t][i] - mean).squaredNorm(), all += v[t][i].squaredNorm();
    }
  std::sort(speeds.begin(), speeds.end());
  out.p99 = speeds[size_t(0.99 * double(speeds.size()))] / sq;
  out.hf_share = hf / all;
  return out;
}

// Where a settled tank sits (docs/architecture.md "The settled surface"):
// the bulk keeps the fill's lattice number density, the first layers settle
// ~0.25 r nearer the wall samples than the quiet start's 2.2 r, and the free
// surface ends about one radius below the fill.
void expect_settled_where_it_was_filled(const Settled& s, const char* name) {
  std::printf("%s: surface %.2f r below the fill, bulk number density x (2r)^3 %.4f, first layer %.3f r (floor) / "
              "%.3f r (side) from the wall samples\n",
              name, s.surface_deficit, s.bulk_number_density, s.floor_layer, s.side_layer);
  EXPECT_NEAR(s.bulk_number_density, 1.0, 0.01) << name;  // measured within 0.3 %
  EXPECT_GT(s.surface_deficit, 0.0) << name;
  EXPECT_LT(s.surface_deficit, 1.5) << name;
  EXPECT_GT(s.floor_layer, 1.8) << name;
  EXPECT_LT(s.floor_layer, 2.1) << name;
  EXPECT_GT(s.side_layer, 1.8) << name;
  EXPECT_LT(s.side_layer, 2.1) << name;
}

}  // namespace

// The hydrostatic claim (docs/architecture.md "DFSPH"), on the shipped
// hydrostatic_tank.json (its numbers read from the file) and at two other
// sizes: with the projected solve the shipped tank uses (relaxation 0.5,
// warm start 0.8) the lowest rows no longer buzz against the walls (above
// ~30 Hz at most 13 % of the kinetic power on two CPU types, against
// 48-84 % with DFSPH's solve, which this test also runs on the shipped
// tank), and the 99th percentile of the speeds is at most 1.2 % of sqrt(gH)
// (1.6-2.1 % before).
TEST_F(DfsphTest, SettledTanksDoNotBuzzAgainstTheirWallsWithTheProjectedSolve) {
  std::ifstream in(SOAK_SCENES "/hydrostatic_tank.json");
  ASSERT_TRUE(in) << SOAK_SCENES "/hydrostatic_tank.json";
  const nlohmann::json j = nlohmann::json::parse(in);
  const auto& f = j.at("fluid");
  const float r = f.at("particle_radius"), omega = f.at("solver").at("projected_jacobi"),
              warm = f.at("solver").at("warm_start_scale");
  const float side = j.at("boundaries")[0].at("max")[0], height = j.at("boundaries")[0].at("max")[2],
              fill = f.at("blocks")[0].at("max")[2];
  ASSERT_EQ(float(j.at("time").at("dt")), 1e-3f);
  ASSERT_EQ(float(f.at("viscosity").at("xsph")), 0.1f);
  struct Tank {
    const char* name;
    float r, side, fill, height;
  };
  for (const Tank& t : {Tank{"shipped", r, side, fill, height}, Tank{"5 mm", 0.005f, 0.12f, 0.15f, 0.2f},
                        Tank{"3 mm", 0.003f, 0.06f, 0.12f, 0.16f}}) {
    const Settled s = settle(ctx(), t.r, t.side, t.fill, t.height, omega, warm);
    std::printf("%s tank (r %.0f mm, %.2f m, fill %.2f m): max %.2f %%, p99 %.2f %% of sqrt(gH), above 30 Hz %.1f %% "
                "of the power, %.1f density iterations\n",
                t.name, 1e3 * t.r, t.side, t.fill, 100 * s.max, 100 * s.p99, 100 * s.hf_share, s.density_iterations);
    // above 30 Hz: 9.4 / 10.9 / 5.0 % natively, 12.4 / 13.1 / 12.5 % with pocl's SSE2 kernels (DFSPH's:
    // 48-84 %); the 99th percentile 1.0-1.2 % on both (DFSPH's 1.6-2.1 %); the max, a few particles of the
    // lowest rows, moves with the rounding (2.2 / 2.6 / 4.0 % natively, 3.2 / 5.3 / 2.0 % SSE2): a bound
    // against a blow-up only
    EXPECT_LT(s.hf_share, 0.25) << t.name;
    EXPECT_LT(s.p99, 0.02) << t.name;
    EXPECT_LT(s.max, 0.1) << t.name;
    expect_settled_where_it_was_filled(s, t.name);
  }
  const Settled before = settle(ctx(), r, side, fill, height, 0.0f, 0.5f);
  std::printf("shipped tank with DFSPH's solve: max %.2f %%, p99 %.2f %%, above 30 Hz %.1f %% of the power, %.1f "
              "density iterations\n",
              100 * before.max, 100 * before.p99, 100 * before.hf_share, before.density_iterations);
  EXPECT_GT(before.hf_share, 0.5) << "the buzz this test is about";  // 84 % natively, 80 % SSE2
}

// The settled surface against the filled volume (docs/architecture.md "The
// settled surface"): one tank at r = 3 mm and 1.5 mm (2,000 and 16,000
// particles), the shipped tank's solver settings.  The surface sits about a
// radius below the fill at both, so the relative gap shrinks as r does:
// a discretization offset of the free surface and the walls' first layers,
// not a fill or wall that holds the wrong volume.
TEST_F(DfsphTest, SettledSurfaceSitsARadiusBelowTheFillAndConvergesAsTheRadiusHalves) {
  const float side = 0.06f, fill = 0.12f, height = 0.16f;
  const Settled coarse = settle(ctx(), 0.003f, side, fill, height, 0.5f, 0.8f);
  expect_settled_where_it_was_filled(coarse, "r = 3 mm");
  const Settled fine = settle(ctx(), 0.0015f, side, fill, height, 0.5f, 0.8f);
  expect_settled_where_it_was_filled(fine, "r = 1.5 mm");
  const double gap_coarse = coarse.surface_deficit * 0.003 / fill, gap_fine = fine.surface_deficit * 0.0015 / fill;
  std::printf("surface below the fill: %.2f %% at 3 mm, %.2f %% at 1.5 mm\n", 100 * gap_coarse, 100 * gap_fine);
  EXPECT_LT(gap_fine, 0.8 * gap_coarse);
}
