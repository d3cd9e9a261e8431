// Emission of a porous cloth's excess liquid (seed paper eqs. 9-10 and its
// four emission rules; docs/porous.md "Emission").  Once per step, after
// absorption and before diffusion (the paper's order):
//   offer (eqs. 9-10): each node's excess over s = 1 is shared among its
//     porous particles by w / w' (floored, so a node never gives more than
//     its excess), plus the particle's hanging drop (below);
//   direction: the pore-flow direction (eqs. 5-6, as absorption's) and the
//     cone theta_e around it; a rigid wall particle in the cone blocks
//     everything but merging (rule 3); the porous neighbour in the cone
//     nearest its axis is where a drop is forwarded (rule 3: the liquid
//     travels inside the cloth, down a slope to its lowest point);
//   merge (rule 1): into the fluid particles in the cone, up to m_max each,
//     decided on the fluid side once per pair (whole quanta);
//   place: what is left forms a hanging drop on the particle; a drop of at
//     least m_min with no porous particle in its cone spawns a new fluid
//     particle (rule 2) 0.5 h along the flow, if no fluid particle is closer
//     than 0.8 (r_new + r_i) and no heavier spawn nearby is; a drop below
//     m_min waits for more (real fabric holds far less than one SPH particle
//     per node, so drops gather over steps and along the cloth: a drop below
//     m_min joins the largest drop within h, so drops coalesce until they fall);
//   nodes (rule 4): each node gives exactly what its particles placed.
// New particles are "fresh" for N_b steps: not absorbed (a refractory window)
// and their speed is capped at their birth speed plus what gravity adds
// (method.md [20]; the density solve's relaxation over 1 ms does the density
// blend).  Hanging drops count as liquid in the cloth in the ledger, so the
// books still close exactly; they are in the checkpoint.
#pragma once

#include <algorithm>

#include "core/attributes.hpp"
#include "core/scan.hpp"
#include "core/stage.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/dfsph.hpp"

#include <vector>

namespace soak {

struct EmissionParams {
  float cone_angle = 80.0f;  // degrees: theta_e, the emission and blocking cone's half-angle (paper 80)
  float min_mass = 0.25f;    // m_min / m0: the smallest particle a drop spawns (porous.min_mass_fraction)
  float max_mass = 1.0f;     // m_max / m0: merges fill a particle to it, and a spawn is at most it
  uint32_t fresh_steps = 10; // N_b: a new particle's refractory and speed-limit window, in steps (<= 4096)
  float k_p = 16.8f;         // the pore-flow direction's virtual-pressure coefficient (eq. 5)
  float gravity[3] = {0.0f, 0.0f, -9.81f};
};

struct EmissionStepStats {
  uint64_t merged = 0;   // quanta merged into fluid particles this step
  uint64_t spawned_quanta = 0;
  uint32_t spawned = 0;  // new fluid particles
  uint32_t removed = 0;  // particles absorbed whole this step, removed at the end of emission
};

// The two fluid attributes emission adds (registered before the fluid allocates).
struct EmissionAttributes {
  Buffer<cl_uint>* fresh = nullptr;  // steps left in the window (0: not fresh)
  Buffer<cl_float>* cap = nullptr;   // a fresh particle's speed cap, m/s
};

class Emission : public Stage {
 public:
  const char* name() const override { return "emission"; }
  static EmissionAttributes register_attributes(Attributes& a);
  // capacity: kg each node holds at s = 1; r, m0: the fluid's radius and rest mass.
  Emission(Context& ctx, NeighborSearch& ns, Dfsph& fluid, const Boundary* boundary, Cloth& cloth,
           ClothPorous& porous, const std::vector<float>& capacity, float r, float m0, const EmissionParams& p,
           EmissionAttributes attrs);

  // Before the fluid advects: fresh particles' speed caps.
  void limit_fresh(float dt);
  // After absorption (whose whole-absorbed particles hold 0 quanta until
  // here: `removal_pending` compacts them away at the end).
  EmissionStepStats step(float dt, bool removal_pending);

  uint64_t drop_quanta() const;  // the hanging drops, one device sum
  std::vector<cl_uint> drops() const;  // sampling order (tests)
  const Buffer<cl_uint>& fresh() const { return *attrs_.fresh; }
  // With Darcy's rate: absorption's (n, share) per porous particle (sorted), so the liquid
  // leaves on the side away from the one that gave (Absorption::darcy_buffer).
  void set_darcy(const Buffer<cl_float4>* darcy) { darcy_ = darcy; }
  // A new particle's counters (cl/emission.cl emission_age): N_b steps in the low 16 bits; in the high
  // 16, up to 16 N_b more steps of refractory window that end once it has left the cloth's reach (h):
  // a drop born 2 r below a sheet is within h for ~40 ms, and without them 14 % of what a lifted sheet
  // released was taken back (EmissionTest.ASoakedClothLiftedOutOfWaterDrains).
  static cl_uint fresh_word(uint32_t fresh_steps) {
    return cl_uint(std::min<uint32_t>(fresh_steps, 0xffffu)) | (cl_uint(std::min<uint32_t>(16u * fresh_steps, 0xffffu)) << 16);
  }
  std::vector<cl_uint> fresh_by_id() const;  // steps left in each particle's window, in id order (tests)
  void mark_start();
  void restore_start();

  static constexpr uint32_t kSectionVersion = 1;
  uint32_t section_tag() const override { return bytes::tag("EMIT"); }
  uint32_t section_version() const override { return kSectionVersion; }
  void save_section(std::vector<uint8_t>& out) const override;
  void load_section(const uint8_t*& p, const uint8_t* end) override;

 private:
  Context& ctx_;
  NeighborSearch& ns_;
  Dfsph& fluid_;
  const Boundary* boundary_;
  Cloth& cloth_;
  ClothPorous& porous_;
  EmissionParams p_;
  EmissionAttributes attrs_;
  float r_, h_, rho0_, cos_e_, g_;
  const Buffer<cl_float4>* darcy_ = nullptr;
  cl_uint q_min_, q_pmax_;
  bool warned_full_ = false;
  mutable Scan scan_;
  Kernel offer_k_, direction_k_, merge_k_, place_k_, resolve_k_, spawn_k_, nodes_k_, age_k_, limit_k_, keep_k_;
  Kernel near_k_;  // the active particles and their neighbours: who needs a porous-porous list
  Kernel hang_k_;  // the drops' mass on their nodes (Cloth::hang_buffer)
  void hang(bool kick);  // recompute it from drop_ (kick: and give the nodes dp_), then Cloth::liquid_changed
  Buffer<cl_uint> cap_q_, drop_, drop_start_;
  Buffer<cl_uint4> share_, offer_, loss_;
  Buffer<cl_float4> u_s_, flow_s_, spawn_s_;
  Buffer<cl_float4> dp_;  // each new drop's momentum less its hanging part (emission_resolve)
  Buffer<cl_uint> active_s_, act_off_, near_s_, near_off_, blocked_s_, target_s_, merged_s_, rest_s_, give_s_, cand_s_, gather_s_;
  Buffer<cl_uint> spawn_flag_s_, spawn_dst_, spawn_q_s_, bad_;
  Buffer<cl_float> room_s_;
  Buffer<cl_uint> pair_q_, keep_, dst_, no_off_;
  void remove_empty(EmissionStepStats& st);
};

}  // namespace soak
