/* Particle lifecycle: emission (append at the end of the active range) and
 * outflow removal (stream compaction that keeps the order).  Arrays are the
 * fluid's state in its current internal order. */
#include "common.h"

/* disc[0..k) (offsets from the nozzle centre), origin, velocity, mass, first_id ->
 * particles n..n+k) of x, v, m, kappa sums (0), rho (rho0: the disc is a rest lattice) and id. */
__kernel void lifecycle_emit(__global float4* x, __global float4* v, __global float* m,
                             __global float* ksum_div, __global float* ksum_den, __global float* rho,
                             __global uint* id, uint n, __global const float4* disc, uint k, float4 origin,
                             float4 velocity, float mass, float rho0, uint first_id) {
  uint i = get_global_id(0);
  if (i >= k) return;
  uint o = n + i;
  x[o] = (float4)(origin.xyz + disc[i].xyz, 0.0f);
  v[o] = (float4)(velocity.xyz, 0.0f);
  m[o] = mass;
  ksum_div[o] = 0.0f;
  ksum_den[o] = 0.0f;
  rho[o] = rho0;
  id[o] = first_id + i;
}

/* x -> keep_i = 1 where x_i lies in [lo, hi], else 0; gone_i = 1 - keep_i. */
__kernel void lifecycle_flag(__global const float4* x, uint n, float4 lo, float4 hi, __global uint* keep,
                             __global uint* gone) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 p = x[i];
  int4 below = isless(p, lo), above = isgreater(p, hi);
  uint out = (uint)((below.x | below.y | below.z | above.x | above.y | above.z) & 1);
  keep[i] = 1u - out;
  gone[i] = out;
}

/* keep, dst (exclusive scan of keep), gdst (of 1 - keep), state -> state' with the kept
 * particles at dst_i, and gone_mass[gdst_i] = m_i for the removed ones (each i writes
 * one distinct slot: order kept, deterministic). */
__kernel void lifecycle_compact(__global const uint* keep, __global const uint* dst,
                                __global const uint* gdst, uint n,
                                __global const float4* x, __global const float4* v, __global const float* m,
                                __global const float* ksum_div, __global const float* ksum_den,
                                __global const float* rho, __global const uint* id, __global float4* x2,
                                __global float4* v2, __global float* m2, __global float* ksum_div2,
                                __global float* ksum_den2, __global float* rho2, __global uint* id2,
                                __global float* gone_mass) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (keep[i] == 0u) {
    gone_mass[gdst[i]] = m[i];
    return;
  }
  uint o = dst[i];
  x2[o] = x[i];
  v2[o] = v[i];
  m2[o] = m[i];
  ksum_div2[o] = ksum_div[i];
  ksum_den2[o] = ksum_den[i];
  rho2[o] = rho[i];
  id2[o] = id[i];
}
