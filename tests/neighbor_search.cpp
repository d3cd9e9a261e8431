// Neighbour search against a brute-force double-precision O(N^2) reference,
// compared as sets, plus determinism, memory and bad-input checks.
#include "stages/neighbor_search.hpp"

#include "core/error.hpp"
#include "fixture.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <cstring>

using namespace soak;

namespace {

using P = std::array<float, 3>;
using Sets = std::vector<std::vector<uint32_t>>;  // per query (user order): sorted target user indices

class NeighborSearchTest : public soak_test::SoakTest {};

Buffer<cl_float4> upload(Context& ctx, const std::vector<P>& p) {
  std::vector<cl_float4> v(p.size());
  for (size_t i = 0; i < p.size(); ++i) v[i] = cl_float4{{p[i][0], p[i][1], p[i][2], 0.0f}};
  Buffer<cl_float4> b(ctx, p.size(), "test.positions");
  b.write(v.data(), v.size());
  return b;
}

// Lists of (q, t) mapped back to user indices.
Sets user_lists(NeighborSearch& ns, size_t q, size_t t) {
  NeighborLists& l = ns.build_lists(q, t);
  const PointSet& qs = ns.set(q);
  const PointSet& ts = ns.set(t);
  std::vector<cl_uint> off = l.offsets.to_vector(qs.count + 1);
  std::vector<cl_uint> idx = l.indices.to_vector(l.total);
  std::vector<cl_uint> qperm = qs.perm.to_vector(qs.count), tperm = ts.perm.to_vector(ts.count);
  EXPECT_EQ(off[qs.count], l.total);
  Sets out(qs.count);
  for (size_t i = 0; i < qs.count; ++i) {
    auto& s = out[qperm[i]];
    for (cl_uint o = off[i]; o < off[i + 1]; ++o) s.push_back(tperm[idx[o]]);
    std::sort(s.begin(), s.end());
  }
  return out;
}

struct Domain {
  float lo[3], hi[3], h;
};

// Brute force in double.  The device decides |xi - xj|^2 < h^2 in float32
// (exact differences, so a relative error of a few eps) and finds candidates
// through float32 cells, which can be off by ~eps * g cells at g cells from
// the origin.  So a listed pair must be within h * (1 + 16 eps), and a pair
// closer than h * (1 - 16 eps (2 + g)) must be listed; nothing else is allowed.
void expect_matches_reference(const std::vector<P>& q, const std::vector<P>& t, const Domain& dom, const Sets& got,
                              const std::vector<size_t>& queries = {}) {
  ASSERT_EQ(got.size(), q.size());
  const double h = dom.h, eps = std::numeric_limits<float>::epsilon();
  auto cells_from_origin = [&](const P& x) {
    double g = 0;
    for (int a = 0; a < 3; ++a)
      if (std::isfinite(x[a])) g = std::max(g, std::fabs(double(x[a]) - dom.lo[a]) / h);
    return g;
  };
  std::vector<size_t> all;
  if (queries.empty()) {
    for (size_t i = 0; i < q.size(); ++i) all.push_back(i);
  }
  const std::vector<size_t>& qs = queries.empty() ? all : queries;
  const double h2 = h * h;
  size_t mismatches = 0;
  auto dist2 = [&](size_t i, size_t j) {
    double d2 = 0;
    for (int a = 0; a < 3; ++a) {
      double d = double(q[i][a]) - double(t[j][a]);
      d2 += d * d;
    }
    return d2;  // NaN for non-finite coordinates: never a neighbour
  };
  for (size_t i : qs) {
    const auto& g = got[i];
    ASSERT_TRUE(std::adjacent_find(g.begin(), g.end()) == g.end()) << "duplicate neighbour of " << i;
    for (uint32_t j : g) {  // everything listed is within h (up to the band)
      ASSERT_LT(j, t.size());
      double d2 = dist2(i, j);
      if (!(d2 < h2 * (1 + 16 * eps)) && ++mismatches <= 10)
        ADD_FAILURE() << "query " << i << " lists " << j << " at d/h = " << std::sqrt(d2) / h;
    }
    for (size_t j = 0; j < t.size(); ++j) {  // everything within h (less the band) is listed
      double d2 = dist2(i, j);
      double band = 16 * eps * (2 + std::max(cells_from_origin(q[i]), cells_from_origin(t[j])));
      if (d2 < h2 * (1 - band) && !std::binary_search(g.begin(), g.end(), uint32_t(j)) && ++mismatches <= 10)
        ADD_FAILURE() << "query " << i << " misses " << j << " at d/h = " << std::sqrt(d2) / h;
    }
  }
  EXPECT_EQ(mismatches, 0u);
}

// One set linked to itself; the search is handed to `keep` when given.
Sets run_single(Context& ctx, const std::vector<P>& p, const Domain& d,
                std::unique_ptr<NeighborSearch>* keep = nullptr) {
  auto ns = std::make_unique<NeighborSearch>(ctx, make_grid(d.lo, d.hi, d.h));
  size_t s = ns->add_set("fluid");
  ns->link(s, s);
  Buffer<cl_float4> pos = upload(ctx, p);
  ns->update(s, pos, p.size());
  Sets out = user_lists(*ns, s, s);
  if (keep) *keep = std::move(ns);
  return out;
}

std::vector<P> uniform(size_t n, float lo, float hi, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<P> p(n);
  for (auto& x : p) x = {u(rng), u(rng), u(rng)};
  return p;
}

const Domain kUnit = {{0, 0, 0}, {1, 1, 1}, 0.1f};

}  // namespace

