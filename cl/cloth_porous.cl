/* Porous particles: the cloth's boundary particles (seed paper section 3;
 * method.md section 2).  Each has a fixed face and barycentric weights; it owns
 * no liquid.  Arrays: particles in sampling order, nodes in mesh order. */
#include "common.h"

/* node x, v; particle (face nodes, weights) -> particle x, v = sum_k w_k node_k
 * (each particle reads its three nodes and writes only itself). */
__kernel void porous_interpolate(__global const float4* node_x, __global const float4* node_v,
                                 __global const uint4* corner, __global const float4* weight, uint n,
                                 __global float4* px, __global float4* pv) {
  uint p = get_global_id(0);
  if (p >= n) return;
  uint4 c = corner[p];
  float4 w = weight[p];
  px[p] = (float4)((w.x * node_x[c.x] + w.y * node_x[c.y] + w.z * node_x[c.z]).xyz, 0.0f);
  pv[p] = (float4)((w.x * node_v[c.x] + w.y * node_v[c.y] + w.z * node_v[c.z]).xyz, 0.0f);
}

/* per-particle values f_p (float4), node -> (particle, weight) CSR -> node_f_n = sum_p w_np f_p:
 * what the particles carry (force, mass change) handed to the nodes by the same
 * barycentric weights (the paper's Fig. 1a), gathered: no atomics. */
__kernel void porous_to_nodes(__global const float4* f, __global const uint* off, __global const uint* particle,
                              __global const float* w, uint nodes, __global float4* node_f) {
  uint i = get_global_id(0);
  if (i >= nodes) return;
  float4 s = (float4)(0.0f);
  for (uint o = off[i]; o < off[i + 1u]; ++o) s += w[o] * f[particle[o]];
  node_f[i] = s;
}

/* kernel_sum (sorted order of the porous set) -> psi = rho0 / kernel_sum (Akinci 2012, eq. 4-5);
 * 0 where the sum was not computed (0: no fluid near). */
__kernel void porous_psi(__global const float* kernel_sum, uint n, float rho0, __global float* psi) {
  uint p = get_global_id(0);
  if (p < n) psi[p] = kernel_sum[p] > 0.0f ? rho0 / kernel_sum[p] : 0.0f;
}
