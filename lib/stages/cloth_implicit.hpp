// The cloth's implicit integrator (ClothIntegrator::Implicit): backward Euler
// substeps, each one Newton step solved by block-Jacobi preconditioned
// conjugate gradients on the device (Baraff & Witkin 1998; cl/cloth_implicit.cl).
// Springs and dashpots are solved together and globally, so a fabric-weight
// sheet's slow modes (a bowl of water swinging on it) feel its dashpots in
// one step, where XPBD's Jacobi iterations reach them only after many.
// Stable at any substep; an under-iterated solve is softer and more damped,
// reported as the relative residual.
#pragma once

#include "core/buffer.hpp"
#include "core/kernel.hpp"

namespace soak {

struct ClothImplicitArgs {  // the cloth's buffers, node order
  Buffer<cl_float4>* x;
  Buffer<cl_float4>* v;
  const Buffer<cl_float>* m_solid;
  const Buffer<cl_float>* m_liquid;
  const Buffer<cl_uint>* adj_off;
  const Buffer<cl_uint>* adj_node;
  const Buffer<cl_float>* adj_rest;
  const Buffer<cl_float>* adj_k;
  const Buffer<cl_uint>* pinned;
};

// Moving pins in a substep: pinned nodes end at x0 + d, moving at v; x0 NULL: they stay.
struct ClothPinMove {
  const Buffer<cl_float4>* x0 = nullptr;
  cl_float4 d{}, v{};
};

class ClothImplicit {
 public:
  // Stop iterating (on the device, without a readback) once the
  // preconditioned residual is this fraction of the first.
  static constexpr float kTolerance = 1e-5f;
  ClothImplicit() = default;
  ClothImplicit(Context& ctx, size_t nodes, uint32_t iterations);
  // Resets the step's largest residual.
  void begin_step();
  // One substep of h under node forces f and gravity g: x, v advanced.  A
  // cloth without pins (`free_cloth`) then takes the uniform velocity shift
  // that makes its momentum change exact, whatever the CG residual left.
  // `warm`: CG starts from the last solve's velocity change (valid when that
  // solve was from the same x, v: a strong coupling's trial steps), and
  // `iterations` (0: the constructor's) bounds this solve.  Pinned nodes end at pin.x0 + pin.d,
  // moving at pin.v (their velocities already pin.v: Cloth::integrate); x0 NULL: they stay.
  void substep(const ClothImplicitArgs& a, const Buffer<cl_float4>& f, cl_float4 g, float spring_damping,
               float air_damping, float h, bool free_cloth, bool warm = false, uint32_t iterations = 0,
               const ClothPinMove& pin = ClothPinMove{});
  // The largest relative residual sqrt(r.Pr / r0.Pr0) of the substeps since
  // begin_step() (a readback).
  double residual() const;

 private:
  size_t n_ = 0;
  uint32_t iterations_ = 0;
  Kernel setup_, reduce_, matvec_, update_, direction_, commit_, momentum_, warm_;
  Buffer<cl_float4> r_, z_, p_, ap_, dv_, pd_, po_;
  Buffer<cl_float> s_;
};

}  // namespace soak