TEST_F(NeighborSearchTest, UniformRandomMatchesBruteForce) {
  for (size_t n : {127u, 128u, 1000u, 4097u}) {
    SCOPED_TRACE(n);
    auto p = uniform(n, 0.0f, 1.0f, uint32_t(n));
    expect_matches_reference(p, p, kUnit, run_single(ctx(), p, kUnit));
  }
}

TEST_F(NeighborSearchTest, ZeroOneAndTwoParticles) {
  EXPECT_TRUE(run_single(ctx(), {}, kUnit).empty());
  auto one = run_single(ctx(), {P{0.5f, 0.5f, 0.5f}}, kUnit);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], std::vector<uint32_t>{0});  // a particle is its own neighbour
  std::vector<P> near = {P{0.5f, 0.5f, 0.5f}, P{0.55f, 0.5f, 0.5f}};
  expect_matches_reference(near, near, kUnit, run_single(ctx(), near, kUnit));
  std::vector<P> far = {P{0.1f, 0.1f, 0.1f}, P{0.9f, 0.9f, 0.9f}};
  auto f = run_single(ctx(), far, kUnit);
  EXPECT_EQ(f[0], std::vector<uint32_t>{0});
  EXPECT_EQ(f[1], std::vector<uint32_t>{1});
}

TEST_F(NeighborSearchTest, AllParticlesInOneCell) {
  auto p = uniform(600, 0.42f, 0.48f, 5);
  std::unique_ptr<NeighborSearch> ns;
  auto got = run_single(ctx(), p, kUnit, &ns);
  EXPECT_EQ(ns->num_cells(0), 1u);
  expect_matches_reference(p, p, kUnit, got);
}

TEST_F(NeighborSearchTest, AllParticlesAtOnePoint) {
  std::vector<P> p(500, P{0.3f, 0.3f, 0.3f});
  auto got = run_single(ctx(), p, kUnit);
  for (const auto& s : got) ASSERT_EQ(s.size(), p.size());
}

TEST_F(NeighborSearchTest, ParticlesExactlyOnCellFaces) {
  // h = 0.25 is exact in binary: every coordinate below is a cell face or a
  // half-cell, and many pairs sit exactly at distance h (not neighbours: < h).
  Domain d = {{0, 0, 0}, {2, 2, 2}, 0.25f};
  std::vector<P> p;
  for (int x = 0; x <= 8; ++x)
    for (int y = 0; y <= 8; ++y)
      for (int z = 0; z <= 8; z += 2) p.push_back({0.125f * x, 0.125f * y, 0.125f * z});
  auto got = run_single(ctx(), p, d);
  expect_matches_reference(p, p, d, got);
  // the band is not needed here: with exact coordinates, d == h is never a neighbour
  for (size_t i = 0; i < p.size(); ++i)
    for (uint32_t j : got[i]) {
      float dx = p[i][0] - p[j][0], dy = p[i][1] - p[j][1], dz = p[i][2] - p[j][2];
      ASSERT_LT(dx * dx + dy * dy + dz * dz, d.h * d.h);
    }
}

