// Emission of a porous cloth's excess liquid (stages/emission.hpp): each
// node's excess over saturation 1 offered by eqs. 9-10 against a double
// reference; small drops coalescing and falling as particles within the mass
// bounds, never overlapping; a bucket (s_max = 1) passing nothing; the drip
// rate rising with s_max; the ledger exact throughout; a checkpoint resuming
// bitwise; a scene the stage cannot serve refused by name.
#include "stages/emission.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/plan.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <numeric>

using namespace soak;

namespace {

class EmissionTest : public soak_test::SoakTest {};

constexpr float kR = 0.004f;  // fluid radius; h = 4r
constexpr float kZ = 0.2f;    // the sheet's height

// A porous sheet of side 0.1 m at z = kZ, pinned on all edges, with a fluid
// block (lo, hi), emission on, the liquid's inflow side driving saturation
// past 1 (absorb_side = inflow: the model's pass-through, docs/porous.md).
SceneSpec sheet_scene(const Vec3f& lo, const Vec3f& hi, float s_max, float thickness, float r = kR) {
  SceneSpec s;
  s.has_fluid = true;
  s.gravity = {0, 0, -9.81f};
  s.dt = 1e-3f;
  s.fluid.radius = r;
  BlockSpec b;
  b.min = lo, b.max = hi;
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  ClothSpec c;
  c.integrator = 1;
  c.origin = {-0.05f, -0.05f, kZ};
  c.u = {0.1f, 0, 0};
  c.v = {0, 0.1f, 0};
  c.nu = c.nv = 21;
  c.areal_density = 5.0f;
  c.k_stretch = 1000, c.k_shear = 100, c.k_bend = 1;
  c.pin_preset = 4;  // all edges
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.thickness = thickness;
  c.porous.k_d = 0, c.porous.drift_speed = 0;
  c.porous.s_max = s_max;
  c.porous.absorb_side = 1;
  c.porous.emission = true;
  s.cloths.push_back(c);
  return s;
}

// A pool resting on the sheet: 8 x 8 x 4 particles of 4 mm (0.13 kg) on a
// thin sheet (0.5 mm, 0.3 kg/m^2 at s = 1: 3 g).
SceneSpec pool(float s_max, float r = kR) {
  const float z0 = kZ + 1.2f * r;
  return sheet_scene({-0.032f, -0.032f, z0}, {0.032f, 0.032f, z0 + 0.032f}, s_max, 0.0005f, r);
}

// A fluid block well away from the sheet (it falls beside it) and a thick
// sheet (1 cm, 6 kg/m^2 at s = 1) filled to s0 > 1: what the nodes give is
// eq. 10 alone, with no fluid in reach to merge into.
SceneSpec oversaturated(float s0, float r = kR) {
  SceneSpec s = sheet_scene({0.2f, 0.2f, kZ}, {0.216f, 0.216f, kZ + 0.016f}, 1.18f, 0.01f, r);
  s.cloths[0].porous.initial_saturation = s0;
  return s;
}

double radius_of(double m, double m0) { return kR * std::cbrt(m / m0); }

// The closest pair among the fluid particles, as a fraction of r_i + r_j (radii from the masses).
double closest_pair(const Dfsph& f, double m0) {
  const std::vector<Point> x = f.positions();
  const std::vector<float> m = f.masses();
  double worst = 1e9;
  for (size_t i = 0; i < x.size(); ++i)
    for (size_t j = i + 1; j < x.size(); ++j) {
      double d2 = 0;
      for (int a = 0; a < 3; ++a) d2 += (double(x[i][a]) - x[j][a]) * (double(x[i][a]) - x[j][a]);
      worst = std::min(worst, std::sqrt(d2) / (radius_of(m[i], m0) + radius_of(m[j], m0)));
    }
  return worst;
}

// The height of the sheet (21 x 21 grid, sheet_scene) over (x, y), through the
// triangle of its current state that covers it; NaN off the sheet.
double sheet_height(const std::vector<Point>& c, double x, double y) {
  const uint32_t nu = 21;
  for (uint32_t j = 0; j + 1 < nu; ++j)
    for (uint32_t i = 0; i + 1 < nu; ++i) {
      const uint32_t p = j * nu + i;
      for (const std::array<uint32_t, 3>& t : {std::array<uint32_t, 3>{p, p + 1, p + nu + 1},
                                               std::array<uint32_t, 3>{p, p + nu + 1, p + nu}}) {
        const Point &a = c[t[0]], &b = c[t[1]], &d = c[t[2]];
        const double det = (double(b[0]) - a[0]) * (double(d[1]) - a[1]) - (double(d[0]) - a[0]) * (double(b[1]) - a[1]);
        if (det == 0) continue;
        const double l1 = ((x - a[0]) * (double(d[1]) - a[1]) - (double(d[0]) - a[0]) * (y - a[1])) / det;
        const double l2 = ((double(b[0]) - a[0]) * (y - a[1]) - (x - a[0]) * (double(b[1]) - a[1])) / det;
        if (l1 < 0 || l2 < 0 || l1 + l2 > 1) continue;
        return (1 - l1 - l2) * a[2] + l1 * b[2] + l2 * d[2];
      }
    }
  return std::nan("");
}

}  // namespace

