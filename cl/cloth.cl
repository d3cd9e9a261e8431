/* Mass-spring cloth (Provot 1995 springs, semi-implicit Euler substeps as the
 * seed paper's "previous technique").  Node arrays in mesh order; springs in
 * a per-node CSR (every spring listed at both ends), so each node gathers its
 * own force: no atomics, bitwise reproducible. */
#include "common.h"

/* x, v, mass (solid + liquid), springs of i: adj_off/adj_node/adj_rest/adj_k, pinned, f_ext ->
 * x_out, v_out after one substep: v += dt (F/m + g), x += dt v; pinned nodes at pin_x0 + pin_d, moving
 * at pin_v (pin_x0 = x without moving pins, pin_d = pin_v = 0).
 * F_i = f_ext_i (the fluid's, held for the step) + sum_j k (|x_ij| - L) x_ij/|x_ij| + c ((v_j - v_i) . e) e with x_ij = x_j - x_i, e = x_ij/|x_ij|,
 * minus air damping d v_i (per unit mass). */
__kernel void cloth_substep(__global const float4* x, __global const float4* v, __global const float* m_solid,
                            __global const float* m_liquid, __global const uint* adj_off,
                            __global const uint* adj_node, __global const float* adj_rest,
                            __global const float* adj_k, __global const uint* pinned,
                            __global const float4* f_ext, uint n, float4 g,
                            __global const float4* pin_x0, float4 pin_d, float4 pin_v,
                            float spring_damping, float air_damping, float dt, __global float4* x_out,
                            __global float4* v_out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], vi = v[i];
  if (pinned[i]) {
    x_out[i] = pin_x0[i] + pin_d;
    v_out[i] = pin_v;
    return;
  }
  float4 f = f_ext[i];
  for (uint o = adj_off[i]; o < adj_off[i + 1u]; ++o) {
    uint j = adj_node[o];
    float4 d = x[j] - xi;
    float len = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    if (len <= 0.0f || adj_k[o] == 0.0f) continue; /* k = 0: no spring, so no dashpot either */
    float4 e = d / len;
    f += (adj_k[o] * (len - adj_rest[o]) + spring_damping * dot(v[j] - vi, e)) * e;
  }
  float mi = m_solid[i] + m_liquid[i];
  float4 vn = vi + dt * (f / mi + g - air_damping * vi);
  vn.w = 0.0f;
  v_out[i] = vn;
  x_out[i] = xi + dt * vn;
}

/* x, v, springs (any order) -> partial[w] over chunk w of nodes: (max |v|, non-finite
 * count, max spring strain |len - L| / L, 0). */
__kernel void cloth_health(__global const float4* x, __global const float4* v, __global const uint* adj_off,
                           __global const uint* adj_node, __global const float* adj_rest, uint n, uint chunk,
                           uint W, __global float4* partial) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  float vmax = 0.0f, bad = 0.0f, strain = 0.0f;
  for (uint i = begin; i < end; ++i) {
    float4 xi = x[i], vi = v[i];
    int4 fx = isfinite(xi), fv = isfinite(vi);
    if ((fx.x & fx.y & fx.z & fv.x & fv.y & fv.z) == 0) {
      bad += 1.0f;
      continue;
    }
    vmax = fmax(vmax, length(vi.xyz));
    for (uint o = adj_off[i]; o < adj_off[i + 1u]; ++o) {
      float4 d = x[adj_node[o]] - xi;
      float len = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
      strain = fmax(strain, fabs(len - adj_rest[o]) / adj_rest[o]);
    }
  }
  partial[w] = (float4)(vmax, bad, strain, 0.0f);
}

/* XPBD (Macklin, Mueller & Chentanez 2016) with Jacobi iterations: each spring is the
 * constraint C = |x_a - x_b| - L with compliance 1/k.  Substep: predict, iterate on the
 * displacement d (springs compute their own multiplier update, nodes gather their springs'
 * corrections), then v = d / h and x += d, then the dashpots' velocity solve (with spring
 * damping).  Unconditionally stable in h; too few iterations make the cloth softer, never
 * unstable. */

