// Akinci 2012 boundary particles: shape sampling, psi against a double
// reference, and the rest density a fluid lattice sees next to a wall.
#include "stages/boundary.hpp"

#include "core/error.hpp"
#include "fixture.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>

using namespace soak;

namespace {

class BoundaryTest : public soak_test::SoakTest {};

double cubic(double r, double h) {  // Monaghan cubic spline, support h
  const double q = r / h, sigma = 8.0 / (M_PI * h * h * h);
  if (q <= 0.5) return sigma * (6 * q * q * (q - 1) + 1);
  if (q < 1) return sigma * 2 * std::pow(1 - q, 3);
  return 0;
}

double dist(const Point& a, const Point& b) {
  double s = 0;
  for (int k = 0; k < 3; ++k) s += (double(a[k]) - b[k]) * (double(a[k]) - b[k]);
  return std::sqrt(s);
}

// psi in the caller's order from the sorted device result
std::vector<float> psi_user(NeighborSearch& ns, const Boundary& b) {
  std::vector<float> sorted = b.psi().to_vector(b.count());
  std::vector<cl_uint> perm = ns.set(b.set()).perm.to_vector(b.count());
  std::vector<float> out(b.count());
  for (size_t i = 0; i < b.count(); ++i) out[perm[i]] = sorted[i];
  return out;
}

}  // namespace

TEST_F(BoundaryTest, BoxSamplesLieOnTheFacesOnceAndCloseEnough) {
  float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.05f, 0.2f};
  auto p = sample_box(lo, hi, 0.01f);
  EXPECT_EQ(p.size(), size_t(11 * 6 * 21 - 9 * 4 * 19));  // lattice minus its interior
  std::set<Point> unique(p.begin(), p.end());
  EXPECT_EQ(unique.size(), p.size());
  for (const Point& x : p) {
    bool on = false;
    for (int a = 0; a < 3; ++a) on = on || x[a] == lo[a] || x[a] == hi[a];
    ASSERT_TRUE(on);
  }
  // a spacing that does not divide the edges is rounded down, never up
  auto q = sample_box(lo, hi, 0.03f);
  for (const Point& x : q) {
    double nearest = 1e9;
    for (const Point& y : q)
      if (&x != &y) nearest = std::min(nearest, dist(x, y));
    ASSERT_LE(nearest, 0.03 + 1e-7);
  }
}

TEST_F(BoundaryTest, SphereSamplesLieOnTheSphereAtTheSpacing) {
  float c[3] = {0.5f, 0.5f, 0.5f};
  auto p = sample_sphere(c, 0.1f, 0.01f);
  EXPECT_EQ(p.size(), size_t(std::lround(4 * M_PI * 0.01 / 1e-4)));
  double mean = 0;
  for (const Point& x : p) {
    ASSERT_NEAR(dist(x, {c[0], c[1], c[2]}), 0.1, 1e-6);
    double nearest = 1e9;
    for (const Point& y : p)
      if (&x != &y) nearest = std::min(nearest, dist(x, y));
    mean += nearest;
  }
  mean /= double(p.size());
  // a Fibonacci lattice's nearest-neighbour distance is ~0.95-1.0 of sqrt(area / n)
  EXPECT_GT(mean, 0.85 * 0.01);
  EXPECT_LT(mean, 1.05 * 0.01);
}

TEST_F(BoundaryTest, PlaneSamplesSpanTheParallelogram) {
  float o[3] = {0, 0, 0}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0.1f};
  auto p = sample_plane(o, u, v, 0.02f);
  EXPECT_EQ(p.size(), size_t(6 * 9));  // 0.1/0.02 = 5 and 0.1414/0.02 -> 8 intervals
  EXPECT_NE(std::find(p.begin(), p.end(), Point{0.1f, 0.1f, 0.1f}), p.end());
}

TEST_F(BoundaryTest, BadShapesAreRejected) {
  float lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1}, flat[3] = {1, 0, 1};
  for (float s : {0.0f, -1.0f, std::nanf("")}) EXPECT_THROW(sample_box(lo, hi, s), Error);
  EXPECT_THROW(sample_box(lo, flat, 0.1f), Error);
  EXPECT_THROW(sample_sphere(lo, 0.0f, 0.1f), Error);
  EXPECT_THROW(sample_sphere(lo, -1.0f, 0.1f), Error);
  NeighborSearch ns(ctx(), make_grid(lo, hi, 0.1f));
  Boundary b(ctx(), ns, 1000.0f);
  EXPECT_THROW(b.set_points({Point{0.5f, 0.5f, 2.0f}}), Error);
  EXPECT_THROW(b.set_points({Point{0.5f, std::nanf(""), 0.5f}}), Error);
  EXPECT_THROW(Boundary(ctx(), ns, 0.0f), Error);
}

