#include "stages/coupling.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>

namespace soak {

Coupling::Coupling(Context& ctx, NeighborSearch& ns, Dfsph& fluid, Cloth& cloth, ClothPorous& porous, float r,
                   float spacing, const CouplingParams& p)
    : ctx_(ctx),
      ns_(ns),
      fluid_(fluid),
      cloth_(cloth),
      porous_(porous),
      p_(p),
      pressure_(ctx, "coupling", "coupling_pressure_porous"),
      pick_(ctx, "coupling", "coupling_ccd_pick"),
      resolve_(ctx, "coupling", "coupling_ccd_resolve"),
      scan_(ctx) {
  for (float v : {p.friction, p.gap, p.reach})
    if (!(v >= 0.0f) || !std::isfinite(v))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "coupling: friction, gap and reach must be finite and >= 0");
  if (p_.gap == 0.0f) p_.gap = 0.5f * r;
  if (p_.reach == 0.0f) p_.reach = 1.5f * spacing;
  if (p_.friction > 0.0f) {
    friction_fluid_ = Kernel(ctx, "coupling", "coupling_friction_fluid");
    friction_porous_ = Kernel(ctx, "coupling", "coupling_friction_porous");
  }
  const size_t np = std::max<size_t>(porous.count(), 1);
  f_s_ = Buffer<cl_float4>(ctx, p_.friction > 0.0f ? np : 1, "coupling.friction");
  f_ = Buffer<cl_float4>(ctx, np, "coupling.force");
  f_.fill(cl_float4{{0, 0, 0, 0}}, np);
  const size_t cap = std::max<size_t>(fluid.capacity(), 1);
  fluid.set_porous(porous.set(), &porous.velocities_sorted(), &porous.psi_sorted());
  near_ = Buffer<cl_uint>(ctx, cap, "coupling.ccd_near");
  side_ = Buffer<cl_float>(ctx, cap, "coupling.ccd_side");
  crossed_ = Buffer<cl_float>(ctx, cap, "coupling.ccd_crossed");
}

void Coupling::begin() {
  const size_t n = fluid_.count(), np = porous_.count(), ps = porous_.set();
  if (!(p_.friction > 0.0f) || n == 0 || np == 0) return;
  Dfsph::State s = fluid_.state();
  const NeighborLists& fp = ns_.lists(fluid_.set(), ps);
  const NeighborLists& pf = ns_.lists(ps, fluid_.set());
  const Buffer<cl_float4>& xp = ns_.set(ps).sorted_pos;
  const float h = fluid_.support(), dt = fluid_.dt();
  // the reaction first: both read the same fluid velocities
  friction_porous_
      .args(s.x, s.v, s.m, s.rho, xp, porous_.velocities_sorted(), porous_.psi_sorted(), cl_uint(np), pf.offsets,
            pf.indices, h, p_.friction, f_s_)
      .run(np);
  Buffer<cl_float4>& tmp = fluid_.scratch4();
  friction_fluid_
      .args(s.x, s.v, s.rho, cl_uint(n), xp, porous_.velocities_sorted(), porous_.psi_sorted(), fp.offsets, fp.indices,
            h, p_.friction, dt, tmp)
      .run(n);
  s.v.swap(tmp);
}

void Coupling::exchange() {
  const size_t n = fluid_.count(), np = porous_.count(), ps = porous_.set();
  if (np == 0) return;
  if (n == 0) {
    f_.fill(cl_float4{{0, 0, 0, 0}}, np);
  } else {
    Dfsph::State s = fluid_.state();
    const NeighborLists& fp = ns_.lists(fluid_.set(), ps);
    const NeighborLists& pf = ns_.lists(ps, fluid_.set());
    const PointSet& set = ns_.set(ps);
    pressure_
        .args(s.x, s.m, s.rho, s.kappa_sum_div, s.kappa_sum_den, set.sorted_pos, porous_.psi_sorted(),
              cl_uint(np), pf.offsets, pf.indices, set.perm, f_s_, cl_uint(p_.friction > 0.0f ? 1 : 0),
              fluid_.support(), f_)
        .run(np);
    near_.ensure(fluid_.capacity());
    side_.ensure(fluid_.capacity());
    pick_.args(s.x, s.v, cl_uint(n), set.sorted_pos, set.perm, porous_.corners(), cloth_.x(), fp.offsets, fp.indices,
               fluid_.dt(), near_, side_)
        .run(n);
  }
  porous_.to_nodes(f_, cloth_.external_force());
}

CouplingStepStats Coupling::resolve() {
  CouplingStepStats st;
  const size_t n = fluid_.count();
  if (n == 0 || porous_.count() == 0) return st;
  Dfsph::State s = fluid_.state();
  crossed_.ensure(fluid_.capacity());
  resolve_.args(s.x, s.v, cl_uint(n), near_, side_, porous_.positions(), porous_.velocities(), porous_.corners(),
                cloth_.x(), p_.gap, p_.reach, crossed_)
      .run(n);
  st.crossed = uint32_t(std::lround(scan_.sum(crossed_, n)));
  return st;
}

std::vector<Point> Coupling::particle_forces() const {
  std::vector<Point> out;
  for (const cl_float4& q : f_.to_vector(porous_.count())) out.push_back({q.s[0], q.s[1], q.s[2]});
  return out;
}

}  // namespace soak