/* x, v, pinned, f_ext, inverse mass -> v += h (g + w f_ext - air v), the substep's displacement
 * d = h v (pinned nodes: v = pin_v, d = pin_x0 + pin_d - x, where their inverse mass 0 keeps
 * them).  The iterations move d, not x: a displacement keeps its float precision however far the
 * cloth is from the origin, where x + h v would round it to the coordinates' float32 steps and
 * v = (x - x_prev) / h divide that rounding by h (a stiff light sheet at z = 0.5 m with 0.1 ms
 * substeps read 5.9x its weight on its pins; docs/benchmarks.md). */
__kernel void cloth_xpbd_predict(__global const float4* x, __global float4* v, __global float4* d,
                                 __global const uint* pinned, __global const float4* f_ext,
                                 __global const float* inv_mass, uint n, float4 g,
                                 __global const float4* pin_x0, float4 pin_d, float4 pin_v, float air_damping,
                                 float h) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (pinned[i]) {
    v[i] = pin_v;
    d[i] = (pin_x0[i] + pin_d) - x[i];
    return;
  }
  float4 vi = v[i];
  vi += h * (g + inv_mass[i] * f_ext[i] - air_damping * vi);
  vi.w = 0.0f;
  v[i] = vi;
  d[i] = h * vi;
}

/* Spring s's inverse-mass sum and, from the vector between its ends (a - b), its length and unit
 * direction n: false where it carries nothing (coincident ends, both ends pinned, or k = 0:
 * compliance inf, or 1/k over h^2 beyond a float; inf * 0 would be NaN). */
inline bool cloth_spring_geometry(float4 ab, __global const uint2* ends, __global const float* inv_mass, float at,
                                  uint s, float4* n, float* len, float* wsum) {
  uint2 e = ends[s];
  *len = sqrt(ab.x * ab.x + ab.y * ab.y + ab.z * ab.z);
  *wsum = inv_mass[e.x] + inv_mass[e.y];
  if (*len <= 0.0f || *wsum <= 0.0f || isinf(at)) return false;
  *n = ab / *len;
  return true;
}

/* x (the substep's start), d, springs (a, b, rest, compliance), inverse masses, lambda -> for
 * spring s, with its ends at x + d: dl = (-C - at lambda_s) / (w_a + w_b + at) with
 * at = compliance / h^2 (XPBD, Macklin et al. 2016 eq. 18), scaled by beta_s (1 / the larger
 * spring count of its ends: under-relaxed Jacobi, same fixed point); lambda_s += dl,
 * corr_s = dl * n with n the unit vector from end b to end a (at x + d), moved_s += corr_s (the substep's sum: its force on end a is moved_s / h^2, the pins'
 * measure).  ab0: x_a - x_b, written when `first`, read after.  The dashpots are not here
 * (cloth_xpbd_dashpots). */
__kernel void cloth_xpbd_springs(__global const float4* x, __global const float4* d, __global float4* ab0,
                                 uint first, __global const uint2* ends, __global const float* rest,
                                 __global const float* compliance, __global const float* beta,
                                 __global const float* inv_mass, __global float* lambda, __global float4* corr,
                                 __global float4* moved_sum, uint springs, float h, float omega,
                                 __global float* lambda_km1, __global float4* moved_km1) {
  uint s = get_global_id(0);
  if (s >= springs) return;
  float at = compliance[s] / (h * h);
  float4 n;
  float len, wsum;
  float lk = lambda[s], lo = lambda_km1[s];
  float4 mk = moved_sum[s], mo = moved_km1[s];
  lambda_km1[s] = lk;
  moved_km1[s] = mk;
  uint2 e = ends[s];
  /* x_a - x_b, once a substep (the first iteration; x does not move during the iterations) */
  float4 ab = first ? x[e.x] - x[e.y] : ab0[s];
  if (first) ab0[s] = ab;
  if (!cloth_spring_geometry(ab + (d[e.x] - d[e.y]), ends, inv_mass, at, s, &n, &len, &wsum)) {
    corr[s] = (float4)(0.0f);
    return;
  }
  float dl = beta[s] * (-(len - rest[s]) - at * lk) / (wsum + at);
  corr[s] = dl * n;
  /* Chebyshev (cloth_xpbd_gather): the multipliers and the pins' sums are extrapolated as the
   * displacements are, so d = d~ + W sum(moved) holds at every iteration */
  lambda[s] = omega == 1.0f ? lk + dl : omega * (lk + dl - lo) + lo;
  moved_sum[s] = omega == 1.0f ? mk + dl * n : omega * (mk + dl * n - mo) + mo;
}

