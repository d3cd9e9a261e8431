// Porous particles: sampling on the faces, interpolation from the nodes,
// Akinci volumes of the moved sheet against a double reference, and the
// node <- particle gather (conservation, each node against a reference).
#include "stages/cloth_porous.hpp"

#include "pipeline/pipeline.hpp"
#include "stages/coupling.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "sph_reference.hpp"

#include <cmath>
#include <random>

using namespace soak;
using soak_test::vec;
using soak_test::Vec;
using soak_test::w;

namespace {

class ClothPorousTest : public soak_test::SoakTest {};

ClothMesh sheet() {
  const float o[3] = {0.02f, 0.02f, 0.05f}, u[3] = {0.1f, 0, 0}, v[3] = {0, 0.08f, 0};
  return make_grid_mesh(o, u, v, 6, 5);
}

}  // namespace

TEST_F(ClothPorousTest, SamplesLieInsideTheirFacesAtTheSpacing) {
  ClothMesh m = sheet();  // cells 0.02 x 0.02 m, diagonals 0.028 m
  const float r = 0.005f;
  std::vector<PorousSample> s = sample_porous(m, r);
  // n = ceil(max(sqrt(2e-4 m^2), 0.0283 m / 2) / 0.005) = 3: 9 per face
  ASSERT_EQ(s.size(), m.triangles.size() * 9);
  for (const PorousSample& p : s) {
    float sum = 0;
    for (int k = 0; k < 3; ++k) {
      EXPECT_GT(p.weight[k], 0.0f);
      EXPECT_EQ(p.corner[k], m.triangles[p.face][k]);
      sum += p.weight[k];
    }
    EXPECT_NEAR(sum, 1.0f, 1e-6f);
  }
  // nearest-neighbour spacing on the flat sheet: at most 1.2 r, never below
  // 0.4 r (the two halves of a square sub-cell have centroids sqrt(2)/3 of
  // its side apart: 0.63 r here)
  std::vector<Vec> x;
  for (const PorousSample& p : s) {
    Vec q = Vec::Zero();
    for (int k = 0; k < 3; ++k) q += p.weight[k] * vec(m.vertices[p.corner[k]]);
    x.push_back(q);
  }
  double nmin = 1e9, nmax = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    double best = 1e9;
    for (size_t j = 0; j < x.size(); ++j)
      if (i != j) best = std::min(best, (x[i] - x[j]).norm());
    nmin = std::min(nmin, best), nmax = std::max(nmax, best);
  }
  EXPECT_GT(nmin, 0.4 * r);
  EXPECT_LT(nmax, 1.2 * r);
  // and no hole: every point of the sheet lies within r of a sample (what
  // keeps the fluid from slipping between them)
  double worst = 0;
  for (int j = 0; j <= 80; ++j)
    for (int i = 0; i <= 100; ++i) {
      const Vec q(0.02 + 0.001 * i, 0.02 + 0.001 * j, 0.05);
      double best = 1e9;
      for (const Vec& p : x) best = std::min(best, (p - q).norm());
      worst = std::max(worst, best);
    }
  EXPECT_LT(worst, r);
}

TEST_F(ClothPorousTest, ParticlesFollowTheNodesWithAkinciVolumes) {
  ClothMesh m = sheet();
  const float r = 0.005f, h = 4 * r, lo[3] = {-0.05f, -0.05f, -0.05f}, hi[3] = {0.2f, 0.2f, 0.2f};
  NeighborSearch ns(ctx(), make_grid(lo, hi, h));
  ClothPorous porous(ctx(), ns, m, r, 1000.0f);
  // bend and shake the sheet: node positions and velocities of our own
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> vel(-1, 1);
  std::vector<cl_float4> nx, nv;
  for (const Point& q : m.vertices) {
    nx.push_back({{q[0], q[1], q[2] + 0.3f * (q[0] - 0.07f) * (q[0] - 0.07f) * 10, 0}});
    nv.push_back({{vel(rng), vel(rng), vel(rng), 0}});
  }
  Buffer<cl_float4> bx(ctx(), nx.size(), "test.nx"), bv(ctx(), nv.size(), "test.nv");
  bx.write(nx);
  bv.write(nv);
  porous.update(bx, bv);
  std::vector<cl_float4> px = porous.positions().to_vector(porous.count()), pv = porous.velocities().to_vector(porous.count());
  std::vector<Vec> X;
  for (size_t p = 0; p < porous.count(); ++p) {
    const PorousSample& s = porous.samples()[p];
    Vec x = Vec::Zero(), v = Vec::Zero();
    for (int k = 0; k < 3; ++k) {
      const cl_float4 &a = nx[s.corner[k]], &b = nv[s.corner[k]];
      x += double(s.weight[k]) * Vec(a.s[0], a.s[1], a.s[2]);
      v += double(s.weight[k]) * Vec(b.s[0], b.s[1], b.s[2]);
    }
    X.push_back(x);
    EXPECT_LT((Vec(px[p].s[0], px[p].s[1], px[p].s[2]) - x).norm(), 1e-6);
    EXPECT_LT((Vec(pv[p].s[0], pv[p].s[1], pv[p].s[2]) - v).norm(), 1e-5);
  }
  // psi = rho0 / sum_k W_pk over the moved particles, against double
  std::vector<float> psi = porous.psi();
  double worst = 0;
  for (size_t p = 0; p < X.size(); ++p) {
    double sum = 0;
    for (const Vec& q : X) sum += w((X[p] - q).norm(), h);
    worst = std::max(worst, std::fabs(psi[p] - 1000.0 / sum) / (1000.0 / sum));
  }
  EXPECT_LT(worst, 1e-5);
}