TEST_F(NeighborSearchTest, OutsideTheDomainAndNonFiniteAreClampedAndReported) {
  auto p = uniform(800, -0.3f, 1.3f, 9);  // a good part outside [0, 1]^3
  p.push_back({std::nanf(""), 0.5f, 0.5f});
  p.push_back({0.5f, std::numeric_limits<float>::infinity(), 0.5f});
  p.push_back({-std::numeric_limits<float>::infinity(), 0.5f, 0.5f});
  p.push_back({1e30f, -1e30f, 1e30f});
  p.push_back({1e30f, -1e30f, 1e30f});  // two far-away twins: neighbours of each other
  std::unique_ptr<NeighborSearch> ns;
  auto got = run_single(ctx(), p, kUnit, &ns);
  expect_matches_reference(p, p, kUnit, got);
  size_t outside = 0;
  for (size_t i = 0; i < 800; ++i)
    for (float c : p[i]) {
      if (c < 0.0f || c > 1.0f) {
        ++outside;
        break;
      }
    }
  DomainReport r = ns->report(0);
  EXPECT_EQ(r.outside, outside + 2);
  EXPECT_EQ(r.non_finite, 3u);
  EXPECT_TRUE(got[800].empty()) << "a NaN particle has no neighbours, not even itself";
  EXPECT_EQ(got[803], (std::vector<uint32_t>{803, 804}));
}

TEST_F(NeighborSearchTest, TwoPointSetsAgainstEachOther) {
  Domain d = {{0, 0, 0}, {1, 1, 1}, 0.08f};
  auto fluid = uniform(1500, 0.1f, 0.6f, 21);
  std::vector<P> wall;  // a sampled floor at z = 0.1 and a wall at x = 0.1
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) {
      wall.push_back({0.1f + 0.0125f * i, 0.1f + 0.0125f * j, 0.1f});
      wall.push_back({0.1f, 0.1f + 0.0125f * i, 0.1f + 0.0125f * j});
    }
  NeighborSearch ns(ctx(), make_grid(d.lo, d.hi, d.h));
  size_t f = ns.add_set("fluid"), b = ns.add_set("boundary");
  ns.link(f, f);
  ns.link(f, b);
  ns.link(b, f);
  Buffer<cl_float4> fp = upload(ctx(), fluid), bp = upload(ctx(), wall);
  ns.update(b, bp, wall.size());  // static set: sorted once
  ns.update(f, fp, fluid.size());
  expect_matches_reference(fluid, wall, d, user_lists(ns, f, b));
  expect_matches_reference(wall, fluid, d, user_lists(ns, b, f));
  expect_matches_reference(fluid, fluid, d, user_lists(ns, f, f));
  // the fluid moves; the boundary is not re-sorted, its tables follow
  for (auto& x : fluid) x[2] -= 0.05f;
  Buffer<cl_float4> fp2 = upload(ctx(), fluid);
  ns.update(f, fp2, fluid.size());
  expect_matches_reference(fluid, wall, d, user_lists(ns, f, b));
  expect_matches_reference(wall, fluid, d, user_lists(ns, b, f));
}

