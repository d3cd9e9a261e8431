/* Absorption of fluid particles into a porous cloth (seed paper eqs. 3, 5-8,
 * in the conservative, per-second form of docs/porous.md).  Fluid arrays in
 * the fluid set's sorted order; porous arrays named *_s in the porous set's
 * sorted order, the others in sampling order (perm_p: sorted -> sampling);
 * nodes in mesh order.  fp lists: fluid -> porous (sorted porous indices),
 * pf: porous -> fluid, pb: porous -> rigid boundary (built at the step's
 * start; the distances are the current ones).
 *
 * Liquid moves in whole quanta of the ledger: each pair's quanta are decided
 * once, on the fluid side (absorption_take), and the porous side finds the
 * same integers in the fluid's list (absorption_gain), so what the fluid loses
 * the nodes gain exactly; nothing is scattered and there are no atomics. */
#include "common.h"

/* The viscosity kernel's Laplacian (Mueller et al. 2003), >= 0: the absorption weight's shape. */
inline float absorption_lap(float r, float h) {
  return r < h ? 45.0f / (M_PI_F * h * h * h * h * h * h) * (h - r) : 0.0f;
}

/* One fluid-porous pair: the weight omega = V_k lap(r) / c_norm (sum 1 for a particle at r
 * over a flat dry sheet) and the target s* = s_max + (s_max - 1) cos(theta) (eq. 7), theta
 * between x_i - x_k and the flow direction (side 0, the paper's) or its reverse (side 1,
 * the inflow side); returns omega max(0, s* - s_k). */
inline float absorption_pair(float4 xi, float4 xk, float4 flow_k, float s_k, float vol_k, float h, float c_norm,
                             float s_max, uint side) {
  float4 d = xi - xk;
  d.w = 0.0f;
  float r = length(d);
  float w = vol_k * absorption_lap(r, h) / c_norm;
  if (w <= 0.0f) return 0.0f;
  float fl = length(flow_k.xyz);
  float c = (r > 0.0f && fl > 0.0f) ? dot(d.xyz, flow_k.xyz) / (r * fl) : 0.0f;
  if (side == 1u) c = -c;
  float target = s_max + (s_max - 1.0f) * c;
  return w * fmax(target - s_k, 0.0f);
}

/* Darcy's rate (docs/porous.md "Darcy"): ds = (n, share), n the face normal, share the quanta
 * the giving side gives per unit kernel weight, signed: > 0 the side n points to, < 0 the other.
 * A fluid particle on the giving side takes share W(r); elsewhere nothing. */
inline float absorption_darcy_pair(float4 xi, float4 xk, float4 ds, float h) {
  float4 d = xi - xk;
  d.w = 0.0f;
  float side = dot(d.xyz, ds.xyz);
  if (!(side * ds.w > 0.0f)) return 0.0f;
  return fabs(ds.w) * soak_cubic_w(length(d), h);
}

/* A pair's share of the fluid particle's request: eq. 7's (the paper's rate) or Darcy's (darcy 1). */
inline float absorption_share(float4 xi, float4 xk, uint k, __global const float4* flow_s, __global const float* s_s,
                              __global const float* vol_s, __global const float4* darcy_s, uint darcy, float h,
                              float c_norm, float s_max, uint side) {
  if (darcy) return absorption_darcy_pair(xi, xk, darcy_s[k], h);
  return absorption_pair(xi, xk, flow_s[k], s_s[k], vol_s[k], h, c_norm, s_max, side);
}

/* What particle i asks of its pairs: all of itself when it goes whole and no limiter cuts it
 * (whole_ok), else its rate's t, but never below m_min. */
inline float absorption_ask(uint whole, uint whole_ok, float t, uint q, uint q_min) {
  if (whole && whole_ok) return (float)q;
  /* q - q_min in floats: no unsigned saturating subtraction (oclgrind lacks llvm.usub.sat) */
  return whole ? fmin(t, fmax((float)q - (float)q_min, 0.0f)) : t;
}

