// The implicit cloth integrator (stages/cloth_implicit): one substep against
// the same backward-Euler Newton step solved exactly in double (Eigen), the
// settled sag of a fabric-weight sheet against its static solution at few
// iterations, and the slowest mode of a sagging fabric-weight sheet ringing
// down at the rate its dashpots give it (the mode XPBD's Jacobi iterations
// leave almost undamped: docs/benchmarks.md).
#include "stages/cloth.hpp"

#include "fixture.hpp"
#include "spring_reference.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

using namespace soak;
using Vec = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

namespace {

class ClothImplicitTest : public soak_test::SoakTest {};

Vec vec(const Point& p) { return Vec(p[0], p[1], p[2]); }

struct Linear {  // over the free nodes (dof[i] >= 0), 3 rows each
  Eigen::MatrixXd K, C;  // -dF/dx (with the compressed springs' transverse term dropped if psd), -dF/dv
  Eigen::VectorXd F;     // springs + dashpots (no gravity, no air)
  std::vector<int> dof;
  int nd = 0;
};

// The spring network's force and Jacobians at (x, v), in double (cl/cloth_implicit.cl's model).
Linear linearize(const std::vector<Vec>& x, const std::vector<Vec>& v, const std::vector<Spring>& springs,
                 const ClothParams& p, const std::vector<bool>& pinned, bool psd) {
  Linear L;
  L.dof.assign(x.size(), -1);
  for (size_t i = 0; i < x.size(); ++i)
    if (!pinned[i]) L.dof[i] = L.nd++;
  L.K = Eigen::MatrixXd::Zero(3 * L.nd, 3 * L.nd);
  L.C = L.K;
  L.F = Eigen::VectorXd::Zero(3 * L.nd);
  for (const Spring& s : springs) {
    const double k = soak_test::spring_k(p, s.kind);
    if (k <= 0) continue;
    const Vec d = x[s.b] - x[s.a];
    const double l = d.norm();
    const Vec e = d / l;
    const double a = psd ? std::max(0.0, 1 - s.rest / l) : 1 - s.rest / l;
    const Mat3 Ks = k * (e * e.transpose() + a * (Mat3::Identity() - e * e.transpose()));
    const Mat3 Ds = p.spring_damping * e * e.transpose();
    const Vec fa = (k * (l - s.rest) + p.spring_damping * (v[s.b] - v[s.a]).dot(e)) * e;  // on a
    const int ia = L.dof[s.a], ib = L.dof[s.b];
    if (ia >= 0) L.F.segment<3>(3 * ia) += fa, L.K.block<3, 3>(3 * ia, 3 * ia) += Ks, L.C.block<3, 3>(3 * ia, 3 * ia) += Ds;
    if (ib >= 0) L.F.segment<3>(3 * ib) -= fa, L.K.block<3, 3>(3 * ib, 3 * ib) += Ks, L.C.block<3, 3>(3 * ib, 3 * ib) += Ds;
    if (ia >= 0 && ib >= 0) {
      L.K.block<3, 3>(3 * ia, 3 * ib) -= Ks, L.K.block<3, 3>(3 * ib, 3 * ia) -= Ks;
      L.C.block<3, 3>(3 * ia, 3 * ib) -= Ds, L.C.block<3, 3>(3 * ib, 3 * ia) -= Ds;
    }
  }
  return L;
}

}  // namespace

