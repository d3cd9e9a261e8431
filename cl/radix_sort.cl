/* Stable LSD radix sort of (key, value) uint pairs, chunk per work-item:
 * histogram -> exclusive scan (digit-major, so equal digits keep chunk order)
 * -> scatter.  Each work-item touches only its own column of the histogram. */
#include "common.h"

/* keys[0..n) -> hist[d * W + w] = count of digit d in chunk w. */
__kernel void radix_histogram(__global const uint* keys, uint n, uint chunk, uint W, uint shift,
                              uint radix, __global uint* hist) {
  uint w = get_global_id(0);
  if (w >= W) return;
  for (uint d = 0u; d < radix; ++d) hist[d * W + w] = 0u;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  uint mask = radix - 1u;
  for (uint i = begin; i < end; ++i) hist[((keys[i] >> shift) & mask) * W + w] += 1u;
}

/* keys/vals in, scanned hist -> keys_out/vals_out, stable by digit. */
__kernel void radix_scatter(__global const uint* keys, __global const uint* vals, uint n, uint chunk,
                            uint W, uint shift, uint radix, __global uint* offsets,
                            __global uint* keys_out, __global uint* vals_out) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  uint mask = radix - 1u;
  for (uint i = begin; i < end; ++i) {
    uint k = keys[i];
    uint slot = ((k >> shift) & mask) * W + w;
    uint dst = offsets[slot];
    offsets[slot] = dst + 1u;
    keys_out[dst] = k;
    vals_out[dst] = vals[i];
  }
}

/* -> vals[i] = i for i < n (identity permutation before a key sort). */
__kernel void radix_iota(uint n, __global uint* vals) {
  uint i = get_global_id(0);
  if (i < n) vals[i] = i;
}