/* Darcy's law through the fabric, per porous particle (sorted k): node x, corners, xp, perm_p, its
 * rest area A and the fluid's force on it F (coupling, this step; sampling order); fluid x, m,
 * pf lists; walls -> darcy_s[k] = (n, share) for absorption_darcy_pair, u_s[k] = u (m/s).
 * The pressure difference across the cloth is the normal traction the fluid puts on it,
 * P_+ - P_- = -F.n / A (n the face normal, + its side): the SPH pressure of the first layer
 * at a wall reads ~30 % above hydrostatic (docs/porous.md "Darcy"), the force is the weight the
 * cloth carries.  The flux through the layer of thickness L, from + to -, is
 * u = (K / mu) ((P_+ - P_-) / L - f rho0 g.n) (Darcy; the falling head's (K rho g / mu)(H + L) / L),
 * f = F_s / (F_s + B_s) on the giving side s (F_s = sum V_i W over the fluid, B_s over the rigid
 * walls: the cloth under a tube's wall or without fluid has no gravity flux).  The giving side
 * gives rho0 |u| A dt, shared by W over its fluid neighbours; none if it has none. */
__kernel void absorption_darcy(__global const float4* node_x, __global const uint4* corner,
                               __global const float4* xp, __global const uint* perm_p, __global const float* area,
                               __global const float4* force, uint np, __global const float4* x,
                               __global const float* m, __global const uint* fresh, uint has_fresh,
                               __global const uint* pf_off,
                               __global const uint* pf_idx, __global const float4* xb, __global const float* psi_b,
                               __global const uint* pb_off, __global const uint* pb_idx, uint has_boundary,
                               float k_over_mu, float inv_l, float rho0, float4 g, float h, float dt, float quantum,
                               __global float4* darcy_s, __global float* u_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  uint p = perm_p[k];
  uint4 c = corner[p];
  float4 xk = xp[p];
  float3 nrm = cross(node_x[c.y].xyz - node_x[c.x].xyz, node_x[c.z].xyz - node_x[c.x].xyz);
  float nl = length(nrm);
  nrm = nl > 0.0f ? nrm / nl : (float3)(0.0f, 0.0f, 1.0f);
  /* per side (+, -): kernel weight over the fluid, fluid volume sum F, wall volume sum B */
  float wp = 0.0f, fp = 0.0f, wm = 0.0f, fm = 0.0f, bp = 0.0f, bm = 0.0f;
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    float4 d = x[i] - xk;
    d.w = 0.0f;
    float w = soak_cubic_w(length(d), h);
    /* a particle in its refractory window gives nothing: the others share the flux */
    float wt = (has_fresh && fresh[i] > 0u) ? 0.0f : w;
    if (dot(d.xyz, nrm) > 0.0f)
      wp += wt, fp += m[i] / rho0 * w;
    else
      wm += wt, fm += m[i] / rho0 * w;
  }
  for (uint o = pb_off[k]; has_boundary && o < pb_off[k + 1u]; ++o) {
    uint b = pb_idx[o];
    float4 d = xb[b] - xk;
    d.w = 0.0f;
    float vw = psi_b[b] / rho0 * soak_cubic_w(length(d), h);
    if (dot(d.xyz, nrm) >= 0.0f)
      bp += vw;
    else
      bm += vw;
  }
  float a = area[p];
  float dp = a > 0.0f ? -dot(force[p].xyz, nrm) / a : 0.0f;
  /* gravity's part on the side it draws from (-n when g.n < 0) */
  float gn = dot(g.xyz, nrm);
  float f = gn < 0.0f ? (fp > 0.0f ? fp / (fp + bp) : 0.0f) : (fm > 0.0f ? fm / (fm + bm) : 0.0f);
  float u = k_over_mu * (dp * inv_l - f * rho0 * gn);
  float wg = u > 0.0f ? wp : wm;
  float share = wg > 0.0f ? rho0 * fabs(u) * a * dt / (quantum * wg) : 0.0f;
  darcy_s[k] = (float4)(nrm, u > 0.0f ? share : -share);
  u_s[k] = wg > 0.0f ? u : 0.0f;
}

