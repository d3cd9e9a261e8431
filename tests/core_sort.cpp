// Radix sort against std::stable_sort for random, sorted, reversed, all-equal
// and few-distinct keys, sizes around chunk and work-group multiples.
#include "core/sort.hpp"
#include "fixture.hpp"

#include <algorithm>
#include <numeric>
#include <random>

using namespace soak;

namespace {

class SortTest : public soak_test::SoakTest {};

void check_sort(Context& ctx, RadixSort& sort, const std::vector<cl_uint>& keys, unsigned bits,
                const char* what) {
  const size_t n = keys.size();
  Buffer<cl_uint> k(ctx, n, "test.keys"), v(ctx, n, "test.vals");
  k.write(keys.data(), n);
  sort.iota(v, n);
  sort.sort(k, v, n, bits);
  std::vector<cl_uint> gk = k.to_vector(n), gv = v.to_vector(n);
  std::vector<cl_uint> idx(n);
  std::iota(idx.begin(), idx.end(), 0u);
  std::stable_sort(idx.begin(), idx.end(), [&](cl_uint a, cl_uint b) { return keys[a] < keys[b]; });
  std::vector<cl_uint> wk(n);
  for (size_t i = 0; i < n; ++i) wk[i] = keys[idx[i]];
  ASSERT_EQ(gk, wk) << what << ", n = " << n << ", bits = " << bits;
  ASSERT_EQ(gv, idx) << what << " (stability), n = " << n << ", bits = " << bits;
}

std::vector<size_t> test_sizes() {
  // Under the simulator: every edge (0-3, around 64/128/256 and a few chunks), small.
  if (soak_test::small_inputs()) return {0, 1, 2, 3, 63, 64, 65, 127, 128, 129, 255, 256, 257, 1000, 2049};
  return {0,    1,    2,    3,    7,    63,   64,    65,    127,   128,    129,    255,    256, 257,
          1000, 2047, 2048, 2049, 4095, 4096, 4097, 8191, 8193, 65535, 65537, 262145, 1 << 20};
}

std::vector<unsigned> test_bits() {
  if (soak_test::small_inputs()) return {32u, 19u, 3u};
  return {32u, 19u, 8u, 3u};
}

}  // namespace

TEST_F(SortTest, MatchesStdStableSortOnEveryPattern) {
  Scan scan(ctx());
  RadixSort sort(ctx(), scan);
  std::mt19937 rng(11);
  for (unsigned bits : test_bits()) {
    const cl_uint mask = bits == 32 ? 0xFFFFFFFFu : (1u << bits) - 1u;
    for (size_t n : test_sizes()) {
      if (bits != 19 && n > 70000) continue;  // the big sizes once are enough
      std::vector<cl_uint> random(n), sorted, reversed, equal(n, 5u & mask), few(n);
      for (auto& k : random) k = cl_uint(rng()) & mask;
      for (auto& k : few) k = cl_uint(rng() % 4) & mask;
      sorted = random;
      std::sort(sorted.begin(), sorted.end());
      reversed.assign(sorted.rbegin(), sorted.rend());
      check_sort(ctx(), sort, random, bits, "random");
      check_sort(ctx(), sort, sorted, bits, "sorted");
      check_sort(ctx(), sort, reversed, bits, "reversed");
      check_sort(ctx(), sort, equal, bits, "all equal");
      check_sort(ctx(), sort, few, bits, "four distinct");
    }
  }
}

TEST_F(SortTest, SortsOnlyTheRequestedLowBits) {
  // Keys whose high bits differ but low bits are equal must keep their order.
  Scan scan(ctx());
  RadixSort sort(ctx(), scan);
  std::vector<cl_uint> keys = {0x300u, 0x101u, 0x200u, 0x001u, 0x100u};
  const size_t n = keys.size();
  Buffer<cl_uint> k(ctx(), n, "test.keys"), v(ctx(), n, "test.vals");
  k.write(keys);
  sort.iota(v, n);
  sort.sort(k, v, n, 8);
  EXPECT_EQ(v.to_vector(n), (std::vector<cl_uint>{0, 2, 4, 1, 3}));
}

TEST_F(SortTest, IsDeterministic) {
  Scan scan(ctx());
  RadixSort sort(ctx(), scan);
  std::mt19937 rng(3);
  const size_t n = soak_test::small_inputs() ? 5000 : 300000;
  std::vector<cl_uint> keys(n);
  for (auto& k : keys) k = cl_uint(rng() % 1000);
  std::vector<cl_uint> first;
  for (int rep = 0; rep < 2; ++rep) {
    Buffer<cl_uint> k(ctx(), n, "test.keys"), v(ctx(), n, "test.vals");
    k.write(keys);
    sort.iota(v, n);
    sort.sort(k, v, n, 10);
    if (rep == 0)
      first = v.to_vector(n);
    else
      EXPECT_EQ(v.to_vector(n), first);
  }
}
