#include "stages/absorption.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>

namespace soak {

namespace {

double cubic_w(double r, double h) {  // as cl/common.h soak_cubic_w
  const double q = r / h, sigma = 8.0 / (M_PI * h * h * h);
  if (q <= 0.5) return sigma * (6.0 * q * q * (q - 1.0) + 1.0);
  if (q <= 1.0) return sigma * 2.0 * (1 - q) * (1 - q) * (1 - q);
  return 0.0;
}

double viscosity_lap(double r, double h) { return r < h ? 45.0 / (M_PI * std::pow(h, 6)) * (h - r) : 0.0; }

}  // namespace

double absorption_norm(double h, double z) {
  // sum_p V_p L(x - x_p) with V_p = 1 / sum_q W_pq over a flat sheet of
  // spacing d: (1/d^2) int L dA / ((1/d^2) int W dA), whatever d (Simpson in rho)
  const int n = 4000;
  double num = 0, den = 0;
  for (int k = 0; k <= n; ++k) {
    const double rho = h * k / n, c = (k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2);
    num += c * viscosity_lap(std::sqrt(rho * rho + z * z), h) * rho;
    den += c * cubic_w(rho, h) * rho;
  }
  return num / den;  // the 2 pi and the step cancel
}

Absorption::Absorption(Context& ctx, NeighborSearch& ns, Dfsph& fluid, const Boundary* boundary, Cloth& cloth,
                       ClothPorous& porous, const std::vector<float>& capacity, float r, float m0,
                       const AbsorptionParams& p)
    : ctx_(ctx),
      ns_(ns),
      fluid_(fluid),
      boundary_(boundary),
      cloth_(cloth),
      porous_(porous),
      p_(p),
      h_(fluid.support()),
      rho0_(fluid.rest_density()),
      scan_(ctx),
      state_(ctx, "absorption", "absorption_porous_state"),
      darcy_k_(ctx, "absorption", "absorption_darcy"),
      request_(ctx, "absorption", "absorption_request"),
      limit_(ctx, "absorption", "absorption_limit"),
      take_(ctx, "absorption", "absorption_take"),
      gain_k_(ctx, "absorption", "absorption_gain"),
      nodes_(ctx, "absorption", "absorption_nodes") {
  if (!(p.k_a >= 0) || !std::isfinite(p.k_a)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.absorption_rate must be >= 0");
  if (!(p.s_max >= 1.0f && p.s_max <= 2.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.s_max must be in [1, 2]");
  if (!(p.k_p >= 0) || !std::isfinite(p.k_p)) fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.pressure_coefficient must be >= 0");
  if (!(p.min_mass > 0.0f && p.min_mass < 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.min_mass_fraction must be in (0, 1)");
  if (!(p.permeability >= 0) || !std::isfinite(p.permeability))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.darcy.permeability must be >= 0");
  if (p.permeability > 0 && (!(p.viscosity > 0) || !std::isfinite(p.viscosity) || !(p.layer > 0)))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.darcy: viscosity and thickness must be > 0");
  if (p.permeability > 0 && !(std::isfinite(p.permeability / p.viscosity) && p.permeability / p.viscosity < 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.darcy: permeability / viscosity must be below 1 m^2 / (Pa s) (water "
                                      "through fabric: ~1e-9 to 1e-7)");
  if (p.side != AbsorbSide::Literal && p.side != AbsorbSide::Inflow)
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous.absorb_side must be literal or inflow");
  const size_t nodes = cloth.nodes();
  if (capacity.size() != nodes) fail(SOAK_ERROR_INTERNAL, "absorption: one capacity per node");
  c_norm_ = absorption_norm(h_, 2.0 * r);  // one fluid spacing above the sheet
  const double q = cloth.quantum();
  q_min_ = cl_uint(std::ceil(double(p.min_mass) * double(m0) / q));
  // per node: the most quanta absorption fills it to (s*_max), and 1 / the
  // sum of its particles' weights (eq. 9's w'), so shares of its room add up
  std::vector<cl_uint> qmax(nodes);
  std::vector<float> inv(nodes, 0.0f);
  const std::vector<uint32_t>& off = porous.map_offsets();
  const std::vector<float>& w = porous.map_weights();
  for (size_t n = 0; n < nodes; ++n) {
    if (!(capacity[n] > 0)) fail(SOAK_ERROR_INVALID_ARGUMENT, "absorption: every node needs a capacity > 0");
    // Darcy's: one full particle of room beyond s*_max, so a particle at m_min goes whole into
    // fabric that holds less than it (emission gives everything over s = 1 out the same step)
    const double m = std::floor(double(s_star_max()) * capacity[n] / q) + (darcy() ? double(m0) / q : 0.0);
    if (m > 4.0e9) fail(SOAK_ERROR_SCENE, "porous: a node holds more than 4e9 quanta of the fluid's ledger at s*_max; "
                                          "lower the capacity (thickness, pore_fraction) or raise fluid.radius");
    qmax[n] = cl_uint(m);
    double s = 0;
    for (uint32_t o = off[n]; o < off[n + 1]; ++o) s += w[o];
    inv[n] = s > 0 ? float(1.0 / s) : 0.0f;
  }
  // fixed-point weights of corners 0 and 1 (corner 2 takes the rest)
  const size_t np = std::max<size_t>(porous.count(), 1);
  std::vector<cl_uint2> wq(np, cl_uint2{{0, 0}});
  for (size_t i = 0; i < porous.count(); ++i) {
    const PorousSample& s = porous.samples()[i];
    wq[i] = {{cl_uint(std::floor(double(s.weight[0]) * 16777216.0)),
              cl_uint(std::floor(double(s.weight[1]) * 16777216.0))}};
  }
  cap_ = Buffer<cl_float>(ctx, nodes, "absorption.capacity");
  cap_.write(capacity);
  q_max_ = Buffer<cl_uint>(ctx, nodes, "absorption.q_max");
  q_max_.write(qmax);
  inv_wsum_ = Buffer<cl_float>(ctx, nodes, "absorption.inv_wsum");
  inv_wsum_.write(inv);
  wq_ = Buffer<cl_uint2>(ctx, np, "absorption.weight_fixed");
  wq_.write(wq);
  s_s_ = Buffer<cl_float>(ctx, np, "absorption.saturation");
  room_s_ = Buffer<cl_float>(ctx, np, "absorption.room");
  vol_s_ = Buffer<cl_float>(ctx, np, "absorption.volume");
  lambda_s_ = Buffer<cl_float>(ctx, np, "absorption.lambda");
  flow_s_ = Buffer<cl_float4>(ctx, np, "absorption.flow");
  mom_ = Buffer<cl_float4>(ctx, np, "absorption.momentum");
  darcy_s_ = Buffer<cl_float4>(ctx, p.permeability > 0 ? np : 1, "absorption.darcy");
  darcy_s_.fill(cl_float4{{0, 0, 0, 0}}, p.permeability > 0 ? np : 1);
  if (p.permeability > 0) {
    area_ = Buffer<cl_float>(ctx, np, "absorption.area");
    area_.write(porous.rest_areas().data(), porous.count());
    u_s_ = Buffer<cl_float>(ctx, np, "absorption.darcy_speed");
    u_s_.fill(0.0f, np);
  }
  const size_t nd = p.permeability > 0 ? np : 1;
  budget_s_ = Buffer<cl_float>(ctx, nd, "absorption.darcy_budget");
  budget_s_.fill(0.0f, nd);
  debt_ = Buffer<cl_float>(ctx, nd, "absorption.darcy_debt");
  debt_.fill(0.0f, nd);
  debt_start_ = Buffer<cl_float>(ctx, nd, "absorption.darcy_debt_start");
  gain_ = Buffer<cl_uint>(ctx, np, "absorption.gain");
  no_off_ = Buffer<cl_uint>(ctx, np + 1, "absorption.no_lists");
  no_off_.fill(0u, np + 1);
  if (boundary_ && (p_.k_p > 0 || p_.permeability > 0)) ns_.link(porous.set(), boundary_->set());
}

void Absorption::ensure_fluid(size_t cap, size_t pairs) {
  if (a_.size() < cap) {
    a_ = Buffer<cl_float>(ctx_, cap, "absorption.a");
    take_amount_ = Buffer<cl_float>(ctx_, cap, "absorption.take");
    whole_ = Buffer<cl_uint>(ctx_, cap, "absorption.whole");
    keep_ = Buffer<cl_uint>(ctx_, cap, "absorption.keep");
    dst_ = Buffer<cl_uint>(ctx_, cap, "absorption.dst");
    bad_ = Buffer<cl_uint>(ctx_, cloth_.nodes() + cap, "absorption.bad");  // nodes, then particles
  }
  if (pair_q_.size() < std::max<size_t>(pairs, 1))
    pair_q_ = Buffer<cl_uint>(ctx_, std::max<size_t>(pairs, 1) * 3 / 2, "absorption.pair_quanta");
}

AbsorptionStepStats Absorption::step(float dt) {
  AbsorptionStepStats st;
  const size_t n = fluid_.count(), np = porous_.count(), nodes = cloth_.nodes();
  if (darcy() && np) u_s_.fill(0.0f, np);  // no flux unless computed below (darcy_speeds)
  if (n == 0 || np == 0 || !(p_.k_a > 0 || darcy())) return st;
  const size_t fs = fluid_.set(), ps = porous_.set();
  const NeighborLists& fp = ns_.lists(fs, ps);
  const NeighborLists& pf = ns_.lists(ps, fs);
  if (fp.total == 0) return st;
  ensure_fluid(fluid_.capacity(), fp.total);
  Dfsph::State f = fluid_.state();
  const Buffer<cl_uint>& perm = ns_.set(ps).perm;
  const float q = float(cloth_.quantum());
  const float norm = float(c_norm_);
  const cl_uint side = cl_uint(p_.side);
  const cl_float4 g{{p_.gravity[0], p_.gravity[1], p_.gravity[2], 0.0f}};
  // only for the porous particles with fluid near: the others' state is not read
  const PorousWalls w = porous_.walls(boundary_, &pf.offsets, p_.k_p > 0 || darcy());
  Buffer<cl_uint>& nq = cloth_.liquid_quanta();
  state_
      .args(nq, cap_, q_max_, inv_wsum_, porous_.corners(), porous_.positions(), perm,
            porous_.psi_sorted(), cl_uint(np), f.x, f.m, pf.offsets, pf.indices, w.x, w.psi, w.offsets, w.indices,
            cl_uint(w.on ? 1 : 0), q, rho0_, h_, p_.k_p, g, s_s_, flow_s_, room_s_, vol_s_)
      .run(np);
  const cl_uint darcy_on = darcy() ? 1 : 0;
  if (darcy_on && !force_) fail(SOAK_ERROR_INTERNAL, "absorption: Darcy's rate needs the coupling's forces");
  if (darcy_on)
    darcy_k_
        .args(cloth_.x(), porous_.corners(), porous_.positions(), perm, area_, *force_, cl_uint(np), f.x, f.m,
              fresh_ ? *fresh_ : no_off_, cl_uint(fresh_ ? 1 : 0), pf.offsets, pf.indices, w.x, w.psi, w.offsets, w.indices,
              cl_uint(w.on ? 1 : 0), p_.permeability / p_.viscosity,
              1.0f / p_.layer, rho0_, g, h_, dt, q, darcy_s_, u_s_)
        .run(np);
  st.darcy = darcy_on != 0;
  request_
      .args(f.x, f.quanta, fresh_ ? *fresh_ : no_off_, cl_uint(fresh_ ? 1 : 0), cl_uint(n), fp.offsets, fp.indices,
            porous_.positions(), perm, s_s_, flow_s_, vol_s_, darcy_s_, darcy_on, h_, norm, p_.s_max, side, p_.k_a, dt,
            q_min_, a_, take_amount_, whole_)
      .run(n);
  limit_
      .args(f.x, a_, take_amount_, whole_, f.quanta, q_min_, porous_.positions(), perm, s_s_, flow_s_, vol_s_,
            darcy_s_, darcy_on, room_s_,
            cl_uint(np), pf.offsets, pf.indices, h_, norm, p_.s_max, side, debt_, budget_s_, lambda_s_)
      .run(np);
  take_
      .args(f.x, f.quanta, f.m, cl_uint(n), a_, take_amount_, whole_, fp.offsets, fp.indices, porous_.positions(),
            perm, s_s_, flow_s_, vol_s_, darcy_s_, darcy_on, lambda_s_, h_, norm, p_.s_max, side, q_min_, q, pair_q_,
            keep_, cl_uint(nodes), bad_)
      .run(n);
  gain_k_
      .args(f.v, pair_q_, fp.offsets, fp.indices, pf.offsets, pf.indices, perm, cl_uint(np), q, darcy_on, budget_s_,
            debt_, gain_, mom_)
      .run(np);
  nodes_
      .args(gain_, mom_, wq_, porous_.corners(), porous_.map_offsets_buffer(), porous_.map_particles_buffer(),
            porous_.map_weights_buffer(), cl_uint(nodes), nq, cloth_.velocity_buffer(), cloth_.solid_mass(),
            cloth_.pinned_buffer(), q_max_, q, bad_)
      .run(nodes);
  cloth_.liquid_changed();
  // three small readbacks: what moved, the bounds (nodes then particles in one
  // array), the particles kept; those absorbed whole leave through the registry
  st.quanta = scan_.sum64(gain_, np);
  const uint64_t bad = scan_.sum64(bad_, nodes + n);
  if (bad)
    fail(SOAK_ERROR_INTERNAL, "porous: absorption broke a bound (a node beyond s*_max, with Darcy's rate s*_max plus "
                              "a particle, or a particle below m_min) at " +
                                  std::to_string(bad) + " places; " + fluid_.setting());
  const uint64_t kept = scan_.sum64(keep_, n);
  if (kept < n && fresh_) {
    st.removed = uint32_t(n - kept);  // emission removes them, after it used the lists
  } else if (kept < n) {
    scan_.exclusive(keep_, dst_, n);
    f.attributes.compact(keep_, dst_, n);
    fluid_.set_count(size_t(kept));
    st.removed = uint32_t(n - kept);
  }
  return st;
}

std::vector<float> Absorption::saturations() const {
  const size_t np = porous_.count();
  std::vector<float> s = s_s_.to_vector(np), out(np);
  std::vector<cl_uint> perm = ns_.set(porous_.set()).perm.to_vector(np);
  for (size_t k = 0; k < np; ++k) out[perm[k]] = s[k];
  return out;
}

std::vector<Point> Absorption::flow_directions() const {
  const size_t np = porous_.count();
  std::vector<cl_float4> s = flow_s_.to_vector(np);
  std::vector<cl_uint> perm = ns_.set(porous_.set()).perm.to_vector(np);
  std::vector<Point> out(np);
  for (size_t k = 0; k < np; ++k) out[perm[k]] = {s[k].s[0], s[k].s[1], s[k].s[2]};
  return out;
}

void Absorption::mark_start() {
  if (darcy()) debt_start_.copy_from(debt_, std::max<size_t>(porous_.count(), 1));
}

void Absorption::restore_start() {
  if (darcy()) debt_.copy_from(debt_start_, std::max<size_t>(porous_.count(), 1));
}

void Absorption::save_section(std::vector<uint8_t>& out) const {
  bytes::put(out, uint64_t(porous_.count()));
  bytes::put_buffer(out, debt_, porous_.count());
}

void Absorption::load_section(const uint8_t*& p, const uint8_t* end) {
  uint64_t np = 0;
  bytes::take(p, end, np);
  bytes::check_value(np == porous_.count(), "absorption: porous particle count");
  std::vector<cl_float> d = bytes::take_vector<cl_float>(p, end, size_t(np));
  for (float v : d) bytes::check_value(std::isfinite(v) && v >= 0.0f, "absorption: Darcy debt");
  if (np) debt_.write(d);
}

std::vector<float> Absorption::darcy_speeds() const {
  const size_t np = porous_.count();
  std::vector<float> out(np, 0.0f);
  if (!darcy()) return out;
  std::vector<float> u = u_s_.to_vector(np);
  std::vector<cl_uint> perm = ns_.set(porous_.set()).perm.to_vector(np);
  for (size_t k = 0; k < np; ++k) out[perm[k]] = u[k];
  return out;
}

}  // namespace soak
