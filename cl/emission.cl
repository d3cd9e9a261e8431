/* Emission of a porous cloth's excess liquid (seed paper eqs. 9-10 and its
 * emission rules; docs/porous.md "Emission").  Porous arrays named *_s are in
 * the porous set's sorted order (perm_p: sorted -> sampling), the others in
 * sampling order; fluid arrays in the fluid set's sorted order; nodes in mesh
 * order.  Lists: pf porous -> fluid, fp fluid -> porous, pb porous -> rigid
 * boundary, pp porous -> porous (sorted indices, the step's start; distances
 * are the current ones).
 *
 * Liquid moves in whole quanta: what a porous particle merges into a fluid
 * particle is decided once, on the fluid side (emission_merge), and found
 * again by the porous side in the fluid's list; a drop forwarded along the
 * cloth is gathered by its target; the nodes gather their losses through the
 * node -> particle map.  Nothing is scattered and there are no atomics. */
#include "common.h"

#define EMISSION_NONE 0xFFFFFFFFu

/* max(a - b, 0) for uints, in signed 64 bits and a mask: oclgrind lacks the saturating
 * subtraction (llvm.usub.sat) clang makes of `a > b ? a - b : 0` */
inline uint emission_sub0(uint a, uint b) {
  long d = (long)a - (long)b;
  return (uint)(d & ~(d >> 63));
}

/* cos of the angle between d and the unit-ish flow f (0 when either is zero) */
inline float emission_cos(float4 d, float4 f) {
  float a = length(d.xyz), b = length(f.xyz);
  return (a > 0.0f && b > 0.0f) ? dot(d.xyz, f.xyz) / (a * b) : 0.0f;
}

/* radius of a particle of q quanta (2^24 at the rest mass m0, radius r) */
inline float emission_radius(uint q, float r) { return r * cbrt((float)q * (1.0f / 16777216.0f)); }

/* node quanta, capacity quanta (s = 1), shares (w_pc / w'_c in 2^-24, eq. 9), corners, node v,
 * barycentric weights, drops (sampling order) -> per porous particle: offer[p] = each corner's share of its
 * node's excess max(0, q_c - cap_c) (eq. 10, floored: the shares of a node never exceed its
 * excess) and .w their sum; u_s[k] the velocity the liquid leaves with (the corners' by their
 * parts, the drop's at sum_c w_c v_c, as its mass sits on them: emission_hang); active_s[k] = 1
 * where it has any liquid to place. */
__kernel void emission_offer(__global const uint* node_q, __global const uint* cap_q, __global const uint4* share,
                             __global const uint4* corner, __global const float4* node_v,
                             __global const float4* weight, __global const float4* vp, __global const uint* drop,
                             __global const uint* perm_p,
                             uint np, __global uint4* offer, __global float4* u_s, __global uint* active_s) {
  uint k = get_global_id(0);
  if (k > np) return;
  if (k == np) { /* the exclusive scan's last element: the list mask's total */
    active_s[k] = 0u;
    return;
  }
  uint p = perm_p[k];
  uint4 c = corner[p], f = share[p];
  ulong e0 = emission_sub0(node_q[c.x], cap_q[c.x]);
  ulong e1 = emission_sub0(node_q[c.y], cap_q[c.y]);
  ulong e2 = emission_sub0(node_q[c.z], cap_q[c.z]);
  uint o0 = (uint)((e0 * f.x) >> 24), o1 = (uint)((e1 * f.y) >> 24), o2 = (uint)((e2 * f.z) >> 24);
  ulong sum = (ulong)o0 + o1 + o2;
  uint o = (uint)min(sum, (ulong)0x7FFFFFFFu);
  offer[p] = (uint4)(o0, o1, o2, o);
  uint d = drop[p];
  float4 b = weight[p];
  float4 vd = vp[p];
  float4 u = (float)o0 * node_v[c.x] + (float)o1 * node_v[c.y] + (float)o2 * node_v[c.z] + (float)d * vd;
  float all = (float)o + (float)d;
  u = all > 0.0f ? u / all : vd;
  u.w = 0.0f;
  u_s[k] = u;
  active_s[k] = (o > 0u || d > 0u) ? 1u : 0u;
}

