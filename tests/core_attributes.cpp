// The particle attribute registry against host references: compaction keeps
// the order in every attribute, an append gives each unwritten attribute its
// fresh value, the re-sort follows the permutation, a step's start and a
// checkpoint round-trip, and a checkpoint value that cannot be is refused by
// name.  One more registered attribute is carried by all of them.
#include "core/attributes.hpp"
#include "core/scan.hpp"
#include "fixture.hpp"

#include <random>

using namespace soak;

namespace {

class AttributesTest : public soak_test::SoakTest {
 protected:
  // x, m, id as a fluid registers them, plus one extra attribute
  struct Set {
    explicit Set(Context& ctx)
        : a(ctx),
          x(a.add_float4({"test.x", AttributeType::Float4})),
          m(a.add_float({"test.m", AttributeType::Float, true, true, AttributeCheck::Positive})),
          id(a.add_uint({"test.id", AttributeType::Uint, true, true, AttributeCheck::None})),
          extra(a.add_float({"test.extra", AttributeType::Float, true, true, AttributeCheck::Finite, 7.5f})) {}
    Attributes a;
    Buffer<cl_float4>& x;
    Buffer<cl_float>& m;
    Buffer<cl_uint>& id;
    Buffer<cl_float>& extra;
  };
  void fill(Set& s, size_t n) {
    std::vector<cl_float4> x(n);
    std::vector<cl_float> m(n), e(n);
    std::vector<cl_uint> id(n);
    for (size_t i = 0; i < n; ++i) {
      x[i] = cl_float4{{float(i), float(2 * i), float(3 * i), 0.0f}};
      m[i] = 1.0f + float(i);
      e[i] = -float(i);
      id[i] = cl_uint(100 + i);
    }
    s.x.write(x), s.m.write(m), s.extra.write(e), s.id.write(id);
  }
};

TEST_F(AttributesTest, CompactionKeepsTheOrderInEveryAttribute) {
  for (size_t n : {1u, 2u, 37u, 1000u, 4099u}) {
    Set s(ctx());
    s.a.allocate(n);
    fill(s, n);
    std::mt19937 rng{static_cast<unsigned>(n)};
    std::vector<cl_uint> keep(n), dst(n);
    for (auto& k : keep) k = rng() % 3 != 0;
    Buffer<cl_uint> keep_b(ctx(), n, "test.keep"), dst_b(ctx(), n, "test.dst");
    keep_b.write(keep);
    Scan scan(ctx());
    scan.exclusive(keep_b, dst_b, n);
    s.a.compact(keep_b, dst_b, n);
    size_t kept = 0;
    for (cl_uint k : keep) kept += k;
    const auto x = s.x.to_vector(kept);
    const auto m = s.m.to_vector(kept), e = s.extra.to_vector(kept);
    const auto id = s.id.to_vector(kept);
    size_t o = 0;
    for (size_t i = 0; i < n; ++i) {
      if (!keep[i]) continue;
      EXPECT_EQ(x[o].s[1], float(2 * i)) << n << " " << i;
      EXPECT_EQ(m[o], 1.0f + float(i));
      EXPECT_EQ(e[o], -float(i));  // the extra attribute too, with no line of its own here
      EXPECT_EQ(id[o], cl_uint(100 + i));
      ++o;
    }
    EXPECT_EQ(o, kept);
  }
}

TEST_F(AttributesTest, AnAppendGivesUnwrittenAttributesTheirFreshValue) {
  Set s(ctx());
  s.a.allocate(16);
  s.id.fill(12345u, 16);
  fill(s, 10);
  s.a.append(10, 4, {&s.x, &s.id});  // as an emitter that writes x and id itself
  const auto m = s.m.to_vector(14), e = s.extra.to_vector(14);
  for (size_t i = 0; i < 10; ++i) EXPECT_EQ(e[i], -float(i)) << "an existing particle changed";
  for (size_t i = 10; i < 14; ++i) {
    EXPECT_EQ(m[i], 0.0f);
    EXPECT_EQ(e[i], 7.5f);
  }
  const auto id = s.id.to_vector(14);
  EXPECT_EQ(id[13], 12345u) << "an attribute its emitter writes was filled";
}

TEST_F(AttributesTest, TheResortFollowsThePermutation) {
  const size_t n = 257;
  Set s(ctx());
  s.a.allocate(n);
  fill(s, n);
  std::vector<size_t> perm(n);  // new -> old
  for (size_t i = 0; i < n; ++i) perm[i] = (i * 31) % n;
  s.a.resort([&](auto& src, auto& dst) {
    auto h = src.to_vector(n), out = h;
    for (size_t i = 0; i < n; ++i) out[i] = h[perm[i]];
    dst.write(out);
  });
  const auto m = s.m.to_vector(n), e = s.extra.to_vector(n);
  const auto id = s.id.to_vector(n);
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(m[i], 1.0f + float(perm[i]));
    EXPECT_EQ(e[i], -float(perm[i]));
    EXPECT_EQ(id[i], cl_uint(100 + perm[i]));
  }
}