/* node quanta, capacity (kg), room limit (quanta) and 1/sum of weights; porous corners,
 * weights, x (sampling order), psi_s; fluid x, m; boundary x_b, psi_b; pf, pb lists ->
 * per porous particle (sorted): s_s (its fullest node's saturation), flow_s (eqs. 5-6, with P' = -k_p sum V grad W:
 * away from the fluid and the walls), room_s (quanta it may take: its share of its
 * nodes' room, eq. 9's normalisation), vol_s (Akinci volume). */
__kernel void absorption_porous_state(__global const uint* node_q, __global const float* cap, __global const uint* q_max,
                                      __global const float* inv_wsum, __global const uint4* corner, __global const float4* xp,
                                      __global const uint* perm_p, __global const float* psi_s, uint np,
                                      __global const float4* x, __global const float* m, __global const uint* pf_off,
                                      __global const uint* pf_idx, __global const float4* xb,
                                      __global const float* psi_b, __global const uint* pb_off,
                                      __global const uint* pb_idx, uint has_boundary, float quantum, float rho0,
                                      float h, float k_p, float4 g, __global float* s_s, __global float4* flow_s,
                                      __global float* room_s, __global float* vol_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  uint p = perm_p[k];
  uint4 c = corner[p];
  float4 xk = xp[p];
  /* the saturation a pair fills towards its target: the fullest of the three nodes, not eq. 3's
   * interpolation (with it the nodes under one particle passed the paper's "only up to 1" by 21 %:
   * tests/absorption.cpp, docs/porous.md) */
  s_s[k] = fmax(node_q[c.x] * quantum / cap[c.x], fmax(node_q[c.y] * quantum / cap[c.y], node_q[c.z] * quantum / cap[c.z]));
  /* a margin of 1024 quanta per node covers the integer rounding of the splits */
  float r0 = ((float)q_max[c.x] - (float)node_q[c.x] - 1024.0f) * inv_wsum[c.x];
  float r1 = ((float)q_max[c.y] - (float)node_q[c.y] - 1024.0f) * inv_wsum[c.y];
  float r2 = ((float)q_max[c.z] - (float)node_q[c.z] - 1024.0f) * inv_wsum[c.z];
  room_s[k] = fmax(fmin(r0, fmin(r1, r2)) - 256.0f, 0.0f);
  vol_s[k] = psi_s[k] / rho0;
  flow_s[k] = soak_pore_flow(xk, k, x, m, pf_off, pf_idx, xb, psi_b, pb_off, pb_idx, has_boundary, rho0, h, k_p, g);
}

/* fluid x, quanta, fresh; porous state; fp lists -> per fluid particle: a_i = sum_k omega (s* - s)+
 * (0 for a particle emitted within the last N_b steps, has_fresh: the refractory window),
 * take_i = quanta_i (1 - exp(-k_a dt a_i)) (the rate per second, exact for a constant a_i),
 * whole_i = 1 when the rest would fall below m_min (then the whole particle is asked for). */
__kernel void absorption_request(__global const float4* x, __global const uint* quanta,
                                 __global const uint* fresh, uint has_fresh, uint n,
                                 __global const uint* fp_off, __global const uint* fp_idx,
                                 __global const float4* xp, __global const uint* perm_p, __global const float* s_s,
                                 __global const float4* flow_s, __global const float* vol_s,
                                 __global const float4* darcy_s, uint darcy, float h, float c_norm,
                                 float s_max, uint side, float k_a, float dt, uint q_min, __global float* a_out,
                                 __global float* take, __global uint* whole) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i];
  float a = 0.0f;
  uint refractory = has_fresh && fresh[i] > 0u;
  for (uint o = fp_off[i]; o < fp_off[i + 1u] && !refractory; ++o) {
    uint k = fp_idx[o];
    a += absorption_share(xi, xp[perm_p[k]], k, flow_s, s_s, vol_s, darcy_s, darcy, h, c_norm, s_max, side);
  }
  float q = (float)quanta[i];
  /* Darcy's shares are quanta already (this step's); the paper's a rate, exact for a constant a */
  float t = a > 0.0f ? (darcy ? fmin(a, q) : q * -expm1(-k_a * dt * a)) : 0.0f;
  uint all = (t > 0.0f && q - t < (float)q_min) ? 1u : 0u;
  a_out[i] = a;
  take[i] = t; /* a whole particle asks for all of itself (whole = 1), or, if cut, for t down to m_min */
  whole[i] = all;
}