/* x, v, springs, inverse masses, dashpot c, J (the substep's impulse so far) -> one Jacobi
 * iteration of the dashpots' backward-Euler solve, each a dashpot c in parallel with its spring:
 * J_s + h c r_s(v) = 0 with r = n . (v_a - v_b), n = (x_a - x_b) / |x_a - x_b|, the impulse on
 * end a: dJ = -beta_s (h c r + J_s) / (1 + h c (w_a + w_b)); corr_s = dJ n (the gather adds
 * w_i dJ to v_i).  Chebyshev as the springs (cloth_xpbd_springs), on J and v.  In the last
 * iteration moved_s += h J n (force J / h on end a, the pins' measure).  A velocity solve after
 * the springs' rather than XPBD's constraint damping (Macklin et al. 2016 eq. 26): that divides
 * each iteration's step by 1 + c compliance / h, so a sheet with few iterations sagged up to
 * 3.6 times deeper than its springs (docs/benchmarks.md). */
__kernel void cloth_xpbd_dashpots(__global const float4* x, __global const float4* v, __global const uint2* ends,
                                  __global const float* compliance, __global const float* beta,
                                  __global const float* inv_mass, __global float4* corr,
                                  __global float4* moved_sum, uint springs, float h, float dashpot,
                                  __global float* jsum, __global float* jsum_km1, uint first, uint last,
                                  float omega) {
  uint s = get_global_id(0);
  if (s >= springs) return;
  float4 n;
  float len, wsum;
  uint2 e = ends[s];
  if (!cloth_spring_geometry(x[e.x] - x[e.y], ends, inv_mass, compliance[s], s, &n, &len, &wsum)) {
    corr[s] = (float4)(0.0f); /* k = 0 springs carry no dashpot */
    jsum[s] = 0.0f;
    jsum_km1[s] = 0.0f;
    return;
  }
  float4 dv = v[e.x] - v[e.y];
  float r = n.x * dv.x + n.y * dv.y + n.z * dv.z;
  float hc = h * dashpot;
  float jk = first ? 0.0f : jsum[s], jo = first ? 0.0f : jsum_km1[s];
  float dJ = -beta[s] * (hc * r + jk) / (1.0f + hc * wsum);
  corr[s] = dJ * n;
  float jn = omega == 1.0f ? jk + dJ : omega * (jk + dJ - jo) + jo;
  jsum_km1[s] = jk;
  jsum[s] = jn;
  if (last) moved_sum[s] += (h * jn) * n;
}

/* corr (per spring), node -> spring CSR (node_spring, with the node at end a or b) ->
 * x_i += w_i * sum of its springs' corrections (+ at end a, - at end b); x is the springs'
 * displacements d, or v for the dashpots' impulses. */
__kernel void cloth_xpbd_gather(__global float4* x, __global const uint* adj_off,
                                __global const uint* adj_spring, __global const uint2* ends,
                                __global const float4* corr, __global const float* inv_mass, uint n,
                                float omega, __global float4* x_km1) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float w = inv_mass[i];
  if (w == 0.0f) return;
  float4 dx = (float4)(0.0f);
  for (uint o = adj_off[i]; o < adj_off[i + 1u]; ++o) {
    uint s = adj_spring[o];
    dx += ends[s].x == i ? corr[s] : -corr[s];
  }
  dx.w = 0.0f;
  /* Chebyshev semi-iteration (Wang 2015): x_k+1 = omega (x_k + w dx - x_k-1) + x_k-1 */
  float4 xk = x[i], xo = x_km1[i];
  x_km1[i] = xk;
  x[i] = omega == 1.0f ? xk + w * dx : omega * (xk + w * dx - xo) + xo;
}

