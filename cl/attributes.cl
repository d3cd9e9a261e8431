/* Particle attributes (lib/core/attributes): the compaction every reason a particle
 * leaves goes through.  One kernel per element type. */
#include "common.h"

/* keep, dst (exclusive scan of keep), src -> out[dst_i] = src_i where keep_i (user or
 * sorted order, whichever src is in; each i writes one distinct slot, so the order is kept
 * and the result is deterministic). */
__kernel void attributes_compact_float(__global const uint* keep, __global const uint* dst, uint n,
                                       __global const float* src, __global float* out) {
  uint i = get_global_id(0);
  if (i >= n || keep[i] == 0u) return;
  out[dst[i]] = src[i];
}

/* As attributes_compact_float, for float4. */
__kernel void attributes_compact_float4(__global const uint* keep, __global const uint* dst, uint n,
                                        __global const float4* src, __global float4* out) {
  uint i = get_global_id(0);
  if (i >= n || keep[i] == 0u) return;
  out[dst[i]] = src[i];
}

/* As attributes_compact_float, for uint. */
__kernel void attributes_compact_uint(__global const uint* keep, __global const uint* dst, uint n,
                                      __global const uint* src, __global uint* out) {
  uint i = get_global_id(0);
  if (i >= n || keep[i] == 0u) return;
  out[dst[i]] = src[i];
}