/* porous x, active; fluid x, m, quanta; boundary x_b, psi_b; pf, pb, pp lists -> per active porous
 * particle: flow_s (eqs. 5-6: P' = -k_p sum V gradW over the fluid and the walls, plus g,
 * normalised), blocked_s (1: a wall particle within h in the cone theta_e around the flow, so
 * nothing leaves here but into fluid), target_s (the porous neighbour within h in the cone
 * nearest its axis, EMISSION_NONE if none: the drop is forwarded there, rule 3) and room_s
 * (the quanta the fluid particles in the cone may still take, to m_max).  With Darcy's rate
 * (darcy 1; absorption_darcy's (n, share)) the flow is Darcy's where it flows: out on the side
 * away from the one that gave (the pore flow turns sideways at a wall, and merged the liquid back
 * into the column it came from). */
__kernel void emission_direction(__global const float4* xp, __global const uint* perm_p, uint np,
                                 __global const uint* active_s, __global const float4* x, __global const float* m,
                                 __global const uint* quanta, __global const uint* pf_off, __global const uint* pf_idx,
                                 __global const float4* xb, __global const float* psi_b, __global const uint* pb_off,
                                 __global const uint* pb_idx, uint has_boundary, __global const uint* pp_off,
                                 __global const uint* pp_idx, float rho0, float h, float k_p, float4 g,
                                 float cos_e, uint q_pmax, __global const float4* darcy_s, uint darcy,
                                 __global float4* flow_s, __global uint* blocked_s,
                                 __global uint* target_s, __global float* room_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  blocked_s[k] = 0u;
  target_s[k] = EMISSION_NONE;
  room_s[k] = 0.0f;
  if (!active_s[k]) return;
  float4 xk = xp[perm_p[k]];
  float4 fl = soak_pore_flow(xk, k, x, m, pf_off, pf_idx, xb, psi_b, pb_off, pb_idx, has_boundary, rho0, h, k_p, g);
  if (darcy && darcy_s[k].w != 0.0f) fl = (float4)(darcy_s[k].w > 0.0f ? -darcy_s[k].xyz : darcy_s[k].xyz, 0.0f);
  flow_s[k] = fl;
  uint blocked = 0u;
  if (has_boundary)
    for (uint o = pb_off[k]; o < pb_off[k + 1u] && !blocked; ++o) {
      float4 d = xb[pb_idx[o]] - xk;
      d.w = 0.0f;
      if (length(d.xyz) < h && emission_cos(d, fl) > cos_e) blocked = 1u;
    }
  blocked_s[k] = blocked;
  uint best = EMISSION_NONE;
  float best_c = cos_e;
  for (uint o = pp_off[k]; o < pp_off[k + 1u]; ++o) {
    uint j = pp_idx[o];
    if (j == k) continue;
    float4 d = xp[perm_p[j]] - xk;
    d.w = 0.0f;
    if (length(d.xyz) >= h) continue;
    float c = emission_cos(d, fl);
    if (c > best_c || (c == best_c && best != EMISSION_NONE && j < best)) best_c = c, best = j;
  }
  target_s[k] = best;
  float room = 0.0f;
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    uint qi = quanta[i];
    if (qi == 0u || qi >= q_pmax) continue; /* 0: absorbed whole, leaving this step */
    float4 d = x[i] - xk;
    d.w = 0.0f;
    if (length(d.xyz) < h && emission_cos(d, fl) > cos_e) room += (float)(q_pmax - qi);
  }
  room_s[k] = room;
}

/* The quanta porous particle k offers fluid particle i in its cone: its liquid in
 * proportion to i's room among the cone's (a request, limited on the fluid side). */