// Eqs. 9-10: after one step every node holds its capacity (s = 1) to within
// the shares' floors, what it gave is on the cloth's particles as drops (or
// fell), and the ledger closes exactly.  Double reference: the excess
// q_n - floor(cap_n / quantum), from the nodes before the step.
TEST_F(EmissionTest, EachNodeGivesItsExcessOverSaturationOne) {
  Pipeline p(ctx(), oversaturated(1.2f));
  ASSERT_TRUE(p.plan().has(StageId::Emission));
  const Cloth& c = p.cloth(0);
  const double q = c.quantum();
  const std::vector<cl_uint> before = c.liquid_quanta().to_vector(c.nodes());
  const std::vector<float>& cap = p.diffusion(0)->capacity();
  p.step();
  const std::vector<cl_uint> after = c.liquid_quanta().to_vector(c.nodes());
  const std::vector<uint32_t>& off = p.porous()->map_offsets();
  double excess = 0, worst = 0;
  for (size_t n = 0; n < c.nodes(); ++n) {
    const double cq = std::floor(double(cap[n]) / q), ex = double(before[n]) - cq;
    ASSERT_GT(ex, 0) << "node " << n << " starts at s > 1";
    excess += ex;
    // each of its particles' shares is floored, a little under w/w' (2^-24 x 64): below 1e-5 of the excess
    // plus a quantum a particle
    const double left = double(after[n]) - cq;
    EXPECT_GE(left, 0) << "node " << n << " gave more than its excess";
    EXPECT_LE(left, 1e-5 * ex + (off[n + 1] - off[n]) + 1) << "node " << n;
    worst = std::max(worst, left / ex);
  }
  uint64_t drops = 0;
  for (cl_uint d : p.emission()->drops()) drops += d;
  const uint64_t fell = p.totals().released_quanta;
  std::printf("excess %.4g kg; left in the nodes at most %.2g of theirs; %.4g kg in drops, %.4g kg fell\n",
              excess * q, worst, double(drops) * q, double(fell) * q);
  EXPECT_NEAR(double(drops + fell), excess, 1e-5 * excess + double(off.back()) + c.nodes());
  EXPECT_TRUE(p.ledger().report().exact);
}