/* x, d, pinned -> v = d / h, x += d (pinned nodes: x = pin_x0 + pin_d, exactly where they go, and
 * v = pin_v, the step's, as the other integrators: d / h of a moving pin is a difference of float
 * coordinates over h). */
__kernel void cloth_xpbd_velocity(__global float4* x, __global const float4* d, __global float4* v,
                                  __global const uint* pinned, __global const float4* pin_x0, float4 pin_d,
                                  float4 pin_v, uint n, float h) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (pinned[i]) {
    v[i] = pin_v;
    x[i] = pin_x0[i] + pin_d;
    return;
  }
  float4 di = d[i];
  v[i] = di / h;
  x[i] = x[i] + di;
}

/* Velocity filter of a contact with outward normal nrm (Bridson et al. 2002, 7.2): an
 * approaching normal part dv_n goes, and with Coulomb friction up to mu |dv_n| of the
 * tangential part. */
inline float4 cloth_contact_filter(float4 vi, float4 nrm, float mu) {
  float vn = dot(vi, nrm);
  if (vn >= 0.0f) return vi;
  float4 vt = vi - vn * nrm;
  float t = length(vt.xyz);
  float keep = t > 0.0f ? fmax(0.0f, 1.0f - mu * (-vn) / t) : 0.0f;
  return keep * vt;
}

/* A node's wet contact (docs/porous.md "Wet contact"): its saturation s = m_liquid / capacity
 * (0 without a capacity: dry) gives .x = mu(s) = mu + (mu_wet - mu) L(s), L Chen et al. 2012's
 * logistic of slope 10 about s_half rescaled to 0 at s = 0 and 1 at s = 1 (so mu(0) = mu, the
 * dry one, and mu(1) = mu_wet), and .y = the capillary pull toward a shape within reach,
 * p_adh min(s, 1) A / m (m/s^2; A the node's rest area, m its mass with the liquid). */
inline float2 cloth_wet(uint i, uint wet, __global const float* m_liq, __global const float* m_solid,
                        __global const float* cap, __global const float* area, float mu, float mu_wet,
                        float s_half, float p_adh) {
  if (!wet || !(cap[i] > 0.0f)) return (float2)(mu, 0.0f);
  float s = clamp(m_liq[i] / cap[i], 0.0f, 1.0f);
  float l0 = 1.0f / (1.0f + exp(10.0f * s_half)), l1 = 1.0f / (1.0f + exp(-10.0f * (1.0f - s_half)));
  float l = (1.0f / (1.0f + exp(-10.0f * (s - s_half))) - l0) / (l1 - l0);
  return (float2)(mu + (mu_wet - mu) * l, p_adh * s * area[i] / (m_solid[i] + m_liq[i]));
}

/* x, v, pinned, shapes -> nodes closer than `thickness` to a static shape (two float4
 * each: (a.xyz, kind), (b.xyz, 0); kind 1 box [a, b], 2 sphere centre a radius b.x,
 * 3 half-space through a with outward normal b, 4 the inside of box [a, b], a container)
 * are moved out to that distance; the
 * velocity loses its inward normal part dv_n and, Coulomb, up to mu |dv_n| of its
 * tangential part (Bridson et al. 2002, the velocity filter of section 7.2). */