inline float emission_request(float4 xi, uint qi, float4 xk, float4 fl, float avail, float room_k, float h,
                              float cos_e, uint q_pmax) {
  if (qi == 0u || qi >= q_pmax || room_k <= 0.0f || avail <= 0.0f) return 0.0f;
  float4 d = xi - xk;
  d.w = 0.0f;
  if (length(d.xyz) >= h || emission_cos(d, fl) <= cos_e) return 0.0f;
  return fmin(avail * (float)(q_pmax - qi) / room_k, (float)(q_pmax - qi));
}

/* fluid x, v, quanta, m; porous state (offer, drop, u_s, flow_s, room_s); fp lists -> pair_q[o]:
 * the quanta porous neighbour o merges into i (rule 1: up to m_max, decided here once:
 * requests scaled to i's room), quanta_i, m_i and v_i after (the liquid keeps its momentum). */
__kernel void emission_merge(__global const float4* x, __global float4* v, __global uint* quanta,
                             __global float* m, uint n, __global const uint* fp_off, __global const uint* fp_idx,
                             __global const float4* xp, __global const uint* perm_p,
                             __global const uint* active_s, __global const uint4* offer,
                             __global const uint* drop, __global const float4* u_s, __global const float4* flow_s,
                             __global const float* room_s, float h, float cos_e, uint q_pmax, float quantum,
                             __global uint* pair_q) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint o0 = fp_off[i], o1 = fp_off[i + 1u];
  uint qi = quanta[i];
  float4 xi = x[i];
  float req = 0.0f;
  for (uint o = o0; o < o1; ++o) {
    uint k = fp_idx[o], p = perm_p[k];
    if (!active_s[k]) continue;
    float avail = (float)offer[p].w + (float)drop[p];
    req += emission_request(xi, qi, xp[p], flow_s[k], avail, room_s[k], h, cos_e, q_pmax);
  }
  if (req <= 0.0f) {
    for (uint o = o0; o < o1; ++o) pair_q[o] = 0u;
    return;
  }
  float room = (float)(q_pmax - qi);
  float lambda = req > room ? room / req : 1.0f;
  ulong sum = 0;
  float4 pm = (float4)(0.0f);
  for (uint o = o0; o < o1; ++o) {
    uint k = fp_idx[o], p = perm_p[k];
    uint g = 0u;
    if (active_s[k]) {
      float avail = (float)offer[p].w + (float)drop[p];
      float r = emission_request(xi, qi, xp[p], flow_s[k], avail, room_s[k], h, cos_e, q_pmax);
      /* 1 - 1e-5: the floors stay below both the room and what k holds (its cone's room is a float sum) */
      g = (uint)floor(fmax(r * lambda * (1.0f - 1e-5f), 0.0f));
      g = min(g, (uint)min((ulong)offer[p].w + drop[p], (ulong)0xFFFFFFFFu));
    }
    pair_q[o] = g;
    sum += g;
    pm += ((float)g * quantum) * u_s[k];
  }
  if (sum == 0u) return;
  if ((ulong)qi + sum > (ulong)q_pmax) { /* cannot happen (the scale); refuse the merge rather than overfill */
    for (uint o = o0; o < o1; ++o) pair_q[o] = 0u;
    return;
  }
  uint after = qi + (uint)sum;
  float m_new = (float)after * quantum;
  float4 vi = v[i];
  float4 vn = vi + (pm - ((float)sum * quantum) * vi) / m_new;
  vn.w = 0.0f;
  v[i] = vn;
  quanta[i] = after;
  m[i] = m_new;
}

/* Coalescence of drops too small to fall (below m_min): porous particle k (holding `own`
 * quanta to place) joins the neighbour within h holding the most (ties: the lower index), if
 * that one holds more than k; a local largest keeps its drop and grows.  Real fabric holds far
 * less than one SPH particle per porous particle, so without this the excess would spread in
 * drops that never reach m_min.  A drop that may fall (k unblocked) does not join one a wall
 * blocks (it would run back: a blocked drop escapes to its unblocked neighbours).  Nor does it
 * join one that already holds a full particle (q_full = m_max): that one falls one particle a
 * step at most, once the last has cleared its spawn point, so a local largest that kept
 * gathering became a queue (the dripping hammock at K = 1e-10 held 0.15 kg of drops on ~70-100
 * of them, ~10 m0 each; with this 5 g, as the small drops form more sites).  EMISSION_NONE:
 * k keeps it. */
