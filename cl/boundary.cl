/* Akinci et al. 2012 boundary particles: per-particle volume from the
 * boundary set's own neighbourhood, V_b = 1 / sum_k W(x_b - x_k) (eq. 4 of the
 * paper; k runs over boundary neighbours, b itself included), psi_b = rho0 V_b. */
#include "common.h"

/* boundary pos/particle_cell (sorted), table of (boundary, boundary) -> psi[b] = rho0 / sum_k W_bk (sorted). */
__kernel void boundary_psi(__global const float4* pos, __global const uint* pcell, uint n,
                           __global const uint2* table, float h, float rho0, __global float* psi) {
  uint b = get_global_id(0);
  if (b >= n) return;
  float4 xb = pos[b];
  float h2 = h * h, sum = 0.0f;
  __global const uint2* row = table + pcell[b] * 27u;
  for (uint k = 0u; k < 27u; ++k) {
    uint2 r = row[k];
    for (uint j = r.x; j < r.y; ++j) {
      float4 d = xb - pos[j];
      float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
      if (r2 < h2) sum += soak_cubic_w(sqrt(r2), h);
    }
  }
  psi[b] = rho0 / sum; /* sum >= W(0) > 0: b is its own neighbour */
}
