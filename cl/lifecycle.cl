/* Particle lifecycle: emission (append at the end of the active range) and
 * outflow removal (stream compaction that keeps the order).  Arrays are the
 * fluid's state in its current internal order. */
#include "common.h"

/* disc[0..k) (offsets from the nozzle centre), origin, velocity, mass, first_id ->
 * particles n..n+k) of x, v, m, rho (rho0: the disc is a rest lattice), id and quanta; every other
 * attribute gets its fresh value from the registry (core/attributes). */
__kernel void lifecycle_emit(__global float4* x, __global float4* v, __global float* m, __global float* rho,
                             __global uint* id, __global uint* quanta, uint quanta_each, uint n, __global const float4* disc, uint k, float4 origin,
                             float4 velocity, float mass, float rho0, uint first_id) {
  uint i = get_global_id(0);
  if (i >= k) return;
  uint o = n + i;
  x[o] = (float4)(origin.xyz + disc[i].xyz, 0.0f);
  v[o] = (float4)(velocity.xyz, 0.0f);
  m[o] = mass;
  quanta[o] = quanta_each;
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

/* keep, gdst (exclusive scan of 1 - keep), m, quanta -> gone_mass[gdst_i] = m_i and
 * gone_quanta[gdst_i] = quanta_i for the removed particles (each writes one distinct slot:
 * order kept, deterministic); the kept ones are compacted by the registry. */
__kernel void lifecycle_gone(__global const uint* keep, __global const uint* gdst, uint n,
                             __global const float* m, __global const uint* quanta, __global float* gone_mass,
                             __global uint* gone_quanta) {
  uint i = get_global_id(0);
  if (i >= n || keep[i] != 0u) return;
  gone_mass[gdst[i]] = m[i];
  gone_quanta[gdst[i]] = quanta[i];
}