// A perturbed, moving 6 x 5 sheet with pins, dashpots, air damping, liquid on
// some nodes and external forces: one substep of h = 2 ms (h^2 k / m = 2.4,
// far beyond the explicit bound) against (M (1 + h air) + h C + h^2 K) dv =
// h (F + h K v) solved by Eigen's LDLT in double.
TEST_F(ClothImplicitTest, OneSubstepMatchesTheDoubleNewtonStep) {
  const float o[3] = {0, 0, 0}, u[3] = {0.5f, 0, 0}, vv[3] = {0, 0.4f, 0};
  const ClothMesh mesh = make_grid_mesh(o, u, vv, 6, 5);
  ClothParams p;
  p.integrator = ClothIntegrator::Implicit;
  p.xpbd_iterations = 200;  // converged: the device stops at ClothImplicit::kTolerance
  p.k_stretch = 800, p.k_shear = 90, p.k_bend = 7, p.spring_damping = 0.3f, p.air_damping = 0.5f;
  p.substeps = 1;
  const std::vector<uint32_t> pins = {0, 5};
  Cloth c(ctx(), mesh, p, pins);
  const size_t N = mesh.vertices.size();
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> jit(-0.02f, 0.02f), vel(-0.5f, 0.5f), frc(-0.01f, 0.01f);
  std::vector<Point> x0 = mesh.vertices, v0(N);
  for (size_t i = 0; i < N; ++i)
    for (int a = 0; a < 3; ++a) x0[i][a] += jit(rng), v0[i][a] = vel(rng);
  for (uint32_t i : pins) v0[i] = {0, 0, 0};
  c.set_state(x0, v0);
  std::vector<float> liquid(N, 0.0f);
  for (size_t i = 0; i < N; i += 3) liquid[i] = 0.002f;
  c.set_liquid_mass(liquid);
  std::vector<cl_float4> f(N);
  for (cl_float4& q : f) q = {{frc(rng), frc(rng), frc(rng), 0.0f}};
  c.external_force().write(f);
  const float h = 2e-3f;
  const ClothStepStats st = c.step(h);

  std::vector<Vec> X, V;
  std::vector<bool> pinned(N, false);
  for (uint32_t i : pins) pinned[i] = true;
  for (size_t i = 0; i < N; ++i) X.push_back(vec(x0[i])), V.push_back(vec(v0[i]));
  const Linear L = linearize(X, V, c.springs(), p, pinned, true);
  const std::vector<float> m = c.masses();
  Eigen::MatrixXd A = h * L.C + double(h) * h * L.K;
  Eigen::VectorXd b(3 * L.nd), vfree(3 * L.nd);
  for (size_t i = 0; i < N; ++i) {
    const int d = L.dof[i];
    if (d < 0) continue;
    A.block<3, 3>(3 * d, 3 * d) += m[i] * (1 + h * p.air_damping) * Mat3::Identity();
    const Vec fi = L.F.segment<3>(3 * d) + Vec(f[i].s[0], f[i].s[1], f[i].s[2]) + m[i] * Vec(0, 0, -9.81) -
                   p.air_damping * m[i] * V[i];
    b.segment<3>(3 * d) = fi;
    vfree.segment<3>(3 * d) = V[i];
  }
  b = h * (b - h * L.K * vfree);
  const Eigen::VectorXd dv = A.ldlt().solve(b);
  const std::vector<Point> gx = c.positions(), gv = c.velocities();
  double worst = 0, scale = 0, worst_x = 0;
  for (size_t i = 0; i < N; ++i) {
    const int d = L.dof[i];
    const Vec vn = d < 0 ? Vec::Zero() : Vec(V[i] + dv.segment<3>(3 * d));
    const Vec xn = d < 0 ? X[i] : Vec(X[i] + h * vn);
    worst = std::max(worst, (vec(gv[i]) - vn).norm());
    worst_x = std::max(worst_x, (vec(gx[i]) - xn).norm());
    if (d >= 0) scale = std::max(scale, dv.segment<3>(3 * d).norm());
  }
  std::printf("one implicit substep: velocity change up to %.3f m/s, device against double %.2e m/s (%.2e of it), "
              "positions %.2e m; CG residual %.2e\n", scale, worst, worst / scale, worst_x, st.residual);
  ASSERT_GT(scale, 0.1) << "the springs changed nothing: not a test";
  // measured 2.8e-5 of the change (float CG stopped at a relative residual of 1e-5)
  EXPECT_LT(worst, 1e-4 * scale);
  EXPECT_LT(worst_x, 1e-4 * scale * h + 1e-6);
  EXPECT_LT(st.residual, 1e-4);
}

