/* Exclusive prefix sum of uints in three passes over W contiguous chunks
 * (one work-item per chunk, the layout that runs well on CPUs; see
 * lib/core/scan.cpp for how W is chosen per device). */
#include "common.h"

/* in[0..n) user order -> sums[w] = sum of chunk w (w < W). */
__kernel void scan_chunk_sums(__global const uint* in, uint n, uint chunk, uint W,
                              __global uint* sums) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  uint s = 0u;
  for (uint i = begin; i < end; ++i) s += in[i];
  sums[w] = s;
}

/* in[0..n) -> wide[w] = sum of chunk w in 64 bits (totals that may pass 2^32). */
__kernel void scan_chunk_sums_wide(__global const uint* in, uint n, uint chunk, uint W,
                                   __global ulong* wide) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  ulong s = 0ul;
  for (uint i = begin; i < end; ++i) s += in[i];
  wide[w] = s;
}

/* in[0..n) floats -> fsum[w] = sum of chunk w, in index order (reproducible). */
__kernel void scan_chunk_sums_float(__global const float* in, uint n, uint chunk, uint W,
                                    __global float* fsum) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  float s = 0.0f;
  for (uint i = begin; i < end; ++i) s += in[i];
  fsum[w] = s;
}

/* sums[0..W) -> exclusive prefix of sums in place, total[0] = sum; one work-group. */
__kernel void scan_partials(__global uint* sums, uint W, __global uint* total, __local uint* tmp) {
  uint lid = get_local_id(0), L = get_local_size(0);
  uint per = (W + L - 1u) / L;
  uint begin = min(lid * per, W), end = min(begin + per, W);
  uint s = 0u;
  for (uint i = begin; i < end; ++i) s += sums[i];
  tmp[lid] = s;
  barrier(CLK_LOCAL_MEM_FENCE);
  for (uint off = 1u; off < L; off <<= 1) { /* Hillis-Steele inclusive scan */
    uint v = lid >= off ? tmp[lid - off] : 0u;
    barrier(CLK_LOCAL_MEM_FENCE);
    tmp[lid] += v;
    barrier(CLK_LOCAL_MEM_FENCE);
  }
  uint run = lid > 0u ? tmp[lid - 1u] : 0u;
  for (uint i = begin; i < end; ++i) {
    uint v = sums[i];
    sums[i] = run;
    run += v;
  }
  if (lid == L - 1u) total[0] = tmp[L - 1u];
}

/* in[0..n), scanned sums -> out[i] = exclusive prefix (out may be in). */
__kernel void scan_chunk_apply(__global const uint* in, uint n, uint chunk, uint W,
                               __global const uint* sums, __global uint* out) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  uint run = sums[w];
  for (uint i = begin; i < end; ++i) {
    uint v = in[i];
    out[i] = run;
    run += v;
  }
}
