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