// The drops coalesce (a drop below m_min joins the largest within h) and
// fall as new particles: masses within [m_min, m_max], never closer than
// 0.8 (r_i + r_j) to any particle, below the sheet; within the blend window
// they are not re-absorbed, and after it their density is at most 1.05 rho0.
TEST_F(EmissionTest, DropsCoalesceAndFallAsParticlesThatDoNotOverlap) {
  const SceneSpec s = oversaturated(1.2f);
  Pipeline p(ctx(), s);
  const size_t n0 = p.fluid()->count();
  const double m0 = s.fluid.rest_density * std::pow(2.0 * kR, 3);
  const double m_min = s.cloths[0].porous.min_mass * m0, q = p.cloth(0).quantum();
  double closest = 1e9, lowest = 1e9, highest = 0, top_z = -1e9, dense = 0;
  uint64_t spawned = 0;
  std::map<uint32_t, float> born;  // the new particles' masses, the last step
  for (int k = 0; k < 150; ++k) {
    p.step();
    const Dfsph& f = *p.fluid();
    const std::vector<uint32_t> id = f.ids();
    const std::vector<float> m = f.masses();
    const std::vector<Point> x = f.positions();
    const std::vector<cl_uint> fresh = p.emission()->fresh_by_id();
    const std::vector<float> rho = f.densities();
    for (size_t i = 0; i < id.size(); ++i) {
      if (id[i] < n0) continue;  // the block's
      if (fresh[i] > 0 && fresh[i] < s.cloths[0].porous.fresh_steps && born.count(id[i])) {
        EXPECT_GE(m[i], born[id[i]]) << "particle " << id[i] << " lost mass within its window";
      }
      born[id[i]] = m[i];
      lowest = std::min(lowest, double(m[i])), highest = std::max(highest, double(m[i]));
      if (fresh[i] == s.cloths[0].porous.fresh_steps) top_z = std::max(top_z, double(x[i][2]));  // born this step
      if (fresh[i] == 0) dense = std::max(dense, double(rho[i]) / s.fluid.rest_density);
    }
    if (p.totals().spawned > spawned) closest = std::min(closest, closest_pair(f, m0));
    spawned = p.totals().spawned;
    ASSERT_TRUE(p.ledger().report().exact) << "step " << k;
  }
  uint64_t drops = 0;
  for (cl_uint d : p.emission()->drops()) drops += d;
  std::printf("%llu particles from the cloth (%.4g kg; %.4g kg still in drops), masses %.3f to %.3f m0, "
              "closest pair %.3f (r_i + r_j), highest birth %.4f m below the sheet, density %.3f rho0 at most "
              "after the window\n",
              (unsigned long long)spawned, double(p.totals().released_quanta) * q, double(drops) * q, lowest / m0,
              highest / m0, closest, top_z > -1e9 ? kZ - top_z : 0.0, dense);
  ASSERT_GT(spawned, 10u);
  EXPECT_GE(lowest, m_min * (1 - 1e-6));
  EXPECT_LE(highest, m0 * (s.cloths[0].porous.max_mass + 1e-6));
  EXPECT_GE(closest, 0.8);
  EXPECT_LT(top_z, kZ);
  EXPECT_LE(dense, 1.05);
}

// A fluid with room for a few particles only: the first candidates spawn up
// to the room and a warning says the others' drops wait; the ledger stays
// exact.  Before, with fewer free places than active porous particles (every
// wet one) nothing spawned at all, so a soaked hammock stopped dripping.
TEST_F(EmissionTest, AFullFluidSpawnsUpToItsRoomAndSaysSo) {
  SceneSpec s = oversaturated(1.2f);
  Pipeline probe(ctx(), s);
  const size_t n0 = probe.fluid()->count();
  constexpr size_t kRoom = 3;
  s.fluid.capacity = uint32_t(n0 + kRoom);
  Pipeline p(ctx(), s);
  ASSERT_EQ(p.fluid()->capacity(), n0 + kRoom);
  bool warned = false;
  {
    soak_test::ExpectErrors expect;
    for (int k = 0; k < 150; ++k) {
      p.step();
      ASSERT_LE(p.fluid()->count(), n0 + kRoom);
      ASSERT_TRUE(p.ledger().report().exact) << "step " << k;
    }
    for (const std::string& w : soak_test::shared_log().warnings)
      warned = warned || w.find("capacity of " + std::to_string(n0 + kRoom) + " particles is full") != std::string::npos;
  }
  uint64_t drops = 0;
  for (cl_uint d : p.emission()->drops()) drops += d;
  std::printf("%llu spawned with room for %zu (%zu porous particles, all wet); %.4g kg wait in drops\n",
              (unsigned long long)p.totals().spawned, kRoom, p.porous()->count(), double(drops) * p.cloth(0).quantum());
  EXPECT_EQ(p.totals().spawned, kRoom) << "the room was not filled (none spawned: every wet porous particle counted)";
  EXPECT_EQ(p.fluid()->count(), n0 + kRoom);
  EXPECT_TRUE(warned) << "no warning that the fluid is full";
  EXPECT_GT(drops, 0u);
}

// s_max = 1 (a bucket): nothing ever exceeds saturation 1, so nothing is
// emitted and no fluid gets below the cloth.
TEST_F(EmissionTest, ABucketPassesNothing) {
  Pipeline p(ctx(), pool(1.0f));
  double lowest = 1e9;
  for (int k = 0; k < 250; ++k) {
    p.step();
    const std::vector<Point> c = p.cloth(0).positions();
    for (const Point& x : p.fluid()->positions()) {
      const double zc = sheet_height(c, x[0], x[1]);
      if (std::isnan(zc)) continue;  // off the sheet: it would have to pass its pinned edge
      ASSERT_GT(x[2], zc) << "step " << k << ": fluid below the cloth at " << x[0] << ", " << x[1];
      lowest = std::min(lowest, double(x[2]) - zc);
    }
  }
  const std::vector<float> sat = p.absorption()->saturations();
  std::printf("bucket: absorbed %.4g kg, saturation at most %.6f, %llu particles from the cloth, the lowest "
              "fluid %.2f r above the cloth\n",
              double(p.totals().absorbed_quanta) * p.cloth(0).quantum(), *std::max_element(sat.begin(), sat.end()),
              (unsigned long long)p.totals().spawned, lowest / kR);
  EXPECT_GT(p.totals().absorbed_quanta, 0u);
  EXPECT_EQ(p.totals().spawned, 0u);
  EXPECT_EQ(p.totals().released_quanta, 0u);
  EXPECT_TRUE(p.ledger().report().exact);
}