// A masked build (the porous particles' walls, stages/absorption): the query
// particles whose range in the mask (another list's offsets) is empty get no
// neighbours, the others exactly those of the unmasked build.
TEST_F(NeighborSearchTest, AMaskedBuildListsOnlyTheMaskedIn) {
  Domain d = {{0, 0, 0}, {1, 1, 1}, 0.08f};
  auto fluid = uniform(800, 0.1f, 0.6f, 5), wall = uniform(600, 0.1f, 0.6f, 6);
  NeighborSearch ns(ctx(), make_grid(d.lo, d.hi, d.h));
  size_t f = ns.add_set("fluid"), b = ns.add_set("boundary");
  ns.link(f, b);
  Buffer<cl_float4> fp = upload(ctx(), fluid), bp = upload(ctx(), wall);
  ns.update(b, bp, wall.size());
  ns.update(f, fp, fluid.size());
  const Sets all = user_lists(ns, f, b);
  // mask: every third sorted query particle in
  std::vector<cl_uint> m(fluid.size() + 1, 0);
  for (size_t i = 0; i < fluid.size(); ++i) m[i + 1] = m[i] + (i % 3 == 0 ? 1u : 0u);
  Buffer<cl_uint> mask(ctx(), m.size(), "test.mask");
  mask.write(m);
  NeighborLists& l = ns.build_lists(f, b, &mask);
  std::vector<cl_uint> off = l.offsets.to_vector(fluid.size() + 1), idx = l.indices.to_vector(l.total);
  std::vector<cl_uint> qperm = ns.set(f).perm.to_vector(fluid.size()), tperm = ns.set(b).perm.to_vector(wall.size());
  size_t in = 0;
  for (size_t i = 0; i < fluid.size(); ++i) {
    std::vector<uint32_t> got;
    for (cl_uint o = off[i]; o < off[i + 1]; ++o) got.push_back(tperm[idx[o]]);
    std::sort(got.begin(), got.end());
    if (i % 3 == 0) {
      EXPECT_EQ(got, all[qperm[i]]) << "sorted " << i;
      in += !got.empty();
    } else {
      EXPECT_TRUE(got.empty()) << "sorted " << i;
    }
  }
  EXPECT_GT(in, 50u);
}

TEST_F(NeighborSearchTest, EmptyTargetSetGivesNoNeighbours) {
  NeighborSearch ns(ctx(), make_grid(kUnit.lo, kUnit.hi, kUnit.h));
  size_t f = ns.add_set("fluid"), b = ns.add_set("empty");
  ns.link(f, b);
  auto p = uniform(100, 0.0f, 1.0f, 2);
  Buffer<cl_float4> fp = upload(ctx(), p), none = upload(ctx(), {});
  ns.update(b, none, 0);
  ns.update(f, fp, p.size());
  for (const auto& s : user_lists(ns, f, b)) EXPECT_TRUE(s.empty());
}

TEST_F(NeighborSearchTest, HundredThousandParticles) {
  const size_t n = soak_test::small_inputs() ? 3000 : 100000;
  // ~30 neighbours each: the density of an SPH fluid with h = 4r, spacing 2r
  const float side = 1.0f, h = side * std::cbrt(30.0f / (4.18879f * float(n)));
  Domain d = {{0, 0, 0}, {side, side, 2 * side}, h};
  auto p = uniform(n, 0.0f, side, 77);
  auto got = run_single(ctx(), p, d);
  std::vector<size_t> queries;  // brute force against all n for a sample of queries
  std::mt19937 rng(1);
  for (int i = 0; i < 1500; ++i) queries.push_back(rng() % n);
  expect_matches_reference(p, p, d, got, queries);
  // symmetry over all pairs: j in N(i) <=> i in N(j)
  size_t asym = 0;
  for (size_t i = 0; i < n; ++i)
    for (uint32_t j : got[i]) asym += !std::binary_search(got[j].begin(), got[j].end(), uint32_t(i));
  EXPECT_EQ(asym, 0u);
}

TEST_F(NeighborSearchTest, TallMostlyEmptyDomainUsesMemoryPerParticleNotPerCell) {
  // 100 x 100 x 100000 cells = 1e9 cells; a dense grid would need gigabytes.
  Domain d = {{0, 0, 0}, {1, 1, 1000}, 0.01f};
  auto p = uniform(soak_test::small_inputs() ? 2000 : 20000, 0.0f, 0.3f, 13);
  p.push_back({0.5f, 0.5f, 999.99f});  // one particle at the top
  uint64_t before = ctx().device_bytes();
  std::unique_ptr<NeighborSearch> ns;
  auto got = run_single(ctx(), p, d, &ns);
  EXPECT_GE(ns->grid().dims[2], 100000u);  // 1000 / 0.01f rounds up to 100001
  uint64_t used = ctx().device_bytes() - before;
  EXPECT_LT(double(used) / double(p.size()), 2000.0) << used << " bytes for " << p.size() << " particles";
  std::vector<size_t> queries;
  for (size_t i = 0; i < p.size(); i += 7) queries.push_back(i);
  queries.push_back(p.size() - 1);
  expect_matches_reference(p, p, d, got, queries);
}