/* fluid x, a, take; porous state; pf lists -> lambda_s[k] = min(1, room / requested): the
 * porous side's limiter, so several particles absorbing at once cannot overfill its nodes
 * (a little below the room, so the fluid side's rounding stays inside it). */
__kernel void absorption_limit(__global const float4* x, __global const float* a_in, __global const float* take,
                               __global const uint* whole, __global const uint* quanta, uint q_min,
                               __global const float4* xp, __global const uint* perm_p, __global const float* s_s,
                               __global const float4* flow_s, __global const float* vol_s,
                               __global const float4* darcy_s, uint darcy,
                               __global const float* room_s, uint np, __global const uint* pf_off,
                               __global const uint* pf_idx, float h, float c_norm, float s_max, uint side,
                               __global const float* debt, __global float* budget_s, __global float* lambda_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  float4 xk = xp[perm_p[k]];
  /* the requests with every whole particle taken whole, and with them kept at m_min */
  float req = 0.0f, req_kept = 0.0f, budget = 0.0f, req_whole = 0.0f;
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    float sh = absorption_share(x[i], xk, k, flow_s, s_s, vol_s, darcy_s, darcy, h, c_norm, s_max, side);
    if (a_in[i] <= 0.0f) continue; /* refractory: not in Darcy's share either (absorption_darcy) */
    budget += sh;
    float w = sh / a_in[i];
    req += w * absorption_ask(whole[i], 1u, take[i], quanta[i], q_min);
    req_kept += w * absorption_ask(whole[i], 0u, take[i], quanta[i], q_min);
    if (whole[i]) req_whole += w * (float)quanta[i];
  }
  float room = 0.999f * room_s[k];
  /* lambda_s >= 0: whole particles go whole, the others take lambda of their request; < 0: whole
   * particles are kept at m_min (a particle at m_min then asks nothing and does not crowd the
   * others out), and the others take -lambda_s - 1 */
  if (!darcy) {
    lambda_s[k] = req <= room ? 1.0f : -1.0f - fmin(1.0f, room / fmax(req_kept, 1e-30f));
    return;
  }
  /* Darcy's: over the steps the side gives the flux, whole particles included.  A whole particle
   * goes at once where the room takes it (m_min is ~100 steps of one porous particle's flux), and
   * what it gave beyond the flux is a debt the next steps' flux pays first; without it the last
   * m_min of every particle passed on top of the flux (+33 % measured, docs/porous.md). */
  budget_s[k] = budget;
  float avail = fmax(budget - debt[perm_p[k]], 0.0f), others = req_kept;
  if (req_whole <= room) {
    float left = fmin(room - req_whole, fmax(avail - req_whole, 0.0f));
    others = req - req_whole;
    lambda_s[k] = others > left ? left / others : 1.0f;
  } else {
    float left = fmin(room, avail);
    lambda_s[k] = -1.0f - (others > left ? left / others : 1.0f);
  }
}

/* fluid x, v, quanta, m, a, take, whole; porous state, lambda_s; fp lists -> pair_q[o]: the
 * quanta pair o moves (whole, decided here once), quanta_i and m_i = quanta_i q after,
 * keep_i (0: absorbed whole), bad[bad_at + i] (1: left between 0 and m_min, a broken bound).  A whole
 * particle not cut by any limiter goes entirely (the rounding remainder one quantum per
 * pair); one that was cut keeps at least m_min. */
