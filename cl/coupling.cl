/* Two-way coupling of the fluid with a cloth's porous particles (seed paper
 * section 3, Fig. 1a; method.md section 2).  Fluid arrays in the fluid set's
 * sorted order; porous arrays named *_s in the porous set's sorted order, the
 * others in sampling order (perm_p: sorted -> sampling).  fp_* lists: fluid ->
 * porous (sorted porous indices); pf_*: porous -> fluid.
 *
 * Every exchange is computed twice, once from each side, by the same pair
 * term, so what the fluid gains the cloth loses (to round-off) while every
 * work-item writes only its own outputs. */
#include "common.h"

/* Friction pair term (SPlisHSPlasH Viscosity_Standard boundary term, as
 * cl/akinci_forces.cl, with the boundary particle's velocity): the acceleration
 * of fluid particle i from porous particle k,
 *   a_ik = 10 nu (psi_k / rho_i) ((v_i - v_k) . x_ik) / (r^2 + 0.01 h^2) gradW_ik. */
inline float4 coupling_friction_term(float4 xi, float4 vi, float rho_i, float4 xk, float4 vk, float psi_k, float h,
                                     float nu) {
  float4 d = xi - xk;
  float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
  float r = sqrt(r2);
  float4 a = (10.0f * nu * psi_k / rho_i) * (dot((vi - vk).xyz, d.xyz) / (r2 + 0.01f * h * h)) *
             soak_cubic_grad(d, r, h);
  a.w = 0.0f;
  return a;
}

/* fluid x, v, rho; porous x_s, v_s, psi_s; fp lists -> v_out_i = v_i + dt sum_k a_ik. */
__kernel void coupling_friction_fluid(__global const float4* x, __global const float4* v, __global const float* rho,
                                      uint n, __global const float4* xp_s, __global const float4* vp_s,
                                      __global const float* psi_s, __global const uint* fp_off,
                                      __global const uint* fp_idx, float h, float nu, float dt,
                                      __global float4* v_out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], vi = v[i], a = (float4)(0.0f);
  for (uint o = fp_off[i]; o < fp_off[i + 1u]; ++o) {
    uint k = fp_idx[o];
    a += coupling_friction_term(xi, vi, rho[i], xp_s[k], vp_s[k], psi_s[k], h, nu);
  }
  v_out[i] = vi + dt * a;
}

/* fluid x, v, m, rho; porous x_s, v_s, psi_s; pf lists -> f_s[k] = -sum_i m_i a_ik: the
 * friction force on porous particle k, the reaction to coupling_friction_fluid (same v). */
__kernel void coupling_friction_porous(__global const float4* x, __global const float4* v, __global const float* m,
                                       __global const float* rho, __global const float4* xp_s,
                                       __global const float4* vp_s, __global const float* psi_s, uint np,
                                       __global const uint* pf_off, __global const uint* pf_idx, float h, float nu,
                                       __global float4* f_s) {
  uint k = get_global_id(0);
  if (k >= np) return;
  float4 xk = xp_s[k], vk = vp_s[k], f = (float4)(0.0f);
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    f -= m[i] * coupling_friction_term(x[i], v[i], rho[i], xk, vk, psi_s[k], h, nu);
  }
  f_s[k] = f;
}

/* fluid x, m, rho, kappa sums of both solves (K_i, all the pressure applied this step);
 * porous x_s, psi_s, f_s (friction, or nothing: has_friction 0); pf lists ->
 * f[perm_p[k]] = f_s[k] + sum_i m_i (K_i / rho_i) psi_k gradW(x_i - x_k).
 * The fluid's pressure change from k was dv_i = -dt (K_i / rho_i) psi_k gradW_ik
 * (cl/dfsph.cl, dfsph_correct): this is minus its momentum over dt.  Written
 * in sampling order through the permutation (each slot once). */