TEST_F(NeighborSearchTest, DomainNeedingMoreThan32KeyBitsIsRejectedClearly) {
  float lo[3] = {0, 0, 0}, hi[3] = {100, 100, 100};
  try {
    make_grid(lo, hi, 0.01f);  // 10^4 cells an axis: 3 x 14 bits
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(e.what()).find("42-bit"), std::string::npos) << e.what();
  }
  for (float h : {0.0f, -1.0f, std::nanf("")}) EXPECT_THROW(make_grid(lo, hi, h), Error);
  float bad_hi[3] = {0, 1, 1};
  EXPECT_THROW(make_grid(lo, bad_hi, 0.1f), Error);
}

TEST_F(NeighborSearchTest, SameInputTwiceIsBitwiseIdentical) {
  auto p = uniform(soak_test::small_inputs() ? 2000 : 50000, 0.0f, 1.0f, 31);
  Domain d = {{0, 0, 0}, {1, 1, 1}, 0.03f};
  std::vector<cl_float4> pos[2];
  std::vector<cl_uint> perm[2], off[2], idx[2];
  std::vector<float> dens[2];
  for (int rep = 0; rep < 2; ++rep) {
    NeighborSearch ns(ctx(), make_grid(d.lo, d.hi, d.h));
    size_t s = ns.add_set("fluid");
    ns.link(s, s);
    Buffer<cl_float4> b = upload(ctx(), p);
    ns.update(s, b, p.size());
    ns.update(s, b, p.size());  // a second rebuild on the same object
    NeighborLists& l = ns.build_lists(s, s);
    Buffer<cl_float> m(ctx(), p.size(), "test.mass"), out(ctx(), p.size(), "test.density");
    m.fill(1.0f, p.size());
    ns.density(s, s, m, out);
    pos[rep] = ns.set(s).sorted_pos.to_vector(p.size());
    perm[rep] = ns.set(s).perm.to_vector(p.size());
    off[rep] = l.offsets.to_vector(p.size() + 1);
    idx[rep] = l.indices.to_vector(l.total);
    dens[rep] = out.to_vector(p.size());
  }
  EXPECT_EQ(0, std::memcmp(pos[0].data(), pos[1].data(), pos[0].size() * sizeof(cl_float4)));
  EXPECT_EQ(perm[0], perm[1]);
  EXPECT_EQ(off[0], off[1]);
  EXPECT_EQ(idx[0], idx[1]);
  EXPECT_EQ(0, std::memcmp(dens[0].data(), dens[1].data(), dens[0].size() * sizeof(float)));
}

TEST_F(NeighborSearchTest, SortedOrderIsZOrderOfCells) {
  auto p = uniform(3000, 0.0f, 1.0f, 4);
  std::unique_ptr<NeighborSearch> ns;
  run_single(ctx(), p, kUnit, &ns);
  std::vector<cl_uint> keys = ns->set(0).keys.to_vector(p.size()), perm = ns->set(0).perm.to_vector(p.size());
  const Grid& g = ns->grid();
  for (size_t i = 0; i < p.size(); ++i) {
    uint32_t c[3];
    for (int a = 0; a < 3; ++a) c[a] = uint32_t(std::floor((p[perm[i]][a] - g.origin[a]) / g.cell));
    ASSERT_EQ(keys[i], cell_key(g, c));
    if (i) {
      ASSERT_LE(keys[i - 1], keys[i]);
    }
    if (i && keys[i - 1] == keys[i]) {
      ASSERT_LT(perm[i - 1], perm[i]) << "not stable";
    }
  }
  // Z-order: the key of (x, y, z) with bits interleaved x0 y0 z0 x1 y1 z1 ...
  uint32_t c[3] = {1, 2, 3};  // x = 01, y = 10, z = 11
  EXPECT_EQ(cell_key(g, c), 0b110101u);
}