TEST_F(AttributesTest, StartAndCheckpointRoundTripAndBadValuesAreNamed) {
  const size_t n = 50;
  Set s(ctx());
  s.a.allocate(64);
  fill(s, n);
  s.a.mark(n);
  std::vector<uint8_t> blob;
  s.a.save(blob, n);
  EXPECT_EQ(blob.size(), n * (16 + 4 + 4 + 4));
  s.m.fill(-3.0f, n), s.extra.fill(1.0f, n);
  s.a.restore(n);
  EXPECT_EQ(s.m.read_one(49), 50.0f);
  EXPECT_EQ(s.extra.read_one(49), -49.0f);

  s.m.fill(-3.0f, n);
  const uint8_t* p = blob.data();
  Attributes::Staged st = s.a.stage(p, blob.data() + blob.size(), n);
  EXPECT_EQ(p, blob.data() + blob.size());
  EXPECT_EQ(st.uints(s.a, "test.id")[7], 107u);
  EXPECT_EQ(s.m.read_one(3), -3.0f) << "staging wrote a buffer";
  s.a.commit(st);
  EXPECT_EQ(s.m.read_one(3), 4.0f);

  // a mass of 0 (Positive) and a NaN in x are refused, naming the attribute and particle
  soak_test::ExpectErrors quiet;
  std::vector<uint8_t> bad(blob);
  const float zero = 0.0f, nan = std::nanf("");
  std::memcpy(&bad[n * 16 + 4 * 9], &zero, 4);
  p = bad.data();
  try {
    s.a.stage(p, bad.data() + bad.size(), n);
    ADD_FAILURE() << "a zero mass loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("test.m of particle 9"), std::string::npos) << e.what();
  }
  bad = blob;
  std::memcpy(&bad[16 * 5 + 8], &nan, 4);
  p = bad.data();
  EXPECT_THROW(s.a.stage(p, bad.data() + bad.size(), n), Error);
  p = blob.data();
  EXPECT_THROW(s.a.stage(p, blob.data() + blob.size() - 1, n), Error) << "a truncated blob";
}

TEST_F(AttributesTest, GrowingKeepsTheParticlesInEveryAttribute) {
  Set s(ctx());
  s.a.allocate(8);
  fill(s, 8);
  s.a.grow(100, 8);
  EXPECT_EQ(s.a.capacity(), 100u);
  EXPECT_EQ(s.x.size(), 100u);
  EXPECT_EQ(s.extra.size(), 100u);
  EXPECT_EQ(s.extra.read_one(7), -7.0f);
  EXPECT_EQ(s.id.read_one(7), 107u);
}

TEST_F(AttributesTest, ANameIsRegisteredOnce) {
  soak_test::ExpectErrors quiet;
  Attributes a(ctx());
  a.add_float({"twice", AttributeType::Float});
  EXPECT_THROW(a.add_float({"twice", AttributeType::Float}), Error);
  EXPECT_THROW(a.add_uint({"typed", AttributeType::Float}), Error);
  a.allocate(4);
  EXPECT_THROW(a.add_float({"late", AttributeType::Float}), Error);
}

}  // namespace
