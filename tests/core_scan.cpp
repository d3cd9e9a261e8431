// Prefix scan against std::exclusive_scan, sizes around the chunk and
// work-group multiples the device uses.
#include "core/scan.hpp"
#include "fixture.hpp"

#include <numeric>
#include <random>

using namespace soak;

namespace {

class ScanTest : public soak_test::SoakTest {};

std::vector<size_t> sizes_around(const Scan& scan, std::vector<size_t> base) {
  std::vector<size_t> out = {0, 1, 2, 3};
  for (size_t b : base)
    for (long d : {-1L, 0L, 1L})
      if (long(b) + d > 0) out.push_back(size_t(long(b) + d));
  // where the number of chunks changes
  size_t prev = scan.chunks_for(1);
  for (size_t n = 1; n < (1u << 20) && out.size() < 60; n = n * 5 / 4 + 1) {
    size_t c = scan.chunks_for(n);
    if (c != prev) {
      out.push_back(n - 1);
      out.push_back(n);
      prev = c;
    }
  }
  return out;
}

void check_scan(Context& ctx, Scan& scan, const std::vector<cl_uint>& in, bool in_place) {
  const size_t n = in.size();
  Buffer<cl_uint> a(ctx, n, "test.in"), b(ctx, n, "test.out");
  a.write(in.data(), n);
  if (in_place)
    scan.exclusive(a, a, n);
  else
    scan.exclusive(a, b, n);
  std::vector<cl_uint> got = (in_place ? a : b).to_vector(n);
  std::vector<cl_uint> want(n);
  std::exclusive_scan(in.begin(), in.end(), want.begin(), cl_uint(0));
  ASSERT_EQ(got, want) << "n = " << n << (in_place ? " in place" : "");
  cl_uint total = std::accumulate(in.begin(), in.end(), cl_uint(0));
  EXPECT_EQ(scan.total().read_one(0), total) << "n = " << n;
}

}  // namespace

TEST_F(ScanTest, MatchesStdExclusiveScan) {
  Scan scan(ctx());
  std::mt19937 rng(7);
  std::vector<size_t> sizes = sizes_around(scan, {64, 128, 256, 4096, 32768});
  if (!soak_test::small_inputs()) sizes.push_back(1000003);
  for (size_t n : sizes) {
    std::vector<cl_uint> random(n), ones(n, 1u), zeros(n, 0u);
    for (auto& v : random) v = rng() % 1000;
    check_scan(ctx(), scan, random, false);
    check_scan(ctx(), scan, ones, true);
    check_scan(ctx(), scan, zeros, false);
  }
}

TEST_F(ScanTest, WrapsModulo2To32LikeUnsignedArithmetic) {
  Scan scan(ctx());
  std::vector<cl_uint> big(1000, 0x10000000u);  // sum overflows 32 bits
  check_scan(ctx(), scan, big, false);
}