__kernel void cloth_collide(__global float4* x, __global float4* v, __global const uint* pinned, uint n,
                            __global const float4* shapes, uint n_shapes, float thickness, float mu0, uint wet,
                            __global const float* m_liq, __global const float* m_solid, __global const float* cap,
                            __global const float* area, float mu_wet, float s_half, float p_adh, float reach,
                            float h) {
  uint i = get_global_id(0);
  if (i >= n || pinned[i]) return;
  float4 xi = x[i], vi = v[i];
  /* wet: friction mu(s), and within `reach` beyond the thickness a pull of a h toward the shape */
  float2 w = cloth_wet(i, wet, m_liq, m_solid, cap, area, mu0, mu_wet, s_half, p_adh);
  float mu = w.x, pull = w.y > 0.0f ? w.y * h : 0.0f;
  float r = pull > 0.0f ? reach : 0.0f;
  for (uint s = 0u; s < n_shapes; ++s) {
    float4 a = shapes[2u * s], b = shapes[2u * s + 1u];
    float4 nrm = (float4)(0.0f);
    float depth = -1.0f; /* > 0: penetration below `thickness` */
    if (a.w == 2.0f) {
      float4 d = (float4)(xi.xyz - a.xyz, 0.0f);
      float len = length(d.xyz);
      depth = b.x + thickness - len;
      nrm = len > 0.0f ? d / len : (float4)(0.0f, 0.0f, 1.0f, 0.0f);
    } else if (a.w == 3.0f) {
      nrm = (float4)(b.xyz, 0.0f);
      depth = thickness - dot((float4)(xi.xyz - a.xyz, 0.0f), nrm);
    } else if (a.w == 1.0f) {
      /* inside the box grown by thickness (and the pull's reach): out through the nearest face */
      float4 lo = (float4)(a.xyz - thickness - r, 0.0f), hi = (float4)(b.xyz + thickness + r, 0.0f);
      if (xi.x > lo.x && xi.y > lo.y && xi.z > lo.z && xi.x < hi.x && xi.y < hi.y && xi.z < hi.z) {
        float dd[6] = {xi.x - lo.x, hi.x - xi.x, xi.y - lo.y, hi.y - xi.y, xi.z - lo.z, hi.z - xi.z};
        uint best = 0u;
        for (uint k = 1u; k < 6u; ++k)
          if (dd[k] < dd[best]) best = k;
        depth = dd[best] - r;
        float sign = (best & 1u) ? 1.0f : -1.0f;
        nrm = (float4)(best / 2u == 0u ? sign : 0.0f, best / 2u == 1u ? sign : 0.0f, best / 2u == 2u ? sign : 0.0f, 0.0f);
      }
    } else if (a.w == 4.0f) {
      /* container: the deepest of the six walls the node is too close to */
      float dd[6] = {a.x + thickness - xi.x, xi.x - (b.x - thickness), a.y + thickness - xi.y,
                     xi.y - (b.y - thickness), a.z + thickness - xi.z, xi.z - (b.z - thickness)};
      uint best = 0u;
      for (uint k = 1u; k < 6u; ++k)
        if (dd[k] > dd[best]) best = k;
      depth = dd[best];
      float sign = (best & 1u) ? -1.0f : 1.0f;
      nrm = (float4)(best / 2u == 0u ? sign : 0.0f, best / 2u == 1u ? sign : 0.0f, best / 2u == 2u ? sign : 0.0f, 0.0f);
    }
    if (depth > -r && depth <= 0.0f) vi -= pull * nrm; /* wet, near: the capillary pull */
    if (depth <= 0.0f) continue;
    xi += depth * nrm;
    vi = cloth_contact_filter(vi, nrm, mu);
  }
  xi.w = 0.0f;
  vi.w = 0.0f;
  x[i] = xi;
  v[i] = vi;
}

/* Self-collision as particle repulsion between nodes.  In the sorted order of the
 * neighbour search's node set (perm: sorted -> node): node i and each listed j
 * that were more than 2d apart at rest (not neighbours in the fabric) and are now
 * closer than d are pushed apart, half the overlap each, and lose their approaching
 * relative normal velocity, half each.  Wet (cloth-cloth capillary adhesion, Lin 2014's
 * saturation-gated attraction): a node with partners in [d, d + reach) is pulled toward them
 * by p_adh min(s_i, s_j) A_i / m_i h (averaged over them: one film's pull per node, as against
 * a shape).  x, v (node order) -> x_out, v_out. */
