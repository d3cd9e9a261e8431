/* Implicit (backward Euler) cloth substeps: one Newton step of
 *   (M - h dF/dv - h^2 dF/dx) dv = h (F(x, v) + h dF/dx v)
 * (Baraff & Witkin 1998, eq. 16), solved by block-Jacobi preconditioned
 * conjugate gradients, matrix-free.  Per spring from i to j (d = x_j - x_i,
 * l = |d|, e = d / l, rest L): F_i += k (l - L) e + c ((v_j - v_i) . e) e;
 * dF_i/dx_j = k (e e^T + a (I - e e^T)) with a = max(0, 1 - L / l) (the
 * compressed spring's negative transverse term dropped, Choi & Ko 2002, so the
 * matrix stays positive definite), dF_i/dv_j = c e e^T; air damping -air m v.
 * Pinned nodes are filtered out (their dv is 0).  Node order, springs in the
 * per-node CSR of cloth.cl: each work-item writes only its own node; the dot
 * products are summed by one work-group in a fixed order (bitwise reproducible). */
#include "common.h"

/* scalars: 0 rz, 1 alpha, 2 beta, 3 rz at the start, 4 the substeps' largest sqrt(rz / rz0),
 * 5-7 the momentum shift (cloth_implicit_momentum) */
#define CG_RZ 0
#define CG_ALPHA 1
#define CG_BETA 2
#define CG_RZ0 3
#define CG_RES 4
#define CG_SHIFT 5

/* B p for one spring of node i: (h c + h^2 k (1 - a)) (e . p) e + h^2 k a p, the block that
 * couples i and j (A_ij = -B, A_ii = m (1 + h air) I + sum B). */
inline float4 cg_spring_block(float4 xi, float4 xj, float L, float k, float c, float h, float4 p) {
  float4 d = xj - xi;
  d.w = 0.0f;
  float l = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
  if (l <= 0.0f || k == 0.0f) return (float4)(0.0f);
  float4 e = d / l;
  float a = fmax(0.0f, 1.0f - L / l);
  return (h * c + h * h * k * (1.0f - a)) * dot(e, p) * e + h * h * k * a * p;
}

/* P r for the symmetric 3 x 3 block P (Pd: xx, yy, zz; Po: xy, xz, yz). */
inline float4 cg_precondition(float4 Pd, float4 Po, float4 r) {
  return (float4)(Pd.x * r.x + Po.x * r.y + Po.y * r.z, Po.x * r.x + Pd.y * r.y + Po.z * r.z,
                  Po.y * r.x + Po.z * r.y + Pd.z * r.z, 0.0f);
}

/* x, v, masses, springs, pinned, f_ext, g -> b (the right-hand side), the block-Jacobi inverse
 * (pd: xx, yy, zz; po: xy, xz, yz), r = b, z = P b, p = z, dv = 0 (kept as it is when `warm`:
 * cloth_implicit_warm then starts from it); pinned nodes all 0. */
