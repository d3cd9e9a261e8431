// Liquid diffusion inside a cloth (stages/diffusion): the device against a
// double-precision reference of the same scheme, the ledger exact (not one
// quantum created or lost) with and without gravity, a Gaussian pulse that
// spreads as sigma^2 = sigma0^2 + 2 D_eff t with D_eff computed from the
// lattice, the maximum principle and how one substep beyond the bound
// breaks it, and liquid that moves down a hanging sheet, not up.
#include "stages/diffusion.hpp"

#include "pipeline/pipeline.hpp"

#include "core/error.hpp"
#include "fixture.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

using namespace soak;

namespace {

class DiffusionTest : public soak_test::SoakTest {
 protected:
  // a flat sheet of side L with n x n nodes, in the xy plane (or hanging in xz)
  struct Sheet {
    ClothMesh mesh;
    std::unique_ptr<Cloth> cloth;
    std::vector<float> capacity;  // c * lumped area
  };
  Sheet sheet(uint32_t n, float L, float c, bool hanging = false) {
    Sheet s;
    const float o[3] = {0, 0, 0}, u[3] = {L, 0, 0}, vf[3] = {0, L, 0}, vh[3] = {0, 0, -L};
    s.mesh = make_grid_mesh(o, u, hanging ? vh : vf, n, n);
    ClothParams p;
    p.areal_density = 0.2f;
    std::vector<uint32_t> pins(s.mesh.vertices.size());
    std::iota(pins.begin(), pins.end(), 0u);  // held: only the liquid moves here
    s.cloth = std::make_unique<Cloth>(ctx(), s.mesh, p, pins);
    std::vector<double> area(s.mesh.vertices.size(), 0.0);
    for (const auto& t : s.mesh.triangles) {
      const Point &a = s.mesh.vertices[t[0]], &b = s.mesh.vertices[t[1]], &d = s.mesh.vertices[t[2]];
      const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
      const double e2[3] = {double(d[0]) - a[0], double(d[1]) - a[1], double(d[2]) - a[2]};
      const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
      for (uint32_t k : t) area[k] += std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]) / 6.0;
    }
    for (double A : area) s.capacity.push_back(float(c * A));
    // a quantum fine enough that rounding a flux is far below what is measured
    s.cloth->set_quantum(*std::min_element(s.capacity.begin(), s.capacity.end()) / double(1u << 22));
    return s;
  }
  // a held grid from the origin along u (nu nodes) and v (nv), 0.3 kg/m^2 of capacity
  Sheet strip(const float u[3], const float v[3], uint32_t nu, uint32_t nv) {
    Sheet s;
    const float o[3] = {0, 0, 0};
    s.mesh = make_grid_mesh(o, u, v, nu, nv);
    std::vector<uint32_t> pins(s.mesh.vertices.size());
    std::iota(pins.begin(), pins.end(), 0u);
    s.cloth = std::make_unique<Cloth>(ctx(), s.mesh, ClothParams{}, pins);
    s.capacity = physical_capacity(s.mesh, 0.3);
    s.cloth->set_quantum(*std::min_element(s.capacity.begin(), s.capacity.end()) / double(1u << 22));
    return s;
  }
  static void set_saturation(Sheet& s, const std::vector<double>& sat) {
    std::vector<cl_uint> q(sat.size());
    for (size_t i = 0; i < sat.size(); ++i) q[i] = cl_uint(std::llround(sat[i] * s.capacity[i] / s.cloth->quantum()));
    s.cloth->liquid_quanta().write(q);
    s.cloth->liquid_changed();
  }
  static std::vector<double> saturation(Sheet& s) {
    std::vector<cl_uint> q = s.cloth->liquid_quanta().to_vector(s.capacity.size());
    std::vector<double> out(q.size());
    for (size_t i = 0; i < q.size(); ++i) out[i] = double(q[i]) * s.cloth->quantum() / s.capacity[i];
    return out;
  }
  static uint64_t total(Sheet& s) { return s.cloth->total_liquid_quanta(); }
};