__kernel void cloth_self_repel(__global const float4* x, __global const float4* v, __global const float4* rest_x,
                               __global const uint* pinned, __global const uint* perm, __global const uint* off,
                               __global const uint* idx, uint n, float d, uint wet, __global const float* m_liq,
                               __global const float* m_solid, __global const float* cap, __global const float* area,
                               float p_adh, float reach, float h, __global float4* x_out, __global float4* v_out) {
  uint q = get_global_id(0);
  if (q >= n) return;
  uint i = perm[q];
  float4 xi = x[i], vi = v[i], ri = rest_x[i];
  float4 dx = (float4)(0.0f), dv = (float4)(0.0f), pull = (float4)(0.0f);
  uint films = 0u;
  float si = (wet && p_adh > 0.0f && cap[i] > 0.0f) ? clamp(m_liq[i] / cap[i], 0.0f, 1.0f) : 0.0f;
  if (!pinned[i]) {
    for (uint o = off[q]; o < off[q + 1u]; ++o) {
      uint j = perm[idx[o]];
      if (j == i) continue;
      float4 r0 = ri - rest_x[j];
      if (dot(r0.xyz, r0.xyz) <= 4.0f * d * d) continue; /* fabric neighbours */
      float4 e = xi - x[j];
      float len = length(e.xyz);
      if (len <= 0.0f) continue;
      float4 nrm = (float4)(e.xyz / len, 0.0f);
      if (len >= d) {
        /* not within the same layer: a pull reaches to d + reach, so its partners were farther apart at rest */
        if (si > 0.0f && len < d + reach && dot(r0.xyz, r0.xyz) > 4.0f * (d + reach) * (d + reach)) {
          float sj = cap[j] > 0.0f ? clamp(m_liq[j] / cap[j], 0.0f, 1.0f) : 0.0f;
          pull -= fmin(si, sj) * nrm;
          ++films;
        }
        continue;
      }
      dx += 0.5f * (d - len) * nrm;
      float vrel = dot(vi - v[j], nrm);
      if (vrel < 0.0f) dv -= 0.5f * vrel * nrm;
    }
  }
  if (films > 0u) dv += pull * (p_adh * area[i] / ((m_solid[i] + m_liq[i]) * (float)films)) * h;
  x_out[i] = xi + dx;
  v_out[i] = vi + dv;
}

/* Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection, 5.1.5). */
inline float4 cloth_closest_on_triangle(float4 p, float4 a, float4 b, float4 c) {
  float4 ab = b - a, ac = c - a, ap = p - a;
  float d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0.0f && d2 <= 0.0f) return a;
  float4 bp = p - b;
  float d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0.0f && d4 <= d3) return b;
  float vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0f && d1 >= 0.0f && d3 <= 0.0f) return a + (d1 / (d1 - d3)) * ab;
  float4 cp = p - c;
  float d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0.0f && d5 <= d6) return c;
  float vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0f && d2 >= 0.0f && d6 <= 0.0f) return a + (d2 / (d2 - d6)) * ac;
  float va = d3 * d6 - d5 * d4;
  if (va <= 0.0f && (d4 - d3) >= 0.0f && (d5 - d6) >= 0.0f) return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  float den = 1.0f / (va + vb + vc);
  return a + ab * (vb * den) + ac * (vc * den);
}

/* x, v, pinned; static triangles (three float4 each) in a uniform grid (origin, cell, dims;
 * cell -> triangles CSR, each triangle in every cell its box grown by `thickness` touches)
 * -> a node closer than `thickness` to a triangle (a two-sided shell: planes and meshes)
 * is moved out to that distance on its own side, with cloth_collide's velocity filter; wet,
 * a node within `reach` beyond the thickness of the nearest triangle and touching none is
 * pulled toward it, once (one film, as against an analytic shape; the grid's cells then hold
 * the triangles within the thickness and the reach).  Each node reads its own cell only. */