TEST_F(NeighborSearchTest, DensityPassMatchesDoubleReferenceAndListPass) {
  auto p = uniform(soak_test::small_inputs() ? 800 : 5000, 0.0f, 1.0f, 8);
  Domain d = {{0, 0, 0}, {1, 1, 1}, 0.12f};
  NeighborSearch ns(ctx(), make_grid(d.lo, d.hi, d.h));
  size_t s = ns.add_set("fluid");
  ns.link(s, s);
  Buffer<cl_float4> b = upload(ctx(), p);
  ns.update(s, b, p.size());
  std::vector<float> mass(p.size());
  for (size_t i = 0; i < p.size(); ++i) mass[i] = 0.5f + float(i % 7) * 0.1f;  // per-particle masses
  Buffer<cl_float> mu(ctx(), p.size(), "test.mass_user"), ms(ctx(), p.size(), "test.mass_sorted");
  Buffer<cl_float> out(ctx(), p.size(), "test.out"), out2(ctx(), p.size(), "test.out2"),
      user(ctx(), p.size(), "test.user");
  mu.write(mass);
  ns.to_sorted(s, mu, ms);
  ns.density(s, s, ms, out);
  ns.build_lists(s, s);
  ns.density_lists(s, s, ms, out2);
  std::vector<float> a = out.to_vector(p.size()), bl = out2.to_vector(p.size());
  EXPECT_EQ(0, std::memcmp(a.data(), bl.data(), a.size() * sizeof(float))) << "table and list passes differ";
  // masked: only the rows whose range in the mask is non-empty, bitwise as
  // the full pass there, 0 elsewhere
  std::vector<cl_uint> mask(p.size() + 1, 0);
  for (size_t i = 0; i < p.size(); ++i) mask[i + 1] = mask[i] + (i % 3 == 0 ? 2u : 0u);
  Buffer<cl_uint> mb(ctx(), mask.size(), "test.mask");
  mb.write(mask);
  Buffer<cl_float> out3(ctx(), p.size(), "test.out3");
  ns.density_masked(s, s, ms, mb, out3);
  std::vector<float> mk = out3.to_vector(p.size());
  for (size_t i = 0; i < p.size(); ++i) {
    if (i % 3 == 0)
      EXPECT_EQ(mk[i], a[i]) << i;
    else
      EXPECT_EQ(mk[i], 0.0f) << i;
  }
  ns.to_user(s, out, user);
  std::vector<float> got = user.to_vector(p.size());
  const double h = d.h, sigma = 8.0 / (M_PI * h * h * h);
  double max_rel = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    double sum = 0;
    for (size_t j = 0; j < p.size(); ++j) {
      double r2 = 0;
      for (int k = 0; k < 3; ++k) r2 += (double(p[i][k]) - p[j][k]) * (double(p[i][k]) - p[j][k]);
      double q = std::sqrt(r2) / h;
      double w = q <= 0.5 ? 6 * q * q * (q - 1) + 1 : q < 1 ? 2 * std::pow(1 - q, 3) : 0;
      sum += mass[j] * sigma * w;
    }
    max_rel = std::max(max_rel, std::fabs(got[i] - sum) / sum);
  }
  EXPECT_LT(max_rel, 1e-5);  // float32 sums of ~50 terms
}

TEST_F(NeighborSearchTest, SetsGrowAndShrinkBetweenUpdates) {
  NeighborSearch ns(ctx(), make_grid(kUnit.lo, kUnit.hi, kUnit.h));
  size_t s = ns.add_set("fluid");
  ns.link(s, s);
  for (size_t n : {100u, 3000u, 10u, 0u, 2500u}) {
    SCOPED_TRACE(n);
    auto p = uniform(n, 0.0f, 1.0f, uint32_t(n) + 1);
    Buffer<cl_float4> b = upload(ctx(), p);
    ns.update(s, b, n);
    expect_matches_reference(p, p, kUnit, user_lists(ns, s, s));
  }
}

TEST_F(NeighborSearchTest, LinkMadeAfterTheUpdatesIsBuiltOnFirstUse) {
  NeighborSearch ns(ctx(), make_grid(kUnit.lo, kUnit.hi, kUnit.h));
  size_t a = ns.add_set("a"), b = ns.add_set("b");
  auto pa = uniform(500, 0.0f, 1.0f, 41), pb = uniform(300, 0.0f, 1.0f, 42);
  Buffer<cl_float4> ba = upload(ctx(), pa), bb = upload(ctx(), pb);
  ns.update(a, ba, pa.size());
  ns.update(b, bb, pb.size());
  ns.link(a, b);  // after both updates: no table yet
  Buffer<cl_float> m(ctx(), pb.size(), "test.mass"), out(ctx(), pa.size(), "test.out");
  m.fill(1.0f, pb.size());
  ns.density(a, b, m, out);
  expect_matches_reference(pa, pb, kUnit, user_lists(ns, a, b));
}