// The same scheme in double, without quanta: the edges' fluxes from s, no limiter
// needed below the bound.
std::vector<double> reference(const Diffusion& d, const std::vector<Point>& x, std::vector<double> s,
                              const DiffusionParams& p, double dt, uint32_t substeps) {
  const std::vector<float>& C = d.capacity();
  const double g = std::sqrt(double(p.gravity[0]) * p.gravity[0] + double(p.gravity[1]) * p.gravity[1] +
                             double(p.gravity[2]) * p.gravity[2]);
  const double h = dt / substeps;
  for (uint32_t k = 0; k < substeps; ++k) {
    std::vector<double> m(s.size());
    for (size_t i = 0; i < s.size(); ++i) m[i] = s[i] * C[i];
    for (const Diffusion::Edge& e : d.edges()) {
      double dx[3], len = 0, c = 0;
      for (int a = 0; a < 3; ++a) dx[a] = double(x[e.b][a]) - x[e.a][a], len += dx[a] * dx[a];
      len = std::sqrt(len);
      for (int a = 0; a < 3; ++a) c += g > 0 ? dx[a] * p.gravity[a] / g / len : 0;
      const double up = c > 0 ? s[e.a] : s[e.b];
      const double f = h * e.w * (p.k_d * (s[e.a] - s[e.b]) + p.drift_speed * len * up * c);
      m[e.a] -= f, m[e.b] += f;
    }
    for (size_t i = 0; i < s.size(); ++i) s[i] = m[i] / C[i];
  }
  return s;
}

TEST_F(DiffusionTest, MatchesTheDoubleReferenceAndKeepsTheLedgerExact) {
  for (float drift : {0.0f, 5e-3f}) {
    Sheet sh = sheet(9, 0.04f, 0.3f, /*hanging=*/drift > 0);
    DiffusionParams p;
    p.k_d = 1e-4f, p.drift_speed = drift;
    Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> U(0.1, 0.9);
    std::vector<double> s0(sh.capacity.size());
    for (double& v : s0) v = U(rng);
    set_saturation(sh, s0);
    s0 = saturation(sh);  // as rounded to quanta
    const uint64_t before = total(sh);
    const float dt = float(3.3 * d.stable_substep());
    const uint32_t n = d.step(dt);
    EXPECT_EQ(n, 4u);
    EXPECT_EQ(total(sh), before) << "a quantum was created or lost";
    const std::vector<double> got = saturation(sh), want = reference(d, sh.cloth->positions(), s0, p, dt, n);
    double worst = 0;
    for (size_t i = 0; i < got.size(); ++i) worst = std::max(worst, std::fabs(got[i] - want[i]));
    std::printf("drift %.0e m/s: max |s - s_ref| %.2e after %u substeps\n", drift, worst, n);
    EXPECT_LT(worst, 1e-6);  // float saturations and rounded fluxes against double: measured 2.8e-7
    for (int k = 0; k < 200; ++k) d.step(dt);
    EXPECT_EQ(total(sh), before) << "after 200 more steps";
  }
}