__kernel void coupling_pressure_porous(__global const float4* x, __global const float* m, __global const float* rho,
                                       __global const float* kappa_div, __global const float* kappa_den,
                                       __global const float4* xp_s, __global const float* psi_s, uint np,
                                       __global const uint* pf_off, __global const uint* pf_idx,
                                       __global const uint* perm_p, __global const float4* f_s, uint has_friction,
                                       float h, __global float4* f) {
  uint k = get_global_id(0);
  if (k >= np) return;
  float4 xk = xp_s[k], s = (float4)(0.0f);
  for (uint o = pf_off[k]; o < pf_off[k + 1u]; ++o) {
    uint i = pf_idx[o];
    float4 d = x[i] - xk;
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    s += (m[i] * (kappa_div[i] + kappa_den[i]) / rho[i]) * soak_cubic_grad(d, r, h);
  }
  float4 fk = psi_s[k] * s;
  if (has_friction) fk += f_s[k];
  fk.w = 0.0f;
  f[perm_p[k]] = fk;
}

/* Unit normal of the face of porous particle p (sampling order) from node positions. */
inline float4 coupling_face_normal(__global const float4* node_x, uint4 c) {
  float4 e1 = node_x[c.y] - node_x[c.x], e2 = node_x[c.z] - node_x[c.x];
  float4 nrm = (float4)(cross(e1, e2).xyz, 0.0f);
  float len = length(nrm.xyz);
  return len > 0.0f ? nrm / len : (float4)(0.0f, 0.0f, 1.0f, 0.0f);
}

/* Before the fluid advects (t): fluid x, v; porous x_s, perm_p, corners, node x (t); fp
 * lists -> near_i: the porous particle (sampling order) nearest to where i is
 * heading, x_i + dt v_i, or 0xFFFFFFFF with none within h; side_i = (x_i - x_k) . n_k,
 * i's signed distance from that face's plane now. */
__kernel void coupling_ccd_pick(__global const float4* x, __global const float4* v, uint n,
                                __global const float4* xp_s, __global const uint* perm_p,
                                __global const uint4* corner, __global const float4* node_x,
                                __global const uint* fp_off, __global const uint* fp_idx, float dt,
                                __global uint* near, __global float* side) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], ahead = xi + dt * v[i];
  float best = INFINITY;
  uint bk = 0xFFFFFFFFu;
  for (uint o = fp_off[i]; o < fp_off[i + 1u]; ++o) {
    uint k = fp_idx[o];
    float4 d = ahead - xp_s[k];
    float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
    if (r2 < best) best = r2, bk = k;
  }
  if (bk == 0xFFFFFFFFu) {
    near[i] = bk;
    side[i] = 0.0f;
    return;
  }
  uint p = perm_p[bk];
  float4 nrm = coupling_face_normal(node_x, corner[p]);
  near[i] = p;
  side[i] = dot((xi - xp_s[bk]).xyz, nrm.xyz);
}

/* After the fluid and the cloth advected (t + dt): fluid x, v (in place), near, side;
 * porous x, v (sampling order, t + dt), corners, node x (t + dt) -> a particle whose
 * signed distance from its face's plane changed sign while it is within `reach` of
 * the porous particle along the plane crossed the sheet: it is put back on its
 * side at `gap` from the plane and loses its normal velocity relative to the
 * sheet where it approaches; crossed_i = 1 then, else 0. */
__kernel void coupling_ccd_resolve(__global float4* x, __global float4* v, uint n, __global const uint* near,
                                   __global const float* side, __global const float4* xp,
                                   __global const float4* vp, __global const uint4* corner,
                                   __global const float4* node_x, float gap, float reach,
                                   __global float* crossed) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint p = near[i];
  crossed[i] = 0.0f;
  if (p == 0xFFFFFFFFu) return;
  float4 nrm = coupling_face_normal(node_x, corner[p]);
  float4 xi = x[i], d = xi - xp[p];
  float s1 = dot(d.xyz, nrm.xyz);
  float4 lateral = d - s1 * nrm;
  float sgn = side[i] >= 0.0f ? 1.0f : -1.0f;
  if (sgn * s1 >= 0.0f || dot(lateral.xyz, lateral.xyz) > reach * reach) return;
  xi += (sgn * gap - s1) * nrm;
  xi.w = 0.0f;
  float4 vi = v[i];
  float vr = dot((vi - vp[p]).xyz, nrm.xyz);
  if (sgn * vr < 0.0f) vi -= vr * nrm;
  vi.w = 0.0f;
  x[i] = xi;
  v[i] = vi;
  crossed[i] = 1.0f;
}
