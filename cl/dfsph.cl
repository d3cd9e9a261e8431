/* Divergence-free SPH (Bender & Koschier 2015, 2017) with Akinci 2012
 * boundaries, over compact neighbour lists.  Every array is in the fluid set's
 * sorted order; ff_* lists index the fluid (i itself included), fb_* lists the
 * boundary set (its own sorted order), psi_k = rho0 V_k.
 *
 * Per-particle masses throughout.  With kappa_i = p_i / rho_i the pressure
 * acceleration is a_i = -sum_j m_j (kappa_i/rho_i + kappa_j/rho_j) grad W_ij
 * - (kappa_i/rho_i) sum_k psi_k grad W_ik, and a Jacobi step on kappa_i alone
 * changes i's density rate by -dt kappa_i / alpha_i with
 * alpha_i = rho_i / (|sum_j m_j gW_ij + sum_k psi_k gW_ik|^2 + m_i sum_j m_j |gW_ij|^2)
 * (the 2017 paper's alpha, whose m_j^2 becomes m_i m_j for unequal masses). */
#include "common.h"

/* x, m, lists -> rho_i = sum_j m_j W_ij + sum_k psi_k W_ik (static and moving boundary),
 * alpha_i (0 without neighbours),
 * gb_i = sum_k psi_k gradW_ik (static boundary: fixed for the step, so the solver
 * iterations use it instead of looping over the boundary again), and with cache != 0
 * G[o] = m_j gradW_ij for every list entry o = (i, j) (positions are fixed during the
 * solves, so the iterations read G instead of evaluating the kernel again). */
__kernel void dfsph_density_alpha(__global const float4* x, __global const float* m, uint n,
                                  __global const uint* ff_off, __global const uint* ff_idx,
                                  __global const float4* xb, __global const float* psi,
                                  __global const uint* fb_off, __global const uint* fb_idx,
                                  __global const float4* xp, __global const float4* vp,
                                  __global const float* psip, __global const uint* fp_off,
                                  __global const uint* fp_idx, __global const float* invmp, uint mobile, float h,
                                  __global float* rho, __global float* alpha, __global float4* gb,
                                  __global float* gbv, uint cache, __global float4* G) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i];
  float rho_i = 0.0f, sq = 0.0f;
  float4 g = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    rho_i += m[j] * soak_cubic_w(r, h);
    float4 gw = m[j] * soak_cubic_grad(d, r, h);
    if (cache) G[o] = gw;
    g += gw;
    sq += dot(gw, gw) / m[j] * m[i];  /* m_i m_j |gW|^2 */
  }
  float4 gbi = (float4)(0.0f);
  for (uint o = fb_off[i]; o < fb_off[i + 1u]; ++o) {
    uint k = fb_idx[o];
    float4 d = xi - xb[k];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    rho_i += psi[k] * soak_cubic_w(r, h);
    gbi += psi[k] * soak_cubic_grad(d, r, h);
  }
  /* moving boundary (a cloth's porous particles, velocities vp): its gradient joins
   * gb, and -sum_p psi_p vp . gradW_ip, fixed within the step, joins Drho/Dt */
  float bv = 0.0f;
  for (uint o = fp_off[i]; o < fp_off[i + 1u]; ++o) {
    uint k = fp_idx[o];
    float4 d = xi - xp[k];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    rho_i += psip[k] * soak_cubic_w(r, h);
    float4 gw = psip[k] * soak_cubic_grad(d, r, h);
    gbi += gw;
    bv -= dot(vp[k], gw);
    /* a moving boundary that answers the pressure (mobile, strong coupling) adds its own
     * speed-up to the diagonal: kappa_i moves k by dt m_i (kappa_i / rho_i) psi_k gW invm_k */
    if (mobile) sq += dot(gw, gw) * m[i] * invmp[k];
  }
  g += gbi;
  float denom = dot(g, g) + sq;
  gb[i] = gbi;
  gbv[i] = bv;
  rho[i] = rho_i;
  alpha[i] = denom > 0.0f ? rho_i / denom : 0.0f;
}