TEST_F(DiffusionTest, AGaussianPulseSpreadsAsTheLatticeDiffusivitySays) {
  const uint32_t n = 61;
  const float L = 0.3f;  // 5 mm spacing
  Sheet sh = sheet(n, L, 0.3f);
  DiffusionParams p;
  p.k_d = 1.8e-5f;  // woven cotton
  p.gravity[2] = 0;
  Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
  const double a = L / (n - 1), sigma0 = 4 * a, c = L / 2;
  std::vector<double> s0(sh.capacity.size());
  for (size_t i = 0; i < s0.size(); ++i) {
    const double dx = sh.mesh.vertices[i][0] - c, dy = sh.mesh.vertices[i][1] - c;
    s0[i] = 0.9 * std::exp(-(dx * dx + dy * dy) / (2 * sigma0 * sigma0));
  }
  set_saturation(sh, s0);
  // D_eff from the lattice: an interior node's second moment rate, k_d sum_j W_ij dx_ij^2 / (2 C_i)
  const size_t mid = (n / 2) * n + n / 2;
  double m2 = 0;
  for (const Diffusion::Edge& e : d.edges())
    if (e.a == mid || e.b == mid) {
      const double dx = double(sh.mesh.vertices[e.b][0]) - sh.mesh.vertices[e.a][0];
      m2 += e.w * dx * dx;
    }
  const double D = p.k_d * m2 / (2 * sh.capacity[mid]);
  auto moments = [&](double& var, double& peak) {
    const std::vector<double> s = saturation(sh);
    double w = 0, mx = 0, mxx = 0;
    peak = 0;
    for (size_t i = 0; i < s.size(); ++i) {
      const double m = s[i] * sh.capacity[i], x = sh.mesh.vertices[i][0];
      w += m, mx += m * x, mxx += m * x * x;
      peak = std::max(peak, s[i]);
    }
    var = mxx / w - (mx / w) * (mx / w);
  };
  double var0, peak0;
  moments(var0, peak0);
  const uint64_t before = total(sh);
  const float dt = 0.05f;
  const double t_end = var0 / (2 * D);  // the variance doubles
  double t = 0, max_seen = 0;
  while (t < t_end) {
    d.step(dt);
    t += dt;
    const std::vector<double> s = saturation(sh);
    max_seen = std::max(max_seen, *std::max_element(s.begin(), s.end()));
  }
  double var, peak;
  moments(var, peak);
  const double want = var0 + 2 * D * t, peak_want = peak0 * var0 / (var0 + 2 * D * t);
  std::printf("pulse: D_eff %.4g m^2/s (k_d %.4g); sigma^2 %.4g -> %.4g m^2 (want %.4g, %.4f %%); peak %.4f (want "
              "%.4f, %.2f %%)\n",
              D, double(p.k_d), var0, var, want, 100 * (var - want) / want, peak, peak_want,
              100 * (peak - peak_want) / peak_want);
  EXPECT_NEAR(D, p.k_d, 1e-3 * p.k_d) << "a regular grid's cotangent stencil has D = k_d";
  // measured on pocl: sigma^2 within 0.001 %, the peak 0.28 % above the continuum's (the
  // lattice's own Gaussian decays a little slower); the issue asks 3 %, held at ~3x measured
  EXPECT_NEAR(var, want, 1e-3 * want);
  EXPECT_NEAR(peak, peak_want, 0.01 * peak_want);
  EXPECT_LE(max_seen, peak0 * (1 + 1e-6)) << "the maximum principle";
  EXPECT_EQ(total(sh), before);
}

TEST_F(DiffusionTest, OneSubstepBeyondTheBoundBreaksTheMaximumPrincipleAndSubstepsDoNot) {
  // the node that sets the bound (largest sum_j W_ij / C_i: a corner of the
  // grid) starts wetter than the rest; forward Euler at 1.05x the bound drains
  // it below the driest neighbour (s = 1 - 1.05 (1 - 0.5) = 0.475 < 0.5)
  for (int substeps : {0, 1}) {
    Sheet sh = sheet(16, 0.08f, 0.3f);
    DiffusionParams p;
    p.k_d = 1e-4f;
    p.gravity[2] = 0;
    Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
    std::vector<double> rate(sh.capacity.size(), 0.0);
    for (const Diffusion::Edge& e : d.edges()) rate[e.a] += e.w / sh.capacity[e.a], rate[e.b] += e.w / sh.capacity[e.b];
    const size_t k = size_t(std::max_element(rate.begin(), rate.end()) - rate.begin());
    EXPECT_NEAR(1.0 / (p.k_d * rate[k]), d.stable_substep(), 1e-6 * d.stable_substep());
    std::vector<double> s0(sh.capacity.size(), 0.5);
    s0[k] = 1.0;
    set_saturation(sh, s0);
    const float dt = float(1.05 * d.stable_substep());
    if (substeps)
      EXPECT_EQ(d.step(dt), 2u);
    else
      d.step_substeps(dt, 1);
    const std::vector<double> s = saturation(sh);
    const double low = *std::min_element(s.begin(), s.end());
    std::printf("%s at 1.05x the bound: node %zu from 1.0 to %.4f, lowest saturation %.4f (started at 0.5)\n",
                substeps ? "two substeps" : "one substep", k, s[k], low);
    if (substeps)
      EXPECT_GE(low, 0.5 - 1e-6);
    else
      EXPECT_LT(low, 0.49) << "forward Euler beyond the bound overshoots";
  }
}