__kernel void cloth_collide_mesh(__global float4* x, __global float4* v, __global const uint* pinned, uint n,
                                 __global const float4* tri, __global const uint* cell_off,
                                 __global const uint* cell_tri, float4 origin, float cell, uint4 dims,
                                 float thickness, float mu0, uint wet, __global const float* m_liq,
                                 __global const float* m_solid, __global const float* cap,
                                 __global const float* area, float mu_wet, float s_half, float p_adh, float reach,
                                 float h) {
  uint i = get_global_id(0);
  if (i >= n || pinned[i]) return;
  float4 xi = x[i], vi = v[i];
  float2 w = cloth_wet(i, wet, m_liq, m_solid, cap, area, mu0, mu_wet, s_half, p_adh); /* wet friction, pull */
  float mu = w.x, pull = w.y > 0.0f ? w.y * h : 0.0f;
  float r = pull > 0.0f ? reach : 0.0f;
  float near_len = thickness + r;
  float4 near_n = (float4)(0.0f);
  uint touched = 0u;
  float4 g = (xi - origin) / cell;
  /* written so that a NaN coordinate fails it too */
  if (!(g.x >= 0.0f && g.y >= 0.0f && g.z >= 0.0f && g.x < (float)dims.x && g.y < (float)dims.y && g.z < (float)dims.z))
    return;
  uint c = ((uint)g.z * dims.y + (uint)g.y) * dims.x + (uint)g.x;
  for (uint o = cell_off[c]; o < cell_off[c + 1u]; ++o) {
    uint t = cell_tri[o];
    float4 a = tri[3u * t], b = tri[3u * t + 1u], cc = tri[3u * t + 2u];
    float4 q = cloth_closest_on_triangle((float4)(xi.xyz, 0.0f), a, b, cc);
    float4 d = (float4)(xi.xyz - q.xyz, 0.0f);
    float len = length(d.xyz);
    if (len >= thickness) {
      if (len < near_len) near_len = len, near_n = d / len; /* the nearest film, beyond contact */
      continue;
    }
    touched = 1u;
    float4 nrm;
    if (len > 1e-7f * thickness) {
      nrm = d / len;
    } else { /* on the triangle: its normal (none for a degenerate one: skip it) */
      nrm = (float4)(cross((b - a).xyz, (cc - a).xyz), 0.0f);
      float nl = length(nrm.xyz);
      if (!(nl > 0.0f)) continue;
      nrm /= nl;
    }
    xi = (float4)(q.xyz + thickness * nrm.xyz, 0.0f);
    vi = cloth_contact_filter(vi, nrm, mu);
  }
  if (!touched && near_len < thickness + r) vi -= pull * near_n; /* wet, near: the capillary pull */
  xi.w = 0.0f;
  vi.w = 0.0f;
  x[i] = xi;
  v[i] = vi;
}

/* liquid quanta, hanging drops' mass, m_solid, pinned, quantum -> m_liquid_i = quanta_i * quantum
 * (+ hang_i with emission: the drops hanging from i's triangles, by their barycentric weights) and,
 * for XPBD, inv_mass_i = 0 if pinned else 1 / (m_solid_i + m_liquid_i): node mass = dry + liquid in
 * every kernel of both integrators, computed where the liquid lives (node order). */
__kernel void cloth_liquid_mass(__global const uint* quanta, __global const float* hang, uint hanging,
                                __global const float* m_solid, __global const uint* pinned, uint n, float quantum,
                                uint xpbd, __global float* m_liquid, __global float* inv_mass) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float ml = (float)quanta[i] * quantum;
  if (hanging) ml += hang[i];
  m_liquid[i] = ml;
  if (xpbd) inv_mass[i] = pinned[i] ? 0.0f : 1.0f / (m_solid[i] + ml);
}

/* pinned, pin_v -> v = pin_v on the pinned nodes (the step's pin velocity, before its first
 * substep: the springs' dashpots and the implicit solve see the pins as they will move). */
__kernel void cloth_pin_velocity(__global float4* v, __global const uint* pinned, uint n, float4 pin_v) {
  uint i = get_global_id(0);
  if (i >= n || !pinned[i]) return;
  v[i] = pin_v;
}
