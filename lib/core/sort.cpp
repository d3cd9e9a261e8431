#include "core/sort.hpp"

#include "core/error.hpp"

#include <algorithm>

namespace soak {

RadixSort::RadixSort(Context& ctx, Scan& scan)
    : ctx_(ctx),
      scan_(scan),
      hist_(ctx, "radix_sort", "radix_histogram", 64),
      scatter_(ctx, "radix_sort", "radix_scatter", 64),
      iota_(ctx, "radix_sort", "radix_iota") {
  // Chunks: a CPU runs one work-item per chunk well with a few per core; a GPU
  // needs more, but the histogram grows as radix * chunks, so cap it.
  size_t cu = std::max<cl_uint>(ctx.info().compute_units, 1);
  max_chunks_ = ctx.is_cpu() ? cu * hist_.local() : std::min<size_t>(cu * 64, 8192);
}

void RadixSort::iota(Buffer<cl_uint>& vals, size_t n) {
  iota_.args(static_cast<cl_uint>(n), vals).run(n);
}

void RadixSort::sort(Buffer<cl_uint>& keys, Buffer<cl_uint>& vals, size_t n, unsigned key_bits) {
  if (key_bits > 32) fail(SOAK_ERROR_INTERNAL, "radix sort: key_bits > 32");
  if (n < 2 || key_bits == 0) return;
  if (keys.size() < n || vals.size() < n) fail(SOAK_ERROR_INTERNAL, "radix sort: buffers smaller than n");
  const unsigned passes = (key_bits + 7) / 8;
  const unsigned digit_bits = (key_bits + passes - 1) / passes;  // <= 8, balanced over passes
  const cl_uint radix = 1u << digit_bits;
  const size_t min_chunk = ctx_.is_cpu() ? 2048 : 256;
  const cl_uint W = static_cast<cl_uint>(std::max<size_t>(1, std::min(max_chunks_, (n + min_chunk - 1) / min_chunk)));
  const cl_uint chunk = static_cast<cl_uint>((n + W - 1) / W);
  const cl_uint nn = static_cast<cl_uint>(n);
  if (tmp_keys_.size() < keys.size()) tmp_keys_ = Buffer<cl_uint>(ctx_, keys.size(), "sort.tmp_keys");
  if (tmp_vals_.size() < vals.size()) tmp_vals_ = Buffer<cl_uint>(ctx_, vals.size(), "sort.tmp_vals");
  if (hist_buf_.size() < size_t(radix) * W) hist_buf_ = Buffer<cl_uint>(ctx_, size_t(256) * W, "sort.histogram");
  for (unsigned p = 0; p < passes; ++p) {
    cl_uint shift = p * digit_bits;
    hist_.args(keys, nn, chunk, W, shift, radix, hist_buf_).run(W);
    scan_.exclusive(hist_buf_, hist_buf_, size_t(radix) * W);
    scatter_.args(keys, vals, nn, chunk, W, shift, radix, hist_buf_, tmp_keys_, tmp_vals_).run(W);
    keys.swap(tmp_keys_);
    vals.swap(tmp_vals_);
  }
}

}  // namespace soak