inline uint emission_gather(uint k, uint own, __global const float4* xp, __global const uint* perm_p,
                            __global const uint4* offer, __global const uint* drop, __global const uint* pp_off,
                            __global const uint* pp_idx, __global const uint* blocked_s, uint skip_blocked, float h,
                            uint q_full) {
  float4 xk = xp[perm_p[k]];
  uint best = EMISSION_NONE, best_q = own;
  for (uint o = pp_off[k]; o < pp_off[k + 1u]; ++o) {
    uint j = pp_idx[o];
    if (j == k || (skip_blocked && blocked_s[j])) continue;
    uint pj = perm_p[j];
    float4 d = xp[pj] - xk;
    d.w = 0.0f;
    if (length(d.xyz) >= h) continue;
    uint qj = (uint)min((ulong)offer[pj].w + drop[pj], (ulong)0xFFFFFFFFu);
    if (qj >= q_full) continue;
    if (qj > best_q || (qj == best_q && j < (best == EMISSION_NONE ? k : best))) best_q = qj, best = j;
  }
  return best;
}

/* A drop where a wall blocks the cone (rule 3) runs to the active, unblocked neighbour within h
 * holding the most (ties: the lower index), whatever its size: otherwise a blocked drop of m_min
 * or more hung by a tube's wall for good (7 g of 0.0855 kg in the Darcy test's first tube).
 * EMISSION_NONE: none there. */
inline uint emission_escape(uint k, __global const float4* xp, __global const uint* perm_p,
                            __global const uint* active_s, __global const uint* blocked_s,
                            __global const uint4* offer, __global const uint* drop, __global const uint* pp_off,
                            __global const uint* pp_idx, float h) {
  float4 xk = xp[perm_p[k]];
  uint best = EMISSION_NONE, best_q = 0u;
  for (uint o = pp_off[k]; o < pp_off[k + 1u]; ++o) {
    uint j = pp_idx[o];
    if (j == k || !active_s[j] || blocked_s[j]) continue;
    uint pj = perm_p[j];
    float4 d = xp[pj] - xk;
    d.w = 0.0f;
    if (length(d.xyz) >= h) continue;
    uint qj = (uint)min((ulong)offer[pj].w + drop[pj], (ulong)0xFFFFFFFFu);
    if (best == EMISSION_NONE || qj > best_q || (qj == best_q && j < best)) best_q = qj, best = j;
  }
  return best;
}

/* porous state; fluid x, quanta (after the merge); pf, fp lists, pair_q -> per active porous
 * particle: merged_s (found in each fluid neighbour's own list), rest_s (what is left to place),
 * give_s (what its nodes give: the offer, or only the merged part beyond its drop where a wall
 * blocks it), cand_s (1: a spawn candidate: free, rest >= m_min, a flow not against gravity g, no
 * fluid particle closer than 0.8 (r_new + r_i) to the spawn point), spawn_s (the point, .w its quanta) and gather_s (the
 * neighbour a drop below m_min joins, emission_gather; EMISSION_NONE: it stays). */