// Pass-through: a pool on the sheet drips through once the cloth under it is
// saturated, and the more s_max exceeds 1 the faster (the model's only rate
// control; it has no head dependence, docs/porous.md); at two resolutions
// (r = 4 mm: 8 x 8 x 4 particles; 3.2 mm: 10 x 10 x 5, the same pool).
TEST_F(EmissionTest, TheDripRateRisesWithSMax) {
  for (float r : {kR, 0.0032f}) {
    double last = -1;
    for (float smax : {1.05f, 1.1f, 1.18f, 1.3f}) {
      Pipeline p(ctx(), pool(smax, r));
      const std::vector<float>& cap = p.diffusion(0)->capacity();
      double onset_s = -1;
      for (int k = 0; k < 300; ++k) {
        p.step();
        if (onset_s < 0 && p.totals().released_quanta > 0) {
          const std::vector<float> m = p.cloth(0).liquid_mass();
          onset_s = 0;
          for (size_t n = 0; n < m.size(); ++n) onset_s = std::max(onset_s, double(m[n]) / cap[n]);
        }
      }
      const double released = double(p.totals().released_quanta) * p.cloth(0).quantum();
      std::printf("r = %.1f mm, s_max %.2f: %.4g kg released (%llu particles) in 0.3 s; saturation %.4f where it "
                  "began\n", 1e3 * r, smax, released, (unsigned long long)p.totals().spawned, onset_s);
      EXPECT_TRUE(p.ledger().report().exact);
      // the nodes keep floor(cap / quantum) quanta: s = 1 to the float rounding of one quantum (~1e-8)
      EXPECT_GE(onset_s, 1.0 - 1e-6) << "liquid left before any node was saturated";
      EXPECT_GT(released, last) << "r " << r << ", s_max " << smax;
      last = released;
    }
  }
}

