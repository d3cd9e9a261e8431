// Stable key-value radix sort of uint pairs on the device (cl/radix_sort.cl).
// One interface, so a GPU-tuned variant can be chosen per device later; the
// variant here is the chunk-per-work-item LSD sort that runs well on CPUs.
#pragma once

#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "core/scan.hpp"

namespace soak {

class RadixSort {
 public:
  RadixSort(Context& ctx, Scan& scan);
  // Sorts (keys, vals)[0..n) by the low `key_bits` bits of the keys, stably.
  // Results are in `keys` and `vals`; the buffers may be swapped with internal
  // ones of at least their size (their contents beyond n are undefined after).
  void sort(Buffer<cl_uint>& keys, Buffer<cl_uint>& vals, size_t n, unsigned key_bits);
  // Fills vals[0..n) with 0, 1, ..., n-1.
  void iota(Buffer<cl_uint>& vals, size_t n);

 private:
  Context& ctx_;
  Scan& scan_;
  Kernel hist_, scatter_, iota_;
  Buffer<cl_uint> tmp_keys_, tmp_vals_, hist_buf_;
  size_t max_chunks_;
};

}  // namespace soak