__kernel void emission_place(__global const float4* xp, __global const uint* perm_p, uint np,
                             __global const uint* active_s, __global const uint4* offer, __global const uint* drop,
                             __global const float4* flow_s, __global const uint* blocked_s,
                             __global const uint* target_s, __global const float4* x, __global const uint* quanta,
                             __global const uint* pf_off, __global const uint* pf_idx, __global const uint* fp_off,
                             __global const uint* fp_idx, __global const uint* pair_q, uint has_fluid, float r,
                             float h, uint q_min, uint q_pmax, float4 g, __global const uint* pp_off,
                             __global const uint* pp_idx, __global uint* merged_s, __global uint* rest_s,
                             __global uint* give_s, __global uint* cand_s, __global float4* spawn_s,
                             __global uint* gather_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  merged_s[k] = 0u, rest_s[k] = 0u, give_s[k] = 0u, cand_s[k] = 0u;
  gather_s[k] = EMISSION_NONE;
  spawn_s[k] = (float4)(0.0f);
  if (!active_s[k]) return;
  uint p = perm_p[k];
  uint merged = 0u;
  if (has_fluid)
    for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
      uint i = pf_idx[o];
      for (uint e = fp_off[i]; e < fp_off[i + 1u]; ++e)
        if (fp_idx[e] == k) {
          merged += pair_q[e];
          break;
        }
    }
  uint off = offer[p].w, d = drop[p];
  merged_s[k] = merged;
  if (blocked_s[k]) {
    /* a wall in the cone: nothing falls here.  With an unblocked neighbour the excess runs to it
     * inside the cloth (the node gives its offer, and drop and offer less the merged go there);
     * without one only merges leave, drawing on the drop first */
    uint e = emission_escape(k, xp, perm_p, active_s, blocked_s, offer, drop, pp_off, pp_idx, h);
    if (e != EMISSION_NONE) {
      give_s[k] = off;
      rest_s[k] = emission_sub0(off + d, merged);
      gather_s[k] = rest_s[k] > 0u ? e : EMISSION_NONE;
      return;
    }
    give_s[k] = emission_sub0(merged, d);
    uint rest = emission_sub0(d, merged);
    rest_s[k] = rest;
    if (rest > 0u && rest < q_min)
      gather_s[k] = emission_gather(k, off + d, xp, perm_p, offer, drop, pp_off, pp_idx, blocked_s, 0u, h, q_pmax);
    return;
  }
  float4 fl = flow_s[k];
  float fn = length(fl.xyz);
  if (fn > 0.0f && dot(fl.xyz, g.xyz) < 0.0f) {
    /* the flow points up (fluid below, as under a cloth on a pool): nothing can fall, so the
     * nodes keep their excess and only merges leave, drawing on the drop first; nor is it
     * forwarded up the cloth to a porous particle in the cone.  Else a cloth on a pool took
     * its excess into drops every step, absorbed again, and held 0.027 kg of drops where its
     * nodes hold 0.016 kg (EmissionTest.ASoakedClothLiftedOutOfWaterDrains; with a target in
     * the cone still 0.0134 kg, found once the drops weighed on the sheet) */
    give_s[k] = emission_sub0(merged, d);
    rest_s[k] = emission_sub0(d, merged);
    return;
  }
  give_s[k] = off;
  uint rest = emission_sub0(off + d, merged);
  rest_s[k] = rest;
  /* a porous particle in the cone forwards the drop instead (emission_resolve), unless the two
   * point at each other; a drop too small to fall joins a larger one nearby */
  uint t = target_s[k];
  if (t != EMISSION_NONE && target_s[t] != k) return;
  if (rest < q_min) {
    if (rest > 0u) gather_s[k] = emission_gather(k, off + d, xp, perm_p, offer, drop, pp_off, pp_idx, blocked_s, 1u, h, q_pmax);
    return;
  }
  uint s = min(rest, q_pmax);
  /* a drop falls: not against gravity (fluid that fell from here pushes the flow back up) */
  if (fn <= 0.0f || dot(fl.xyz, g.xyz) < 0.0f) return;
  float4 at = xp[p] + fl * (0.5f * h / fn);
  at.w = 0.0f;
  float rn = emission_radius(s, r);
  if (has_fluid)
    for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
      uint i = pf_idx[o];
      if (quanta[i] == 0u) continue;
      float4 dd = x[i] - at;
      dd.w = 0.0f;
      if (length(dd.xyz) < 0.8f * (rn + emission_radius(quanta[i], r))) return;
    }
  cand_s[k] = 1u;
  at.w = (float)s;
  spawn_s[k] = at;
}

