/* Sorting-based neighbour search (Green 2008; Ihmsen et al. 2011, "compact
 * hashing"): cell keys in Z-order, a stable radix sort, particle reorder, the
 * occupied cells compacted (memory O(particles), not O(domain)), and per
 * occupied cell the index ranges of its 27 neighbour cells in a target set.
 * "sorted" = the set's order after the sort; "user" = the caller's order. */
#include "common.h"

/* pos (user) -> keys[i] = cell key, vals[i] = i, flags[i] = 0 inside, 1 outside, 2 non-finite. */
__kernel void ns_keys(__global const float4* pos, uint n, float4 origin, float inv_cell, int4 dims,
                      __constant const uint* spread, uint coord_bytes, float4 domain_max, __global uint* keys, __global uint* vals,
                      __global uint* flags) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 p = pos[i];
  keys[i] = soak_cell_key(soak_cell_of(p, origin, inv_cell, dims), spread, coord_bytes);
  vals[i] = i;
  /* vector relations give -1 for true (OpenCL C 6.3.d) */
  int4 below = isless(p, origin), above = isgreater(p, domain_max), finite = isfinite(p);
  uint outside = (uint)(below.x | below.y | below.z | above.x | above.y | above.z) & 1u;
  uint nonfinite = (uint)(~(finite.x & finite.y & finite.z)) & 1u;
  flags[i] = nonfinite ? 2u : outside;
}

/* perm (sorted -> user), src (user) -> dst (sorted): dst[i] = src[perm[i]]. */
#define SOAK_GATHER(name, type)                                                               \
  __kernel void name(__global const uint* perm, __global const type* src, uint n, __global type* dst) { \
    uint i = get_global_id(0);                                                                \
    if (i < n) dst[i] = src[perm[i]];                                                         \
  }
SOAK_GATHER(ns_gather_float4, float4)
SOAK_GATHER(ns_gather_float, float)
SOAK_GATHER(ns_gather_uint, uint)

/* perm, src (sorted) -> dst (user): dst[perm[i]] = src[i]; perm is a bijection, so no two
 * work-items write one element. */
__kernel void ns_scatter_float(__global const uint* perm, __global const float* src, uint n,
                               __global float* dst) {
  uint i = get_global_id(0);
  if (i < n) dst[perm[i]] = src[i];
}

/* keys (sorted) -> heads[i] = 1 where a new cell starts. */
__kernel void ns_heads(__global const uint* keys, uint n, __global uint* heads) {
  uint i = get_global_id(0);
  if (i < n) heads[i] = (i == 0u || keys[i] != keys[i - 1u]) ? 1u : 0u;
}

/* keys, heads, exclusive scan of heads (sorted) -> particle_cell[i], and per
 * occupied cell c: cell_key[c], cell_range[c] = (first, one past last). */
__kernel void ns_cells(__global const uint* keys, __global const uint* heads, __global const uint* scanned,
                       uint n, __global uint* particle_cell, __global uint* cell_key,
                       __global uint2* cell_range) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint head = heads[i];
  uint c = scanned[i] + head - 1u;
  particle_cell[i] = c;
  uint k = keys[i];
  if (head) {
    cell_key[c] = k;
    cell_range[c].x = i;
  }
  if (i == n - 1u || keys[i + 1u] != k) cell_range[c].y = i + 1u;
}

#define SOAK_EMPTY_SLOT 0xFFFFFFFFu

/* Fibonacci hashing of a cell key into 2^hash_bits slots. */
inline uint ns_slot(uint key, uint hash_bits) {
  return hash_bits == 0u ? 0u : (key * 2654435761u) >> (32u - hash_bits);
}

/* cell_key[0..nc) -> hash[slot] = cell index, open addressing with linear
 * probing.  The integer atomic makes slot placement depend on timing, but a
 * lookup returns the same cell however the slots were filled, so every result
 * downstream is reproducible bit for bit. hash is pre-filled with SOAK_EMPTY_SLOT. */
