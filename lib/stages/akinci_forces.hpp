// Non-pressure forces for the fluid stage: surface tension (cohesion +
// curvature) and fluid-boundary adhesion of Akinci, Akinci & Teschner 2013
// ("Versatile surface tension and adhesion for SPH fluids"), and viscous
// friction with static Akinci 2012 boundary particles (SPlisHSPlasH's
// Viscosity_Standard boundary term).  Reads the fluid state in sorted order
// with the neighbour lists, as the DFSPH stage holds them; formulas in
// cl/akinci_forces.cl.
#pragma once

#include "core/stage.hpp"
#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "stages/neighbor_search.hpp"

#include <cstddef>

namespace soak {

struct AkinciForceParams {
  float rest_density = 1000.0f;
  float surface_tension = 0.0f;     // Akinci et al. 2013 cohesion + curvature, gamma (0: off)
  float adhesion = 0.0f;            // Akinci et al. 2013 fluid-boundary adhesion, beta (0: off)
  float boundary_viscosity = 0.0f;  // nu, m^2/s: viscous friction with boundary particles (0: free slip)
};

// What the forces read: the fluid state in sorted order and the lists (as Dfsph holds them).
struct FluidView {
  const Buffer<cl_float4>* x;
  const Buffer<cl_float4>* v;
  const Buffer<cl_float>* m;
  const Buffer<cl_float>* rho;
  size_t n;
  const NeighborLists* ff;                                       // fluid-fluid lists
  const Buffer<cl_float4>* xb;                                   // boundary (one-element dummies when none)
  const Buffer<cl_float>* psi;
  const Buffer<cl_uint>* fb_off;                                 // fluid-boundary lists (all-zero offsets when none)
  const Buffer<cl_uint>* fb_idx;
  float h;                                                       // support radius
};

class AkinciForces : public Stage {
 public:
  const char* name() const override { return "akinci_forces"; }
  // Every parameter finite, the rest density > 0 and the coefficients >= 0,
  // else SOAK_ERROR_INVALID_ARGUMENT.
  AkinciForces(Context& ctx, const AkinciForceParams& p);
  // Whether a fluid with these parameters needs the stage (a coefficient is
  // not 0); Dfsph and the plan (pipeline/plan.hpp) both ask this.
  static bool needed(const AkinciForceParams& p) {
    return p.surface_tension != 0.0f || p.adhesion != 0.0f || p.boundary_viscosity != 0.0f;
  }
  bool active() const;  // any of the three on
  // v_out = v + dt * a_nonpressure (sorted order, n entries; v_out sized >= n;
  // v_out != v).  Inactive, v_out = v.  A view that does not fit (null,
  // short buffers, v_out aliasing v) is SOAK_ERROR_INTERNAL; dt or h not
  // finite or negative (h <= 0) is SOAK_ERROR_INVALID_ARGUMENT.
  void apply(const FluidView& f, float dt, Buffer<cl_float4>& v_out);
  // For tests: the normals of the last apply (sorted order; zero where surface
  // tension is off).
  const Buffer<cl_float4>& normals() const { return normals_; }

 private:
  AkinciForceParams p_;
  Kernel normals_kernel_, accelerate_;
  Buffer<cl_float4> normals_;
};

}  // namespace soak
