#include "stages/akinci_forces.hpp"

#include "core/error.hpp"

#include <cmath>
#include <string>

namespace soak {
namespace {

void check_coefficient(float value, const char* what) {
  if (!std::isfinite(value) || !(value >= 0.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, std::string("fluid forces: ") + what + " must be finite and >= 0");
}

template <class T>
void check_buffer(const Buffer<T>* b, size_t need, const char* what) {
  if (!b) fail(SOAK_ERROR_INTERNAL, std::string("fluid forces: no ") + what + " buffer");
  if (b->size() < need)
    fail(SOAK_ERROR_INTERNAL, std::string("fluid forces: ") + what + " holds " + std::to_string(b->size()) +
                                  " elements, needs " + std::to_string(need));
}

}  // namespace

AkinciForces::AkinciForces(Context& ctx, const AkinciForceParams& p)
    : p_(p),
      normals_kernel_(ctx, "akinci_forces", "akinci_normals"),
      accelerate_(ctx, "akinci_forces", "akinci_accelerate"),
      normals_(ctx, 1, "akinci.normals") {
  if (!std::isfinite(p_.rest_density) || !(p_.rest_density > 0.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid forces: rest density must be finite and > 0");
  check_coefficient(p_.surface_tension, "surface tension");
  check_coefficient(p_.adhesion, "adhesion");
  check_coefficient(p_.boundary_viscosity, "boundary viscosity");
  normals_.fill(cl_float4{{0, 0, 0, 0}}, 1);
}

bool AkinciForces::active() const {
  return p_.surface_tension > 0.0f || p_.adhesion > 0.0f || p_.boundary_viscosity > 0.0f;
}

void AkinciForces::apply(const FluidView& f, float dt, Buffer<cl_float4>& v_out) {
  if (!std::isfinite(dt) || !(dt >= 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid forces: dt must be finite and >= 0");
  if (!std::isfinite(f.h) || !(f.h > 0.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid forces: support radius must be finite and > 0");
  const size_t n = f.n;
  if (n == 0) return;
  if (n > 0xFFFFFFFFu) fail(SOAK_ERROR_INTERNAL, "fluid forces: more than 2^32 particles");
  check_buffer(f.x, n, "position");
  check_buffer(f.v, n, "velocity");
  check_buffer(f.m, n, "mass");
  check_buffer(f.rho, n, "density");
  if (!f.ff) fail(SOAK_ERROR_INTERNAL, "fluid forces: no fluid-fluid lists");
  check_buffer(&f.ff->offsets, n + 1, "fluid-fluid offsets");
  check_buffer(&f.ff->indices, 1, "fluid-fluid indices");
  check_buffer(f.xb, 1, "boundary position");
  check_buffer(f.psi, 1, "boundary psi");
  check_buffer(f.fb_off, n + 1, "fluid-boundary offsets");
  check_buffer(f.fb_idx, 1, "fluid-boundary indices");
  check_buffer(&v_out, n, "output velocity");
  if (&v_out == f.v || v_out.cl()() == f.v->cl()())
    fail(SOAK_ERROR_INTERNAL, "fluid forces: the output velocity must not be the input");

  normals_.ensure(n);
  if (!active()) {
    v_out.copy_from(*f.v, n);
    normals_.fill(cl_float4{{0, 0, 0, 0}}, n);
    return;
  }
  const cl_uint nn = static_cast<cl_uint>(n);
  // Pass 1: the normals every particle's curvature term reads from its
  // neighbours (so all of them before pass 2).
  if (p_.surface_tension > 0.0f)
    normals_kernel_.args(*f.x, *f.m, *f.rho, nn, f.ff->offsets, f.ff->indices, f.h, normals_).run(n);
  else
    normals_.fill(cl_float4{{0, 0, 0, 0}}, n);
  // Pass 2: all three terms in one gather over i's lists.
  accelerate_
      .args(*f.x, *f.v, *f.m, *f.rho, normals_, nn, f.ff->offsets, f.ff->indices, *f.xb, *f.psi, *f.fb_off,
            *f.fb_idx, f.h, dt, p_.rest_density, p_.surface_tension, p_.adhesion, p_.boundary_viscosity, v_out)
      .run(n);
}

}  // namespace soak