/* x, v, m, rho, alpha, lists -> the solver residual of i and its kappa.
 * mode 0 (divergence): e_i = max(Drho_i/Dt, 0) * dt, kappa_i = e_i alpha_i / dt^2;
 * mode 1 (density):    e_i = max(beta (rho_i - rho0) + dt Drho_i/Dt, 0), kappa_i = e_i alpha_i / dt^2;
 * (beta = min(1, dt / tau): the compression a step starts with is removed over tau at the
 * shortest, so the velocity it costs stays bounded as dt -> 0; beta = 1 is Bender & Koschier 2017);
 * Drho_i/Dt = sum_j m_j (v_i - v_j) . gW_ij + sum_k psi_k (v_i - v_k) . gW_ik = ... + v_i . gb_i + gbv_i
 * (gb_i = sum_k psi_k gW_ik, gbv_i = -sum_k psi_k v_k . gW_ik: only a cloth's particles move).
 * Only compression is corrected (a free surface may expand). */
__kernel void dfsph_residual(__global const float4* x, __global const float4* v, __global const float* m,
                             __global const float* rho, __global const float* alpha, uint n,
                             __global const uint* ff_off, __global const uint* ff_idx,
                             __global const float4* gb, __global const float* gbv,
                             __global const uint* fb_off, __global const uint* fp_off, float h, float dt,
                             float rho0, float beta, uint mode, uint min_neighbours, float omega,
                             __global const float* ksum, __global float* kappa, __global float* err) {
  uint i = get_global_id(0);
  if (i >= n) return;
  /* neighbours other than i itself: a particle short of them (at a free
   * surface) has no meaningful divergence to correct (as SPlisHSPlasH: 20 in 3D) */
  uint neighbours = ff_off[i + 1u] - ff_off[i] - 1u + fb_off[i + 1u] - fb_off[i] + fp_off[i + 1u] - fp_off[i];
  float4 xi = x[i], vi = v[i];
  float rate = 0.0f;
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    rate += m[j] * dot(vi - v[j], soak_cubic_grad(d, r, h));
  }
  rate += dot(vi, gb[i]) + gbv[i];
  /* fmax(NaN, 0) would be 0: keep a NaN so the average error exposes it */
  float raw = mode == 0u ? rate * dt : beta * (rho[i] - rho0) + dt * rate;
  float e = isnan(raw) ? raw : fmax(raw, 0.0f);
  if (neighbours < min_neighbours) e = 0.0f;
  float k = e * alpha[i] / (dt * dt);
  if (omega > 0.0f) k = fmax(ksum[i] + omega * raw * alpha[i] / (dt * dt), 0.0f) - ksum[i];
  kappa[i] = k;
  err[i] = e;
}

/* x, m, rho, kappa, lists, gb -> v_i -= dt a_i^pressure, kappa_sum_i += kappa_i (only i's
 * own entries are written, so in place). */
__kernel void dfsph_correct(__global const float4* x, __global float4* v, __global const float* m,
                            __global const float* rho, __global const float* kappa,
                            __global float* kappa_sum, uint n,
                            __global const uint* ff_off, __global const uint* ff_idx,
                            __global const float4* gb, float h, float dt) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i];
  float ki = kappa[i] / rho[i];
  float4 a = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    a += m[j] * (ki + kappa[j] / rho[j]) * soak_cubic_grad(d, r, h);
  }
  a += ki * gb[i];
  v[i] -= dt * a;
  kappa_sum[i] += kappa[i];
}

/* x, v, m, rho, lists -> v_out_i = v_i + c sum_j (m_j / rho_j) (v_j - v_i) W_ij: XSPH
 * (Monaghan 1989; Schechter & Bridson 2012 use it as artificial viscosity). */
__kernel void dfsph_xsph(__global const float4* x, __global const float4* v, __global const float* m,
                         __global const float* rho, uint n, __global const uint* ff_off,
                         __global const uint* ff_idx, float h, float c, __global float4* v_out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], vi = v[i], dv = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    dv += (m[j] / rho[j]) * soak_cubic_w(r, h) * (v[j] - vi);
  }
  v_out[i] = vi + c * dv;
}