// A soaked cloth lifted out of water drains (issue 12): a 2 mm sheet
// (1.2 kg/m^2 at s = 1) soaked to s = 1.3 lies on a pool in a tank for 0.2 s,
// then its pins lift it 5 cm clear (0.5 m/s for 0.1 s) and hold it there.
// Most of the excess runs back into the pool as it rises (merges).
// Once clear, its liquid (nodes and hanging drops) only falls: every quantum
// it loses is in a particle born below it, and it ends at saturation 1 with
// less than a drop's worth per particle left hanging.
TEST_F(EmissionTest, ASoakedClothLiftedOutOfWaterDrains) {
  const float top = kZ - 0.2f * kR;  // the pool's top: the sheet starts 1.2 r above its top particles
  SceneSpec s = sheet_scene({-0.06f, -0.06f, top - 0.024f}, {0.06f, 0.06f, top}, 1.18f, 0.002f);
  s.cfl = 0.4f;
  BoundarySpec tank;
  tank.shape = Shape::Box, tank.container = true;
  tank.min = {-0.06f, -0.06f, top - 0.024f}, tank.max = {0.06f, 0.06f, top + 0.1f};
  tank.label = "boundaries[0]";
  s.boundaries.push_back(tank);
  ClothSpec& c = s.cloths[0];
  c.areal_density = 0.5f;  // fabric weight
  c.porous.initial_saturation = 1.3f;
  c.porous.min_mass = 0.1f;  // drops of 0.05 g fall: most of the excess runs back into the pool as it rises
  PinMotionSpec lift;
  lift.start = 0.2f, lift.end = 0.3f, lift.velocity = {0, 0, 0.5f};
  c.pin_motion.push_back(lift);
  Pipeline p(ctx(), s);
  const size_t n0 = p.fluid()->count();
  const double q = p.cloth(0).quantum(), m0 = s.fluid.rest_density * std::pow(2.0 * kR, 3);
  const std::vector<float>& cap = p.diffusion(0)->capacity();
  auto held = [&] {  // the cloth's liquid, quanta: its nodes and the drops hanging on it
    uint64_t k = 0;
    for (cl_uint v : p.cloth(0).liquid_quanta().to_vector(p.cloth(0).nodes())) k += v;
    for (cl_uint d : p.emission()->drops()) k += d;
    return k;
  };
  const uint64_t soaked = held();
  uint64_t clear = 0, last = 0, released_clear = 0, absorbed_clear = 0, rose = 0;
  int64_t cloths_quanta = 0;  // in the particles that came from the cloth (ids from n0): at the end less at clearing
  auto from_cloth = [&] {
    std::vector<uint32_t> id = p.fluid()->ids();
    std::sort(id.begin(), id.end());  // quanta_by_id's order
    const std::vector<cl_uint> qi = p.fluid()->quanta_by_id();
    int64_t k = 0;
    for (size_t i = 0; i < id.size(); ++i)
      if (id[i] >= n0) k += qi[i];
    return k;
  };
  size_t born = 0, born_above = 0;
  std::map<uint32_t, bool> seen;
  double clear_t = -1, worst_above = -1e9;
  while (p.time() < 0.7) {
    p.step();
    ASSERT_TRUE(p.ledger().report().exact) << "t " << p.time();
    const std::vector<uint32_t> id = p.fluid()->ids();
    const std::vector<Point> x = p.fluid()->positions();
    const std::vector<Point> cx = p.cloth(0).positions();
    double lowest_node = 1e9;
    for (const Point& n : cx) lowest_node = std::min(lowest_node, double(n[2]));
    double pool_top = -1e9;
    for (size_t i = 0; i < id.size(); ++i)
      if (id[i] < n0) pool_top = std::max(pool_top, double(x[i][2]));
    const uint64_t now = held();
    if (clear_t < 0 && p.time() > 0.2 && lowest_node - pool_top > 4 * kR * 1.5) {  // beyond h (4 r) and a margin
      clear_t = p.time(), clear = now, last = now, released_clear = p.totals().released_quanta;
      absorbed_clear = p.totals().absorbed_quanta, cloths_quanta = -from_cloth();
      for (uint32_t i : id) seen[i] = true;
      continue;
    }
    if (clear_t < 0) continue;
    if (now > last) ++rose;
    last = now;
    if (std::fabs(p.time() - 0.5) < 5e-4 || std::fabs(p.time() - 0.6) < 5e-4)
      std::printf("t %.3f: %.5g kg\n", p.time(), now * q);
    for (size_t i = 0; i < id.size(); ++i) {
      if (seen.count(id[i])) continue;
      seen[id[i]] = false;  // born after clearing
      ++born;
      const double zc = sheet_height(cx, x[i][0], x[i][1]);
      const double above = std::isnan(zc) ? double(x[i][2]) - lowest_node : double(x[i][2]) - zc;
      worst_above = std::max(worst_above, above);
      if (above >= 0) ++born_above;
    }
  }
  ASSERT_GT(clear_t, 0) << "the sheet never cleared the pool";
  cloths_quanta += from_cloth();  // new particles, and drops merged into those that fell before
  const std::vector<float> liquid = p.cloth(0).liquid_mass();
  double s_end = 0;
  for (size_t n = 0; n < liquid.size(); ++n) s_end = std::max(s_end, double(liquid[n]) / cap[n]);
  uint64_t drops = 0;
  size_t hanging = 0;
  for (cl_uint d : p.emission()->drops()) drops += d, hanging += d > 0;
  const double cap_total = std::accumulate(cap.begin(), cap.end(), 0.0);
  std::printf("soaked %.4g kg (s = 1.3: %.4g kg), clear of the pool at t = %.3f s holding %.4g kg; at 0.7 s %.4g kg "
              "(%.4g kg in %zu drops); %zu particles born after clearing; the cloth's particles gained %.4g kg, it released "
              "%.4g kg; the highest "
              "%.2f r below the sheet; saturation at most %.6f\n",
              soaked * q, 1.3 * cap_total, clear_t, clear * q, last * q, drops * q, hanging, born, cloths_quanta * q,
              (p.totals().released_quanta - released_clear) * q, -worst_above / kR, s_end);
  EXPECT_EQ(rose, 0u) << "the lifted cloth's liquid grew";
  const double full = cap_total / q;  // quanta at s = 1
  const double m_min_q = s.cloths[0].porous.min_mass * m0 / q;
  EXPECT_GT(double(clear) - full, 3 * m_min_q) << "too little to drain: not a test";  // 7.6 m_min measured
  // it drains to s = 1 but for drops below m_min (nothing more reaches them to fall): most of the
  // excess it cleared the pool with fell (6.5 of 7.6 m_min; 85 %)
  EXPECT_GE(double(p.totals().released_quanta - released_clear), 2 * m_min_q) << "nothing fell";
  EXPECT_LE(double(last) - full, hanging * m_min_q + 1e-5 * full) << "it did not drain";  // s = 1: to 6e-6
  EXPECT_EQ(clear - last, p.totals().released_quanta - released_clear) << "what it lost is what it released";
  EXPECT_EQ(p.totals().absorbed_quanta, absorbed_clear) << "the lifted cloth absorbed";
  EXPECT_EQ(cloths_quanta, int64_t(clear - last)) << "what it lost is not in the particles that came from it";
  EXPECT_EQ(born_above, 0u) << "a particle was born above the sheet";
  EXPECT_LE(s_end, 1.0 + 2e-5);  // whole quanta: 1.000006 measured
  EXPECT_LT(double(drops) * q, hanging * s.cloths[0].porous.min_mass * m0 + 1e-9);
}