TEST_F(BoundaryTest, PsiMatchesDoubleReference) {
  const float r = 0.005f, h = 4 * r;
  float lo[3] = {0, 0, 0}, hi[3] = {0.1f, 0.1f, 0.15f}, dlo[3] = {-0.05f, -0.05f, -0.05f},
        dhi[3] = {0.15f, 0.15f, 0.2f};
  auto pts = sample_box(lo, hi, r);
  float c[3] = {0.05f, 0.05f, 0.05f};
  auto sph = sample_sphere(c, 0.02f, r);
  pts.insert(pts.end(), sph.begin(), sph.end());
  NeighborSearch ns(ctx(), make_grid(dlo, dhi, h));
  Boundary b(ctx(), ns, 1000.0f);
  b.set_points(pts);
  std::vector<float> got = psi_user(ns, b);
  double worst = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    double sum = 0;
    for (size_t k = 0; k < pts.size(); ++k) sum += cubic(dist(pts[i], pts[k]), h);
    worst = std::max(worst, std::fabs(got[i] - 1000.0 / sum) / (1000.0 / sum));
  }
  EXPECT_LT(worst, 2e-6);  // float32 sums of ~40 terms
}

namespace {

// Max |rho / rho0 - 1| over a 20^3 fluid lattice (spacing 2r, m = rho0 (2r)^3)
// whose outer layer sits `wall_gap` from the walls of an Akinci box container.
double max_density_deviation(Context& ctx, float wall_gap, float boundary_spacing) {
  const float r = 0.005f, h = 4 * r, dx = 2 * r, rho0 = 1000.0f;
  const int n = 20;
  const float L = 2 * wall_gap + (n - 1) * dx;
  float lo[3] = {0, 0, 0}, hi[3] = {L, L, L}, dlo[3] = {-h, -h, -h}, dhi[3] = {L + h, L + h, L + h};
  NeighborSearch ns(ctx, make_grid(dlo, dhi, h));
  Boundary b(ctx, ns, rho0);
  b.set_points(sample_box(lo, hi, boundary_spacing));
  size_t f = ns.add_set("fluid");
  ns.link(f, f);
  ns.link(f, b.set());
  std::vector<cl_float4> p;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) p.push_back(cl_float4{{wall_gap + i * dx, wall_gap + j * dx, wall_gap + k * dx, 0}});
  Buffer<cl_float4> pos(ctx, p.size(), "test.fluid");
  pos.write(p);
  ns.update(f, pos, p.size());
  Buffer<cl_float> m(ctx, p.size(), "test.mass"), rf(ctx, p.size(), "test.rho_f"), rb(ctx, p.size(), "test.rho_b");
  m.fill(rho0 * dx * dx * dx, p.size());
  ns.density(f, f, m, rf);           // sum_j m_j W_ij
  ns.density(f, b.set(), b.psi(), rb);  // + sum_k psi_k W_ik (Akinci 2012, eq. 6)
  std::vector<float> a = rf.to_vector(p.size()), c = rb.to_vector(p.size());
  double worst = 0;
  for (size_t i = 0; i < p.size(); ++i) worst = std::max(worst, std::fabs((a[i] + c[i]) / rho0 - 1.0));
  return worst;
}

}  // namespace

TEST_F(BoundaryTest, FluidPlaced2_2rFromAkinciWallsStartsAtRestDensity) {
  const float r = 0.005f;
  // Measured: with the outer fluid layer 2.2 r from the wall samples, the
  // density is within 0.3 % (walls sampled at r) / 0.5 % (at 2r) of rho0
  // everywhere, corners included; the lattice interior is exact.
  EXPECT_LT(max_density_deviation(ctx(), 2.2f * r, r), 0.01);
  EXPECT_LT(max_density_deviation(ctx(), 2.2f * r, 2 * r), 0.01);
  // The usual 2r gap (SPlisHSPlasH's placement) starts ~15 % overdense at the
  // corners, ~6 % along the faces: the reason for 2.2 r.
  EXPECT_GT(max_density_deviation(ctx(), 2.0f * r, r), 0.10);
}