__kernel void absorption_take(__global const float4* x, __global uint* quanta, __global float* m, uint n,
                              __global const float* a_in, __global const float* take, __global const uint* whole,
                              __global const uint* fp_off, __global const uint* fp_idx, __global const float4* xp,
                              __global const uint* perm_p, __global const float* s_s, __global const float4* flow_s,
                              __global const float* vol_s, __global const float4* darcy_s, uint darcy,
                              __global const float* lambda_s, float h, float c_norm,
                              float s_max, uint side, uint q_min, float quantum, __global uint* pair_q,
                              __global uint* keep, uint bad_at, __global uint* bad) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint o0 = fp_off[i], o1 = fp_off[i + 1u];
  uint qi = quanta[i];
  float a = a_in[i];
  keep[i] = 1u;
  bad[bad_at + i] = 0u;
  if (a <= 0.0f || take[i] <= 0.0f) {
    for (uint o = o0; o < o1; ++o) pair_q[o] = 0u;
    return;
  }
  float4 xi = x[i];
  uint cut = 0u;
  for (uint o = o0; o < o1; ++o) {
    uint k = fp_idx[o];
    if (lambda_s[k] < 0.0f &&
        absorption_share(xi, xp[perm_p[k]], k, flow_s, s_s, vol_s, darcy_s, darcy, h, c_norm, s_max, side) > 0.0f)
      cut = 1u;
  }
  /* 1 - 1e-6: the sum of the floors stays below the particle's quanta */
  float scale = absorption_ask(whole[i], !cut, take[i], qi, q_min) * (1.0f - 1e-6f) / a;
  ulong sum = 0;
  for (uint o = o0; o < o1; ++o) {
    uint k = fp_idx[o];
    float r = scale * absorption_share(xi, xp[perm_p[k]], k, flow_s, s_s, vol_s, darcy_s, darcy, h, c_norm, s_max,
                                       side);
    float lk = lambda_s[k];
    /* a whole particle no limiter cut goes entirely; the others take their limiter's part */
    float l = (whole[i] && !cut) ? 1.0f : (lk >= 0.0f ? lk : -lk - 1.0f);
    uint qo = (uint)fmin(floor(fmax(l * r, 0.0f)), (float)qi);
    pair_q[o] = qo;
    sum += qo;
  }
  if (sum > qi) sum = qi + 1u; /* cannot happen (the scale); caught below as a broken bound */
  if (whole[i] && !cut && sum <= qi) {
    /* the remainder, one quantum per pair that takes, round after round */
    ulong left = qi - sum;
    while (left > 0u) {
      ulong before = left;
      for (uint o = o0; o < o1 && left > 0u; ++o)
        if (pair_q[o] > 0u) pair_q[o] += 1u, --left;
      if (left == before) break; /* no pair takes: the particle stays */
    }
    sum = qi - left;
  } else if (sum <= qi && qi - sum < q_min && sum > 0u) {
    /* keep m_min: scale every pair down in integers (each only shrinks) */
    /* every particle holds at least q_min (what absorption leaves, and more at the start); a
     * broken invariant wraps here and is caught below as a broken bound (no select: oclgrind
     * lacks the saturating subtraction clang would make of one) */
    ulong allowed = (ulong)qi - (ulong)q_min;
    ulong s2 = 0;
    for (uint o = o0; o < o1; ++o) {
      uint qo = (uint)(((ulong)pair_q[o] * allowed) / sum);
      pair_q[o] = qo;
      s2 += qo;
    }
    sum = s2;
  }
  if (sum > qi) {
    for (uint o = o0; o < o1; ++o) pair_q[o] = 0u;
    bad[bad_at + i] = 1u;
    return;
  }
  uint left = qi - (uint)sum;
  quanta[i] = left;
  m[i] = left * quantum;
  keep[i] = left > 0u ? 1u : 0u;
  bad[bad_at + i] = (left > 0u && left < q_min) ? 1u : 0u;
}

