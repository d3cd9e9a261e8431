#include "stages/cloth_implicit.hpp"

namespace soak {

ClothImplicit::ClothImplicit(Context& ctx, size_t nodes, uint32_t iterations)
    : n_(nodes),
      iterations_(iterations),
      setup_(ctx, "cloth_implicit", "cloth_implicit_setup"),
      reduce_(ctx, "cloth_implicit", "cloth_implicit_reduce", 256),
      matvec_(ctx, "cloth_implicit", "cloth_implicit_matvec"),
      update_(ctx, "cloth_implicit", "cloth_implicit_update"),
      direction_(ctx, "cloth_implicit", "cloth_implicit_direction"),
      commit_(ctx, "cloth_implicit", "cloth_implicit_commit"),
      momentum_(ctx, "cloth_implicit", "cloth_implicit_momentum", 256),
      warm_(ctx, "cloth_implicit", "cloth_implicit_warm"),
      r_(ctx, nodes, "cloth.cg_r"),
      z_(ctx, nodes, "cloth.cg_z"),
      p_(ctx, nodes, "cloth.cg_p"),
      ap_(ctx, nodes, "cloth.cg_Ap"),
      dv_(ctx, nodes, "cloth.cg_dv"),
      pd_(ctx, nodes, "cloth.cg_precond_diagonal"),
      po_(ctx, nodes, "cloth.cg_precond_offdiagonal"),
      s_(ctx, 8, "cloth.cg_scalars") {
  s_.fill(0.0f, 8);
}

void ClothImplicit::begin_step() { s_.fill(0.0f, 8); }

void ClothImplicit::substep(const ClothImplicitArgs& a, const Buffer<cl_float4>& f, cl_float4 g,
                            float spring_damping, float air_damping, float h, bool free_cloth, bool warm,
                            uint32_t iterations, const ClothPinMove& pin) {
  const cl_uint n = cl_uint(n_);
  const LocalMem tmp{reduce_.local() * sizeof(cl_float)};
  setup_.args(*a.x, *a.v, *a.m_solid, *a.m_liquid, *a.adj_off, *a.adj_node, *a.adj_rest, *a.adj_k, *a.pinned, f, n,
              g, spring_damping, air_damping, h, cl_uint(warm ? 1 : 0), r_, z_, p_, dv_, pd_, po_)
      .run(n_);
  if (warm) {
    matvec_.args(*a.x, *a.m_solid, *a.m_liquid, *a.adj_off, *a.adj_node, *a.adj_rest, *a.adj_k, *a.pinned, n,
                 spring_damping, air_damping, h, dv_, ap_)
        .run(n_);
    warm_.args(ap_, pd_, po_, n, r_, z_, p_).run(n_);
  }
  reduce_.args(r_, z_, n, cl_uint(0), kTolerance, s_, tmp).run_one_group();
  const uint32_t count = iterations ? iterations : iterations_;
  for (uint32_t it = 0; it < count; ++it) {
    matvec_.args(*a.x, *a.m_solid, *a.m_liquid, *a.adj_off, *a.adj_node, *a.adj_rest, *a.adj_k, *a.pinned, n,
                 spring_damping, air_damping, h, p_, ap_)
        .run(n_);
    reduce_.args(p_, ap_, n, cl_uint(1), kTolerance, s_, tmp).run_one_group();
    update_.args(s_, p_, ap_, pd_, po_, n, dv_, r_, z_).run(n_);
    if (it + 1 == count) break;  // the last direction is never used
    reduce_.args(r_, z_, n, cl_uint(2), kTolerance, s_, tmp).run_one_group();
    direction_.args(s_, z_, n, p_).run(n_);
  }
  // the residual after the last update (mode 2 also stores rz; its beta is unused)
  reduce_.args(r_, z_, n, cl_uint(2), kTolerance, s_, tmp).run_one_group();
  if (free_cloth)
    momentum_.args(r_, *a.m_solid, *a.m_liquid, n, h, air_damping, s_, LocalMem{momentum_.local() * sizeof(cl_float4)})
        .run_one_group();
  commit_.args(dv_, *a.pinned, n, h, cl_uint(free_cloth ? 1 : 0), pin.x0 ? *pin.x0 : *a.x, pin.d, pin.v, *a.x,
               *a.v, s_).run(n_);
}

double ClothImplicit::residual() const { return s_.to_vector(8)[4]; }

}  // namespace soak
