// Liquid diffusion inside a cloth (seed paper eq. 11, in the conservative
// form of docs/porous.md): the nodes own the liquid (whole quanta of the
// ledger, Cloth::liquid_quanta), and each mesh edge (i, j) carries one
// antisymmetric flux per substep,
//   F_ij = dt c_ij w_ij [k_d (s_i - s_j) + U |x_ij| s_up cos(x_j - x_i, g)],
// with s = m_liquid / capacity, w_ij = (cot a + cot b) / 2 the cotangent
// weight of the rest mesh (clamped at 0), c_ij the mean capacity per area of
// its ends (kg/m^2), s_up the saturation of the edge's upper end (gravity
// cannot draw liquid out of dry cloth, and it moves liquid down at U).  In
// the continuum: d(c s)/dt = div(k_d c grad s) - div(c s U g_hat): D = k_d and
// a drift speed U whatever the mesh (the paper's eta_d (s_i - s_j + eta_d cos)
// drifts at eta_d k_d / |x_ij|, which changes with the resolution).
// Fluxes are whole quanta (rounded), limited so no node gives more than it
// holds nor receives beyond s*_max (max_saturation), computed once per edge
// and gathered by both ends: the ledger stays exact, and there are no atomics.
// The cloth's quantum must be set before a Diffusion is built.  Substeps: forward Euler keeps the
// maximum principle for dt_sub max_i sum_j c_ij w_ij (k_d + U |x_ij|) / C_i <= 1.
#pragma once

#include "core/stage.hpp"
#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "stages/cloth.hpp"

#include <vector>

namespace soak {

struct DiffusionParams {
  float k_d = 1.8e-5f;  // m^2/s: diffusivity (woven cotton ~1.8e-5; the paper's 0.1 is ~5000x faster)
  float drift_speed = 0.0f;  // U, m/s: gravity's drift of liquid down a saturated vertical cloth
  float gravity[3] = {0.0f, 0.0f, -9.81f};
  // s*_max = 2 s_max - 1, the fullest absorption fills a node: no edge brings
  // a node beyond it (gravity's drift would pile liquid up at a hem otherwise;
  // emission, issue 12, is what lets it out)
  float max_saturation = 1.36f;
  uint32_t max_substeps = 4096;  // beyond it a step is refused (StepTooLarge: the pipeline halves dt)
};

// Each node's capacity (kg at saturation 1) in the physical mode: rest density
// x pore fraction x thickness (kg_per_area, kg/m^2) x the node's lumped rest
// area (a third of its triangles'; method.md eq. 1 mode (b)).
std::vector<float> physical_capacity(const ClothMesh& rest, double kg_per_area);

class Diffusion : public Stage {
 public:
  const char* name() const override { return "diffusion"; }
  // capacity: kg of liquid each node holds at s = 1 (rest state, > 0).
  Diffusion(Context& ctx, Cloth& cloth, const ClothMesh& rest, const std::vector<float>& capacity,
            const DiffusionParams& p);

  // The largest substep that keeps the maximum principle.
  double stable_substep() const { return dt_stable_; }
  // dt in ceil(dt / stable_substep) substeps; moves quanta between nodes.
  uint32_t step(float dt);
  // A step of exactly n substeps (tests: n = 1 beyond the bound shows why substeps are needed).
  void step_substeps(float dt, uint32_t n);

  // The rest-mesh edges with their weights (for references in tests).
  struct Edge {
    uint32_t a, b;
    float w;  // cotangent weight times the edge's capacity per area, kg/m^2
  };
  const std::vector<Edge>& edges() const { return edges_; }
  const std::vector<float>& capacity() const { return capacity_; }

 private:
  Cloth& cloth_;
  DiffusionParams p_;
  size_t n_;
  std::vector<Edge> edges_;
  std::vector<float> capacity_;
  double dt_stable_ = 0;
  Buffer<cl_uint2> ends_;
  Buffer<cl_float> weight_, cap_;
  Buffer<cl_uint> lambda_, lambda_in_, q_max_;
  Buffer<cl_long> flux_;
  Buffer<cl_uint> off_, node_edge_;
  Kernel flux_k_, limit_k_, apply_k_;
};

}  // namespace soak