/* fluid v, pair_q; fp, pf lists; perm_p -> per porous particle (sampling order): gain[p] =
 * the quanta its fluid neighbours gave it (found in each neighbour's own list: the same
 * integers), mom[p] = their momentum, quantum * sum pair_q v_i (eq. 7: the absorbed liquid
 * keeps its momentum, perfectly inelastic). */
__kernel void absorption_gain(__global const float4* v, __global const uint* pair_q, __global const uint* fp_off,
                              __global const uint* fp_idx, __global const uint* pf_off, __global const uint* pf_idx,
                              __global const uint* perm_p, uint np, float quantum, uint darcy,
                              __global const float* budget_s, __global float* debt, __global uint* gain,
                              __global float4* mom) {
  uint k = get_global_id(0);
  if (k >= np) return;
  uint g = 0u;
  float4 pm = (float4)(0.0f);
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    for (uint e = fp_off[i]; e < fp_off[i + 1u]; ++e)
      if (fp_idx[e] == k) {
        uint q = pair_q[e];
        g += q;
        pm += (q * quantum) * v[i];
        break;
      }
  }
  pm.w = 0.0f;
  uint p = perm_p[k];
  gain[p] = g;
  mom[p] = pm;
  /* Darcy's: what a whole particle gave beyond the flux is paid back by the next steps' flux */
  if (darcy) debt[p] = fmax(debt[p] + (float)g - budget_s[k], 0.0f);
}

/* gain, mom (sampling order), fixed-point weights wq (w0, w1 in 2^-24), corners; node ->
 * particle CSR; node quanta, v, solid and liquid mass, pinned, q_max -> each node's part of
 * every particle's gain (eq. 8: corners 0 and 1 floor(G w), corner 2 the rest, so the parts
 * sum to G exactly), quanta += parts, and v = (m v + momentum) / (m + absorbed) on free
 * nodes; bad_n = 1 where absorption filled a node beyond s*_max (a broken bound). */
__kernel void absorption_nodes(__global const uint* gain, __global const float4* mom, __global const uint2* wq,
                               __global const uint4* corner, __global const uint* off, __global const uint* part,
                               __global const float* w, uint nodes, __global uint* node_q, __global float4* node_v,
                               __global const float* m_solid,
                               __global const uint* pinned, __global const uint* q_max, float quantum,
                               __global uint* bad) {
  uint n = get_global_id(0);
  if (n >= nodes) return;
  ulong dq = 0;
  float4 pm = (float4)(0.0f);
  for (uint o = off[n]; o < off[n + 1u]; ++o) {
    uint p = part[o];
    ulong g = gain[p];
    if (g == 0u) continue;
    uint4 c = corner[p];
    uint2 f = wq[p];
    ulong p0 = (g * f.x) >> 24, p1 = (g * f.y) >> 24;
    dq += c.x == n ? p0 : (c.y == n ? p1 : g - p0 - p1);
    pm += w[o] * mom[p];
  }
  uint before = node_q[n];
  ulong after = (ulong)before + dq;
  bad[n] = (after > 0xFFFFFFFFul || (dq > 0u && after > (ulong)q_max[n])) ? 1u : 0u;
  /* a small gain can floor to no quanta here and still bring momentum */
  if (dq == 0u && pm.x == 0.0f && pm.y == 0.0f && pm.z == 0.0f) return;
  node_q[n] = (uint)min(after, (ulong)0xFFFFFFFFul);
  if (pinned[n]) return; /* a pin takes the momentum */
  /* as v + (momentum - dm v) / m_new: one rounding of v, not five of m v */
  float m_new = m_solid[n] + (float)after * quantum;
  float4 v0 = node_v[n];
  float4 vn = v0 + (pm - ((float)dq * quantum) * v0) / m_new;
  vn.w = 0.0f;
  node_v[n] = vn;
}
