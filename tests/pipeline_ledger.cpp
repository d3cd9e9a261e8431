// The liquid ledger's books: they close as integers through nozzles and
// outflow, a created or lost quantum is a named failure, and a checkpoint
// whose books do not close is refused.
#include "pipeline/ledger.hpp"
#include "core/error.hpp"

#include <gtest/gtest.h>

#include <cstring>

using namespace soak;

namespace {

TEST(LedgerTest, BooksCloseThroughNozzlesAndOutflow) {
  Ledger l;
  const double q = 0.064 / (1u << 24);
  l.open(q, uint64_t(1000) << 24, 0);
  l.add_from_nozzles(uint64_t(37) << 24);
  l.add_left_domain(uint64_t(5) << 24);
  l.check(uint64_t(1000 + 37 - 5) << 24, 0, 1);
  // liquid moved from the fluid into the cloth: whole quanta, any split
  l.check((uint64_t(1032) << 24) - 12345, 12345, 2);
  const Ledger::Report r = l.report();
  EXPECT_TRUE(r.exact);
  EXPECT_EQ(r.in_cloth_quanta, 12345u);
  EXPECT_DOUBLE_EQ(r.initial, 1000 * 0.064);
  EXPECT_NEAR(r.total + r.left_domain, r.initial + r.nozzles, 1e-12);
}

TEST(LedgerTest, ACreatedOrLostQuantumIsANamedFailure) {
  Ledger l;
  l.open(1e-9, 100, 0);
  try {
    l.check(101, 0, 7);
    ADD_FAILURE() << "a created quantum passed";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_INTERNAL);
    EXPECT_NE(std::string(e.what()).find("liquid ledger: after step 7 the fluid holds 101 quanta"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(l.check(99, 0, 8), Error);
  EXPECT_FALSE(l.report().exact);
}

TEST(LedgerTest, ACheckpointRoundTripsAndOneThatDoesNotCloseIsRefused) {
  Ledger l;
  l.open(1e-9, 100, 3);
  l.add_from_nozzles(10);
  l.add_left_domain(4);
  l.check(104, 5, 1);
  std::vector<uint8_t> blob;
  l.save(blob);
  Ledger m;
  const uint8_t* p = blob.data();
  m.load(p, blob.data() + blob.size());
  EXPECT_EQ(p, blob.data() + blob.size());
  EXPECT_EQ(m.report().fluid_quanta, 104u);
  EXPECT_EQ(m.report().nozzle_quanta, 10u);
  std::vector<uint8_t> bad(blob);
  bad[8] ^= 1;  // the initial count
  p = bad.data();
  EXPECT_THROW(m.load(p, bad.data() + bad.size()), Error);
  EXPECT_EQ(m.report().initial_quanta, 103u) << "a refused blob changed the books";
}

}  // namespace

// Through a whole pipeline: a jet into an open domain, falling out of its
// floor.  After every step the books close, and each term is what the
// particles say: fluid = active count x 2^24, nozzles = emitted x 2^24,
// left = removed x 2^24 (every particle at rest mass).
#include "pipeline/pipeline.hpp"
#include "fixture.hpp"

namespace {

class LedgerPipelineTest : public soak_test::SoakTest {};

TEST_F(LedgerPipelineTest, AJetThroughAnOpenDomainKeepsTheBooksEveryStep) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 2e-3f;
  s.cfl = 0.4f;
  s.fluid.radius = 0.005f;
  s.domain_min = {-0.06f, -0.06f, -0.05f};
  s.domain_max = {0.06f, 0.06f, 0.15f};
  EmitterSpec e;
  e.position = {0, 0, 0.12f};
  e.direction = {0, 0, -1};
  e.radius = 0.02f, e.speed = 1.0f, e.start = 0, e.end = 0.1f;
  e.label = "jet";
  s.emitters.push_back(e);
  Pipeline p(ctx(), s);
  const uint64_t unit = Dfsph::kRestQuanta;
  uint64_t checked = 0;
  std::vector<uint8_t> blob;  // a checkpoint with particles both in the domain and gone
  while (p.time() < 0.3) {
    p.step();
    if (blob.empty() && p.totals().removed > 0 && p.fluid()->count() > 0) blob = p.save();
    const Ledger::Report r = p.ledger().report();
    ASSERT_TRUE(r.exact) << "step " << p.totals().steps;
    ASSERT_EQ(r.fluid_quanta, uint64_t(p.fluid()->count()) * unit);
    ASSERT_EQ(r.nozzle_quanta, p.totals().emitted * unit);
    ASSERT_EQ(r.left_quanta, p.totals().removed * unit);
    ASSERT_EQ(r.in_cloth_quanta, 0u);
    ++checked;
  }
  std::printf("%llu steps: %llu emitted, %llu left the domain, %zu in it; ledger exact every step\n",
              (unsigned long long)checked, (unsigned long long)p.totals().emitted,
              (unsigned long long)p.totals().removed, p.fluid()->count());
  EXPECT_GT(p.totals().emitted, 0u);
  EXPECT_GT(p.totals().removed, 0u) << "the test must cross the outflow";
  // a checkpoint carries the books: a solver loaded from it goes on closing them
  ASSERT_FALSE(blob.empty());
  Pipeline q(ctx(), s);
  q.load(blob.data(), blob.size());
  EXPECT_GT(q.ledger().report().left_quanta, 0u);
  while (q.time() < 0.3) q.step();
  EXPECT_EQ(q.ledger().report().left_quanta, p.ledger().report().left_quanta);
  EXPECT_TRUE(q.ledger().report().exact);
}

// A horizontal porous sheet pinned on its edges at z = 0.2 (11 x 11 nodes
// over `side`, XPBD with few iterations: these runs are about the books).
ClothSpec porous_sheet(float side, float thickness) {
  ClothSpec c;
  c.integrator = 1;
  c.origin = {-side / 2, -side / 2, 0.2f};
  c.u = {side, 0, 0};
  c.v = {0, side, 0};
  c.nu = c.nv = 11;
  c.areal_density = 5.0f;
  c.k_stretch = 1000, c.k_shear = 100, c.k_bend = 1, c.air_damping = 0.5f;
  c.substeps = 4, c.xpbd_iterations = 10;
  c.pin_preset = SOAK_CLOTH_PIN_ALL_EDGES;
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.thickness = thickness;
  return c;
}

// The test (b), absorption only: a pool resting on a porous sheet
// (no diffusion, no drift) in a closed box soaks in over 10^4 steps; the
// library checks the books every step, and here fluid + cloth hold the
// initial quanta exactly.
TEST_F(LedgerPipelineTest, AbsorptionKeepsTheBooksOverTenThousandSteps) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 2e-3f, s.cfl = 0.4f;
  s.fluid.radius = 0.004f;
  BlockSpec b;
  b.min = {-0.016f, -0.016f, 0.2f + 2.2f * 0.004f}, b.max = {0.016f, 0.016f, 0.2f + 2.2f * 0.004f + 0.016f};
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  BoundarySpec box;  // closed: nothing leaves
  box.container = true;
  box.min = {-0.06f, -0.06f, 0.1f}, box.max = {0.06f, 0.06f, 0.3f};
  box.label = "boundaries[0]";
  s.boundaries.push_back(box);
  ClothSpec c = porous_sheet(0.1f, 0.004f);  // 2.4 kg/m^2: 0.024 kg at s = 1, more than the pool
  c.porous.k_d = 0, c.porous.drift_speed = 0;
  s.cloths.push_back(c);
  Pipeline p(ctx(), s);
  const uint64_t initial = p.ledger().report().initial_quanta;
  const size_t n0 = p.fluid()->count();
  for (int k = 1; k <= 10000; ++k) {
    p.step();
    const Ledger::Report r = p.ledger().report();
    ASSERT_TRUE(r.exact) << "step " << k;
    ASSERT_EQ(r.fluid_quanta + r.in_cloth_quanta, initial) << "step " << k;
    ASSERT_EQ(r.left_quanta, 0u) << "step " << k;
  }
  const Ledger::Report r = p.ledger().report();
  std::printf("10^4 steps (%.1f s): %zu of %zu particles absorbed whole, %.4f of the liquid in the cloth\n", p.time(),
              size_t(p.totals().absorbed), n0, double(r.in_cloth_quanta) / double(initial));
  // measured: 16 of 32 whole, 0.86 of the liquid in the cloth (the rest rests on cloth it already filled)
  EXPECT_GE(p.totals().absorbed, n0 / 4);
  EXPECT_GT(double(r.in_cloth_quanta), 0.5 * double(initial)) << "most of the pool soaks in";
  EXPECT_EQ(p.totals().absorbed + p.fluid()->count(), n0);
}

// The test (c): water poured from a nozzle onto a porous sheet in a
// closed box (absorption, diffusion and drift on) for 10^4 steps: the books
// close every step with what the nozzle added; a checkpoint taken half-way
// goes on bitwise.
// A nozzle pouring (radius 2 cm, 0.5 m/s, until `end`) onto a porous sheet
// of `thickness` in a closed box (diffusion 1e-4 m^2/s, drift 1 mm/s).
SceneSpec poured_box(float end, float thickness) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 2e-3f, s.cfl = 0.4f;
  s.fluid.radius = 0.004f;
  BoundarySpec box;
  box.container = true;
  box.min = {-0.06f, -0.06f, 0.1f}, box.max = {0.06f, 0.06f, 0.32f};
  box.label = "boundaries[0]";
  s.boundaries.push_back(box);
  EmitterSpec e;
  e.position = {0.01f, 0, 0.3f};
  e.direction = {0, 0, -1};
  e.radius = 0.02f, e.speed = 0.5f, e.start = 0, e.end = end;
  e.label = "fluid.emitters[0]";
  s.emitters.push_back(e);
  ClothSpec c = porous_sheet(0.1f, thickness);
  c.porous.k_d = 1e-4f, c.porous.drift_speed = 1e-3f;
  s.cloths.push_back(c);
  return s;
}