__kernel void cloth_implicit_setup(__global const float4* x, __global const float4* v,
                                   __global const float* m_solid, __global const float* m_liquid,
                                   __global const uint* adj_off, __global const uint* adj_node,
                                   __global const float* adj_rest, __global const float* adj_k,
                                   __global const uint* pinned, __global const float4* f_ext, uint n, float4 g,
                                   float spring_damping, float air_damping, float h, uint warm,
                                   __global float4* r, __global float4* z, __global float4* p,
                                   __global float4* dv, __global float4* pd, __global float4* po) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 zero = (float4)(0.0f);
  if (!warm || pinned[i]) dv[i] = zero;
  if (pinned[i]) {
    r[i] = zero, z[i] = zero, p[i] = zero, pd[i] = zero, po[i] = zero;
    return;
  }
  float4 xi = x[i], vi = v[i];
  float mi = m_solid[i] + m_liquid[i];
  float4 f = f_ext[i] + mi * g - air_damping * mi * vi; /* F(x, v) */
  float4 kv = zero;                                     /* h dF/dx v: sum K_s (v_j - v_i) */
  float dm = mi * (1.0f + h * air_damping);
  float dxx = dm, dyy = dm, dzz = dm, dxy = 0.0f, dxz = 0.0f, dyz = 0.0f;
  for (uint o = adj_off[i]; o < adj_off[i + 1u]; ++o) {
    uint j = adj_node[o];
    float k = adj_k[o];
    float4 d = x[j] - xi;
    d.w = 0.0f;
    float l = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
    if (l <= 0.0f || k == 0.0f) continue; /* k = 0: no spring, no dashpot (cloth_substep) */
    float4 e = d / l, dvij = v[j] - vi;
    dvij.w = 0.0f;
    float a = fmax(0.0f, 1.0f - adj_rest[o] / l);
    f += (k * (l - adj_rest[o]) + spring_damping * dot(dvij, e)) * e;
    kv += k * ((1.0f - a) * dot(e, dvij) * e + a * dvij);
    float along = h * spring_damping + h * h * k * (1.0f - a), iso = h * h * k * a;
    dxx += along * e.x * e.x + iso, dyy += along * e.y * e.y + iso, dzz += along * e.z * e.z + iso;
    dxy += along * e.x * e.y, dxz += along * e.x * e.z, dyz += along * e.y * e.z;
  }
  float4 b = h * (f + h * kv);
  b.w = 0.0f;
  /* the symmetric 3 x 3 block's inverse by cofactors (positive definite: m I plus PSD terms) */
  float cxx = dyy * dzz - dyz * dyz, cxy = dxz * dyz - dxy * dzz, cxz = dxy * dyz - dxz * dyy;
  float cyy = dxx * dzz - dxz * dxz, cyz = dxy * dxz - dxx * dyz, czz = dxx * dyy - dxy * dxy;
  float det = dxx * cxx + dxy * cxy + dxz * cxz;
  float id = 1.0f / det;
  float4 Pd = (float4)(cxx * id, cyy * id, czz * id, 0.0f), Po = (float4)(cxy * id, cxz * id, cyz * id, 0.0f);
  pd[i] = Pd, po[i] = Po;
  float4 zi = cg_precondition(Pd, Po, b);
  r[i] = b, z[i] = zi, p[i] = zi;
}

/* a, b (n nodes) -> s = sum a . b in a fixed order (one work-group), then by mode: 0 rz = rz0 = s;
 * 1 alpha = rz / s; 2 beta = s / rz, rz = s.  Once rz <= tol^2 rz0 the solve is converged:
 * alpha = beta = 0 from then on (no readback to stop it). */
__kernel void cloth_implicit_reduce(__global const float4* a, __global const float4* b, uint n, uint mode,
                                    float tol, __global float* s, __local float* tmp) {
  uint lid = get_local_id(0), L = get_local_size(0);
  float acc = 0.0f;
  for (uint i = lid; i < n; i += L) acc += dot(a[i].xyz, b[i].xyz);
  tmp[lid] = acc;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid != 0) return;
  float t = 0.0f;
  for (uint q = 0; q < L; ++q) t += tmp[q];
  float rz = s[CG_RZ];
  bool done = !(rz > tol * tol * s[CG_RZ0]);
  if (mode == 0u) {
    s[CG_RZ] = t, s[CG_RZ0] = t;
  } else if (mode == 1u) {
    s[CG_ALPHA] = (done || !(t > 0.0f)) ? 0.0f : rz / t;
  } else {
    s[CG_BETA] = (done || !(rz > 0.0f)) ? 0.0f : t / rz;
    if (!done) s[CG_RZ] = t;
  }
}

/* x (the substep's start), p, springs -> Ap = A p (pinned rows 0; p is 0 on pinned nodes). */
__kernel void cloth_implicit_matvec(__global const float4* x, __global const float* m_solid,
                                    __global const float* m_liquid, __global const uint* adj_off,
                                    __global const uint* adj_node, __global const float* adj_rest,
                                    __global const float* adj_k, __global const uint* pinned, uint n,
                                    float spring_damping, float air_damping, float h, __global const float4* p,
                                    __global float4* Ap) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (pinned[i]) {
    Ap[i] = (float4)(0.0f);
    return;
  }
  float4 xi = x[i], pi = p[i];
  float4 y = (m_solid[i] + m_liquid[i]) * (1.0f + h * air_damping) * pi;
  for (uint o = adj_off[i]; o < adj_off[i + 1u]; ++o) {
    uint j = adj_node[o];
    y += cg_spring_block(xi, x[j], adj_rest[o], adj_k[o], spring_damping, h, pi - p[j]);
  }
  y.w = 0.0f;
  Ap[i] = y;
}