/* x, v, m, rho, lists -> v_out_i = v_i + dt 2 (d + 2) nu sum_j (m_j / rho_j) (v_ij . x_ij) /
 * (|x_ij|^2 + 0.01 h^2) gradW_ij: the Laplacian viscosity of Morris et al. 1997 in the form of
 * Monaghan 2005 eq. 6.11 (d = 3), a physical rate in m^2/s. */
__kernel void dfsph_viscosity(__global const float4* x, __global const float4* v, __global const float* m,
                              __global const float* rho, uint n, __global const uint* ff_off,
                              __global const uint* ff_idx, float h, float nu, float dt, __global float4* v_out) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i], vi = v[i], a = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    float4 d = xi - x[j];
    float r2 = d.x * d.x + d.y * d.y + d.z * d.z;
    float r = sqrt(r2);
    a += (m[j] / rho[j]) * dot(vi - v[j], d) / (r2 + 0.01f * h * h) * soak_cubic_grad(d, r, h);
  }
  v_out[i] = vi + (dt * 10.0f * nu) * a;
}

/* v -> v + dt g (gravity; the other non-pressure forces are stages/akinci_forces). */
__kernel void dfsph_accelerate(__global float4* v, uint n, float4 g, float dt) {
  uint i = get_global_id(0);
  if (i < n) v[i] += dt * g;
}

/* x, v (any order), obstacles -> partial[2w], partial[2w+1] over chunk w:
 * (max |v|, non-finite count, count whose next position x + dt v leaves
 * [lo, hi] (the container, or the domain when it is closed), count entering an
 * obstacle), (count whose next position leaves the domain [dlo, dhi], max rho, 0, 0). */
__kernel void dfsph_health(__global const float4* x, __global const float4* v, __global const float* rho,
                           uint n, uint chunk, uint W,
                           float dt, float4 lo, float4 hi, float4 dlo, float4 dhi,
                           __global const float4* obstacles, uint n_obstacles, __global float4* partial) {
  uint w = get_global_id(0);
  if (w >= W) return;
  uint begin = min(w * chunk, n), end = min(begin + chunk, n);
  float vmax = 0.0f, bad = 0.0f, out = 0.0f, inside = 0.0f, gone = 0.0f, rmax = 0.0f;
  for (uint i = begin; i < end; ++i) {
    float4 xi = x[i], vi = v[i];
    rmax = fmax(rmax, rho[i]);
    int4 fx = isfinite(xi), fv = isfinite(vi); /* -1 for true */
    if ((fx.x & fx.y & fx.z & fv.x & fv.y & fv.z) == 0) {
      bad += 1.0f;
      continue;
    }
    vmax = fmax(vmax, length(vi.xyz));
    float4 next = xi + dt * vi;
    int4 below = isless(next, lo), above = isgreater(next, hi);
    if ((below.x | below.y | below.z | above.x | above.y | above.z) & 1) out += 1.0f;
    below = isless(next, dlo);
    above = isgreater(next, dhi);
    if ((below.x | below.y | below.z | above.x | above.y | above.z) & 1) gone += 1.0f;
    for (uint o = 0u; o < n_obstacles; ++o) {
      float4 a = obstacles[2u * o], b = obstacles[2u * o + 1u];
      int in;
      if (a.w == 1.0f) {
        int4 ge = isgreater(next, a), le = isless(next, b);
        in = (ge.x & ge.y & ge.z & le.x & le.y & le.z) & 1;
      } else {
        float4 d = next - a;
        in = d.x * d.x + d.y * d.y + d.z * d.z < b.x * b.x;
      }
      if (in) inside += 1.0f;
    }
  }
  partial[2u * w] = (float4)(vmax, bad, out, inside);
  partial[2u * w + 1u] = (float4)(gone, rmax, 0.0f, 0.0f);
}

