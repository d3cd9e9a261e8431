// The liquid ledger's books: they close as integers through nozzles and
// outflow, a created or lost quantum is a named failure, and a checkpoint
// whose books do not close is refused.
#include "pipeline/ledger.hpp"
#include "core/error.hpp"

#include <gtest/gtest.h>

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

}  // namespace