TEST_F(LedgerPipelineTest, WaterPouredOntoAPorousClothInAClosedBoxKeepsTheBooks) {
  const SceneSpec s = poured_box(0.3f, 0.001f);  // 0.6 kg/m^2: it fills and the rest runs off its edges
  Pipeline p(ctx(), s);
  std::vector<uint8_t> blob;
  std::vector<Point> x500;
  std::vector<float> l500;
  for (int k = 1; k <= 10000; ++k) {
    p.step();
    const Ledger::Report r = p.ledger().report();
    ASSERT_TRUE(r.exact) << "step " << k;
    ASSERT_EQ(r.fluid_quanta + r.in_cloth_quanta, r.initial_quanta + r.nozzle_quanta) << "step " << k;
    ASSERT_EQ(r.left_quanta, 0u) << "a closed box";
    if (k == 400) blob = p.save();
    if (k == 500) x500 = p.fluid()->positions(), l500 = p.cloth(0).liquid_mass();
  }
  const Ledger::Report r = p.ledger().report();
  std::printf("10^4 steps (%.1f s): %llu particles poured, %llu absorbed whole, %.3g kg in the cloth, %.3g kg in the "
              "fluid\n",
              p.time(), (unsigned long long)p.totals().emitted, (unsigned long long)p.totals().absorbed, r.in_cloth,
              r.fluid);
  EXPECT_GT(p.totals().emitted, 100u);
  EXPECT_GT(r.in_cloth_quanta, 0u);
  EXPECT_GT(r.fluid_quanta, 0u) << "more than the cloth holds was poured";
  // a solver loaded from step 400's checkpoint (absorbing then) reaches step 500 bitwise as the run did
  Pipeline a(ctx(), s);
  a.load(blob.data(), blob.size());
  for (int k = 0; k < 100; ++k) a.step();
  const std::vector<Point> xa = a.fluid()->positions();
  ASSERT_EQ(xa.size(), x500.size());
  EXPECT_EQ(0, std::memcmp(xa.data(), x500.data(), xa.size() * sizeof(Point)));
  const std::vector<float> la = a.cloth(0).liquid_mass();
  EXPECT_EQ(0, std::memcmp(la.data(), l500.data(), la.size() * sizeof(float)));
  EXPECT_GT(a.totals().absorbed_quanta, 0u);
}