TEST_F(BoundaryTest, TriangleSamplingIsEvenOnSliversAndCoversTheSurface) {
  // a 0.1 x 0.004 quad split along its diagonal: two slivers
  const float sp = 0.005f;
  std::vector<Point> v = {{0, 0, 0}, {0.004f, 0, 0}, {0.004f, 0, 0.1f}, {0, 0, 0.1f}};
  std::vector<std::array<uint32_t, 3>> t = {{0, 1, 2}, {0, 2, 3}};
  std::vector<Point> s = sample_triangles(v, t, sp);
  double nearest_min = 1e9;
  for (size_t i = 0; i < s.size(); ++i) {
    double best = 1e9;
    for (size_t j = 0; j < s.size(); ++j) {
      if (i == j) continue;
      double d = 0;
      for (int a = 0; a < 3; ++a) d += double(s[i][a] - s[j][a]) * (s[i][a] - s[j][a]);
      best = std::min(best, std::sqrt(d));
    }
    nearest_min = std::min(nearest_min, best);
  }
  // rows along the long edges: no crowding (a barycentric lattice puts 231
  // points on each sliver, 0.2 mm apart sideways)
  EXPECT_GT(nearest_min, 0.00025);
  EXPECT_LE(s.size(), 70u);
  // coverage: every point of the quad has a sample within the spacing
  for (int i = 0; i <= 8; ++i)
    for (int k = 0; k <= 200; ++k) {
      const double x = 0.004 * i / 8, z = 0.1 * k / 200;
      double best = 1e9;
      for (const Point& p : s) best = std::min(best, std::hypot(p[0] - x, p[2] - z));
      ASSERT_LE(best, sp) << x << " " << z;
    }
  // the shared diagonal is sampled once
  size_t on_diagonal = 0;
  for (const Point& p : s) on_diagonal += std::fabs(p[2] - 25.0f * p[0]) < 1e-6f;
  EXPECT_EQ(on_diagonal, 22u);  // 0.10008 m at most 5 mm apart: 21 intervals
}

// The counts a solver checks max_particles with, before sampling, are the
// samplers' own (box, sphere, plane, porous: exactly; meshes, nozzle discs:
// upper bounds, and not loose ones).
TEST_F(BoundaryTest, CountsBeforeSamplingMatchTheSamplers) {
  struct Box {
    float lo[3], hi[3], sp;
  };
  for (const Box& b : std::vector<Box>{{{0, 0, 0}, {0.1f, 0.04f, 0.15f}, 0.005f},
                                       {{-0.3f, 0.1f, 0}, {0.31f, 0.1001f, 0.07f}, 0.004f},
                                       {{0, 0, 0}, {1, 1, 1}, 0.3f}}) {
    EXPECT_EQ(count_box(b.lo, b.hi, b.sp), double(sample_box(b.lo, b.hi, b.sp).size()));
    const float u[3] = {b.hi[0] - b.lo[0], 0, 0}, v[3] = {0, b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]};
    EXPECT_EQ(count_plane(u, v, b.sp), double(sample_plane(b.lo, u, v, b.sp).size()));
  }
  const float c[3] = {0, 0, 0};
  for (float radius : {0.001f, 0.05f, 0.3f})
    EXPECT_EQ(count_sphere(radius, 0.005), double(sample_sphere(c, radius, 0.005f).size()));

  // meshes: an upper bound, within 1.5x (measured ratios in the output)
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> coord(-0.1f, 0.1f);
  std::vector<Point> v = {{0, 0, 0}, {0.004f, 0, 0}, {0.004f, 0, 0.1f}, {0, 0, 0.1f}};  // slivers
  std::vector<std::array<uint32_t, 3>> t = {{0, 1, 2}, {0, 2, 3}};
  for (int k = 0; k < 20; ++k) {
    const uint32_t base = uint32_t(v.size());
    for (int j = 0; j < 3; ++j) v.push_back({coord(rng), coord(rng), coord(rng)});
    t.push_back({base, base + 1, base + 2});
  }
  for (float sp : {0.002f, 0.005f, 0.02f}) {
    const double bound = count_triangles(v, t, sp), n = double(sample_triangles(v, t, sp).size());
    std::printf("mesh at spacing %g: %.0f samples, counted %.0f (%.2fx)\n", sp, n, bound, bound / n);
    EXPECT_GE(bound, n);
    EXPECT_LE(bound, 1.5 * n);
  }
}