// A free sheet (no pins) keeps its momentum exact however few the CG
// iterations: after the solve a uniform velocity shift (which stretches no
// spring) zeroes the residual's sum, so each step changes the momentum by
// exactly h (weight + external forces - air drag).  3 iterations on a moving,
// perturbed 11 x 11 sheet with dashpots, 20 steps.
TEST_F(ClothImplicitTest, AFreeSheetsMomentumIsExactAtThreeIterations) {
  const float o[3] = {0, 0, 0}, u[3] = {0.3f, 0, 0}, vv[3] = {0, 0.3f, 0};
  const ClothMesh mesh = make_grid_mesh(o, u, vv, 11, 11);
  ClothParams p;
  p.integrator = ClothIntegrator::Implicit;
  p.xpbd_iterations = 3;
  p.substeps = 1;
  p.areal_density = 0.2f;
  p.spring_damping = 2.0f, p.air_damping = 0.5f;
  Cloth c(ctx(), mesh, p, {});
  const size_t N = mesh.vertices.size();
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> jit(-0.003f, 0.003f), vel(-0.3f, 0.3f), frc(-1e-3f, 1e-3f);
  std::vector<Point> x0 = mesh.vertices, v0(N);
  for (size_t i = 0; i < N; ++i)
    for (int a = 0; a < 3; ++a) x0[i][a] += jit(rng), v0[i][a] = vel(rng);
  c.set_state(x0, v0);
  std::vector<cl_float4> f(N);
  Vec F = Vec::Zero();
  for (cl_float4& q : f) q = {{frc(rng), frc(rng), frc(rng), 0.0f}}, F += Vec(q.s[0], q.s[1], q.s[2]);
  c.external_force().write(f);
  const std::vector<float> m = c.masses();
  auto momentum = [&] {
    Vec P = Vec::Zero();
    const std::vector<Point> v = c.velocities();
    for (size_t i = 0; i < N; ++i) P += double(m[i]) * vec(v[i]);
    return P;
  };
  double M = 0;
  for (float q : m) M += q;
  const double h = 1e-3;
  double worst = 0, residual = 0;
  Vec P0 = momentum();
  for (int k = 0; k < 20; ++k) {
    const ClothStepStats st = c.step(float(h));
    residual = std::max(residual, st.residual);
    const Vec P1 = momentum();
    // backward Euler's air drag acts on the new velocity: m dv = h (F + m g - air m v1)
    const Vec want = h * (F + M * Vec(0, 0, -9.81) - p.air_damping * P1);
    worst = std::max(worst, (P1 - P0 - want).norm() / want.norm());
    P0 = P1;
  }
  std::printf("free sheet, 3 CG iterations (relative residual up to %.2e): momentum change against h (forces) within "
              "%.2e\n", residual, worst);
  EXPECT_GT(residual, 1e-3) << "the solve converged: not a test of the shift";
  EXPECT_LT(worst, 2e-4);  // measured 6.5e-5 (float sums; without the shift the residual's 29 % goes astray)
}

namespace {

// A 0.2 m fabric-weight sheet (0.2 kg/m^2, 21 x 21 nodes) pinned on all
// edges, each node holding liquid that adds `load` kg in all: the hammock of
// water of CouplingTest.ALightHammockCatchesWaterSettlesAndCarriesIt, with
// the water's mass and weight on the nodes.
struct LoadedSheet {
  ClothMesh mesh;
  std::vector<uint32_t> pins;
  ClothParams p;
  std::vector<float> liquid;
};

LoadedSheet loaded_sheet(ClothIntegrator integ, uint32_t iterations, uint32_t substeps, double load, float k_stretch) {
  LoadedSheet s;
  const float o[3] = {-0.1f, -0.1f, 0}, u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  s.mesh = make_grid_mesh(o, u, v, 21, 21);
  s.pins = pin_preset(s.mesh, "all_edges");
  s.p.integrator = integ;
  s.p.xpbd_iterations = iterations;
  s.p.substeps = substeps;
  s.p.areal_density = 0.2f;
  s.p.k_stretch = k_stretch, s.p.k_shear = 0.1f * k_stretch, s.p.k_bend = 1e-3f * k_stretch;
  s.liquid.assign(s.mesh.vertices.size(), float(load / double(s.mesh.vertices.size())));
  return s;
}

// The settled shape in double: the device's, refined by Newton on the spring network.
soak_test::StaticSolution settle(Cloth& c, const LoadedSheet& s, int steps) {
  for (int i = 0; i < steps; ++i) c.step(1e-3f);
  const std::vector<Point> x = c.positions();
  const std::vector<float> m = c.masses();
  std::vector<bool> pinned(x.size());
  std::vector<Vec> X(x.size()), load(x.size());
  for (size_t i = 0; i < x.size(); ++i)
    pinned[i] = c.pinned()[i] != 0, X[i] = vec(x[i]), load[i] = Vec(0, 0, -9.81 * m[i]);
  return soak_test::static_equilibrium(c.springs(), s.p, pinned, X, load);
}

}  // namespace