// Momentum through emission (issue 12): what the liquid carries out, the
// nodes lose.  The oversaturated sheet sags (its nodes move at 0 to ~0.5 m/s,
// each its own speed) while its excess hangs as drops, coalesces and falls;
// around every emission pass the total momentum of the nodes (dry mass,
// liquid and the drops hanging on them, from the ledger's quanta) and the
// fluid changes only by what the liquid moving within the cloth carries from
// node to node: the drops hang on their particle's corners by barycentric
// weights, while a node offers its excess by eq. 9's shares, and a drop that
// coalesces moves to another particle's corners.  Two sizes.
TEST_F(EmissionTest, TheNodesLoseTheMomentumTheirLiquidCarriesOut) {
  for (float r : {kR, 0.0032f}) {
    SceneSpec sc = oversaturated(1.2f, r);
    sc.cloths[0].pin_preset = 3;  // its top edge: the sheet swings down from it
    Pipeline p(ctx(), sc);
    const double q = p.cloth(0).quantum();
    const Cloth& c = p.cloth(0);
    const std::vector<float> dry = c.solid_mass().to_vector(c.nodes());
    const std::vector<PorousSample>& ps = p.porous()->samples();
    struct M {
      double f[3] = {0, 0, 0}, c[3] = {0, 0, 0};
      double scale = 0;  // sum of m |v| over nodes and fluid: what float32 rounds the total against
    };
    auto momentum = [&] {
      M m;
      const std::vector<cl_uint> qf = p.fluid()->quanta_by_id();
      std::vector<Point> vf = p.fluid()->velocities();  // user order, as quanta_by_id
      for (size_t i = 0; i < qf.size(); ++i)
        for (int a = 0; a < 3; ++a) m.f[a] += double(qf[i]) * q * vf[i][a], m.scale += double(qf[i]) * q * std::fabs(vf[i][a]);
      std::vector<double> node(c.nodes());
      const std::vector<cl_uint> qc = c.liquid_quanta().to_vector(c.nodes());
      for (size_t n = 0; n < node.size(); ++n) node[n] = double(dry[n]) + double(qc[n]) * q;
      const std::vector<cl_uint> d = p.emission()->drops();
      for (size_t k = 0; k < ps.size(); ++k)
        for (int e = 0; e < 3; ++e) node[ps[k].corner[e]] += double(ps[k].weight[e]) * double(d[k]) * q;
      const std::vector<Point> vc = c.velocities();
      for (size_t n = 0; n < node.size(); ++n)
        for (int a = 0; a < 3; ++a) m.c[a] += node[n] * vc[n][a], m.scale += node[n] * std::fabs(vc[n][a]);
      return m;
    };
    // the drops' weight on the nodes (emission_hang) against a double reference: the node masses less
    // their dry mass and own liquid
    double worst_hang = 0, most_hang = 0;
    auto check_hang = [&] {
      std::vector<double> hang(c.nodes(), 0.0);
      const std::vector<cl_uint> d = p.emission()->drops();
      for (size_t k = 0; k < ps.size(); ++k)
        for (int e = 0; e < 3; ++e) hang[ps[k].corner[e]] += double(ps[k].weight[e]) * double(d[k]) * q;
      const std::vector<float> m = c.masses(), own = c.liquid_mass();
      double total = 0;
      for (size_t n = 0; n < hang.size(); ++n) {
        worst_hang = std::max(worst_hang, std::fabs(double(m[n]) - dry[n] - own[n] - hang[n]));
        total += hang[n];
      }
      most_hang = std::max(most_hang, total);
    };
    M before;
    double roundings = 0;  // the largest change of the total, in float32 steps of the momenta it holds
    std::vector<std::array<double, 3>> passes;  // carried to the fluid, the total's change, the total
    p.set_probe([&](StageId, bool after) {
      if (!after) {
        before = momentum();
        return;
      }
      const M now = momentum();
      double carried = 0, change = 0, total = 0;
      for (int a = 0; a < 3; ++a) {
        const double df = now.f[a] - before.f[a], dc = now.c[a] - before.c[a], t = before.f[a] + before.c[a];
        carried += df * df, change += (df + dc) * (df + dc), total += t * t;
      }
      passes.push_back({std::sqrt(carried), std::sqrt(change), std::sqrt(total)});
      roundings = std::max(roundings, std::sqrt(change) / (before.scale * std::ldexp(1.0, -24)));
      check_hang();
    });
    double fastest = 0;
    for (int k = 0; k < 150; ++k) {
      p.step();
      for (const Point& v : c.velocities()) fastest = std::max(fastest, double(std::hypot(v[0], v[1], v[2])));
    }
    double largest = 0, worst = 0, worst_total = 0, carried_sum = 0;
    for (const auto& e : passes) largest = std::max(largest, e[0]), carried_sum += e[0];
    size_t counted = 0;
    for (const auto& e : passes) {
      worst_total = std::max(worst_total, e[1] / e[2]);
      if (e[0] < 0.01 * largest) continue;  // a pass that gave the fluid (almost) nothing: its rounding alone
      worst = std::max(worst, e[1] / e[0]), ++counted;
    }
    std::printf("r = %.1f mm: up to %.4g kg of drops hung on the nodes; their masses held it to %.2g kg at worst\n",
                1e3 * r, most_hang, worst_hang);
    ASSERT_GT(most_hang, 1e-3);  // a gram of drops: not a test otherwise
    EXPECT_LT(worst_hang, 2.5e-10);  // float32 sums of a node's mass: 5.6e-11 / 4e-11 kg (SSE2 7.4e-11 / 4e-11)
    std::printf("r = %.1f mm: %zu emission passes gave the fluid %.3g kg m/s (%llu particles), nodes up to %.2f m/s; "
                "the total changed by at most %.3g of what a pass gave (%zu passes of 1 %% of the largest or more) "
                "and %.3g of the total\n",
                1e3 * r, passes.size(), carried_sum, (unsigned long long)p.totals().spawned, fastest, worst, counted,
                worst_total);
    std::printf("r = %.1f mm: at most %.3g float32 steps (2^-24) of the momenta the total holds (sum m |v|)\n",
                1e3 * r, roundings);
    EXPECT_GT(counted, 10u);
    EXPECT_GT(fastest, 1.0) << "the nodes hardly move: not a test";
    // Every pass changes the total by float32 rounding of the kicked nodes' velocities alone: at most
    // 0.049 / 0.091 of one float32 step of the momenta it holds (pocl's SSE2 kernels: 0.080 / 0.115),
    // 3.0e-9 / 5.4e-9 of the total (SSE2 4.7e-9 / 6.8e-9).  A spawn whose momentum the nodes kept would
    // read ~1e4 steps.  Against what a pass gave the same rounding reads 3.9e-6 / 9.0e-6 (SSE2 4.0e-6 /
    // 2.8e-5): a pass of 1 % of the largest is small against the sheet's momenta, so that ratio is no
    // bound.  Before the drops weighed and the nodes took their momentum: up to 6.3e-4 kg m/s in a
    // pass that gave the fluid nothing, on this sheet pinned on all its edges
    EXPECT_LT(roundings, 0.35);
    EXPECT_LT(worst_total, 2e-8);
    EXPECT_TRUE(p.ledger().report().exact);
  }
}

