/* Akinci et al. 2012 boundary particles: per-particle volume from the
 * boundary set's own neighbourhood, V_b = 1 / sum_k W(x_b - x_k) (eq. 4 of the
 * paper; k runs over boundary neighbours, b itself included), psi_b = rho0 V_b.
 * The sum is the neighbour search's density pass with unit masses. */
#include "common.h"

/* sum_k W_bk (sorted) -> psi[b] = rho0 / sum (sorted); sum >= W(0) > 0 since b is its own neighbour. */
__kernel void boundary_psi(__global const float* kernel_sum, uint n, float rho0, __global float* psi) {
  uint b = get_global_id(0);
  if (b < n) psi[b] = rho0 / kernel_sum[b];
}