// Settled, a backward-Euler step is at rest only where the forces balance,
// however few the CG iterations: the sag is the static solution's.  XPBD at
// 20 iterations on the same taut sheet (k = 1000) sags 60 % deeper than its
// springs (docs/benchmarks.md).
TEST_F(ClothImplicitTest, AFabricWeightSheetSettlesAtItsStaticSolutionInFewIterations) {
  for (uint32_t iterations : {5u, 20u}) {
    LoadedSheet s = loaded_sheet(ClothIntegrator::Implicit, iterations, 1, 0.15, 1000.0f);
    s.p.air_damping = 20.0f;
    Cloth c(ctx(), s.mesh, s.p, s.pins);
    c.set_liquid_mass(s.liquid);
    const std::vector<Point> x0 = c.positions();
    const soak_test::StaticSolution st = settle(c, s, 1500);
    ASSERT_LT(st.residual, 1e-9);
    const std::vector<Point> x = c.positions();
    double sag = 0, sag_static = 0, worst = 0;
    for (size_t i = 0; i < x.size(); ++i) {
      sag = std::max(sag, double(x0[i][2]) - x[i][2]);
      sag_static = std::max(sag_static, double(x0[i][2]) - st.x[i].z());
      worst = std::max(worst, (vec(x[i]) - st.x[i]).norm());
    }
    std::printf("taut fabric-weight sheet, %u CG iterations a step: sag %.3f mm, static %.3f mm (%+.3f %%); farthest "
                "node %.1f um from the static solution\n", iterations, 1e3 * sag, 1e3 * sag_static,
                100 * (sag / sag_static - 1), 1e6 * worst);
    ASSERT_GT(sag_static, 5e-3) << "no sag: not a test";
    EXPECT_LT(worst, 1e-3 * sag_static);  // float positions of 0.1 m
  }
}

