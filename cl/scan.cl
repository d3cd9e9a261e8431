/* Exclusive prefix sum of uints in three passes over W contiguous chunks
 * (one work-item per chunk, the layout that runs well on CPUs; see
 * lib/core/scan.cpp for how W is chosen per device). */
#include "common.h"

/* in[0..n) -> out[w] = sum of chunk w (w < W) in the accumulator type, in index
 * order (so float sums are reproducible): uint for the scan, ulong for totals
 * that may pass 2^32, float for convergence values. */
#define SOAK_CHUNK_SUM(name, in_t, acc_t)                                                  \
  __kernel void name(__global const in_t* in, uint n, uint chunk, uint W, __global acc_t* out) { \
    uint w = get_global_id(0);                                                             \
    if (w >= W) return;                                                                    \
    uint begin = min(w * chunk, n), end = min(begin + chunk, n);                           \
    acc_t s = (acc_t)0;                                                                    \
    for (uint i = begin; i < end; ++i) s += in[i];                                         \
    out[w] = s;                                                                            \
  }
SOAK_CHUNK_SUM(scan_chunk_sums, uint, uint)
SOAK_CHUNK_SUM(scan_chunk_sums_wide, uint, ulong)
SOAK_CHUNK_SUM(scan_chunk_sums_float, float, float)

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