TEST_F(DiffusionTest, LiquidMovesDownAHangingSheetNotUp) {
  Sheet sh = sheet(21, 0.1f, 0.3f, /*hanging=*/true);
  DiffusionParams p;
  p.k_d = 1e-4f, p.drift_speed = 1e-2f;
  Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
  std::vector<double> s0(sh.capacity.size(), 0.0);
  for (uint32_t i = 0; i < 21; ++i) s0[10 * 21 + i] = 0.8;  // a wet band across the middle row
  set_saturation(sh, s0);
  for (int k = 0; k < 100; ++k) d.step(0.05f);
  const std::vector<double> s = saturation(sh);
  double above = 0, below = 0;
  for (uint32_t j = 0; j < 21; ++j)
    for (uint32_t i = 0; i < 21; ++i) (j < 10 ? above : j > 10 ? below : above) += j == 10 ? 0 : s[j * 21 + i];
  std::printf("hanging: liquid above the band %.4f, below %.4f (saturation sums)\n", above, below);
  EXPECT_GT(below, 5 * above);  // measured 15.6x
  // dry cloth stays dry where gravity alone would draw: no drift without liquid upwind
  Sheet dry = sheet(5, 0.02f, 0.3f, true);
  Diffusion dd(ctx(), *dry.cloth, dry.mesh, dry.capacity, p);
  dd.step(0.05f);
  EXPECT_EQ(total(dry), 0u);
}

// A hanging sheet wet to 0.9 with a strong drift piles its liquid up at the
// hem; no node ever goes beyond s*_max (the receivers' limiter: the hem's
// rows fill to it and stop, the rest stays above), at two s_max, and the
// ledger is exact throughout.
TEST_F(DiffusionTest, DriftFillsTheHemUpToTheMaximumAndNoFurther) {
  for (float s_star : {1.0f, 1.36f}) {
    Sheet sh = sheet(11, 0.1f, 0.3f, /*hanging=*/true);  // row 10 at the bottom
    DiffusionParams p;
    p.k_d = 1e-5f, p.drift_speed = 2e-2f;
    p.max_saturation = s_star;
    Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
    set_saturation(sh, std::vector<double>(sh.capacity.size(), 0.9));
    const uint64_t before = total(sh);
    double top = 0;
    for (int k = 0; k < 200; ++k) {
      d.step(0.05f);
      for (double v : saturation(sh)) top = std::max(top, v);
    }
    const std::vector<double> s = saturation(sh);
    double hem = 0;
    for (uint32_t i = 0; i < 11; ++i) hem += s[10 * 11 + i] / 11;
    std::printf("s*_max %.2f: the hem's row %.6f after 10 s, the largest node ever %.6f\n", s_star, hem, top);
    EXPECT_EQ(total(sh), before) << "not one quantum created or lost";
    EXPECT_LE(top, s_star * (1 + 1e-6)) << "a node beyond s*_max";
    EXPECT_GT(hem, 0.999 * s_star) << "the hem filled up to it";
  }
}

