// Absorption of fluid into a porous cloth (seed paper eqs. 3 and 5-8, in the
// conservative per-second form of docs/porous.md).  Once per step, after the
// fluid has advected and the cloth has moved:
//   porous state: s_p = max_k s_k over its three nodes (eq. 3 interpolates;
//     the fullest node keeps every node within the pair's target); the pore-flow direction
//     v_p = (P' + g) / (|P' + g| + eps), P' = -k_p sum_i V_i gradW_pi over the
//     fluid and rigid boundary particles near p (eqs. 5-6: away from them);
//     the quanta p may take (its share of its nodes' room below s*_max);
//   Darcy (with a permeability, instead of eq. 7's rate): each porous
//     particle's flux u = (K / mu)((P_+ - P_-) / L - f rho0 g.n), the
//     pressure difference from the fluid's force on it, rho0 |u| A dt from
//     the giving side;
//   request (each fluid particle): a_i = sum_p omega_ip max(0, s*_ip - s_p),
//     s*_ip = s_max + (s_max - 1) cos(theta_ip) (eq. 7), and it gives
//     m_i (1 - exp(-k_a dt a_i)): k_a is a rate per second (the paper's
//     per-step constant is k_a dt); all of it when the rest would fall below
//     m_min;
//   limiter (each porous particle): requests scaled to its room;
//   take (fluid side, once per pair): whole quanta per pair; the particle
//     keeps m_i = quanta q and, if emptied, is removed (registry compaction);
//   gain (porous side): the same integers, found in the fluid's list, and
//     their momentum; nodes (eq. 8): integer barycentric split, node velocity
//     from momentum (perfectly inelastic).
// Bounds are checked every step: no node is filled beyond s*_max and no
// particle is left between 0 and m_min (an internal error otherwise).
#pragma once

#include "core/stage.hpp"
#include "core/scan.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/dfsph.hpp"

#include <vector>

namespace soak {

enum class AbsorbSide : uint32_t { Literal = 0, Inflow = 1 };

struct AbsorptionParams {
  float k_a = 10.0f;         // 1/s: fraction of a particle taken per second at zero saturation (paper 0.01 per 1 ms step)
  float s_max = 1.18f;       // paper: the largest saturation absorption reaches side-on (eq. 7)
  float k_p = 16.8f;         // paper: virtual-pressure coefficient, m^2/s^2 (eq. 5)
  AbsorbSide side = AbsorbSide::Literal;  // theta against the flow (paper) or against its reverse
  float min_mass = 0.25f;    // m_min / m0: below it a particle is absorbed whole
  // Darcy's rate instead of eq. 7's (docs/porous.md "Darcy"): through-plane
  // permeability K (m^2; 0: the paper's rate), the liquid's dynamic viscosity
  // mu (Pa s) and the layer's thickness L (m)
  float permeability = 0.0f, viscosity = 1.0e-3f, layer = 0.5e-3f;
  float gravity[3] = {0.0f, 0.0f, -9.81f};
};

struct AbsorptionStepStats {
  uint64_t quanta = 0;      // moved from the fluid into the cloth this step
  uint32_t removed = 0;     // particles absorbed whole
  bool darcy = false;       // Darcy's fluxes and directions were computed this step (darcy_buffer)
};

// c_norm: the plane integral ratio that makes sum_p omega_ip = 1 for a particle
// at height z over a flat sheet of Akinci volumes (cubic W for the volumes,
// the viscosity Laplacian for omega), support h.
double absorption_norm(double h, double z);

class Absorption : public Stage {
 public:
  const char* name() const override { return "absorption"; }
  // capacity: kg each node holds at s = 1 (the diffusion stage's); r: the
  // fluid radius (omega is normalised at height 2r, one fluid spacing); m0: a full particle's mass.
  Absorption(Context& ctx, NeighborSearch& ns, Dfsph& fluid, const Boundary* boundary, Cloth& cloth,
             ClothPorous& porous, const std::vector<float>& capacity, float r, float m0,
             const AbsorptionParams& p);

  // After the fluid advected and the porous particles were interpolated
  // (the step's lists are still those of its start).  Three small
  // readbacks: what moved, the bounds and the particles kept.
  AbsorptionStepStats step(float dt);
  // With emission (stages/emission.hpp): particles emitted within the last
  // N_b steps are not absorbed (`fresh` > 0, a refractory window), and the
  // particles absorbed whole keep their slot with 0 quanta until emission,
  // which uses the same lists, removes them.
  void set_emission(const Buffer<cl_uint>* fresh) { fresh_ = fresh; }
  // Darcy's rate reads the fluid's force on each porous particle this step
  // (Coupling::particle_force_buffer, sampling order): the traction across the cloth.
  void set_fluid_force(const Buffer<cl_float4>* force) { force_ = force; }

  // The largest saturation any pair can target: s_max + (s_max - 1).
  float s_star_max() const { return 2.0f * p_.s_max - 1.0f; }
  // The last step's porous state (sampling order; readbacks, for tests):
  // each particle's fullest node's saturation, and its flow direction.
  std::vector<float> saturations() const;
  std::vector<Point> flow_directions() const;
  // Darcy's rate: the last step's flux u (m/s) through each porous particle
  // from the side its face normal points to (sampling order; 0 where no fluid gives).
  std::vector<float> darcy_speeds() const;
  bool darcy() const { return p_.permeability > 0; }
  const Buffer<cl_float4>& darcy_buffer() const { return darcy_s_; }  // (n, share) per porous particle, sorted
  // Darcy's state: what whole particles gave beyond the flux, per porous
  // particle (quanta), paid back by the next steps' flux; kept for a redone
  // step and saved in the checkpoint (section ABSD, only with Darcy's rate).
  void mark_start();
  void restore_start();
  static constexpr uint32_t kSectionVersion = 1;
  uint32_t section_tag() const override { return darcy() ? bytes::tag("ABSD") : 0; }
  uint32_t section_version() const override { return darcy() ? kSectionVersion : 0; }
  void save_section(std::vector<uint8_t>& out) const override;
  void load_section(const uint8_t*& p, const uint8_t* end) override;

 private:
  Context& ctx_;
  NeighborSearch& ns_;
  Dfsph& fluid_;
  const Boundary* boundary_;
  Cloth& cloth_;
  ClothPorous& porous_;
  AbsorptionParams p_;
  float h_, rho0_;
  double c_norm_;
  cl_uint q_min_;
  Scan scan_;
  Kernel state_, darcy_k_, request_, limit_, take_, gain_k_, nodes_;
  Buffer<cl_float> cap_, inv_wsum_;
  Buffer<cl_uint> q_max_;
  Buffer<cl_uint2> wq_;
  Buffer<cl_float> s_s_, room_s_, vol_s_, lambda_s_;
  Buffer<cl_float4> flow_s_, mom_, darcy_s_;
  Buffer<cl_float> area_, u_s_;  // Darcy: rest area per porous particle (sampling order), flux (sorted)
  Buffer<cl_float> budget_s_, debt_, debt_start_;  // Darcy: this step's flux (sorted), the debt (sampling order)
  Buffer<cl_uint> gain_;
  Buffer<cl_float> a_, take_amount_;
  Buffer<cl_uint> whole_, keep_, dst_, bad_, pair_q_;
  Buffer<cl_uint> no_off_;
  const Buffer<cl_uint>* fresh_ = nullptr;
  const Buffer<cl_float4>* force_ = nullptr;
  void ensure_fluid(size_t cap, size_t pairs);
};

}  // namespace soak