// Issue 12's test: pour -> absorb -> saturate -> emit -> drip in a closed box
// over 10^4 steps (absorption on the inflow side, emission on, diffusion and
// drift): the books close every step with the hanging drops counted in the
// cloth, and liquid leaves the cloth as new particles.
TEST_F(LedgerPipelineTest, PouredWaterSoaksThroughAndDripsWithTheBooksExact) {
  SceneSpec s = poured_box(0.2f, 0.0005f);  // 0.3 kg/m^2: 3 g at s = 1, saturated under the stream at once
  s.cloths[0].porous.absorb_side = 1;       // the pool's side drives it past 1 (docs/porous.md)
  s.cloths[0].porous.emission = true;
  Pipeline p(ctx(), s);
  ASSERT_TRUE(p.plan().has(StageId::Emission));
  uint64_t most_drops = 0;
  for (int k = 1; k <= 10000; ++k) {
    p.step();
    const Ledger::Report r = p.ledger().report();
    ASSERT_TRUE(r.exact) << "step " << k;
    ASSERT_EQ(r.fluid_quanta + r.in_cloth_quanta, r.initial_quanta + r.nozzle_quanta) << "step " << k;
    ASSERT_EQ(r.left_quanta, 0u) << "a closed box";
    if (k % 500 == 0) most_drops = std::max(most_drops, p.emission()->drop_quanta());
  }
  const Ledger::Report r = p.ledger().report();
  const double q = r.quantum;
  std::printf("10^4 steps (%.1f s): %llu particles poured, %llu absorbed whole, %llu made by the cloth, %.3g kg "
              "released, %.3g kg in the cloth (%.3g kg in drops at most)\n",
              p.time(), (unsigned long long)p.totals().emitted, (unsigned long long)p.totals().absorbed,
              (unsigned long long)p.totals().spawned, double(p.totals().released_quanta) * q, r.in_cloth,
              double(most_drops) * q);
  EXPECT_GT(p.totals().emitted, 50u);
  EXPECT_GT(p.totals().spawned, 10u) << "the cloth drips";
  EXPECT_GT(p.totals().released_quanta, 0u);
}

}  // namespace
