// Two-way coupling of the fluid with one cloth through its porous particles
// (seed paper section 3, Fig. 1a; method.md section 2), with the porous
// stages off: the porous particles are a moving Akinci boundary.
//
// Per step, around Dfsph's three parts:
//   ClothPorous::sort -> Dfsph::begin (lists both ways) -> begin()
//   (friction: the fluid's acceleration and its reaction on the particles) ->
//   Dfsph::pressure -> exchange() (pressure force of both solves on each
//   particle, + friction, -> node forces by barycentric weights; positions
//   at t kept) -> Cloth::step -> ClothPorous::interpolate -> Dfsph::advect ->
//   resolve() (continuous collision of each particle's path with the moving
//   faces: those that crossed are put back).
// The density and divergence terms of the moving boundary are in Dfsph
// (set_porous).  No atomics: every force is gathered from its own side.
// The exchange is explicit (weak coupling): stable for a cloth of at least
// half a fluid layer per area (docs/architecture.md, coupling).
#pragma once

#include "core/stage.hpp"
#include "core/scan.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/dfsph.hpp"

#include <string>
#include <utility>

namespace soak {

struct CouplingParams {
  float friction = 0.0f;  // nu, m^2/s: viscous friction of the fluid on the cloth (0: free slip)
  // No-leak check: a fluid particle whose path over the step crosses a face
  // of the sheet (continuous collision, in the face's moving frame) is put
  // back on its side at `gap` from it.
  float gap = 0.0f;  // m; 0: r
  // The cloth's areal density / (rho0 2r): below kStableLayerRatio a step
  // refused for the reach or the cloth says why (light_cloth_hint).
  float layer_ratio = 1.0f;
  // Strong coupling (the cloth in the pressure solve, after Gissler et al.
  // 2019): after every pressure correction of both solves the cloth takes a
  // trial step under the fluid's force so far (springs, pins and collisions
  // included), and the solve sees the porous particles move with the nodes'
  // trial velocities; the solve's diagonal takes the particles' mobility
  // (their share of the nodes' mass), so a light cloth gets small pressure
  // steps.  The step itself then runs as in the weak exchange.
  bool strong = false;
};

// Coupling policy.  Porous particles sit this many r apart on a coupled
// cloth: denser than the fluid's 2r lattice (every point of the sheet within
// 1.5 r of one), half the count of spacing r; the no-leak check holds what
// slips (tests/coupling.cpp).
constexpr float kPorousSpacing = 1.5f;
// The force exchange is explicit (weak coupling): stable only for a cloth
// heavy against one layer of fluid particles, rho0 2r per area (measured,
// docs/benchmarks.md: a ratio of 1/8 blows up, 1/4 shakes, 1/2 holds at
// r = 3, 4 and 6 mm).
constexpr float kStableLayerRatio = 0.5f;
inline float layer_ratio(float areal_density, float rest_density, float r) {
  return areal_density / (rest_density * 2.0f * r);
}
// The warning a solver logs when it couples a cloth below the stable ratio; "" otherwise.
std::string light_cloth_warning(const std::string& label, float areal_density, float rest_density, float r);

struct CouplingStepStats {
  uint32_t crossed = 0;  // fluid particles the no-leak check put back this step
};

class Coupling : public Stage {
 public:
  const char* name() const override { return "coupling"; }
  // Attaches the porous set to `fluid` (Dfsph::set_porous); build it after
  // the fluid's particles are set (per-particle buffers take its capacity).
  // `r` is the fluid particle radius.
  Coupling(Context& ctx, NeighborSearch& ns, Dfsph& fluid, Cloth& cloth, ClothPorous& porous, float r,
           const CouplingParams& p);

  void begin();                  // after Dfsph::begin
  void exchange();               // after Dfsph::pressure, before Cloth::step
  CouplingStepStats resolve();   // after Dfsph::advect (one readback: the count)

  // The largest dt the CFL step allows at these speeds (fluid + cloth; > 0),
  // within 0.9 of the no-leak reach at the cloth's rest shape.
  double dt_cap(double speed) const;
  // A step moving the fluid (relative to the cloth) beyond the reach of the
  // no-leak check is StepTooLarge ("coupling: no-leak reach"); `strain` is
  // the cloth's largest once it has stepped, `step` the step's number.
  void check_reach(double fluid_speed, double cloth_speed, double dt, double strain, uint64_t step) const;
  // a light cloth under the weak exchange (the strong one holds it)
  bool strong() const { return p_.strong; }
  // Trial cloth steps taken inside the pressure solves since the last call (strong).
  uint32_t take_trials() { return std::exchange(trials_, 0u); }
  bool light() const { return !p_.strong && !(p_.layer_ratio >= kStableLayerRatio); }
  std::string light_cloth_hint() const;  // "" unless light()

  // The force of the fluid on each porous particle this step (sampling
  // order) and its total, for tests (readbacks).
  std::vector<Point> particle_forces() const;
  const Buffer<cl_float4>& particle_force_buffer() const { return f_; }
  // Strong: each porous particle's mobility, 1/kg, the porous set's sorted order (tests).
  const Buffer<cl_float>& porous_inverse_masses() const { return inv_m_; }

 private:
  Context& ctx_;
  NeighborSearch& ns_;
  Dfsph& fluid_;
  Cloth& cloth_;
  ClothPorous& porous_;
  CouplingParams p_;
  Kernel friction_fluid_, friction_porous_, pressure_, ccd_;
  Scan scan_;
  Buffer<cl_float4> f_s_, f_;   // friction (porous sorted order), total force (sampling order)
  Buffer<cl_float4> x0_, node_x0_;  // fluid and node positions at the step's start
  Buffer<cl_float> crossed_;
  Buffer<cl_float> inv_m_;           // strong: the porous particles' mobility (sorted order)
  Buffer<cl_float4> node_f_, node_v_;  // strong: the nodes' force and velocity within the solve
  void iterate();                    // strong: the cloth's answer to one pressure correction
  uint32_t trials_ = 0;
};

}  // namespace soak