// A settled bucket (s_max = 1) hangs its whole weight on its pins: a soft
// sheet (k_stretch 100 N/m, implicit) pinned on its edges sags into a bowl
// under a block of water dropped into it (0.05 kg at r = 4 mm, 1 cm up);
// nothing passes it or spills, and once the water has settled the pins'
// vertical force (averaged over 1.6-2 s) is the weight of the cloth, the
// liquid in it and the water on it.  Two resolutions.
TEST_F(EmissionTest, ASettledBucketHangsItsWholeWeightOnItsPins) {
  for (float r : {kR, 0.0032f}) {
    SceneSpec s = sheet_scene({-0.024f, -0.024f, kZ + 0.01f}, {0.024f, 0.024f, kZ + 0.058f}, 1.0f, 0.0005f, r);
    s.cfl = 0.4f;
    ClothSpec& c = s.cloths[0];
    c.integrator = 2;  // implicit, one substep
    c.substeps = 1;
    c.areal_density = 0.2f;
    c.k_stretch = 100, c.k_shear = 10, c.k_bend = 0.5f;
    c.spring_damping = 2.0f, c.air_damping = 2.0f;
    Pipeline p(ctx(), s);
    const double g = 9.81;
    double fz = 0, weight = 0, lowest = 1e9;
    int samples = 0;
    while (p.time() < 2.0) {
      p.step();
      const std::vector<Point> cx = p.cloth(0).positions();
      for (const Point& x : p.fluid()->positions()) {
        const double zc = sheet_height(cx, x[0], x[1]);
        if (!std::isnan(zc)) lowest = std::min(lowest, double(x[2]) - zc);
      }
      if (p.time() < 1.6) continue;
      const std::array<double, 3> f = p.cloth(0).pin_force();
      double m = p.fluid()->total_mass();
      for (float mi : p.cloth(0).masses()) m += mi;
      fz += f[2], weight += m * g, ++samples;
    }
    fz /= samples, weight /= samples;
    size_t off = 0;  // spilled past the pinned edges: not on the pins
    const std::vector<Point> cx = p.cloth(0).positions();
    for (const Point& x : p.fluid()->positions()) off += std::isnan(sheet_height(cx, x[0], x[1]));
    ASSERT_EQ(off, 0u) << "water spilled off the bucket: not a test of its pins";
    std::printf("r = %.1f mm: pins carry %.5f N, the weight is %.5f N (%+.3f %%); %llu particles from the cloth, the "
                "lowest fluid %.2f r above it\n",
                1e3 * r, fz, weight, 100 * (fz / weight - 1), (unsigned long long)p.totals().spawned, lowest / r);
    EXPECT_EQ(p.totals().spawned, 0u);
    EXPECT_GT(lowest, 0.0) << "fluid below the cloth";
    // the issue asks for 1 %; measured -0.004 % (r = 4 mm) and -0.000 % (3.2 mm)
    EXPECT_NEAR(fz / weight, 1.0, 5e-4);
    EXPECT_TRUE(p.ledger().report().exact);
  }
}

