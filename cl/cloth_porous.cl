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

/* node v; particle faces, weights; perm (the porous set's sorted -> sampling order) ->
 * v_s[k] = sum_c w_c node_v[c] of sorted particle k: the velocities a strong coupling's
 * pressure iterations see (positions stay those of the step's start). */
__kernel void porous_velocity_sorted(__global const float4* node_v, __global const uint4* corner,
                                     __global const float4* weight, __global const uint* perm, uint n,
                                     __global float4* v_s) {
  uint k = get_global_id(0);
  if (k >= n) return;
  uint p = perm[k];
  uint4 c = corner[p];
  float4 w = weight[p];
  v_s[k] = (float4)((w.x * node_v[c.x] + w.y * node_v[c.y] + w.z * node_v[c.z]).xyz, 0.0f);
}

/* node solid and liquid mass, pinned, W_n (the sum of the weights node n has over its
 * particles); faces, weights, perm -> inv_m_s[k] = sum_c w_c W_c / m_c over free corners:
 * how fast sorted particle k moves per unit force when every particle near it is pushed
 * alike (a node's force is W_c F, its speed-up W_c F / m_c), 0 where all corners are pinned. */
__kernel void porous_inverse_mass_sorted(__global const float* m_solid, __global const float* m_liquid,
                                         __global const uint* pinned, __global const float* wsum,
                                         __global const uint4* corner, __global const float4* weight,
                                         __global const uint* perm, uint n, __global float* inv_m_s) {
  uint k = get_global_id(0);
  if (k >= n) return;
  uint p = perm[k];
  uint4 c = corner[p];
  float4 w = weight[p];
  float s = 0.0f;
  if (!pinned[c.x]) s += w.x * wsum[c.x] / (m_solid[c.x] + m_liquid[c.x]);
  if (!pinned[c.y]) s += w.y * wsum[c.y] / (m_solid[c.y] + m_liquid[c.y]);
  if (!pinned[c.z]) s += w.z * wsum[c.z] / (m_solid[c.z] + m_liquid[c.z]);
  inv_m_s[k] = s;
}
