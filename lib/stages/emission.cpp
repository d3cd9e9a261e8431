#include "stages/emission.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>

namespace soak {

EmissionAttributes Emission::register_attributes(Attributes& a) {
  EmissionAttributes e;
  e.fresh = &a.add_uint({"fluid.emission_fresh", AttributeType::Uint, true, true, AttributeCheck::None});
  e.cap = &a.add_float({"fluid.emission_speed_cap", AttributeType::Float, true, true, AttributeCheck::NonNegative});
  return e;
}

Emission::Emission(Context& ctx, NeighborSearch& ns, Dfsph& fluid, const Boundary* boundary, Cloth& cloth,
                   ClothPorous& porous, const std::vector<float>& capacity, float r, float m0,
                   const EmissionParams& p, EmissionAttributes attrs)
    : ctx_(ctx),
      ns_(ns),
      fluid_(fluid),
      boundary_(boundary),
      cloth_(cloth),
      porous_(porous),
      p_(p),
      attrs_(attrs),
      r_(r),
      h_(fluid.support()),
      rho0_(fluid.rest_density()),
      scan_(ctx),
      offer_k_(ctx, "emission", "emission_offer"),
      direction_k_(ctx, "emission", "emission_direction"),
      merge_k_(ctx, "emission", "emission_merge"),
      place_k_(ctx, "emission", "emission_place"),
      resolve_k_(ctx, "emission", "emission_resolve"),
      spawn_k_(ctx, "emission", "emission_spawn"),
      nodes_k_(ctx, "emission", "emission_nodes"),
      age_k_(ctx, "emission", "emission_age"),
      limit_k_(ctx, "emission", "emission_limit"),
      keep_k_(ctx, "emission", "emission_keep"),
      near_k_(ctx, "emission", "emission_near"),
      hang_k_(ctx, "emission", "emission_hang") {
  if (!attrs.fresh || !attrs.cap) fail(SOAK_ERROR_INTERNAL, "emission: its fluid attributes were not registered");
  // the fluid's first particles are not fresh
  attrs.fresh->fill(0u, attrs.fresh->size());
  attrs.cap->fill(0.0f, attrs.cap->size());
  if (!(p.cone_angle > 0.0f && p.cone_angle < 90.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.emission.cone_angle must be in (0, 90) degrees");
  if (!(p.min_mass > 0.0f && p.min_mass < 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.min_mass_fraction must be in (0, 1)");
  if (!(p.max_mass >= p.min_mass && p.max_mass <= 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.emission.max_mass_fraction must be in [min_mass_fraction, 1]");
  cos_e_ = float(std::cos(double(p.cone_angle) * 3.14159265358979323846 / 180.0));
  g_ = std::sqrt(p.gravity[0] * p.gravity[0] + p.gravity[1] * p.gravity[1] + p.gravity[2] * p.gravity[2]);
  const double q = cloth.quantum();
  q_min_ = cl_uint(std::ceil(double(p.min_mass) * double(m0) / q));
  q_pmax_ = cl_uint(std::floor(double(p.max_mass) * double(m0) / q));
  const size_t nodes = cloth.nodes(), np = porous.count(), npa = std::max<size_t>(np, 1);
  if (capacity.size() != nodes) fail(SOAK_ERROR_INTERNAL, "emission: one capacity per node");
  std::vector<cl_uint> cq(nodes);
  for (size_t n = 0; n < nodes; ++n) cq[n] = cl_uint(std::min(std::floor(double(capacity[n]) / q), 4.0e9));
  // eq. 9: each particle's share w_pc / w'_c of its corners' excess, in 2^-24
  // (a little under, so the floors of a node's shares never add up past it)
  std::vector<double> wsum(nodes, 0.0);
  const std::vector<uint32_t>& off = porous.map_offsets();
  const std::vector<float>& w = porous.map_weights();
  for (size_t n = 0; n < nodes; ++n)
    for (uint32_t o = off[n]; o < off[n + 1]; ++o) wsum[n] += w[o];
  std::vector<cl_uint4> share(npa, cl_uint4{{0, 0, 0, 0}});
  for (size_t i = 0; i < np; ++i) {
    const PorousSample& s = porous.samples()[i];
    for (int c = 0; c < 3; ++c) {
      const double f = wsum[s.corner[c]] > 0 ? double(s.weight[c]) / wsum[s.corner[c]] : 0.0;
      share[i].s[c] = cl_uint(std::floor(f * (16777216.0 - 64.0)));
    }
  }
  cap_q_ = Buffer<cl_uint>(ctx, nodes, "emission.capacity_quanta");
  cap_q_.write(cq);
  share_ = Buffer<cl_uint4>(ctx, npa, "emission.shares");
  share_.write(share);
  drop_ = Buffer<cl_uint>(ctx, npa, "emission.drops");
  drop_.fill(0u, npa);
  drop_start_ = Buffer<cl_uint>(ctx, npa, "emission.drops_start");
  drop_start_.fill(0u, npa);
  offer_ = Buffer<cl_uint4>(ctx, npa, "emission.offer");
  loss_ = Buffer<cl_uint4>(ctx, npa, "emission.loss");
  u_s_ = Buffer<cl_float4>(ctx, npa, "emission.velocity");
  dp_ = Buffer<cl_float4>(ctx, npa, "emission.drop_momentum");
  flow_s_ = Buffer<cl_float4>(ctx, npa, "emission.flow");
  spawn_s_ = Buffer<cl_float4>(ctx, npa, "emission.spawn_point");
  active_s_ = Buffer<cl_uint>(ctx, np + 1, "emission.active");
  act_off_ = Buffer<cl_uint>(ctx, np + 1, "emission.active_offsets");
  near_s_ = Buffer<cl_uint>(ctx, np + 1, "emission.near");
  near_off_ = Buffer<cl_uint>(ctx, np + 1, "emission.near_offsets");
  blocked_s_ = Buffer<cl_uint>(ctx, npa, "emission.blocked");
  target_s_ = Buffer<cl_uint>(ctx, npa, "emission.target");
  merged_s_ = Buffer<cl_uint>(ctx, npa, "emission.merged");
  rest_s_ = Buffer<cl_uint>(ctx, npa, "emission.rest");
  give_s_ = Buffer<cl_uint>(ctx, npa, "emission.give");
  cand_s_ = Buffer<cl_uint>(ctx, np + 1, "emission.candidate");
  gather_s_ = Buffer<cl_uint>(ctx, npa, "emission.gather");
  spawn_flag_s_ = Buffer<cl_uint>(ctx, np + 1, "emission.spawn_flag");
  spawn_dst_ = Buffer<cl_uint>(ctx, np + 1, "emission.spawn_dst");
  spawn_q_s_ = Buffer<cl_uint>(ctx, npa, "emission.spawn_quanta");
  bad_ = Buffer<cl_uint>(ctx, std::max<size_t>(nodes, 1), "emission.bad");
  room_s_ = Buffer<cl_float>(ctx, npa, "emission.room");
  pair_q_ = Buffer<cl_uint>(ctx, 1, "emission.pair_quanta");
  no_off_ = Buffer<cl_uint>(ctx, np + 1, "emission.no_lists");
  no_off_.fill(0u, np + 1);
  if (boundary_) ns_.link(porous.set(), boundary_->set());
  cloth_.hang_buffer();  // the drops' weight is part of the node masses from now on
  hang(false);
}

void Emission::hang(bool kick) {
  hang_k_
      .args(drop_, dp_, cl_uint(kick ? 1 : 0), porous_.map_offsets_buffer(), porous_.map_particles_buffer(),
            porous_.map_weights_buffer(), cl_uint(cloth_.nodes()), float(cloth_.quantum()), cloth_.liquid_quanta(),
            cloth_.solid_mass(), cloth_.pinned_buffer(), cloth_.velocity_buffer(), cloth_.hang_buffer())
      .run(cloth_.nodes());
  cloth_.liquid_changed();
}

void Emission::limit_fresh(float dt) {
  const size_t n = fluid_.count();
  if (n == 0) return;
  Dfsph::State f = fluid_.state();
  limit_k_.args(f.v, *attrs_.fresh, *attrs_.cap, cl_uint(n), g_ * dt).run(n);
}

void Emission::remove_empty(EmissionStepStats& st) {
  const size_t n = fluid_.count();
  if (n == 0) return;
  if (keep_.size() < n) keep_ = Buffer<cl_uint>(ctx_, fluid_.capacity(), "emission.keep");
  if (dst_.size() < n) dst_ = Buffer<cl_uint>(ctx_, fluid_.capacity(), "emission.dst");
  Dfsph::State f = fluid_.state();
  keep_k_.args(f.quanta, cl_uint(n), keep_).run(n);
  const uint64_t kept = scan_.sum64(keep_, n);
  if (kept == n) return;
  scan_.exclusive(keep_, dst_, n);
  f.attributes.compact(keep_, dst_, n);
  fluid_.set_count(size_t(kept));
  st.removed = uint32_t(n - kept);
}

EmissionStepStats Emission::step(float dt, bool removal_pending) {
  EmissionStepStats st;
  const size_t n = fluid_.count(), np = porous_.count(), nodes = cloth_.nodes();
  if (np == 0) {
    if (removal_pending) remove_empty(st);
    return st;
  }
  Dfsph::State f = fluid_.state();
  const size_t ps = porous_.set();
  // new particles age every step, whether or not anything is offered; the refractory part clears for
  // those with no porous particle in the step's lists (built at its start)
  if (n > 0) age_k_.args(*attrs_.fresh, ns_.lists(fluid_.set(), ps).offsets, cl_uint(n)).run(n);
  const Buffer<cl_uint>& perm = ns_.set(ps).perm;
  Buffer<cl_uint>& nq = cloth_.liquid_quanta();
  offer_k_
      .args(nq, cap_q_, share_, porous_.corners(), cloth_.velocity_buffer(), porous_.weights(), porous_.velocities(), drop_, perm,
            cl_uint(np), offer_, u_s_, active_s_)
      .run(np + 1);
  scan_.exclusive(active_s_, act_off_, np + 1);
  const cl_uint active = act_off_.read_one(np);
  if (active == 0) {
    if (removal_pending) remove_empty(st);
    return st;
  }
  // the step's lists (built at its start) where the fluid had particles then
  const bool fluid = n > 0;
  const size_t fs = fluid_.set();
  const NeighborLists* pf = fluid ? &ns_.lists(ps, fs) : nullptr;
  const NeighborLists* fp = fluid ? &ns_.lists(fs, ps) : nullptr;
  const Buffer<cl_uint>& pf_off = fluid ? pf->offsets : no_off_;
  const Buffer<cl_uint>& pf_idx = fluid ? pf->indices : no_off_;
  const PorousWalls w = porous_.walls(boundary_, &act_off_);  // the active particles' walls
  // porous-porous lists where they are read: the active particles' (their cones, drops, spawns) and
  // their neighbours' (a forwarded drop's target gathers it).  The relation is symmetric, so the
  // active particles' own lists say who is near; all 62k of the wet sphere's every step cost
  // 22 ms a step (docs/benchmarks.md "What emission costs")
  {
    const NeighborLists& pa = ns_.build_lists(ps, ps, &act_off_);
    near_s_.fill(0u, np + 1);
    near_k_.args(active_s_, pa.offsets, pa.indices, cl_uint(np), near_s_).run(np);
    scan_.exclusive(near_s_, near_off_, np + 1);
  }
  const NeighborLists& pp = ns_.build_lists(ps, ps, &near_off_);
  const cl_float4 g{{p_.gravity[0], p_.gravity[1], p_.gravity[2], 0.0f}};
  direction_k_
      .args(porous_.positions(), perm, cl_uint(np), active_s_, f.x, f.m, f.quanta, pf_off, pf_idx, w.x, w.psi,
            w.offsets, w.indices, cl_uint(w.on ? 1 : 0), pp.offsets, pp.indices, rho0_, h_, p_.k_p, g, cos_e_, q_pmax_,
            darcy_ ? *darcy_ : flow_s_, cl_uint(darcy_ ? 1 : 0), flow_s_, blocked_s_, target_s_, room_s_)
      .run(np);
  const float q = float(cloth_.quantum());
  if (fluid) {
    pair_q_.ensure(std::max<size_t>(fp->total, 1));
    merge_k_
        .args(f.x, f.v, f.quanta, f.m, cl_uint(n), fp->offsets, fp->indices, porous_.positions(), perm, active_s_,
              offer_, drop_, u_s_, flow_s_, room_s_, h_, cos_e_, q_pmax_, q, pair_q_)
        .run(n);
  }
  const Buffer<cl_uint>& fp_off = fluid ? fp->offsets : no_off_;
  const Buffer<cl_uint>& fp_idx = fluid ? fp->indices : no_off_;
  place_k_
      .args(porous_.positions(), perm, cl_uint(np), active_s_, offer_, drop_, flow_s_, blocked_s_, target_s_, f.x,
            f.quanta, pf_off, pf_idx, fp_off, fp_idx, pair_q_, cl_uint(fluid ? 1 : 0), r_, h_, q_min_, q_pmax_, g,
            pp.offsets, pp.indices, merged_s_, rest_s_, give_s_, cand_s_, spawn_s_, gather_s_)
      .run(np);
  // the fluid's room: every spawn is a candidate, and a candidate one per active particle at most, so
  // with room for every active particle all may spawn; else the first candidates (in the porous
  // set's sorted order) up to the room, and the others' drops wait (before, none spawned then: the
  // dripping hammock at K = 1e-10 had 28,800 porous particles, 9,432 active and ~5,000 fluid in a
  // capacity of 13,922, so from 0.41 s on nothing fell)
  const size_t room = fluid_.capacity() - n;
  cl_uint limit = 0xFFFFFFFFu;
  if (room < active) {
    cand_s_.fill(0u, 1, np);  // the scan's last element
    scan_.exclusive(cand_s_, spawn_dst_, np + 1);
    limit = cl_uint(room);
    if (!warned_full_ && spawn_dst_.read_one(np) > room) {
      warned_full_ = true;
      ctx_.log(SOAK_LOG_WARNING, "porous emission: the fluid's capacity of " + std::to_string(fluid_.capacity()) +
                                     " particles is full, so drops wait on the cloth; raise fluid.capacity");
    }
  }
  resolve_k_
      .args(perm, cl_uint(np), active_s_, offer_, blocked_s_, target_s_, rest_s_, give_s_, cand_s_, spawn_s_,
            pp.offsets, pp.indices, gather_s_, r_, spawn_dst_, limit, u_s_, cloth_.velocity_buffer(),
            porous_.corners(), porous_.weights(), cloth_.pinned_buffer(), drop_, loss_, spawn_flag_s_, spawn_q_s_,
            dp_)
      .run(np + 1);
  scan_.exclusive(spawn_flag_s_, spawn_dst_, np + 1);
  const cl_uint spawned = spawn_dst_.read_one(np);
  if (spawned > 0) {
    spawn_k_
        .args(spawn_flag_s_, spawn_dst_, cl_uint(np), spawn_s_, spawn_q_s_, u_s_, cl_uint(n), q, rho0_,
              cl_uint(fluid_.next_id()), fresh_word(p_.fresh_steps), g_ * dt, f.x, f.v, f.m, f.rho, f.id, f.quanta,
              *attrs_.fresh, *attrs_.cap)
        .run(np);
    f.attributes.append(n, spawned, {&f.x, &f.v, &f.m, &f.rho, &f.id, &f.quanta, attrs_.fresh, attrs_.cap});
    fluid_.set_next_id(fluid_.next_id() + spawned);
    fluid_.set_count(n + spawned);
    st.spawned = spawned;
    st.spawned_quanta = scan_.sum64(spawn_q_s_, np);
  }
  nodes_k_
      .args(loss_, porous_.corners(), porous_.map_offsets_buffer(), porous_.map_particles_buffer(), cl_uint(nodes),
            nq, bad_)
      .run(nodes);
  hang(true);  // and liquid_changed
  const uint64_t bad = scan_.sum64(bad_, nodes);
  if (bad)
    fail(SOAK_ERROR_INTERNAL, "porous: emission took more liquid than " + std::to_string(bad) + " nodes held; " +
                                  fluid_.setting());
  st.merged = fluid ? scan_.sum64(merged_s_, np) : 0;
  if (removal_pending) remove_empty(st);
  return st;
}

uint64_t Emission::drop_quanta() const { return porous_.count() ? scan_.sum64(drop_, porous_.count()) : 0; }

std::vector<cl_uint> Emission::fresh_by_id() const {
  const size_t n = fluid_.count();
  const std::vector<cl_uint> f = attrs_.fresh->to_vector(n), id = fluid_.state().id.to_vector(n);
  std::vector<std::pair<cl_uint, cl_uint>> by(n);
  for (size_t i = 0; i < n; ++i) by[i] = {id[i], f[i] & 0xffffu};  // the N_b window's count
  std::sort(by.begin(), by.end());
  std::vector<cl_uint> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = by[i].second;
  return out;
}

std::vector<cl_uint> Emission::drops() const { return drop_.to_vector(porous_.count()); }

void Emission::mark_start() { drop_start_.copy_from(drop_, std::max<size_t>(porous_.count(), 1)); }

void Emission::restore_start() {
  drop_.copy_from(drop_start_, std::max<size_t>(porous_.count(), 1));
  hang(false);
}

void Emission::save_section(std::vector<uint8_t>& out) const {
  bytes::put(out, uint64_t(porous_.count()));
  bytes::put_buffer(out, drop_, porous_.count());
}

void Emission::load_section(const uint8_t*& p, const uint8_t* end) {
  uint64_t np = 0;
  bytes::take(p, end, np);
  bytes::check_value(np == porous_.count(), "emission: porous particle count");
  std::vector<cl_uint> d = bytes::take_vector<cl_uint>(p, end, size_t(np));
  if (np) drop_.write(d);
  hang(false);
}

}  // namespace soak