TEST_F(ClothPorousTest, NodesGatherWhatTheirParticlesCarry) {
  ClothMesh m = sheet();
  const float r = 0.005f, lo[3] = {-0.05f, -0.05f, -0.05f}, hi[3] = {0.2f, 0.2f, 0.2f};
  NeighborSearch ns(ctx(), make_grid(lo, hi, 4 * r));
  ClothPorous porous(ctx(), ns, m, r, 1000.0f);
  const size_t n = porous.count(), nodes = m.vertices.size();
  // the CSR lists every particle three times, once at each corner, with its weight
  std::vector<int> seen(n, 0);
  for (size_t i = 0; i < nodes; ++i)
    for (uint32_t o = porous.map_offsets()[i]; o < porous.map_offsets()[i + 1]; ++o) ++seen[porous.map_particles()[o]];
  for (int c : seen) ASSERT_EQ(c, 3);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> f(-1, 1);
  std::vector<cl_float4> fp(n);
  Vec total = Vec::Zero();
  for (cl_float4& q : fp) {
    q = {{f(rng), f(rng), f(rng), 0}};
    total += Vec(q.s[0], q.s[1], q.s[2]);
  }
  Buffer<cl_float4> bf(ctx(), n, "test.f"), bn(ctx(), nodes, "test.node_f");
  bf.write(fp);
  porous.to_nodes(bf, bn);
  std::vector<cl_float4> got = bn.to_vector(nodes);
  Vec sum = Vec::Zero();
  std::vector<Vec> want(nodes, Vec::Zero());
  for (size_t p = 0; p < n; ++p)
    for (int k = 0; k < 3; ++k)
      want[porous.samples()[p].corner[k]] += double(porous.samples()[p].weight[k]) * Vec(fp[p].s[0], fp[p].s[1], fp[p].s[2]);
  for (size_t i = 0; i < nodes; ++i) {
    Vec g(got[i].s[0], got[i].s[1], got[i].s[2]);
    EXPECT_LT((g - want[i]).norm(), 1e-5) << "node " << i;
    sum += g;
  }
  // equal and opposite: the nodes receive exactly what the particles carry
  EXPECT_LT((sum - total).norm(), 1e-4);
  soak_test::ExpectErrors e;
  EXPECT_THROW(sample_porous(m, 0.0f), Error);
}

// The count a solver checks max_particles with, before sampling, is exact.
TEST_F(ClothPorousTest, FaceCountsBeforeSamplingAreTheSamplersOwn) {
  for (float sp : {0.002f, 0.0075f, 0.03f}) {
    const ClothMesh m = sheet();
    double n = 0;
    for (const auto& t : m.triangles) n += porous_face_count(m.vertices[t[0]], m.vertices[t[1]], m.vertices[t[2]], sp);
    EXPECT_EQ(n, double(sample_porous(m, sp).size())) << sp;
  }
}

// The paper's capacity mode (eq. 1): on a flat sheet a node holds (1 - Phi)
// rho0 per area times an effective thickness 1 / int W dA, the porous
// particles' Akinci volumes per area; without a fluid (no radius) the mode is
// refused by name.
TEST_F(ClothPorousTest, ThePapersCapacityIsTheAkinciVolumesPorousShare) {
  for (float r : {0.004f, 0.0025f}) {  // two sizes: the thickness follows h, whatever the sampling
    const double h = 4 * r, sigma = 8.0 / (M_PI * h * h * h);
    double integral = 0;  // int W dA over a plane through the kernel's centre (Simpson in rho)
    const int steps = 4000;
    for (int k = 0; k <= steps; ++k) {
      const double rho = h * k / steps, q = rho / h, c = (k == 0 || k == steps) ? 1 : (k % 2 ? 4 : 2);
      const double w = q <= 0.5 ? sigma * (6 * q * q * (q - 1) + 1) : sigma * 2 * (1 - q) * (1 - q) * (1 - q);
      integral += c * w * 2 * M_PI * rho;
    }
    integral *= h / steps / 3;
    const double tau = 1 / integral, pore = 0.03;
    const float o[3] = {-0.15f, -0.15f, 0}, u[3] = {0.3f, 0, 0}, v[3] = {0, 0.3f, 0};
    const ClothMesh mesh = make_grid_mesh(o, u, v, 31, 31);
    const std::vector<float> cap = paper_capacity(mesh, sample_porous(mesh, kPorousSpacing * r), h, 1000.0 * pore);
    const double area = 0.01 * 0.01;  // an interior node's lumped area
    const double got = cap[15 * 31 + 15] / area, want = 1000.0 * pore * tau;
    std::printf("r = %.1f mm: effective thickness 1 / int W dA = %.4f h = %.2f mm; interior node %.4f kg/m^2 (want "
                "%.4f, %+.2f %%)\n",
                1e3 * r, tau / h, 1e3 * tau, got, want, 100 * (got - want) / want);
    EXPECT_NEAR(got, want, 0.005 * want);
  }
}

TEST_F(ClothPorousTest, ThePapersCapacityWithoutAFluidIsRefusedByName) {
  soak_test::ExpectErrors quiet;
  SceneSpec s;
  ClothSpec c;
  c.origin = {0, 0, 0}, c.u = {0.1f, 0, 0}, c.v = {0, 0.1f, 0};
  c.nu = c.nv = 5;
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.capacity_mode = 1;
  s.cloths.push_back(c);
  try {
    Pipeline p(ctx(), s);
    ADD_FAILURE() << "built";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_NE(std::string(e.what()).find("cloths[0].porous.capacity"), std::string::npos) << e.what();
  }
}
