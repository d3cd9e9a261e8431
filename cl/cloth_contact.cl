/* Contact between separate cloths (lib/stages/cloth_contact.hpp): after every cloth's step,
 * nodes of different cloths closer than d are pushed apart and lose their approaching
 * normal velocity, and wet nodes within the pair's adhesion reach beyond d pull each other
 * (capillary adhesion, as cloth_self_repel's between the layers of one cloth).  Every pair's
 * push and pull is shared by both nodes' counts, so each pair's impulse is equal and
 * opposite (momentum kept) and no node is moved by more than its deepest contact. */
#include "common.h"

/* one cloth's node state, mesh order -> its rows of the packed arrays at `offset`:
 * X = (x, mu) with mu its Coulomb coefficient, V = (v, s) with s the wet-gated saturation, P = (w, area, p_adh, reach) with
 * w = 1 / m (0 where pinned), m = solid + liquid (drops included, as every cloth kernel). */
__kernel void cloth_contact_pack(__global const float4* x, __global const float4* v,
                                 __global const float* m_solid, __global const float* m_liq,
                                 __global const float* cap, __global const float* area,
                                 __global const uint* pinned, uint n, uint offset, uint wet, float p_adh,
                                 float reach, float mu, __global float4* X, __global float4* V,
                                 __global float4* P) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float m = m_solid[i] + m_liq[i];
  float s = (wet && p_adh > 0.0f && cap[i] > 0.0f) ? clamp(m_liq[i] / cap[i], 0.0f, 1.0f) : 0.0f;
  uint k = offset + i;
  X[k] = (float4)(x[i].xyz, mu);
  V[k] = (float4)(v[i].xyz, s);
  P[k] = (float4)(pinned[i] ? 0.0f : 1.0f / m, area[i], wet ? p_adh : 0.0f, reach);
}

/* packed X, V, P, owner (cloth of each node), pairs (sorted order, within d + the largest
 * reach) -> count[k] = (contacts closer than d, wet films within the pair's reach beyond d,
 * touching ones included: a film pulls as the contact pushes)
 * of node k, packed order.  Pairs of one cloth are its self-collision's, not counted. */
__kernel void cloth_contact_count(__global const float4* X, __global const float4* V, __global const float4* P,
                                  __global const uint* owner, __global const uint* perm,
                                  __global const uint* off, __global const uint* idx, uint n, float d,
                                  __global uint2* count) {
  uint q = get_global_id(0);
  if (q >= n) return;
  uint i = perm[q];
  float4 xi = X[i], pi = P[i];
  float si = V[i].w;
  uint contacts = 0u, films = 0u;
  for (uint o = off[q]; o < off[q + 1u]; ++o) {
    uint j = perm[idx[o]];
    if (owner[j] == owner[i]) continue;
    float4 pj = P[j];
    float len = length(xi.xyz - X[j].xyz);
    if (len < d && pi.x + pj.x > 0.0f) ++contacts;
    if (len < d + fmin(pi.w, pj.w) && pi.x + pj.x > 0.0f && fmin(si, V[j].w) > 0.0f && fmin(pi.z, pj.z) > 0.0f)
      ++films;
  }
  count[i] = (uint2)(contacts, films);
}

/* packed X, V, P, owner, count, pairs, step h -> X_out, V_out (packed order): for each
 * contact with a node j of another cloth, x_i += w_i / (w_i + w_j) (d - |x_ij|) n / c_ij and
 * the approaching normal velocity removed in the same shares, c_ij = max(contacts_i,
 * contacts_j), and the tangential relative velocity in the same shares up to Coulomb's
 * bound; for each wet film (closer than d + the smaller reach) an impulse J toward each
 * other, v_i -= w_i J n: what stops their separation and closes the gap beyond d within the
 * step, over (w_i + w_j) max(f_i, f_j), at most h p min(s_i, s_j) (A_i / f_i + A_j / f_j) / 2
 * (the capillary force over the step), p the smaller of the two cloths' adhesion pressures, f
 * the films counts, and (apart, not touching: the contact's friction acts there) the tangential
 * relative velocity in the films' shares up to mu J. */
