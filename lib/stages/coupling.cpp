#include "stages/coupling.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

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
  // read before the first begin() writes it: by a strong coupling's trials in the first divergence solve
  f_s_.fill(cl_float4{{0, 0, 0, 0}}, p_.friction > 0.0f ? np : 1);
  f_ = Buffer<cl_float4>(ctx, np, "coupling.force");
  f_.fill(cl_float4{{0, 0, 0, 0}}, np);
  const size_t cap = std::max<size_t>(fluid.capacity(), 1);
  // psi only where fluid is near (the porous -> fluid lists' non-empty rows)
  fluid.set_porous(porous.set(), &porous.velocities_sorted(), &porous.psi_sorted(), [this] {
    porous_.compute_psi(&ns_.lists(porous_.set(), fluid_.set()).offsets);
    if (p_.strong)
      porous_.inverse_masses_sorted(cloth_.solid_mass(), cloth_.liquid_mass_buffer(), cloth_.pinned_buffer(), inv_m_);
  });
  if (p_.strong) {
    inv_m_ = Buffer<cl_float>(ctx, np, "coupling.porous_inverse_mass");
    inv_m_.fill(0.0f, np);
    node_f_ = Buffer<cl_float4>(ctx, std::max<size_t>(cloth.nodes(), 1), "coupling.node_force");
    node_v_ = Buffer<cl_float4>(ctx, std::max<size_t>(cloth.nodes(), 1), "coupling.node_velocity");
    fluid.set_porous_mobility(&inv_m_);
    fluid.set_iteration_hook([this](uint32_t) { iterate(); });  // both solves
  }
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

void Coupling::iterate() {
  const size_t n = fluid_.count(), np = porous_.count(), ps = porous_.set();
  if (n == 0 || np == 0) return;
  Dfsph::State s = fluid_.state();
  const NeighborLists& pf = ns_.lists(ps, fluid_.set());
  const PointSet& set = ns_.set(ps);
  // the fluid's force on the particles so far (as exchange: both solves' kappa sums; in
  // the divergence solve the density sums are the last step's, which its warm start
  // applies again), on the nodes, and the cloth's answer: a trial step under it
  pressure_
      .args(s.x, s.m, s.rho, s.kappa_sum_div, s.kappa_sum_den, set.sorted_pos, porous_.psi_sorted(), cl_uint(np),
            pf.offsets, pf.indices, set.perm, f_s_, cl_uint(p_.friction > 0.0f ? 1 : 0), fluid_.support(), f_)
      .run(np);
  porous_.to_nodes(f_, node_f_);
  cloth_.trial_velocity(fluid_.dt(), node_f_, node_v_);
  ++trials_;
  porous_.velocities_sorted_from(node_v_);
  fluid_.refresh_porous_rate();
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

std::string light_cloth_warning(const std::string& label, float areal_density, float rest_density, float r) {
  const float ratio = layer_ratio(areal_density, rest_density, r);
  if (!(ratio < kStableLayerRatio)) return "";
  char msg[400];
  std::snprintf(msg, sizeof msg,
                "%s: areal density %.3g kg/m^2 is %.2f of one fluid layer (rest density x 2r = %.3g kg/m^2); below "
                "%.1f the weak (explicit) exchange of forces with the water can shake the cloth apart: use the strong "
                "coupling (coupling \"strong\" or \"auto\"), raise areal_density or refine the fluid",
                label.c_str(), double(areal_density), double(ratio), double(rest_density * 2.0f * r),
                double(kStableLayerRatio));
  return msg;
}

double Coupling::dt_cap(double speed) const {
  // the rest margin keeps this a function of the checkpointed state; a redo
  // catches a cloth that speeds up or stretches within the step
  const double reach = fluid_.support() - porous_.reach_margin();
  return 0.9 * reach / speed;
}

void Coupling::check_reach(double fluid_speed, double cloth_speed, double dt, double strain, uint64_t step) const {
  // the no-leak check sees the faces with a porous particle within h of a
  // fluid particle's start: a step moving it (relative to the cloth) further
  // than h less the farthest a face point lies from its own porous particle
  // could cross a face it does not see (the margin is the rest shape's,
  // grown with the largest spring strain once the cloth has stepped)
  const double reach = fluid_.support() - porous_.reach_margin() * (1.0 + strain);
  const double moved = (fluid_speed + cloth_speed) * dt;
  if (moved <= reach) return;
  char msg[300];
  std::snprintf(msg, sizeof msg,
                "coupling: step %llu moves fluid up to %.3g m against the cloth (%.3g m/s fluid, %.3g m/s cloth, "
                "dt = %.3g s), beyond the %.3g m the no-leak check covers: use the CFL limit (time.cfl) or a "
                "smaller dt",
                (unsigned long long)step, moved, fluid_speed, cloth_speed, dt, reach);
  fail_step("coupling: no-leak reach", msg + light_cloth_hint());
}

std::string Coupling::light_cloth_hint() const {
  if (!light()) return "";
  char msg[200];
  std::snprintf(msg, sizeof msg,
                " (the cloth is coupled weakly to water it weighs %.2f of a fluid layer against, below the %.1f the "
                "weak exchange needs: use coupling \"strong\" or \"auto\", or raise areal_density)",
                double(p_.layer_ratio), double(kStableLayerRatio));
  return msg;
}

}  // namespace soak