__kernel void ns_hash_insert(__global const uint* cell_key, uint nc, uint hash_bits,
                             __global volatile uint* hash) {
  uint c = get_global_id(0);
  if (c >= nc) return;
  uint mask = (1u << hash_bits) - 1u;
  uint slot = ns_slot(cell_key[c], hash_bits);
  while (atomic_cmpxchg(&hash[slot], SOAK_EMPTY_SLOT, c) != SOAK_EMPTY_SLOT) slot = (slot + 1u) & mask;
}

/* index of the cell with `key` in (cell_key, hash), or SOAK_EMPTY_SLOT. */
inline uint ns_find(uint key, __global const uint* cell_key, __global const uint* hash, uint hash_bits) {
  uint mask = (1u << hash_bits) - 1u;
  uint slot = ns_slot(key, hash_bits);
  for (;;) {
    uint c = hash[slot];
    if (c == SOAK_EMPTY_SLOT || cell_key[c] == key) return c;
    slot = (slot + 1u) & mask;
  }
}

/* query cell_key/cell_range/pos (sorted, nq cells), target cell_key/cell_range/hash
 * (nt cells) -> table[c * 27 + k] = target index range of neighbour cell k of query cell c. */
__kernel void ns_table(__global const uint* q_cell_key, __global const uint2* q_cell_range,
                       __global const float4* q_pos, uint nq, __global const uint* t_cell_key,
                       __global const uint2* t_cell_range, __global const uint* t_hash, uint t_hash_bits,
                       uint nt, float4 origin, float inv_cell, int4 dims, uint4 masks,
                       __global uint2* table) {
  uint c = get_global_id(0);
  if (c >= nq) return;
  uint key = q_cell_key[c];
  /* the cell's coordinates, from any of its particles (all clamp to it) */
  int4 cc = soak_cell_of(q_pos[q_cell_range[c].x], origin, inv_cell, dims);
  uint k = 0u;
  for (int dz = -1; dz <= 1; ++dz) {
    uint kz = soak_key_axis_step(key, masks.z, dz);
    for (int dy = -1; dy <= 1; ++dy) {
      uint kyz = kz | soak_key_axis_step(key, masks.y, dy);
      for (int dx = -1; dx <= 1; ++dx, ++k) {
        int4 nb = cc + (int4)(dx, dy, dz, 0);
        uint2 range = (uint2)(0u, 0u);
        if (all(nb.xyz >= (int3)(0)) && all(nb.xyz < dims.xyz) && nt > 0u) {
          uint t = ns_find(kyz | soak_key_axis_step(key, masks.x, dx), t_cell_key, t_hash, t_hash_bits);
          if (t != SOAK_EMPTY_SLOT) range = t_cell_range[t];
        }
        table[c * 27u + k] = range;
      }
    }
  }
}

/* query pos/particle_cell (sorted), table, target pos/mass (sorted) -> out[i] =
 * sum_j m_j W(|xi - xj|, h) over |xi - xj| < h (the density-like pass). */
__kernel void ns_density(__global const float4* qpos, __global const uint* qcell, uint n,
                         __global const uint2* table, __global const float4* tpos,
                         __global const float* tmass, float h, __global const uint* mask, uint masked,
                         __global float* out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (masked && mask[i + 1u] == mask[i]) { /* not asked for: 0 */
    out[i] = 0.0f;
    return;
  }
  float4 xi = qpos[i];
  float h2 = h * h, sum = 0.0f;
  __global const uint2* row = table + qcell[i] * 27u;
  for (uint k = 0u; k < 27u; ++k) {
    uint2 r = row[k];
    for (uint j = r.x; j < r.y; ++j) {
      float4 d = xi - tpos[j];
      float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
      if (r2 < h2) sum += tmass[j] * soak_cubic_w(sqrt(r2), h);
    }
  }
  out[i] = sum;
}

/* The neighbours of query i (sorted order) among the targets within h: their count, and
 * their indices written from list[o] on, in cell-table order. */