__kernel void cloth_contact_resolve(__global const float4* X, __global const float4* V, __global const float4* P,
                                    __global const uint* owner, __global const uint2* count,
                                    __global const uint* perm, __global const uint* off, __global const uint* idx,
                                    uint n, float d, float h, __global float4* X_out, __global float4* V_out) {
  uint q = get_global_id(0);
  if (q >= n) return;
  uint i = perm[q];
  float4 xi = X[i], vi = V[i], pi = P[i];
  uint2 ci = count[i];
  float3 dx = (float3)(0.0f), dv = (float3)(0.0f);
  if (pi.x > 0.0f && (ci.x > 0u || ci.y > 0u)) {
    for (uint o = off[q]; o < off[q + 1u]; ++o) {
      uint j = perm[idx[o]];
      if (owner[j] == owner[i]) continue;
      float4 pj = P[j], vj = V[j];
      float3 e = xi.xyz - X[j].xyz;
      float len = length(e);
      if (len <= 0.0f) continue;
      float3 nrm = e / len;
      uint2 cj = count[j];
      if (len < d) {
        float share = pi.x / (pi.x + pj.x) / (float)max(ci.x, cj.x);
        dx += share * (d - len) * nrm;
        float3 vr = vi.xyz - vj.xyz;
        float vrel = dot(vr, nrm);
        if (vrel < 0.0f) dv -= share * vrel * nrm;
        /* Coulomb: the tangential relative velocity goes, up to mu x the normal change (the
         * approach removed plus the push over the step); mu = sqrt(mu_i mu_j) */
        float3 vt = vr - vrel * nrm;
        float t = length(vt);
        if (t > 0.0f) {
          float normal = share * (fmax(-vrel, 0.0f) + (d - len) / h);
          dv -= fmin(share * t, sqrt(xi.w * X[j].w) * normal) * (vt / t);
        }
      }
      if (len < d + fmin(pi.w, pj.w) && fmin(vi.w, vj.w) > 0.0f && fmin(pi.z, pj.z) > 0.0f) {  /* pi.x > 0 here */
        /* a film holds the pair at d: the impulse that stops their separation and closes the gap
         * beyond d within the step, shared by the films of both ends, at most the capillary
         * force x h */
        float a = 0.5f * (pi.y / (float)ci.y + pj.y / (float)cj.y);
        float cap = h * fmin(pi.z, pj.z) * fmin(vi.w, vj.w) * a;
        float sep = dot(vi.xyz - vj.xyz, nrm);
        float c = (float)max(ci.y, cj.y);
        float need = (fmax(sep, 0.0f) + fmax(len - d, 0.0f) / h) / ((pi.x + pj.x) * c);
        float J = fmin(need, cap);
        dv -= (pi.x * J) * nrm;
        /* the film's pull presses the pair together: Coulomb friction against it, where the
         * contact's own (above) does not already act on the same slip */
        float3 vt = vi.xyz - vj.xyz - sep * nrm;
        float t = length(vt);
        if (len >= d && t > 0.0f) dv -= fmin(pi.x / (pi.x + pj.x) / c * t, sqrt(xi.w * X[j].w) * pi.x * J) * (vt / t);
      }
    }
  }
  X_out[i] = (float4)(xi.xyz + dx, 0.0f);
  V_out[i] = (float4)(vi.xyz + dv, vi.w);
}

/* packed X_out, V_out at `offset` -> one cloth's x, v (mesh order; the packed rows of its
 * pinned nodes are unchanged). */
__kernel void cloth_contact_unpack(__global const float4* X, __global const float4* V, uint n, uint offset,
                                   __global float4* x, __global float4* v) {
  uint i = get_global_id(0);
  if (i >= n) return;
  x[i] = (float4)(X[offset + i].xyz, x[i].w);
  v[i] = (float4)(V[offset + i].xyz, v[i].w);
}
