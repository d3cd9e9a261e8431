/* Shared by every kernel file (resolved into each at build time).
 * OpenCL C 1.2, float32. */
#ifndef SOAK_COMMON_H
#define SOAK_COMMON_H

/* Grid of cubic cells of edge `cell` from `origin`; dims.xyz cells per axis,
 * bits.xyz = bits per axis of the cell key, bits.w = their sum (<= 32). */

/* Cell of a position, clamped into the grid.  NaN converts to 0 (saturating
 * conversion), +-inf saturate, so every particle lands in a valid cell. */
inline int4 soak_cell_of(float4 p, float4 origin, float inv_cell, int4 dims) {
  float4 g = (p - origin) * inv_cell;
  int4 c = (int4)(convert_int_sat_rtn(g.x), convert_int_sat_rtn(g.y), convert_int_sat_rtn(g.z), 0);
  return clamp(c, (int4)(0), dims - (int4)(1, 1, 1, 0));
}

/* Z-order (Morton) key with per-axis bit counts: bit l of x, y, z are
 * interleaved while each axis still has bits, so a tall, thin grid wastes no
 * key bits and cells close in space stay close in the key. */
inline uint soak_cell_key(int4 c, uint4 bits) {
  uint key = 0u, pos = 0u;
  uint maxb = max(bits.x, max(bits.y, bits.z));
  for (uint l = 0u; l < maxb; ++l) {
    if (l < bits.x) { key |= (((uint)c.x >> l) & 1u) << pos; ++pos; }
    if (l < bits.y) { key |= (((uint)c.y >> l) & 1u) << pos; ++pos; }
    if (l < bits.z) { key |= (((uint)c.z >> l) & 1u) << pos; ++pos; }
  }
  return key;
}

inline int4 soak_cell_coords(uint key, uint4 bits) {
  uint x = 0u, y = 0u, z = 0u, pos = 0u;
  uint maxb = max(bits.x, max(bits.y, bits.z));
  for (uint l = 0u; l < maxb; ++l) {
    if (l < bits.x) { x |= ((key >> pos) & 1u) << l; ++pos; }
    if (l < bits.y) { y |= ((key >> pos) & 1u) << l; ++pos; }
    if (l < bits.z) { z |= ((key >> pos) & 1u) << l; ++pos; }
  }
  return (int4)((int)x, (int)y, (int)z, 0);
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

#endif
