#include "stages/coupling.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>

namespace soak {

Coupling::Coupling(Context& ctx, NeighborSearch& ns, Dfsph& fluid, Cloth& cloth, ClothPorous& porous, float r,
                   const CouplingParams& p)
    : ctx_(ctx),
      ns_(ns),
      fluid_(fluid),
      cloth_(cloth),
      porous_(porous),
      p_(p),
      pressure_(ctx, "coupling", "coupling_pressure_porous"),
      ccd_(ctx, "coupling", "coupling_ccd"),
      scan_(ctx) {
  for (float v : {p.friction, p.gap})
    if (!(v >= 0.0f) || !std::isfinite(v))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "coupling: friction and gap must be finite and >= 0");
  if (p_.gap == 0.0f) p_.gap = r;
  if (p_.friction > 0.0f) {
    friction_fluid_ = Kernel(ctx, "coupling", "coupling_friction_fluid");
    friction_porous_ = Kernel(ctx, "coupling", "coupling_friction_porous");
  }
  const size_t np = std::max<size_t>(porous.count(), 1);
  f_s_ = Buffer<cl_float4>(ctx, p_.friction > 0.0f ? np : 1, "coupling.friction");
  f_ = Buffer<cl_float4>(ctx, np, "coupling.force");
  f_.fill(cl_float4{{0, 0, 0, 0}}, np);
  const size_t cap = std::max<size_t>(fluid.capacity(), 1);
  // psi only where fluid is near (the porous -> fluid lists' non-empty rows)
  fluid.set_porous(porous.set(), &porous.velocities_sorted(), &porous.psi_sorted(), [this] {
    porous_.compute_psi(&ns_.lists(porous_.set(), fluid_.set()).offsets);
  });
  x0_ = Buffer<cl_float4>(ctx, cap, "coupling.fluid_x0");
  node_x0_ = Buffer<cl_float4>(ctx, cloth.nodes(), "coupling.node_x0");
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
    const NeighborLists& pf = ns_.lists(ps, fluid_.set());
    const PointSet& set = ns_.set(ps);
    pressure_
        .args(s.x, s.m, s.rho, s.kappa_sum_div, s.kappa_sum_den, set.sorted_pos, porous_.psi_sorted(),
              cl_uint(np), pf.offsets, pf.indices, set.perm, f_s_, cl_uint(p_.friction > 0.0f ? 1 : 0),
              fluid_.support(), f_)
        .run(np);
    x0_.copy_from(s.x, n);  // the no-leak check's path start
  }
  node_x0_.copy_from(cloth_.x(), cloth_.nodes());
  porous_.to_nodes(f_, cloth_.external_force());
}

CouplingStepStats Coupling::resolve() {
  CouplingStepStats st;
  const size_t n = fluid_.count();
  if (n == 0 || porous_.count() == 0) return st;
  Dfsph::State s = fluid_.state();
  crossed_.ensure(fluid_.capacity());
  const NeighborLists& fp = ns_.lists(fluid_.set(), porous_.set());
  ccd_.args(s.x, s.v, x0_, cl_uint(n), fp.offsets, fp.indices, ns_.set(porous_.set()).perm, porous_.corners(), node_x0_,
            cloth_.x(), cloth_.v(), p_.gap, crossed_)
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