// The slowest mode of the sagging sheet under its load (the water swinging on
// it) must ring down at the rate its dashpots give it.  From the settled
// shape, the linearised system M q'' + C q' + K q = 0 (double; K the tangent
// stiffness, C the dashpots c e e^T) gives the mode phi (K phi = w^2 M phi)
// and its decay sigma = phi^T C phi / (2 phi^T M phi); backward Euler with
// substep h damps it at -ln|mu| / h (mu the step's eigenvalue for that mode
// that decays slowest: the slow root when overdamped).  The sheet starts at
// the settled shape plus 0.5 mm of phi, and the mode's amplitude
// phi^T M (x - x_eq) is fitted: through its peaks when it rings (c = 0.3
// N s/m, damping ratio 0.19), through its tail below 30 % when it creeps
// (c = 3, the hammock's: overdamped, 1.9), and compared with the linearised
// sheet stepped by backward Euler in double (every mode: the dashpots couple
// them).  XPBD's rates are printed beside (docs/benchmarks.md): its Jacobi
// iterations leave the mode ringing at c = 3 as at c = 0.
TEST_F(ClothImplicitTest, TheSlowestModeOfALoadedFabricSheetDecaysAtItsDashpotRate) {
  const double load = 0.15;
  LoadedSheet s = loaded_sheet(ClothIntegrator::Implicit, 20, 1, load, 100.0f);
  s.p.air_damping = 20.0f;
  Cloth settle_cloth(ctx(), s.mesh, s.p, s.pins);
  settle_cloth.set_liquid_mass(s.liquid);
  const soak_test::StaticSolution st = settle(settle_cloth, s, 2000);
  ASSERT_LT(st.residual, 1e-9);
  const std::vector<float> m = settle_cloth.masses();
  std::vector<bool> pinned(m.size());
  for (size_t i = 0; i < m.size(); ++i) pinned[i] = settle_cloth.pinned()[i] != 0;
  ClothParams lp = s.p;
  lp.spring_damping = 1.0f;  // C for c = 1; scaled below
  const Linear L = linearize(st.x, std::vector<Vec>(m.size(), Vec::Zero()), settle_cloth.springs(), lp, pinned, true);
  Eigen::VectorXd Mh(3 * L.nd);  // M^(-1/2)
  for (size_t i = 0; i < m.size(); ++i)
    if (L.dof[i] >= 0) Mh.segment<3>(3 * L.dof[i]).setConstant(1.0 / std::sqrt(double(m[i])));
  const Eigen::MatrixXd Ks = Mh.asDiagonal() * L.K * Mh.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Ks);
  const double w2 = eig.eigenvalues()(0), w = std::sqrt(w2);
  const Eigen::VectorXd phi = Mh.asDiagonal() * eig.eigenvectors().col(0);  // phi^T M phi = 1
  const double sigma1 = 0.5 * phi.dot(L.C * phi);                           // per N s/m of c
  auto be_rate = [&](double h, double sg) {  // backward Euler on q'' + 2 sg q' + w2 q = 0
    Eigen::Matrix2d S;  // (x, v) -> next: v1 = (v0 - h w2 x0) / (1 + 2 sg h + w2 h^2), x1 = x0 + h v1
    const double d = 1 + 2 * sg * h + w2 * h * h;
    S << 1 - h * h * w2 / d, h / d, -h * w2 / d, 1 / d;
    return -std::log(Eigen::EigenSolver<Eigen::Matrix2d>(S).eigenvalues().cwiseAbs().maxCoeff()) / h;
  };
  const double h = 1e-3, amp = 5e-4 / phi.cwiseAbs().maxCoeff();
  std::printf("slowest mode of the loaded sheet: %.2f Hz; backward Euler at h = 1 ms damps it at %.3f /s undamped\n",
              w / (2 * M_PI), be_rate(h, 0));
  auto fit = [](const std::vector<double>& a) {  // the decay rate of a(t), sampled every 1 ms
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    auto add = [&](size_t i) {
      const double t = 1e-3 * double(i + 1), ly = std::log(std::fabs(a[i]));
      n += 1, sx += t, sy += ly, sxx += t * t, sxy += t * ly;
    };
    for (size_t i = 1; i + 1 < a.size(); ++i) {  // the peaks above 2 %
      const double y = std::fabs(a[i]);
      if (y > std::fabs(a[i - 1]) && y >= std::fabs(a[i + 1]) && y > 0.02) add(i);
    }
    if (n < 3) {  // no ring: the creeping tail
      n = sx = sy = sxx = sxy = 0;
      for (size_t i = 0; i < a.size(); ++i)
        if (a[i] < 0.3 && a[i] > 0.02) add(i);
    }
    return n > 2 ? -(n * sxy - sx * sy) / (n * sxx - sx * sx) : NAN;
  };
  auto ring = [&](ClothIntegrator integ, uint32_t iterations, uint32_t substeps, double c_damp) {
    LoadedSheet r = loaded_sheet(integ, iterations, substeps, load, 100.0f);
    r.p.spring_damping = float(c_damp);
    Cloth c(ctx(), r.mesh, r.p, r.pins);
    c.set_liquid_mass(r.liquid);
    std::vector<Point> x0(m.size()), v0(m.size(), Point{0, 0, 0});
    for (size_t i = 0; i < m.size(); ++i) {
      Vec q = st.x[i];
      if (L.dof[i] >= 0) q += amp * phi.segment<3>(3 * L.dof[i]);
      x0[i] = {float(q.x()), float(q.y()), float(q.z())};
    }
    c.set_state(x0, v0);
    std::vector<double> a;
    for (int k = 0; k < 600; ++k) {
      c.step(1e-3f);
      const std::vector<Point> x = c.positions();
      double q = 0;
      for (size_t i = 0; i < m.size(); ++i)
        if (L.dof[i] >= 0) q += m[i] * phi.segment<3>(3 * L.dof[i]).dot(vec(x[i]) - st.x[i]);
      a.push_back(q / amp);
    }
    return fit(a);
  };
  for (double c_damp : {0.3, 3.0}) {
    const double sigma = c_damp * sigma1, modal = be_rate(h, sigma);
    // the linearised sheet stepped by backward Euler in double, every mode and the dashpots' coupling of
    // them included: (M + h C + h^2 K) w1 = M w0 - h K u0, u1 = u0 + h w1
    Eigen::VectorXd Md(3 * L.nd), u = amp * phi, wv = Eigen::VectorXd::Zero(3 * L.nd);
    for (size_t i = 0; i < m.size(); ++i)
      if (L.dof[i] >= 0) Md.segment<3>(3 * L.dof[i]).setConstant(m[i]);
    Eigen::MatrixXd A = h * c_damp * L.C + h * h * L.K;
    A.diagonal() += Md;
    const Eigen::LDLT<Eigen::MatrixXd> lu(A);
    std::vector<double> a;
    for (int k = 0; k < 600; ++k) {
      wv = lu.solve(Md.cwiseProduct(wv) - h * (L.K * u));
      u += h * wv;
      a.push_back(phi.dot(Md.cwiseProduct(u)) / amp);
    }
    const double want = fit(a);
    const double got = ring(ClothIntegrator::Implicit, 20, 1, c_damp);
    const double xpbd = ring(ClothIntegrator::Xpbd, 20, 5, c_damp);
    std::printf("c = %.1f N s/m: damping ratio %.3f; backward Euler at 1 ms: the mode alone %.3f /s, the linearised "
                "sheet %.3f /s; the device: implicit (20 CG iterations) %.3f /s (%+.1f %%), XPBD (5 substeps x 20) "
                "%.3f /s\n",
                c_damp, sigma / w, modal, want, got, 100 * (got / want - 1), xpbd);
    // measured +0.0 % and -0.3 %
    EXPECT_NEAR(got, want, 0.01 * want) << "c = " << c_damp;
  }
}