TEST_F(DiffusionTest, AClosedVerticalStripSettlesToTheExponentialProfile) {
  // diffusion up against a drift down: steady state s(z) ~ exp(-U z / D) below
  // the top, decay length D / U = 0.25 m (k_d 1e-4, U 4e-4 m/s) on a 0.2 m strip
  // of 5 mm nodes; first-order upwind drift: a / ln(1 + U a / D) = 0.2525 m
  const uint32_t rows = 41;
  const float L = 0.2f;
  const float u[3] = {0.01f, 0, 0}, v[3] = {0, 0, -L};
  Sheet sh = strip(u, v, 3, rows);
  DiffusionParams p;
  p.k_d = 1e-4f, p.drift_speed = 4e-4f;
  Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
  set_saturation(sh, std::vector<double>(sh.capacity.size(), 0.3));
  const uint64_t before = total(sh);
  for (int k = 0; k < 3000; ++k) d.step(1.0f);  // 3000 s: 7.5 L^2 / D
  const std::vector<double> s = saturation(sh);
  // ln s against depth along the middle column, a least-squares line
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (uint32_t j = 2; j + 2 < rows; ++j) {
    const double z = double(j) * L / (rows - 1), y = std::log(s[j * 3 + 1]);
    n += 1, sx += z, sy += y, sxx += z * z, sxy += z * y;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx), length = 1.0 / slope;
  const double a = L / (rows - 1), want = p.k_d / p.drift_speed, lattice = a / std::log1p(p.drift_speed * a / p.k_d);
  std::printf("strip: decay length %.4f m (D / U %.4f m, %.2f %%; upwind lattice %.4f m); bottom s %.3f, top s %.3f\n",
              length, want, 100 * (length - want) / want, lattice, s[(rows - 1) * 3 + 1], s[1]);
  EXPECT_NEAR(length, lattice, 0.002 * lattice);  // the scheme's own steady state
  EXPECT_NEAR(length, want, 0.03 * want);         // the continuum's: measured 1.0 %
  EXPECT_EQ(total(sh), before);
}

