// soak_bench_neighbors: times the neighbour-search stage on the caller's particles.
#include "api/guard.hpp"
#include "stages/neighbor_search.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

using namespace soak;
using namespace soak::api;

namespace {

constexpr uint32_t kMaxBenchParticles = 100000000;  // below the neighbour search's 2^32 / 27

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

template <class F>
double timed(Context& ctx, F&& f) {
  ctx.finish();
  auto t0 = std::chrono::steady_clock::now();
  f();
  ctx.finish();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

extern "C" soak_status soak_bench_neighbors(soak_context* ctx, const soak_neighbor_bench_desc* desc,
                                            soak_neighbor_bench_result* result) {
  return guard(ctx, "soak_bench_neighbors", [&] {
    // Everything is validated before any work or any write to caller memory.
    soak_neighbor_bench_desc d = copy_in(desc, soak_neighbor_bench_desc_init, "desc");
    if (!result) fail(SOAK_ERROR_INVALID_ARGUMENT, "result is NULL");
    if (result->struct_size < sizeof(soak_neighbor_bench_result))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "result->struct_size is " + std::to_string(result->struct_size) +
                                            ", too small (use soak_neighbor_bench_result_init())");
    if (d.count > 0 && !d.positions) fail(SOAK_ERROR_INVALID_ARGUMENT, "desc->positions is NULL with count > 0");
    if (d.count > kMaxBenchParticles)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "desc->count is " + std::to_string(d.count) + ", at most " +
                                            std::to_string(kMaxBenchParticles));
    if (d.repetitions > 1000) fail(SOAK_ERROR_INVALID_ARGUMENT, "desc->repetitions is more than 1000");
    if (!std::isfinite(d.mass)) fail(SOAK_ERROR_INVALID_ARGUMENT, "desc->mass is not finite");
    Context& c = *ctx->impl;
    Grid grid = make_grid(d.domain_min, d.domain_max, d.support_radius);
    const size_t n = d.count;
    const uint32_t reps = d.repetitions ? d.repetitions : 5;

    std::vector<cl_float4> host(n);
    for (size_t i = 0; i < n; ++i)
      host[i] = cl_float4{{d.positions[3 * i], d.positions[3 * i + 1], d.positions[3 * i + 2], 0.0f}};
    uint64_t before = c.device_bytes();
    Buffer<cl_float4> pos(c, n, "bench.positions");
    Buffer<cl_float> mass(c, n, "bench.mass"), out(c, n, "bench.density"), user_out(c, n, "bench.density_user");
    pos.write(host.data(), n);
    mass.fill(d.mass, n);  // uniform, so user and sorted order agree

    NeighborSearch ns(c, grid);
    size_t s = ns.add_set("particles");
    ns.link(s, s);
    // Warm-up: builds programs, JITs every (kernel, local size) pair, sizes buffers.
    ns.update(s, pos, n);
    ns.density(s, s, mass, out);
    ns.build_lists(s, s);
    ns.density_lists(s, s, mass, out);
    c.finish();

    std::vector<double> rebuild, pass, list_build, list_pass;
    for (uint32_t r = 0; r < reps; ++r) {
      rebuild.push_back(timed(c, [&] { ns.update(s, pos, n); }));
      pass.push_back(timed(c, [&] { ns.density(s, s, mass, out); }));
      list_build.push_back(timed(c, [&] { ns.build_lists(s, s); }));
      list_pass.push_back(timed(c, [&] { ns.density_lists(s, s, mass, out); }));
    }
    soak_neighbor_bench_result res;
    soak_neighbor_bench_result_init(&res);
    res.repetitions = reps;
    res.cells = ns.num_cells(s);
    res.key_bits = grid.key_bits;
    res.neighbor_pairs = ns.build_lists(s, s).total;
    res.rebuild_s = median(rebuild);
    res.pass_s = median(pass);
    res.list_build_s = median(list_build);
    res.list_pass_s = median(list_pass);
    res.device_bytes = c.device_bytes() - before;
    if (d.density_out && n > 0) {
      ns.density(s, s, mass, out);
      ns.to_user(s, out, user_out);
      user_out.read(d.density_out, n);
    }
    copy_out(result, res, "result");
    return SOAK_OK;
  });
}