/* porous state after emission_place; pp lists; cand_off (the candidates' exclusive scan) and room
 * -> spawn_flag_s (1: k spawns: among the first `room` candidates, and no other candidate
 * whose point lies closer than 0.8 (r_k + r_j) has a larger mass, or the same and a lower index),
 * the drop each particle keeps (sampling order: what stays unplaced, plus the drops forwarded or
 * gathered to it; a 2-cycle of targets forwards nothing), loss[p] (each corner's part of give: the corners'
 * offers, or in proportion where less is given), the spawn's quanta in spawn_q_s, and dp[p] = the new
 * drop's momentum (k's own part: what its pool got less what left at u_s; each forwarded part at
 * the u_s of the particle it came from) less its mass at sum_c w_c v_c, where it hangs, over the
 * weights of its free corners (emission_hang gives dp to them: momentum is conserved when liquid
 * moves within the cloth), in quanta m/s. */
__kernel void emission_resolve(__global const uint* perm_p, uint np, __global const uint* active_s,
                               __global const uint4* offer, __global const uint* blocked_s,
                               __global const uint* target_s, __global const uint* rest_s,
                               __global const uint* give_s, __global const uint* cand_s,
                               __global const float4* spawn_s, __global const uint* pp_off,
                               __global const uint* pp_idx, __global const uint* gather_s, float r,
                               __global const uint* cand_off, uint room, __global const float4* u_s,
                               __global const float4* node_v,
                               __global const uint4* corner, __global const float4* weight,
                               __global const uint* pinned, __global uint* drop,
                               __global uint4* loss, __global uint* spawn_flag_s, __global uint* spawn_q_s,
                               __global float4* dp) {
  uint k = get_global_id(0);
  if (k > np) return;
  if (k == np) {
    spawn_flag_s[k] = 0u;
    return;
  }
  uint p = perm_p[k];
  /* drops forwarded here (rule 3: blocked by a porous particle, the liquid travels inside the cloth) */
  ulong in = 0;
  float4 pin = (float4)(0.0f);  /* their momentum */
  for (uint o = pp_off[k]; o < pp_off[k + 1u]; ++o) {
    uint j = pp_idx[o];
    if (j == k || !active_s[j]) continue;
    if ((!blocked_s[j] && target_s[j] == k && target_s[k] != j) || gather_s[j] == k) {
      in += rest_s[j];
      pin += (float)rest_s[j] * u_s[j];
    }
  }
  uint keep = 0u, spawn = 0u;
  if (active_s[k]) {
    uint t = target_s[k];
    uint forwards = !blocked_s[k] && t != EMISSION_NONE && target_s[t] != k;
    if (!forwards && gather_s[k] == EMISSION_NONE) keep = rest_s[k];
    /* the fluid's room: the first `room` candidates (the exclusive scan cand_off) may spawn, or all
     * when room is 0xFFFFFFFF (room for every active particle); each spawn is a candidate.  One cut
     * off by the room still keeps a lighter candidate near it from spawning (its drop waits too) */
    if (cand_s[k] && (room == 0xFFFFFFFFu || cand_off[k] < room)) {
      float4 sk = spawn_s[k];
      uint qk = (uint)sk.w;
      float rk = emission_radius(qk, r);
      uint wins = 1u;
      for (uint o = pp_off[k]; o < pp_off[k + 1u] && wins; ++o) {
        uint j = pp_idx[o];
        if (j == k || !cand_s[j]) continue;
        float4 sj = spawn_s[j];
        uint qj = (uint)sj.w;
        float4 d = sj - sk;
        d.w = 0.0f;
        if (length(d.xyz) < 0.8f * (rk + emission_radius(qj, r)) && (qj > qk || (qj == qk && j < k))) wins = 0u;
      }
      if (wins) spawn = qk, keep -= qk;
    }
  }
  spawn_flag_s[k] = spawn > 0u ? 1u : 0u;
  spawn_q_s[k] = spawn;
  uint d_old = drop[p], dk = (uint)min((ulong)keep + in, (ulong)0xFFFFFFFFu);
  drop[p] = dk;
  uint4 of = offer[p];
  uint give = active_s[k] ? give_s[k] : 0u;
  uint4 l = (uint4)(0u);
  if (give >= of.w) {
    l = (uint4)(of.x, of.y, of.z, 0u);
  } else if (give > 0u) {
    uint l0 = (uint)(((ulong)give * of.x) / of.w), l1 = (uint)(((ulong)give * of.y) / of.w);
    l = (uint4)(l0, l1, give - l0 - l1, 0u);
  }
  loss[p] = l;
  /* the kept part's momentum: what k's pool got (its drop at sum_c w_c v_c, the nodes' parts at
   * theirs) less what left it at u_s (merged, spawned, forwarded: the parts others count) */
  uint4 c = corner[p];
  float4 b = weight[p];
  float4 vk = b.x * node_v[c.x] + b.y * node_v[c.y] + b.z * node_v[c.z]; /* as emission_offer's vd */
  float4 d = pin - (float)dk * vk;
  if (active_s[k]) {
    float4 pool = (float)d_old * vk + (float)l.x * node_v[c.x] + (float)l.y * node_v[c.y] + (float)l.z * node_v[c.z];
    d += pool - (float)((ulong)d_old + give - keep) * u_s[k];
  }
  /* over the free corners' weights (the pins take a pinned corner's part otherwise) */
  float wf = (pinned[c.x] ? 0.0f : b.x) + (pinned[c.y] ? 0.0f : b.y) + (pinned[c.z] ? 0.0f : b.z);
  d = wf > 0.0f ? d / wf : (float4)(0.0f);
  d.w = 0.0f;
  dp[p] = (active_s[k] || in > 0u) ? d : (float4)(0.0f);
}

