/* Non-pressure forces of Akinci et al.: surface tension (cohesion + curvature)
 * and fluid-boundary adhesion of Akinci, Akinci & Teschner 2013, "Versatile
 * surface tension and adhesion for SPH fluids" (ACM TOG 32(6) 182), and
 * viscous friction with static Akinci 2012 boundary particles in the form
 * SPlisHSPlasH's Viscosity_Standard applies to them.
 *
 * Every array is in the fluid set's sorted order; ff_* lists index the fluid
 * (i itself included), fb_* lists the boundary set (its own sorted order),
 * psi_k = rho0 V_k.  The paper writes forces for equal masses; here they are
 * accelerations (the force over m_i) with per-particle masses m_j. */
#include "common.h"

/* Cohesion spline C(r) of the paper, support h, written in q = r / h:
 *   32/(pi h^9) (h-r)^3 r^3              = 32/(pi h^3) (1-q)^3 q^3           for h/2 < r <= h
 *   32/(pi h^9) (2 (h-r)^3 r^3 - h^6/64) = 32/(pi h^3) (2 (1-q)^3 q^3 - 1/64) for 0 < r <= h/2
 * and 0 beyond h (continuous at h/2: both give 1/64; negative, i.e. repulsive,
 * below r ~ 0.27 h).  SPlisHSPlasH's CohesionKernel subtracts h^6/64 without
 * the 32/(pi h^9) factor, which drops the constant in practice; this follows
 * the paper. */
inline float akinci_cohesion_c(float r, float h) {
  float q = r / h;
  if (q > 1.0f) return 0.0f;
  float t = (1.0f - q) * q;
  float s = t * t * t;
  float c = 32.0f / (M_PI_F * h * h * h);
  return q > 0.5f ? c * s : c * (2.0f * s - 1.0f / 64.0f);
}

/* Adhesion spline A(r) of the paper:
 *   0.007/h^3.25 (-4r^2/h + 6r - 2h)^(1/4) = 0.007/h^3 (-4q^2 + 6q - 2)^(1/4) for h/2 < r <= h,
 * 0 otherwise (zero at both ends, its peak at r = 3h/4).  The base in the
 * factored form 2 (2q - 1)(1 - q), which has no cancellation near the ends. */
inline float akinci_adhesion_a(float r, float h) {
  float q = r / h;
  if (q <= 0.5f || q > 1.0f) return 0.0f;
  float b = 2.0f * (2.0f * q - 1.0f) * (1.0f - q);
  return 0.007f / (h * h * h) * sqrt(sqrt(b));
}

/* x, m, rho, ff lists -> normal_i = h sum_j (m_j / rho_j) grad W_ij (the paper's
 * scaled colour-field gradient, ~0 inside, pointing out of the fluid
 * at its surface with |n| of order 1). */
__kernel void akinci_normals(__global const float4* x, __global const float* m, __global const float* rho,
                             uint n, __global const uint* ff_off, __global const uint* ff_idx, float h,
                             __global float4* normal) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i];
  float4 s = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    s += (m[j] / rho[j]) * soak_cubic_grad(d, r, h);
  }
  s *= h;
  s.w = 0.0f;
  normal[i] = s;
}

/* x, v, m, rho, normal, lists -> v_out_i = v_i + dt a_i with, each term on when its
 * coefficient is > 0 (x_ij = x_i - x_j, r = |x_ij|, pairs with r <= 1e-6 h skipped
 * in the direction terms):
 *   surface tension (cohesion + curvature, symmetrised by K_ij), K_ij = 2 rho0 / (rho_i + rho_j):
 *     a_i += -gamma sum_j K_ij [m_j C(r_ij) x_ij / r_ij + (n_i - n_j)]
 *   adhesion (the paper's force is m_i times this):
 *     a_i += -beta sum_k psi_k A(r_ik) x_ik / r_ik
 *   boundary friction (SPlisHSPlasH Viscosity_Standard, static boundary, d = 2 (3 + 2) = 10):
 *     a_i += 10 nu sum_k (psi_k / rho_i) (v_i . x_ik) / (r_ik^2 + 0.01 h^2) grad W_ik.
 * The friction decelerates: grad W_ik = (W'(r) / r) x_ik with W' <= 0, so its
 * term is -10 nu sum_k c_k (v_i . x_ik) x_ik with c_k >= 0, and
 * a_i . v_i = -10 nu sum_k c_k (v_i . x_ik)^2 <= 0 (a wall slows what moves
 * along it or into it).  Gather only: each work-item writes v_out[i]. */
__kernel void akinci_accelerate(__global const float4* x, __global const float4* v, __global const float* m,
                                __global const float* rho, __global const float4* normal, uint n,
                                __global const uint* ff_off, __global const uint* ff_idx,
                                __global const float4* xb, __global const float* psi,
                                __global const uint* fb_off, __global const uint* fb_idx, float h, float dt,
                                float rho0, float gamma, float beta, float nu, __global float4* v_out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], vi = v[i];
  float rho_i = rho[i];
  float eps = 1e-6f * h;
  float4 a = (float4)(0.0f);
  if (gamma > 0.0f) {
    float4 ni = normal[i];
    float4 st = (float4)(0.0f);
    for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
      uint j = ff_idx[o];
      float4 d = xi - x[j];
      float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
      float4 t = ni - normal[j];
      if (r > eps) t += (m[j] * akinci_cohesion_c(r, h) / r) * d;
      st += (2.0f * rho0 / (rho_i + rho[j])) * t;
    }
    a -= gamma * st;
  }
  if (beta > 0.0f || nu > 0.0f) {
    float4 adh = (float4)(0.0f), fr = (float4)(0.0f);
    float h2 = 0.01f * h * h;
    for (uint o = fb_off[i]; o < fb_off[i + 1u]; ++o) {
      uint k = fb_idx[o];
      float4 d = xi - xb[k];
      float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
      float r = sqrt(r2);
      if (beta > 0.0f && r > eps) adh += (psi[k] * akinci_adhesion_a(r, h) / r) * d;
      if (nu > 0.0f) fr += (psi[k] * dot(vi.xyz, d.xyz) / (r2 + h2)) * soak_cubic_grad(d, r, h);
    }
    a += (-beta) * adh + (10.0f * nu / rho_i) * fr;
  }
  a.w = 0.0f;
  v_out[i] = vi + dt * a;
}