// Horizontal wicking (the cotton test): a 0.4 m strip (81 x 3 nodes
// at 5 mm, no drift, long enough that its closed end does not matter) whose
// first column is held at s = 1 (a reservoir, refilled every step) wicks as s = erfc(x / (2 sqrt(D t))): the s = 0.5 front
// at 0.954 sqrt(D t), 3.13, 6.26 and 9.90 cm after 60, 240 and 600 s for woven
// cotton's D = 1.8e-5 m^2/s (the 3.2, 6.3, 10 cm), and goes as t^0.5.
TEST_F(DiffusionTest, AStripWickingFromAReservoirAdvancesAsTheSquareRootOfTime) {
  const uint32_t cols = 81;
  const float L = 0.4f;
  const float u[3] = {L, 0, 0}, v[3] = {0, 0.01f, 0};
  Sheet sh = strip(u, v, cols, 3);
  DiffusionParams p;
  p.k_d = 1.8e-5f, p.drift_speed = 0;
  p.gravity[0] = p.gravity[1] = p.gravity[2] = 0;
  Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
  std::vector<double> sat(sh.capacity.size(), 0.0);
  const double dt = 0.2;  // one substep (the bound is a^2 / (6 D) = 0.23 s at the corners): the reservoir is refilled at each
  ASSERT_GT(d.stable_substep(), dt);
  auto front = [&](const std::vector<double>& s) {  // where the middle row crosses 0.5
    for (uint32_t i = 1; i < cols; ++i) {
      const double a = s[cols + i - 1], b = s[cols + i];
      if (a >= 0.5 && b < 0.5) return L / (cols - 1) * ((i - 1) + (a - 0.5) / (a - b));
    }
    return -1.0;
  };
  std::vector<std::pair<double, double>> fronts;
  double t = 0;
  for (double mark : {60.0, 120.0, 240.0, 420.0, 600.0}) {
    while (t < mark - 1e-9) {
      sat = saturation(sh);
      for (uint32_t j = 0; j < 3; ++j) sat[j * cols] = 1.0;  // the reservoir end
      set_saturation(sh, sat);
      d.step(float(dt));
      t += dt;
    }
    sat = saturation(sh);
    fronts.push_back({t, front(sat)});
  }
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (auto [tt, x] : fronts) {
    const double want = 2 * 0.476936 * std::sqrt(p.k_d * tt);
    std::printf("t = %3.0f s: front %.2f cm (erfc %.2f cm, %+.1f %%)\n", tt, 100 * x, 100 * want,
                100 * (x - want) / want);
    if (tt == 60 || tt == 240 || tt == 600) {
      EXPECT_NEAR(x, want, 0.05 * want);
    }
    const double lx = std::log(tt), ly = std::log(x);
    n += 1, sx += lx, sy += ly, sxx += lx * lx, sxy += lx * ly;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  std::printf("front ~ t^%.3f\n", slope);
  EXPECT_NEAR(slope, 0.5, 0.03);
}

TEST_F(DiffusionTest, TheLedgerStaysExactOverTenThousandStepsOfAPorousClothScene) {
  // the test (a), diffusion only, through the whole pipeline: a sheet
  // hanging from its top corners (it swings), soaked to 0.7, diffusing and
  // drifting for 10^4 steps; the library checks the books after every step
  // and the cloth's quanta never change
  SceneSpec s;
  ClothSpec c;
  c.origin = {-0.1f, 0, 0}, c.u = {0.2f, 0, 0}, c.v = {0, 0.02f, 0.2f};  // row 8 on top: its corners are pinned
  c.nu = c.nv = 9;
  c.areal_density = 0.3f, c.k_stretch = 300, c.k_shear = 30, c.k_bend = 3, c.air_damping = 1;
  c.substeps = 10;
  c.pin_preset = SOAK_CLOTH_PIN_TOP_CORNERS;
  c.porous.on = true;
  c.porous.thickness = 1e-3f, c.porous.k_d = 1e-4f, c.porous.drift_speed = 2e-3f, c.porous.initial_saturation = 0.7f;
  c.label = "cloths[0]";
  s.cloths.push_back(c);
  s.dt = 2e-3f;
  Pipeline p(ctx(), s);
  const uint64_t held = p.ledger().report().in_cloth_quanta;
  EXPECT_GT(held, 0u);
  for (int k = 1; k <= 10000; ++k) {
    p.step();
    if (k % 1000 == 0) {
      ASSERT_TRUE(p.ledger().report().exact) << "step " << k;
      ASSERT_EQ(p.ledger().report().in_cloth_quanta, held) << "step " << k;
    }
  }
  const std::vector<float> liquid = p.cloth(0).liquid_mass();
  const std::vector<Point> xs = p.cloth(0).positions();
  double top = 0, bottom = 0;  // the second row from the top and from the bottom (interior, equal areas)
  for (uint32_t i = 0; i < 9; ++i) top += liquid[7 * 9 + i], bottom += liquid[9 + i];
  ASSERT_GT(xs[7 * 9 + 4][2], xs[9 + 4][2]) << "the sheet hangs from row 8";
  std::printf("10^4 steps (20 s): %llu quanta in the cloth throughout; liquid 2nd row from the top %.3g kg, from "
              "the bottom %.3g kg\n",
              (unsigned long long)held, top, bottom);
  EXPECT_GT(bottom, 1.5 * top) << "liquid drifts down";
}

TEST_F(DiffusionTest, BadParametersAreRefusedByName) {
  soak_test::ExpectErrors quiet;
  Sheet sh = sheet(4, 0.02f, 0.3f);
  DiffusionParams p;
  p.k_d = -1;
  try {
    Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("porous.k_d"), std::string::npos) << e.what();
  }
  p.k_d = 1e-4f;
  std::vector<float> cap(sh.capacity);
  cap[2] = 0;
  EXPECT_THROW(Diffusion(ctx(), *sh.cloth, sh.mesh, cap, p), Error);
  p.max_substeps = 2;
  Diffusion d(ctx(), *sh.cloth, sh.mesh, sh.capacity, p);
  EXPECT_THROW(d.step(float(10 * d.stable_substep())), StepTooLarge);
}

}  // namespace
