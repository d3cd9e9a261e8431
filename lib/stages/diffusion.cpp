#include "stages/diffusion.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

namespace soak {

std::vector<float> physical_capacity(const ClothMesh& rest, double kg_per_area) {
  std::vector<double> area(rest.vertices.size(), 0.0);
  for (const auto& t : rest.triangles) {
    double e1[3], e2[3];
    for (int a = 0; a < 3; ++a)
      e1[a] = double(rest.vertices[t[1]][a]) - rest.vertices[t[0]][a],
      e2[a] = double(rest.vertices[t[2]][a]) - rest.vertices[t[0]][a];
    const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    const double third = std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]) / 6.0;
    for (uint32_t k : t) area[k] += third;
  }
  std::vector<float> out(area.size());
  for (size_t i = 0; i < area.size(); ++i) out[i] = float(area[i] * kg_per_area);
  return out;
}

Diffusion::Diffusion(Context& ctx, Cloth& cloth, const ClothMesh& rest, const std::vector<float>& capacity,
                     const DiffusionParams& p)
    : cloth_(cloth),
      p_(p),
      n_(cloth.nodes()),
      capacity_(capacity),
      flux_k_(ctx, "diffusion", "diffusion_flux"),
      limit_k_(ctx, "diffusion", "diffusion_limit"),
      apply_k_(ctx, "diffusion", "diffusion_apply") {
  if (rest.vertices.size() != n_) fail(SOAK_ERROR_INTERNAL, "diffusion: the rest mesh and the cloth differ");
  if (capacity_.size() != n_) fail(SOAK_ERROR_INVALID_ARGUMENT, "diffusion: one capacity per node");
  for (float c : capacity_)
    if (!(c > 0.0f) || !std::isfinite(c)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous: a node's capacity must be > 0");
  if (!(p_.k_d >= 0.0f) || !std::isfinite(p_.k_d)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.k_d must be >= 0");
  if (!(p_.drift_speed >= 0.0f) || !std::isfinite(p_.drift_speed))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.drift_speed must be >= 0");
  if (!(p_.max_saturation >= 1.0f && p_.max_saturation <= 1024.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous: s*_max must be in [1, 1024]");

  // cotangent weights of the rest mesh (Pinkall & Polthier 1993): edge (i, j)
  // gets (cot a + cot b) / 2 over the angles opposite it; the lumped node
  // area is a third of the adjacent triangles'
  std::map<std::pair<uint32_t, uint32_t>, double> cot;
  std::vector<double> area(n_, 0.0);
  for (const auto& t : rest.triangles) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t i = t[k], j = t[(k + 1) % 3], o = t[(k + 2) % 3];
      double u[3], v[3];
      for (int a = 0; a < 3; ++a)
        u[a] = double(rest.vertices[i][a]) - rest.vertices[o][a], v[a] = double(rest.vertices[j][a]) - rest.vertices[o][a];
      const double dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
      const double cr[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
      const double twice = std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
      if (!(twice > 0)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous: the cloth has a degenerate triangle");
      cot[{std::min(i, j), std::max(i, j)}] += 0.5 * dot / twice;
      if (k == 0)
        for (uint32_t m : t) area[m] += twice / 6.0;
    }
  }
  // an obtuse pair makes a weight negative: clamped at 0, the maximum
  // principle holds on any mesh (the price: less accuracy there)
  std::vector<cl_uint2> ends;
  std::vector<cl_float> weight, length;
  std::vector<std::vector<uint32_t>> at(n_);
  for (const auto& [e, c] : cot) {
    const double per_area = 0.5 * (capacity_[e.first] / area[e.first] + capacity_[e.second] / area[e.second]);
    const float w = float(std::max(0.0, c) * per_area);
    edges_.push_back({e.first, e.second, w});
    at[e.first].push_back(uint32_t(ends.size()));
    at[e.second].push_back(uint32_t(ends.size()));
    ends.push_back(cl_uint2{{e.first, e.second}});
    weight.push_back(w);
    double l2 = 0;
    for (int a = 0; a < 3; ++a) {
      const double d = double(rest.vertices[e.second][a]) - rest.vertices[e.first][a];
      l2 += d * d;
    }
    length.push_back(float(std::sqrt(l2)));
  }
  std::vector<cl_uint> off(1, 0), node_edge;
  double rate = 0;  // max_i sum_j W_ij (k_d + U |x_ij|) / C_i: the fastest a node can drain
  for (size_t i = 0; i < n_; ++i) {
    double s = 0;
    for (uint32_t e : at[i]) node_edge.push_back(e), s += edges_[e].w * (double(p_.k_d) + double(p_.drift_speed) * length[e]);
    off.push_back(cl_uint(node_edge.size()));
    rate = std::max(rate, s / capacity_[i]);
  }
  dt_stable_ = rate > 0 ? 1.0 / rate : INFINITY;

  const size_t E = std::max<size_t>(ends.size(), 1);
  ends_ = Buffer<cl_uint2>(ctx, E, "diffusion.ends");
  ends_.write(ends.data(), ends.size());
  weight_ = Buffer<cl_float>(ctx, E, "diffusion.weight");
  weight_.write(weight.data(), weight.size());
  flux_ = Buffer<cl_long>(ctx, E, "diffusion.flux");
  cap_ = Buffer<cl_float>(ctx, n_, "diffusion.capacity");
  cap_.write(capacity_);
  lambda_ = Buffer<cl_uint>(ctx, n_, "diffusion.lambda");
  lambda_in_ = Buffer<cl_uint>(ctx, n_, "diffusion.lambda_in");
  // each node's room: whole quanta up to s*_max (as Absorption's q_max)
  std::vector<cl_uint> qmax(n_);
  for (size_t i = 0; i < n_; ++i)
    qmax[i] = cl_uint(std::min(4294967295.0, std::floor(double(p_.max_saturation) * capacity_[i] / cloth.quantum())));
  q_max_ = Buffer<cl_uint>(ctx, n_, "diffusion.q_max");
  q_max_.write(qmax);
  off_ = Buffer<cl_uint>(ctx, off.size(), "diffusion.off");
  off_.write(off);
  node_edge_ = Buffer<cl_uint>(ctx, std::max<size_t>(node_edge.size(), 1), "diffusion.node_edge");
  node_edge_.write(node_edge.data(), node_edge.size());
}

uint32_t Diffusion::step(float dt) {
  if (!(dt > 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "diffusion: dt must be > 0");
  const double need = std::ceil(double(dt) / dt_stable_ * (1 - 1e-6));
  if (!(need <= p_.max_substeps))
    fail_step("porous: diffusion substeps",
              "porous: diffusion needs " + std::to_string(need) + " substeps of at most " + std::to_string(dt_stable_) +
                  " s for dt = " + std::to_string(dt) + " s (more than " + std::to_string(p_.max_substeps) +
                  "): lower porous.k_d or dt");
  const uint32_t n = std::max<uint32_t>(1, uint32_t(need));
  step_substeps(dt, n);
  return n;
}

void Diffusion::step_substeps(float dt, uint32_t n) {
  if (edges_.empty() || !(p_.k_d > 0.0f || p_.drift_speed > 0.0f) || n == 0) return;
  const float h = dt / float(n);
  const double g = std::sqrt(double(p_.gravity[0]) * p_.gravity[0] + double(p_.gravity[1]) * p_.gravity[1] +
                             double(p_.gravity[2]) * p_.gravity[2]);
  const cl_float4 g_hat = g > 0 ? cl_float4{{float(p_.gravity[0] / g), float(p_.gravity[1] / g),
                                             float(p_.gravity[2] / g), 0.0f}}
                                : cl_float4{{0, 0, 0, 0}};
  Buffer<cl_uint>& q = cloth_.liquid_quanta();
  const cl_uint E = cl_uint(edges_.size()), N = cl_uint(n_);
  for (uint32_t s = 0; s < n; ++s) {
    flux_k_.args(ends_, weight_, q, cap_, cloth_.x(), E, float(cloth_.quantum()), h, p_.k_d, p_.drift_speed, g_hat, flux_)
        .run(E);
    limit_k_.args(off_, node_edge_, ends_, flux_, q, q_max_, N, lambda_, lambda_in_).run(N);
    apply_k_.args(off_, node_edge_, ends_, flux_, lambda_, lambda_in_, N, q).run(N);
  }
  cloth_.liquid_changed();
}

}  // namespace soak
