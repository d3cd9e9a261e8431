#include "core/scan.hpp"

#include <algorithm>
#include <cstdint>

namespace soak {

Scan::Scan(Context& ctx)
    : ctx_(ctx),
      sums_(ctx, "scan", "scan_chunk_sums"),
      partials_(ctx, "scan", "scan_partials", 256),
      apply_(ctx, "scan", "scan_chunk_apply"),
      wide_(ctx, "scan", "scan_chunk_sums_wide"),
      fsums_(ctx, "scan", "scan_chunk_sums_float"),
      total_(ctx, 1, "scan.total") {
  // Chunks: enough work-items to fill the device, few enough that the
  // single-group partials pass stays cheap (each of its items sums <= 16).
  size_t cu = std::max<cl_uint>(ctx.info().compute_units, 1);
  size_t want = ctx.is_cpu() ? cu * sums_.local() : cu * 1024;
  max_chunks_ = std::max<size_t>(1, std::min(want, partials_.local() * 16));
  partial_ = Buffer<cl_uint>(ctx, max_chunks_, "scan.partial");
  wide_partial_ = Buffer<cl_ulong>(ctx, max_chunks_, "scan.wide_partial");
  float_partial_ = Buffer<cl_float>(ctx, max_chunks_, "scan.float_partial");
}

template <class In, class Acc, class Total>
Total Scan::chunk_total(Kernel& k, const Buffer<In>& in, size_t n, Buffer<Acc>& partial) {
  if (n == 0) return Total(0);
  cl_uint W = static_cast<cl_uint>(chunks_for(n));
  cl_uint chunk = static_cast<cl_uint>((n + W - 1) / W);
  k.args(in, static_cast<cl_uint>(n), chunk, W, partial).run(W);
  Total total = 0;
  for (Acc v : partial.to_vector(W)) total += v;
  return total;
}

double Scan::sum(const Buffer<cl_float>& in, size_t n) {
  return chunk_total<cl_float, cl_float, double>(fsums_, in, n, float_partial_);
}

uint64_t Scan::sum64(const Buffer<cl_uint>& in, size_t n) {
  return chunk_total<cl_uint, cl_ulong, uint64_t>(wide_, in, n, wide_partial_);
}

size_t Scan::chunks_for(size_t n) const {
  const size_t min_chunk = ctx_.is_cpu() ? 256 : 16;  // below this a chunk is all overhead
  return std::max<size_t>(1, std::min(max_chunks_, (n + min_chunk - 1) / min_chunk));
}

void Scan::exclusive(const Buffer<cl_uint>& in, Buffer<cl_uint>& out, size_t n) {
  if (n == 0) {
    total_.fill(0u, 1);
    return;
  }
  cl_uint W = static_cast<cl_uint>(chunks_for(n));
  cl_uint chunk = static_cast<cl_uint>((n + W - 1) / W);
  cl_uint nn = static_cast<cl_uint>(n);
  sums_.args(in, nn, chunk, W, partial_).run(W);
  partials_.args(partial_, W, total_, LocalMem{partials_.local() * sizeof(cl_uint)}).run_one_group();
  apply_.args(in, nn, chunk, W, partial_, out).run(W);
}

}  // namespace soak
