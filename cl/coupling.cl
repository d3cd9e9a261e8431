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

/* Continuous collision of fluid particles with the moving sheet.  Before the fluid
 * advects nothing is needed but its positions at t (x0, kept by the caller); after the
 * fluid and the cloth moved: fluid x (t + dt, in place), v (in place), x0; fp lists (built
 * at t: every face the particle can reach within the step has a porous particle in
 * them while the step moves it less than h less the farthest a face point lies from its
 * sample, ClothPorous::reach_margin); perm_p, corners; node x at t and
 * t + dt, node v at t + dt -> each face of a listed porous particle, taken in its own
 * frame (the segment start moved with the face's centroid, so a face that moves onto a
 * still particle is a crossing too), is tested against the segment x0' -> x1
 * (Moller & Trumbore 1997).  The first crossing puts the particle back on its start side
 * of the face at `gap`, and its approaching normal velocity relative to the face goes;
 * crossed_i = 1 then, else 0. */
__kernel void coupling_ccd(__global float4* x, __global float4* v, __global const float4* x0, uint n,
                           __global const uint* fp_off, __global const uint* fp_idx, __global const uint* perm_p,
                           __global const uint4* corner, __global const float4* node_x0,
                           __global const float4* node_x1, __global const float4* node_v1, float gap,
                           __global float* crossed) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], xs = x0[i];
  float best = 2.0f;
  float4 hit_n = (float4)(0.0f), hit_p = (float4)(0.0f), hit_v = (float4)(0.0f);
  uint4 last = (uint4)(0xFFFFFFFFu);
  for (uint o = fp_off[i]; o < fp_off[i + 1u]; ++o) {
    uint4 c = corner[perm_p[fp_idx[o]]];
    /* skip runs of the same face (neighbours in a cell often share it) */
    if (c.x == last.x && c.y == last.y && c.z == last.z) continue;
    last = c;
    float4 a1 = node_x1[c.x], b1 = node_x1[c.y], c1 = node_x1[c.z];
    float4 shift = (a1 + b1 + c1 - node_x0[c.x] - node_x0[c.y] - node_x0[c.z]) / 3.0f;
    float4 p0 = xs + shift; /* the start, in the face's frame */
    float4 d = xi - p0;
    float4 e1 = b1 - a1, e2 = c1 - a1;
    float3 pv = cross(d.xyz, e2.xyz);
    float det = dot(e1.xyz, pv);
    if (fabs(det) < 1e-20f) continue; /* moving along the face */
    float inv = 1.0f / det;
    float3 tv = (p0 - a1).xyz;
    /* a path through an edge or a vertex must hit one of the faces there: a
     * little slack in the barycentric bounds */
    const float eps = 1e-4f;
    float u = dot(tv, pv) * inv;
    if (u < -eps || u > 1.0f + eps) continue;
    float3 qv = cross(tv, e1.xyz);
    float w = dot(d.xyz, qv) * inv;
    if (w < -eps || u + w > 1.0f + eps) continue;
    float s = dot(e2.xyz, qv) * inv; /* along the segment */
    if (s < 0.0f || s > 1.0f || s >= best) continue;
    best = s;
    float3 nrm = normalize(cross(e1.xyz, e2.xyz));
    if (dot((p0 - a1).xyz, nrm) < 0.0f) nrm = -nrm; /* towards the start side */
    hit_n = (float4)(nrm, 0.0f);
    hit_p = (float4)((a1 + u * e1 + w * e2).xyz, 0.0f);
    hit_v = (1.0f - u - w) * node_v1[c.x] + u * node_v1[c.y] + w * node_v1[c.z];
  }
  crossed[i] = 0.0f;
  if (best > 1.0f) return;
  float4 vi = v[i];
  float vr = dot((vi - hit_v).xyz, hit_n.xyz);
  if (vr < 0.0f) vi -= vr * hit_n;
  vi.w = 0.0f;
  x[i] = hit_p + gap * hit_n;
  v[i] = vi;
  crossed[i] = 1.0f;
}