// A checkpoint in the middle of dripping resumes bitwise: the fluid, the
// cloth's liquid and the hanging drops.
TEST_F(EmissionTest, ACheckpointResumesBitwise) {
  const SceneSpec s = oversaturated(1.2f);
  Pipeline a(ctx(), s);
  for (int k = 0; k < 40; ++k) a.step();
  const std::vector<uint8_t> blob = a.save();
  for (int k = 0; k < 30; ++k) a.step();
  Pipeline b(ctx(), s);
  b.load(blob.data(), blob.size());
  for (int k = 0; k < 30; ++k) b.step();
  ASSERT_GT(a.totals().spawned, 0u);
  EXPECT_EQ(a.totals().spawned, b.totals().spawned);
  EXPECT_EQ(a.emission()->drops(), b.emission()->drops());
  EXPECT_EQ(a.cloth(0).liquid_quanta().to_vector(a.cloth(0).nodes()),
            b.cloth(0).liquid_quanta().to_vector(b.cloth(0).nodes()));
  const std::vector<Point> xa = a.fluid()->positions(), xb = b.fluid()->positions();
  ASSERT_EQ(xa.size(), xb.size());
  EXPECT_EQ(std::memcmp(xa.data(), xb.data(), xa.size() * sizeof(Point)), 0);
  EXPECT_EQ(a.fluid()->ids(), b.fluid()->ids());
}

// Emission needs the fluid the cloth is coupled to.
TEST_F(EmissionTest, AClothWithoutFluidIsRefusedByName) {
  SceneSpec s = oversaturated(1.2f);
  s.has_fluid = false;
  s.blocks.clear();
  try {
    plan(s);
    ADD_FAILURE() << "emission without fluid was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_EQ(std::string(e.what()).rfind("cloths[0].porous.emission: ", 0), 0u) << e.what();
  }
}