/* x, v -> x + dt v. */
__kernel void dfsph_advect(__global float4* x, __global const float4* v, uint n, float dt) {
  uint i = get_global_id(0);
  if (i < n) x[i] += dt * v[i];
}

/* kappa_sum (last step), err (residual before any pressure this step) -> kappa_i =
 * scale * kappa_sum_i where i is compressed now, else 0 (applied by dfsph_correct, which
 * starts this step's sum with it); kappa_sum = 0.  Warm-starting particles that are not
 * compressed pushes them apart with nothing to stop it (measured: blow-up). */
__kernel void dfsph_warm_start(__global float* kappa_sum, __global const float* err, uint n, float scale,
                               __global float* kappa) {
  uint i = get_global_id(0);
  if (i >= n) return;
  kappa[i] = err[i] > 0.0f ? kappa_sum[i] * scale : 0.0f;
  kappa_sum[i] = 0.0f;
}

/* As dfsph_residual, with the pair terms m_j gradW_ij read from G (dfsph_density_alpha). */
__kernel void dfsph_residual_cached(__global const float4* v, __global const float* rho,
                                    __global const float* alpha, uint n, __global const uint* ff_off,
                                    __global const uint* ff_idx, __global const float4* G,
                                    __global const float4* gb, __global const float* gbv,
                                    __global const uint* fb_off, __global const uint* fp_off, float dt, float rho0,
                                    float beta, uint mode, uint min_neighbours, float omega,
                                    __global const float* ksum, __global float* kappa, __global float* err) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint neighbours = ff_off[i + 1u] - ff_off[i] - 1u + fb_off[i + 1u] - fb_off[i] + fp_off[i + 1u] - fp_off[i];
  float4 vi = v[i];
  float rate = 0.0f;
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) rate += dot(vi - v[ff_idx[o]], G[o]);
  rate += dot(vi, gb[i]) + gbv[i];
  float raw = mode == 0u ? rate * dt : beta * (rho[i] - rho0) + dt * rate;
  float e = isnan(raw) ? raw : fmax(raw, 0.0f);
  if (neighbours < min_neighbours) e = 0.0f;
  float k = e * alpha[i] / (dt * dt);
  if (omega > 0.0f) k = fmax(ksum[i] + omega * raw * alpha[i] / (dt * dt), 0.0f) - ksum[i];
  kappa[i] = k;
  err[i] = e;
}

/* As dfsph_correct, with the pair terms m_j gradW_ij read from G. */
__kernel void dfsph_correct_cached(__global float4* v, __global const float* rho, __global const float* kappa,
                                   __global float* kappa_sum, uint n, __global const uint* ff_off,
                                   __global const uint* ff_idx, __global const float4* G,
                                   __global const float4* gb, float dt) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float ki = kappa[i] / rho[i];
  float4 a = (float4)(0.0f);
  for (uint o = ff_off[i]; o < ff_off[i + 1u]; ++o) {
    uint j = ff_idx[o];
    a += (ki + kappa[j] / rho[j]) * G[o];
  }
  a += ki * gb[i];
  v[i] -= dt * a;
  kappa_sum[i] += kappa[i];
}

/* x, porous x, v, psi (sorted), fp lists -> gbv_i = -sum_k psi_k v_k . gradW_ik: the moving
 * boundary's part of Drho_i/Dt again, after a strong coupling moved its particles within
 * the solve (as in dfsph_density_alpha). */
__kernel void dfsph_porous_rate(__global const float4* x, uint n, __global const float4* xp,
                                __global const float4* vp, __global const float* psip,
                                __global const uint* fp_off, __global const uint* fp_idx, float h,
                                __global float* gbv) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 xi = x[i];
  float bv = 0.0f;
  for (uint o = fp_off[i]; o < fp_off[i + 1u]; ++o) {
    uint k = fp_idx[o];
    float4 d = xi - xp[k];
    float r = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    bv -= dot(vp[k], psip[k] * soak_cubic_grad(d, r, h));
  }
  gbv[i] = bv;
}