/* alpha (s), p, Ap, the preconditioner -> dv += alpha p, r -= alpha Ap, z = P r. */
__kernel void cloth_implicit_update(__global const float* s, __global const float4* p, __global const float4* Ap,
                                    __global const float4* pd, __global const float4* po, uint n,
                                    __global float4* dv, __global float4* r, __global float4* z) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float alpha = s[CG_ALPHA];
  dv[i] += alpha * p[i];
  float4 ri = r[i] - alpha * Ap[i];
  r[i] = ri;
  z[i] = cg_precondition(pd[i], po[i], ri);
}

/* b (in r), A dv (Ap), the preconditioner -> r = b - A dv, z = P r, p = z: CG from the last solve's
 * dv (a trial step of the same substep start under slightly other forces). */
__kernel void cloth_implicit_warm(__global const float4* Ap, __global const float4* pd, __global const float4* po,
                                  uint n, __global float4* r, __global float4* z, __global float4* p) {
  uint i = get_global_id(0);
  if (i >= n) return;
  float4 ri = r[i] - Ap[i];
  ri.w = 0.0f;
  r[i] = ri;
  float4 zi = cg_precondition(pd[i], po[i], ri);
  z[i] = zi;
  p[i] = zi;
}

/* beta (s), z -> p = z + beta p. */
__kernel void cloth_implicit_direction(__global const float* s, __global const float4* z, uint n,
                                       __global float4* p) {
  uint i = get_global_id(0);
  if (i >= n) return;
  p[i] = z[i] + s[CG_BETA] * p[i];
}

/* r, masses (a cloth without pins) -> s[5..7] = sum r / sum m (1 + h air): the uniform velocity
 * shift that makes sum (A dv) = sum b, i.e. the cloth's momentum change exactly h (its weight + the
 * external forces - air), however few the iterations (a uniform shift stretches no spring, so the
 * spring blocks of A annihilate it). One work-group, fixed order. */
__kernel void cloth_implicit_momentum(__global const float4* r, __global const float* m_solid,
                                      __global const float* m_liquid, uint n, float h, float air_damping,
                                      __global float* s, __local float4* tmp) {
  uint lid = get_local_id(0), L = get_local_size(0);
  float4 acc = (float4)(0.0f);
  for (uint i = lid; i < n; i += L) {
    float4 ri = r[i];
    ri.w = (m_solid[i] + m_liquid[i]) * (1.0f + h * air_damping);
    acc += ri;
  }
  tmp[lid] = acc;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid != 0) return;
  float4 t = (float4)(0.0f);
  for (uint q = 0; q < L; ++q) t += tmp[q];
  s[CG_SHIFT] = t.x / t.w, s[CG_SHIFT + 1] = t.y / t.w, s[CG_SHIFT + 2] = t.z / t.w;
}

/* dv, pinned (, the momentum shift when `shift`) -> v += dv, x += h v (pinned nodes: v = pin_v,
 * x = pin_x0 + pin_d); work-item 0 keeps the substeps' largest relative residual sqrt(rz / rz0) in s. */
__kernel void cloth_implicit_commit(__global const float4* dv, __global const uint* pinned, uint n, float h,
                                    uint shift, __global const float4* pin_x0, float4 pin_d, float4 pin_v,
                                    __global float4* x, __global float4* v,
                                    __global float* s) {
  uint i = get_global_id(0);
  if (i >= n) return;
  if (i == 0u) {
    float rz0 = s[CG_RZ0];
    float res = rz0 > 0.0f ? sqrt(fmax(s[CG_RZ], 0.0f) / rz0) : 0.0f;
    s[CG_RES] = fmax(s[CG_RES], res);
  }
  if (pinned[i]) {
    v[i] = pin_v;
    x[i] = pin_x0[i] + pin_d;
    return;
  }
  float4 vi = v[i] + dv[i];
  if (shift) vi += (float4)(s[CG_SHIFT], s[CG_SHIFT + 1], s[CG_SHIFT + 2], 0.0f);
  vi.w = 0.0f;
  v[i] = vi;
  x[i] += h * vi;
}