TEST_F(NeighborSearchTest, MisuseIsAnErrorNotACrash) {
  NeighborSearch ns(ctx(), make_grid(kUnit.lo, kUnit.hi, kUnit.h));
  size_t a = ns.add_set("a"), b = ns.add_set("b");
  ns.link(a, b);
  auto p = uniform(100, 0.0f, 1.0f, 43);
  Buffer<cl_float4> pos = upload(ctx(), p);
  ns.update(a, pos, p.size());
  Buffer<cl_float> m(ctx(), 20000, "test.mass"), out(ctx(), 20000, "test.out");
  auto status_of = [](auto&& f) {
    try {
      f();
    } catch (const Error& e) {
      return e.status();
    }
    return soak_status(SOAK_OK);
  };
  // b never updated
  EXPECT_EQ(status_of([&] { ns.density(a, b, m, out); }), SOAK_ERROR_INTERNAL);
  EXPECT_EQ(status_of([&] { ns.build_lists(a, b); }), SOAK_ERROR_INTERNAL);
  // not linked
  EXPECT_EQ(status_of([&] { ns.build_lists(b, a); }), SOAK_ERROR_INTERNAL);
  ns.update(b, pos, p.size());
  ns.build_lists(a, b);
  // the set grows: the old lists are stale
  auto big = uniform(soak_test::small_inputs() ? 3000 : 20000, 0.0f, 1.0f, 44);
  Buffer<cl_float4> bigpos = upload(ctx(), big);
  ns.update(a, bigpos, big.size());
  EXPECT_EQ(status_of([&] { ns.density_lists(a, b, m, out); }), SOAK_ERROR_INTERNAL);
  ns.build_lists(a, b);
  EXPECT_EQ(status_of([&] { ns.density_lists(a, b, m, out); }), SOAK_OK);
  // output buffers too small for the set
  Buffer<cl_float> tiny(ctx(), 10, "test.tiny");
  EXPECT_EQ(status_of([&] { ns.density(a, b, m, tiny); }), SOAK_ERROR_INTERNAL);
  EXPECT_EQ(status_of([&] { ns.to_user(a, tiny, out); }), SOAK_ERROR_INTERNAL);
}

TEST_F(NeighborSearchTest, DomainsBeyondFloatCellPrecisionAreRejected) {
  // 2e7 cells an axis: float32 cell coordinates would misplace particles by
  // whole cells and lose neighbours silently.
  float lo[3] = {-1e6f, 0, 0}, hi[3] = {1e6f, 1, 1};
  try {
    make_grid(lo, hi, 0.1f);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_INVALID_ARGUMENT);
    EXPECT_NE(std::string(e.what()).find("at most 131072"), std::string::npos) << e.what();
  }
  float hi2[3] = {2147483648.0f, 1, 1};
  float lo2[3] = {0, 0, 0};
  EXPECT_THROW(make_grid(lo2, hi2, 1.0f), Error);
}

TEST_F(NeighborSearchTest, ListsBeyond32BitsAreRefused) {
  // 66,000 particles at one point: 4.36e9 pairs, past what uint offsets hold.
  std::vector<P> p(66000, P{0.5f, 0.5f, 0.5f});
  NeighborSearch ns(ctx(), make_grid(kUnit.lo, kUnit.hi, kUnit.h));
  size_t s = ns.add_set("fluid");
  ns.link(s, s);
  Buffer<cl_float4> pos = upload(ctx(), p);
  ns.update(s, pos, p.size());
  try {
    ns.build_lists(s, s);
    FAIL() << "4.36e9 pairs listed";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_OUT_OF_DEVICE_MEMORY);
    EXPECT_NE(std::string(e.what()).find("4356000000 pairs"), std::string::npos) << e.what();
  }
}
