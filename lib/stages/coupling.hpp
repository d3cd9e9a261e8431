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

#include "core/scan.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/dfsph.hpp"

namespace soak {

struct CouplingParams {
  float friction = 0.0f;  // nu, m^2/s: viscous friction of the fluid on the cloth (0: free slip)
  // No-leak check: a fluid particle whose path over the step crosses a face
  // of the sheet (continuous collision, in the face's moving frame) is put
  // back on its side at `gap` from it.
  float gap = 0.0f;  // m; 0: r
};

struct CouplingStepStats {
  uint32_t crossed = 0;  // fluid particles the no-leak check put back this step
};

class Coupling {
 public:
  // Attaches the porous set to `fluid` (Dfsph::set_porous); build it after
  // the fluid's particles are set (per-particle buffers take its capacity).
  // `r` is the fluid particle radius.
  Coupling(Context& ctx, NeighborSearch& ns, Dfsph& fluid, Cloth& cloth, ClothPorous& porous, float r,
           const CouplingParams& p);

  void begin();                  // after Dfsph::begin
  void exchange();               // after Dfsph::pressure, before Cloth::step
  CouplingStepStats resolve();   // after Dfsph::advect (one readback: the count)

  // The force of the fluid on each porous particle this step (sampling
  // order) and its total, for tests (readbacks).
  std::vector<Point> particle_forces() const;
  const Buffer<cl_float4>& particle_force_buffer() const { return f_; }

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
};

}  // namespace soak
