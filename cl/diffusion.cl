/* Liquid diffusion inside a cloth (lib/stages/diffusion.hpp: seed paper eq. 11 in the
 * conservative form of docs/porous.md).  Node arrays in mesh order; one flux per rest-mesh
 * edge, gathered by both ends: whole quanta, no atomics, the ledger exact. */
#include "common.h"

/* ends, weight W_e (kg/m^2), quanta, capacity, x (current), quantum, dt, k_d, U, g_hat ->
 * flux_e: quanta from end a to end b this substep (signed, rounded, at most the donor's content):
 * F = dt W_e [k_d (s_a - s_b) + U |x_b - x_a| s_up cos(x_b - x_a, g)], s = quanta q / C, s_up the
 * upper end's: a drift at speed U whatever the edge's length. */
__kernel void diffusion_flux(__global const uint2* ends, __global const float* weight, __global const uint* quanta,
                             __global const float* cap, __global const float4* x, uint edges, float quantum,
                             float dt, float k_d, float drift, float4 g_hat, __global long* flux) {
  uint e = get_global_id(0);
  if (e >= edges) return;
  uint a = ends[e].x, b = ends[e].y;
  float sa = (float)quanta[a] * quantum / cap[a], sb = (float)quanta[b] * quantum / cap[b];
  float4 d = x[b] - x[a];
  float len = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
  float c = len > 0.0f ? (d.x * g_hat.x + d.y * g_hat.y + d.z * g_hat.z) / len : 0.0f;  /* > 0: b is below a */
  float s_up = c > 0.0f ? sa : sb;
  float f = dt * weight[e] * (k_d * (sa - sb) + drift * len * s_up * c) / quantum;  /* quanta, a -> b */
  long k = (long)rint(f);
  /* an edge never moves more than its donor holds (keeps the limiter's products in range) */
  if (k > 0) k = min(k, (long)quanta[a]);
  if (k < 0) k = max(k, -(long)quanta[b]);
  flux[e] = k;
}

/* off/node_edge (node i's edges), ends, flux, quanta, q_max -> lambda_i = floor(2^24 min(1, Q_i / O_i)),
 * O_i = what i gives over all its edges: the fixed-point share of each outgoing flux i pays;
 * lambda_in_i = floor(2^24 min(1, R_i / I_i)), R_i = q_max_i - Q_i its room below s*_max and I_i
 * what its edges would bring: the share of each incoming flux i accepts. */
__kernel void diffusion_limit(__global const uint* off, __global const uint* node_edge, __global const uint2* ends,
                              __global const long* flux, __global const uint* quanta, __global const uint* q_max,
                              uint n, __global uint* lambda, __global uint* lambda_in) {
  uint i = get_global_id(0);
  if (i >= n) return;
  long out = 0, in = 0;
  for (uint o = off[i]; o < off[i + 1u]; ++o) {
    uint e = node_edge[o];
    long f = flux[e];
    if (ends[e].x == i) {
      if (f > 0) out += f; else in -= f;
    } else {
      if (f < 0) out -= f; else in += f;
    }
  }
  long q = (long)quanta[i];
  long room = (long)q_max[i] - q;
  if (room < 0) room = 0;
  lambda[i] = out > q ? (uint)((q << 24) / out) : (1u << 24);
  lambda_in[i] = in > room ? (uint)((room << 24) / in) : (1u << 24);
}

/* off/node_edge, ends, flux, lambda, lambda_in -> quanta_i += what its edges bring - what they take:
 * each edge moves (|f| min(lambda_donor, lambda_in_receiver)) >> 24 quanta, the same number seen
 * from both ends. */
__kernel void diffusion_apply(__global const uint* off, __global const uint* node_edge, __global const uint2* ends,
                              __global const long* flux, __global const uint* lambda, __global const uint* lambda_in,
                              uint n, __global uint* quanta) {
  uint i = get_global_id(0);
  if (i >= n) return;
  long dq = 0;
  for (uint o = off[i]; o < off[i + 1u]; ++o) {
    uint e = node_edge[o];
    long f = flux[e];
    if (f == 0) continue;
    uint a = ends[e].x, b = ends[e].y;
    uint share = f > 0 ? min(lambda[a], lambda_in[b]) : min(lambda[b], lambda_in[a]);
    long moved = ((f > 0 ? f : -f) * (long)share) >> 24;  /* a -> b when f > 0 */
    long signed_moved = f > 0 ? moved : -moved;
    dq += a == i ? -signed_moved : signed_moved;
  }
  quanta[i] = (uint)((long)quanta[i] + dq);
}
