/* Shared by every kernel file (resolved into each at build time).
 * OpenCL C 1.2, float32. */
#ifndef SOAK_COMMON_H
#define SOAK_COMMON_H

/* Grid of cubic cells of edge `cell` from `origin`; dims.xyz cells per axis,
 * bits.xyz = bits per axis of the cell key, bits.w = their sum (<= 32). */

/* Cell of a position, clamped into the grid.  fmax/fmin return the non-NaN
 * operand, so NaN lands in cell 0 and +-inf in a border cell: every particle
 * gets a valid cell. */
inline int4 soak_cell_of(float4 p, float4 origin, float inv_cell, int4 dims) {
  float4 g = floor((p - origin) * inv_cell);
  float4 hi = convert_float4(dims - (int4)(1, 1, 1, 0));
  g = fmin(fmax(g, (float4)(0.0f)), hi);
  return convert_int4(g);
}

/* Z-order (Morton) key with per-axis bit counts: bit l of x, y, z are
 * interleaved while each axis still has bits, so a tall, thin grid wastes no
 * key bits and cells close in space stay close in the key.  The host builds
 * spread[(axis * 4 + byte) * 256 + v] = key bits of value v in that byte of
 * that axis's coordinate (lib/stages/neighbor_search.cpp, make_grid);
 * coord_bytes = bytes of the widest coordinate (1 up to 256 cells an axis). */
inline uint soak_cell_key(int4 c, __constant const uint* spread, uint coord_bytes) {
  uint k = 0u;
  for (uint j = 0u; j < coord_bytes; ++j) {
    uint s = 8u * j;
    k |= spread[(0u + j) * 256u + (((uint)c.x >> s) & 255u)];
    k |= spread[(4u + j) * 256u + (((uint)c.y >> s) & 255u)];
    k |= spread[(8u + j) * 256u + (((uint)c.z >> s) & 255u)];
  }
  return k;
}

/* The key's bits of one axis (mask) stepped by d in {-1, 0, 1}: the masked
 * increment fills the other axes' bits with ones so the carry skips them. */
inline uint soak_key_axis_step(uint key, uint mask, int d) {
  if (d > 0) return ((key | ~mask) + 1u) & mask;
  if (d < 0) return ((key & mask) - 1u) & mask;
  return key & mask;
}

/* Cubic spline kernel in 3D with support radius h (Monaghan 1992, in the
 * q = r/h form of Koschier et al. 2019, eq. 4). */
inline float soak_cubic_w(float r, float h) {
  float q = r / h;
  float sigma = 8.0f / (M_PI_F * h * h * h);
  if (q <= 0.5f) return sigma * (6.0f * q * q * (q - 1.0f) + 1.0f);
  if (q <= 1.0f) {
    float t = 1.0f - q;
    return sigma * 2.0f * t * t * t;
  }
  return 0.0f;
}

/* Its gradient with respect to x_i for d = x_i - x_j, r = |d| (zero at r = 0). */
inline float4 soak_cubic_grad(float4 d, float r, float h) {
  float q = r / h;
  if (q > 1.0f || r <= 1e-9f * h) return (float4)(0.0f);
  float sigma = 8.0f / (M_PI_F * h * h * h);
  float dwdr = q <= 0.5f ? sigma * (18.0f * q * q - 12.0f * q) / h
                         : -6.0f * sigma * (1.0f - q) * (1.0f - q) / h;
  float4 g = d * (dwdr / r);
  g.w = 0.0f;
  return g;
}

/* The pore-flow direction at porous particle k (seed paper eqs. 5-6, docs/porous.md):
 * P' = -k_p sum V gradW over the fluid (V = m / rho0, pf list) and the rigid walls
 * (V = psi / rho0, pb list), v = (P' + g) / (|P' + g| + eps), eps = 1e-3 |g| + 1e-6. */
inline float4 soak_pore_flow(float4 xk, uint k, __global const float4* x, __global const float* m,
                             __global const uint* pf_off, __global const uint* pf_idx, __global const float4* xb,
                             __global const float* psi_b, __global const uint* pb_off, __global const uint* pb_idx,
                             uint has_boundary, float rho0, float h, float k_p, float4 g) {
  float4 pv = (float4)(0.0f);
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    float4 d = xk - x[i];
    d.w = 0.0f;
    pv += (m[i] / rho0) * soak_cubic_grad(d, length(d), h);
  }
  if (has_boundary)
    for (uint o = pb_off[k]; o < pb_off[k + 1u]; ++o) {
      uint b = pb_idx[o];
      float4 d = xk - xb[b];
      d.w = 0.0f;
      pv += (psi_b[b] / rho0) * soak_cubic_grad(d, length(d), h);
    }
  float4 a = -k_p * pv + g;
  a.w = 0.0f;
  float eps = 1e-3f * length(g.xyz) + 1e-6f;
  return a / (length(a.xyz) + eps);
}

#endif