/* spawn flags, their exclusive scan dst, points, quanta, u_s -> the new fluid particles at n + dst
 * (x, v at the liquid's velocity, m, quanta, rho0, ids from first_id, fresh = fresh_word (N_b
 * steps low, the near window high: emission_age), the speed cap |v| + |g| dt); every other
 * attribute gets its fresh value from the registry. */
__kernel void emission_spawn(__global const uint* spawn_flag_s, __global const uint* dst, uint np,
                             __global const float4* spawn_s, __global const uint* spawn_q_s,
                             __global const float4* u_s, uint n, float quantum, float rho0, uint first_id,
                             uint fresh_word, float g_dt, __global float4* x, __global float4* v, __global float* m,
                             __global float* rho, __global uint* id, __global uint* quanta, __global uint* fresh,
                             __global float* cap) {
  uint k = get_global_id(0);
  if (k >= np || !spawn_flag_s[k]) return;
  uint o = n + dst[k];
  float4 at = spawn_s[k];
  at.w = 0.0f;
  float4 u = u_s[k];
  u.w = 0.0f;
  x[o] = at;
  v[o] = u;
  quanta[o] = spawn_q_s[k];
  m[o] = (float)spawn_q_s[k] * quantum;
  rho[o] = rho0;
  id[o] = first_id + dst[k];
  fresh[o] = fresh_word;
  cap[o] = length(u.xyz) + g_dt;
}

/* loss (sampling order), corners; node -> particle CSR; node quanta -> each node gives the parts
 * its particles took from it (its velocity is unchanged: the liquid leaves at the node's own);
 * bad[n] = 1 where a node would go below 0 (a broken bound). */
__kernel void emission_nodes(__global const uint4* loss, __global const uint4* corner, __global const uint* off,
                             __global const uint* part, uint nodes, __global uint* node_q, __global uint* bad) {
  uint n = get_global_id(0);
  if (n >= nodes) return;
  ulong out = 0;
  for (uint o = off[n]; o < off[n + 1u]; ++o) {
    uint p = part[o];
    uint4 c = corner[p], l = loss[p];
    out += c.x == n ? l.x : (c.y == n ? l.y : l.z);
  }
  uint q = node_q[n];
  bad[n] = out > (ulong)q ? 1u : 0u;
  if (out > 0u && out <= (ulong)q) node_q[n] = q - (uint)out;
}