inline uint ns_count_one(float4 xi, __global const uint2* row, __global const float4* tpos, float h2) {
  uint cnt = 0u;
  for (uint k = 0u; k < 27u; ++k) {
    uint2 r = row[k];
    for (uint j = r.x; j < r.y; ++j) {
      float4 d = xi - tpos[j];
      cnt += (d.x * d.x + d.y * d.y + d.z * d.z < h2) ? 1u : 0u;
    }
  }
  return cnt;
}
inline void ns_fill_one(float4 xi, __global const uint2* row, __global const float4* tpos, float h2, uint o,
                        __global uint* list) {
  for (uint k = 0u; k < 27u; ++k) {
    uint2 r = row[k];
    for (uint j = r.x; j < r.y; ++j) {
      float4 d = xi - tpos[j];
      if (d.x * d.x + d.y * d.y + d.z * d.z < h2) list[o++] = j;
    }
  }
}

/* query pos/particle_cell (sorted), table, target pos (sorted) -> counts[i] = neighbours of i. */
__kernel void ns_count(__global const float4* qpos, __global const uint* qcell, uint n,
                       __global const uint2* table, __global const float4* tpos, float h2,
                       __global uint* counts) {
  uint i = get_global_id(0);
  if (i >= n) return;
  counts[i] = ns_count_one(qpos[i], table + qcell[i] * 27u, tpos, h2);
}

/* as ns_count, with offsets = exclusive scan of counts -> list[offsets[i] ..) =
 * target indices (sorted) of i's neighbours, in cell-table order. */
__kernel void ns_fill(__global const float4* qpos, __global const uint* qcell, uint n,
                      __global const uint2* table, __global const float4* tpos, float h2,
                      __global const uint* offsets, __global uint* list) {
  uint i = get_global_id(0);
  if (i >= n) return;
  ns_fill_one(qpos[i], table + qcell[i] * 27u, tpos, h2, offsets[i], list);
}

/* ns_count and ns_fill for only the i whose range in mask (another list's offsets) is
 * non-empty; the others get none. */
__kernel void ns_count_masked(__global const float4* qpos, __global const uint* qcell, uint n,
                              __global const uint2* table, __global const float4* tpos, float h2,
                              __global const uint* mask, __global uint* counts) {
  uint i = get_global_id(0);
  if (i >= n) return;
  counts[i] = mask[i + 1u] == mask[i] ? 0u : ns_count_one(qpos[i], table + qcell[i] * 27u, tpos, h2);
}
__kernel void ns_fill_masked(__global const float4* qpos, __global const uint* qcell, uint n,
                             __global const uint2* table, __global const float4* tpos, float h2,
                             __global const uint* mask, __global const uint* offsets, __global uint* list) {
  uint i = get_global_id(0);
  if (i >= n || mask[i + 1u] == mask[i]) return;
  ns_fill_one(qpos[i], table + qcell[i] * 27u, tpos, h2, offsets[i], list);
}

/* query pos (sorted), offsets (n + 1), list, target pos/mass (sorted) -> out[i],
 * the density-like pass over compact lists. */
__kernel void ns_density_list(__global const float4* qpos, uint n, __global const uint* offsets,
                              __global const uint* list, __global const float4* tpos,
                              __global const float* tmass, float h, __global float* out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = qpos[i];
  float sum = 0.0f;
  for (uint o = offsets[i]; o < offsets[i + 1u]; ++o) {
    uint j = list[o];
    float4 d = xi - tpos[j];
    sum += tmass[j] * soak_cubic_w(sqrt(d.x * d.x + d.y * d.y + d.z * d.z), h);
  }
  out[i] = sum;
}

/* flags[0..n) (any order) -> partial[w] = (outside, non-finite) counts of chunk w. */
__kernel void ns_count_flags(__global const uint* flags, uint n, uint chunk, uint W,
                             __global uint2* partial) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  uint2 c = (uint2)(0u, 0u);
  for (uint i = begin; i < end; ++i) {
    uint f = flags[i];
    c.x += f == 1u ? 1u : 0u;
    c.y += f == 2u ? 1u : 0u;
  }
  partial[w] = c;
}