/* drops, dp (sampling order; emission_resolve); node -> (particle, barycentric weight) CSR; node
 * quanta, m_solid, pinned -> hang_n = quantum sum_p w_pn drop_p: the hanging drops' mass on the
 * nodes (their weight; a drop falls at sum_c w_c v_c, so the nodes lose the momentum it carries),
 * and with kick != 0 a free node's v += quantum sum_p w_pn dp_p / m_n (m_n with the new hang: the
 * momentum liquid brought where it now hangs); gathered. */
__kernel void emission_hang(__global const uint* drop, __global const float4* dp, uint kick,
                            __global const uint* off, __global const uint* part, __global const float* w,
                            uint nodes, float quantum, __global const uint* node_q, __global const float* m_solid,
                            __global const uint* pinned, __global float4* v, __global float* hang) {
  uint n = get_global_id(0);
  if (n >= nodes) return;
  float s = 0.0f;
  float4 d = (float4)(0.0f);
  for (uint o = off[n]; o < off[n + 1u]; ++o) {
    uint p = part[o];
    s += w[o] * (float)drop[p];
    if (kick) d += w[o] * dp[p];
  }
  float hn = s * quantum;
  hang[n] = hn;
  if (kick && !pinned[n]) {
    float4 vn = v[n] + (quantum / (m_solid[n] + (float)node_q[n] * quantum + hn)) * d;
    vn.w = 0.0f;
    v[n] = vn;
  }
}

/* active_s, the active particles' porous-porous lists -> near_s = 1 for them and every particle
 * in their lists (the lists are symmetric: these are the particles whose own list an active one's
 * drop may need, emission_resolve); near_s zeroed before.  Writes of 1 only: atomic_or keeps it
 * race-free and the result does not depend on the order. */
__kernel void emission_near(__global const uint* active_s, __global const uint* pa_off, __global const uint* pa_idx,
                            uint np, __global uint* near_s) {
  uint k = get_global_id(0);
  if (k >= np || !active_s[k]) return;
  atomic_or(&near_s[k], 1u);
  for (uint o = pa_off[k]; o < pa_off[k + 1u]; ++o) atomic_or(&near_s[pa_idx[o]], 1u);
}

/* fresh counters, the step's fluid -> porous lists -> one step older: the low 16 bits (the speed
 * limit's window and the first part of the refractory one) count down; the high 16 (the rest of
 * the refractory window: until the particle has left the cloth's reach) count down too, and drop
 * to 0 once no porous particle is within h (a falling drop is not taken back on its way down). */
__kernel void emission_age(__global uint* fresh, __global const uint* fp_off, uint n) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint f = fresh[i];
  if (f == 0u) return;
  uint lo = f & 0xffffu, hi = f >> 16;
  if (lo > 0u) --lo;
  if (hi > 0u) hi = fp_off[i + 1u] == fp_off[i] ? 0u : hi - 1u;
  fresh[i] = (hi << 16) | lo;
}

/* fluid v, fresh, cap -> a fresh particle's speed is at most its cap (its birth speed and what
 * gravity adds since: faster is a new particle's overlap popping, [20]); the cap then grows by
 * |g| dt. */
__kernel void emission_limit(__global float4* v, __global const uint* fresh, __global float* cap, uint n,
                             float g_dt) {
  uint i = get_global_id(0);
  if (i >= n || (fresh[i] & 0xffffu) == 0u) return; /* the low bits: the speed limit's window */
  float4 vi = v[i];
  float s = length(vi.xyz), c = cap[i];
  if (s > c && s > 0.0f) vi.xyz *= c / s;
  v[i] = vi;
  cap[i] = c + g_dt;
}

/* quanta -> keep_i = 1 for particles that still hold liquid (0: absorbed whole this step). */
__kernel void emission_keep(__global const uint* quanta, uint n, __global uint* keep) {
  uint i = get_global_id(0);
  if (i >= n) return;
  keep[i] = quanta[i] > 0u ? 1u : 0u;
}
