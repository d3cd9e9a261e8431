#include "stages/dfsph.hpp"

#include "core/error.hpp"
#include "core/bytes.hpp"
#include "core/scan.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <type_traits>

namespace soak {

Dfsph::Dfsph(Context& ctx, NeighborSearch& ns, const Boundary* boundary, const DfsphParams& params)
    : ctx_(ctx),
      attrs_(ctx),
      x_(attrs_.add_float4({"fluid.position", AttributeType::Float4})),
      v_(attrs_.add_float4({"fluid.velocity", AttributeType::Float4})),
      m_(attrs_.add_float({"fluid.mass", AttributeType::Float, true, true, AttributeCheck::Positive})),
      kappa_sum_div_(attrs_.add_float({"fluid.kappa_sum_divergence", AttributeType::Float})),
      kappa_sum_den_(attrs_.add_float({"fluid.kappa_sum_density", AttributeType::Float})),
      rho_(attrs_.add_float({"fluid.density", AttributeType::Float, true, true, AttributeCheck::NonNegative})),
      id_(attrs_.add_uint({"fluid.id", AttributeType::Uint, true, true, AttributeCheck::None})),
      quanta_(attrs_.add_uint({"fluid.quanta", AttributeType::Uint, true, true, AttributeCheck::Positive})),
      ns_(ns),
      boundary_(boundary),
      p_(params),
      set_(ns.add_set("fluid")),
      density_alpha_(ctx, "dfsph", "dfsph_density_alpha"),
      porous_rate_(ctx, "dfsph", "dfsph_porous_rate"),
      residual_(ctx, "dfsph", params.cache_gradients ? "dfsph_residual_cached" : "dfsph_residual"),
      correct_(ctx, "dfsph", params.cache_gradients ? "dfsph_correct_cached" : "dfsph_correct"),
      accelerate_(ctx, "dfsph", "dfsph_accelerate"),
      advect_(ctx, "dfsph", "dfsph_advect"),
      warm_(ctx, "dfsph", "dfsph_warm_start"),
      xsph_(ctx, "dfsph", "dfsph_xsph"),
      health_(ctx, "dfsph", "dfsph_health"),
      viscosity_(ctx, "dfsph", "dfsph_viscosity"),
      scan_(ctx) {
  if (!(p_.dt > 0.0f) || !std::isfinite(p_.dt)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: dt must be > 0");
  if (!(p_.cfl >= 0.0f) || !std::isfinite(p_.cfl)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: cfl must be >= 0");
  if (!(p_.max_speed >= 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: max_speed must be >= 0");
  if (p_.max_unconverged_steps < 1) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: max_unconverged_steps must be >= 1");
  if (!(p_.projected_jacobi >= 0.0f && p_.projected_jacobi <= 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: projected_jacobi must be in [0, 1]");
  if (!(p_.warm_start_scale >= 0.0f && p_.warm_start_scale <= 1.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: warm_start_scale must be in [0, 1]");
  if (p_.has_container)
    for (int a = 0; a < 3; ++a)
      if (!(p_.container_min[a] < p_.container_max[a]))
        fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: container min must be below max on every axis");
  if (p_.max_speed == 0.0f) {
    const Grid& g = ns_.grid();
    double L = 0, gn = std::sqrt(double(p_.gravity[0]) * p_.gravity[0] + double(p_.gravity[1]) * p_.gravity[1] +
                                 double(p_.gravity[2]) * p_.gravity[2]);
    for (int a = 0; a < 3; ++a) L = std::max(L, double(g.domain_max[a]) - g.origin[a]);
    p_.max_speed = float(std::max(1.0, 10.0 * std::sqrt(2.0 * gn * L)));
  }
  speed_limit_ = p_.max_speed;
  dt_ = p_.dt;
  if (!(p_.viscosity >= 0.0f) || !std::isfinite(p_.viscosity))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: viscosity must be finite and >= 0");
  if (!(p_.xsph_reference_dt > 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: xsph_reference_dt must be > 0");
  if (p_.viscosity > 0.0f && !(p_.cfl > 0.0f)) {
    const double bound = 0.125 * double(ns_.grid().cell) * ns_.grid().cell / p_.viscosity;
    if (p_.dt > bound) {
      char msg[200];
      std::snprintf(msg, sizeof msg,
                    "fluid: a fixed dt of %.3g s exceeds the explicit viscosity bound 0.125 h^2 / nu = %.3g s: lower "
                    "the viscosity or dt, or use the CFL limit",
                    double(p_.dt), bound);
      fail(SOAK_ERROR_INVALID_ARGUMENT, msg);
    }
  }
  if (!(p_.rest_density > 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: rest density must be > 0");
  if (p_.max_iterations < 1 || p_.min_iterations > p_.max_iterations)
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: need 1 <= max_iterations and min_iterations <= max_iterations");
  ns_.link(set_, set_);
  if (boundary_) ns_.link(set_, boundary_->set());
  if (AkinciForces::needed(p_.forces)) forces_ = std::make_unique<AkinciForces>(ctx, p_.forces);
  if (p_.obstacles.size() % 2) fail(SOAK_ERROR_INTERNAL, "fluid: obstacles come in pairs of float4");
  obstacles_ = Buffer<cl_float4>(ctx, std::max<size_t>(p_.obstacles.size(), 1), "dfsph.obstacles");
  obstacles_.write(p_.obstacles.data(), p_.obstacles.size());
  no_boundary_x_ = Buffer<cl_float4>(ctx, 1, "dfsph.no_boundary_x");
  pair_grad_ = Buffer<cl_float4>(ctx, 1, "dfsph.pair_gradients");
  no_boundary_psi_ = Buffer<cl_float>(ctx, 1, "dfsph.no_boundary_psi");
}

void Dfsph::set_particles(const std::vector<Point>& x, const std::vector<Point>& v, const std::vector<float>& m,
                          size_t capacity) {
  const size_t n = x.size(), cap = std::max(n, capacity);
  if (!v.empty() && v.size() != n) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: velocities and positions differ in count");
  if (!m.empty() && m.size() != n) fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: masses and positions differ in count");
  const float dx = 2.0f * ns_.grid().cell / 4.0f;  // h = 4r, spacing 2r
  const float m0 = p_.rest_density * dx * dx * dx;
  const double q = quantum();
  std::vector<cl_float4> hx(n), hv(n);
  std::vector<cl_float> hm(n);
  std::vector<cl_uint> id(n), quanta(n);
  const Grid& grid = ns_.grid();
  double vmax0 = 0;
  for (size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(x[i][a]) || (!v.empty() && !std::isfinite(v[i][a])))
        fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid particle " + std::to_string(i) + " is not finite");
      if (x[i][a] < grid.origin[a] || x[i][a] > grid.domain_max[a])
        fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid particle " + std::to_string(i) + " lies outside the domain");
    }
    if (!v.empty()) vmax0 = std::max(vmax0, std::sqrt(double(v[i][0]) * v[i][0] + double(v[i][1]) * v[i][1] +
                                                      double(v[i][2]) * v[i][2]));
    hx[i] = cl_float4{{x[i][0], x[i][1], x[i][2], 0.0f}};
    hv[i] = v.empty() ? cl_float4{{0, 0, 0, 0}} : cl_float4{{v[i][0], v[i][1], v[i][2], 0.0f}};
    hm[i] = m.empty() ? m0 : m[i];
    if (!(hm[i] > 0.0f) || !std::isfinite(hm[i]))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid particle " + std::to_string(i) + " has a mass that is not > 0");
    // whole quanta (the ledger's unit): m0 / 2^24 each, up to 256 m0
    const double k = std::round(double(hm[i]) / q);
    if (!(k >= 1 && k <= 4294967295.0))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid particle " + std::to_string(i) + " has a mass outside [" +
                                            std::to_string(q) + ", 256 rho0 (2r)^3] kg");
    quanta[i] = cl_uint(k);
    hm[i] = m.empty() ? m0 : float(k * q);
    id[i] = cl_uint(i);
  }
  n_ = n;
  next_id_ = cl_uint(n);
  auto alloc4 = [&](Buffer<cl_float4>& b, const char* name) { b = Buffer<cl_float4>(ctx_, cap, name); };
  auto alloc1 = [&](Buffer<cl_float>& b, const char* name) { b = Buffer<cl_float>(ctx_, cap, name); };
  attrs_.allocate(cap);
  alloc4(tmp4_, "dfsph.tmp4");
  alloc4(gb_, "dfsph.boundary_gradient");
  alloc1(gbv_, "dfsph.boundary_velocity_term");
  alloc1(alpha_, "dfsph.alpha");
  alloc1(kappa_, "dfsph.kappa");
  alloc1(err_, "dfsph.err");
  no_boundary_off_ = Buffer<cl_uint>(ctx_, cap + 1, "dfsph.no_boundary_off");
  no_boundary_off_.fill(0u, cap + 1);
  x_.write(hx.data(), n);
  v_.write(hv.data(), n);
  m_.write(hm.data(), n);
  id_.write(id.data(), n);
  quanta_.write(quanta.data(), n);
  kappa_sum_div_.fill(0.0f, n);
  kappa_sum_den_.fill(0.0f, n);
  rho_.fill(0.0f, n);
  alpha_.fill(0.0f, n);
  // a new run: counters restart, the first CFL step sees the initial speeds,
  // and the speed limit leaves room for them (a jet at rest density, say)
  steps_ = 0;
  unconverged_streak_ = 0;
  last_max_speed_ = vmax0;
  speed_limit_ = std::max<double>(p_.max_speed, 10.0 * vmax0);
}

void Dfsph::set_count(size_t n) {
  if (n > capacity()) fail(SOAK_ERROR_INTERNAL, "fluid: count beyond capacity");
  n_ = n;
}

void Dfsph::sort_and_list() {
  // The current order is the last step's sorted order; perm maps new -> old.
  ns_.update(set_, x_, n_);
  attrs_.resort([&](auto& b, auto& sorted) {
    if constexpr (std::is_same_v<std::decay_t<decltype(b)>, Buffer<cl_float4>>)
      if (&b == &x_) return sorted.copy_from(ns_.set(set_).sorted_pos, n_);  // the search sorted it
    ns_.to_sorted(set_, b, sorted);
  });
  ns_.build_lists(set_, set_);
  if (boundary_) ns_.build_lists(set_, boundary_->set());
  if (porous_v_) {
    ns_.build_lists(set_, porous_set_);
    ns_.build_lists(porous_set_, set_);  // the reaction on the particles is gathered from their side
    if (porous_after_lists_) porous_after_lists_();
  }
}


void Dfsph::set_porous(size_t set, const Buffer<cl_float4>* v_sorted, const Buffer<cl_float>* psi_sorted,
                       std::function<void()> after_lists) {
  porous_after_lists_ = std::move(after_lists);
  if (!v_sorted || !psi_sorted) fail(SOAK_ERROR_INTERNAL, "fluid: a moving boundary needs velocities and psi");
  porous_set_ = set;
  porous_v_ = v_sorted;
  porous_psi_ = psi_sorted;

  ns_.link(set_, set);
  ns_.link(set, set_);
}

void Dfsph::set_porous_mobility(const Buffer<cl_float>* inv_mass_sorted) { porous_invm_ = inv_mass_sorted; }

void Dfsph::set_iteration_hook(std::function<void(uint32_t)> hook) { hook_ = std::move(hook); }

void Dfsph::refresh_porous_rate() {
  if (!porous_v_ || n_ == 0) return;
  const Neighbours nb = neighbours();
  porous_rate_.args(x_, cl_uint(n_), *nb.xp, *nb.vp, *nb.psip, *nb.fp_off, *nb.fp_idx, ns_.grid().cell, gbv_).run(n_);
}

Dfsph::Neighbours Dfsph::neighbours() const {
  Neighbours nb{&ns_.lists(set_, set_), &no_boundary_x_,   &no_boundary_psi_, &no_boundary_off_, &no_boundary_off_,
                &no_boundary_x_,        &no_boundary_x_,   &no_boundary_psi_, &no_boundary_off_, &no_boundary_off_};
  if (porous_v_) {
    const NeighborLists& fp = ns_.lists(set_, porous_set_);
    nb.xp = &ns_.set(porous_set_).sorted_pos;
    nb.vp = porous_v_;
    nb.psip = porous_psi_;
    nb.fp_off = &fp.offsets;
    nb.fp_idx = &fp.indices;
  }
  if (boundary_) {
    const NeighborLists& fb = ns_.lists(set_, boundary_->set());
    nb.xb = &ns_.set(boundary_->set()).sorted_pos;
    nb.psi = &boundary_->psi();
    nb.fb_off = &fb.offsets;
    nb.fb_idx = &fb.indices;
  }
  return nb;
}

void Dfsph::correct(const Neighbours& nb, Buffer<cl_float>& kappa_sum) {
  if (p_.cache_gradients)
    correct_.args(v_, rho_, kappa_, kappa_sum, cl_uint(n_), nb.ff->offsets, nb.ff->indices, pair_grad_, gb_, dt_)
        .run(n_);
  else
    correct_
        .args(x_, v_, m_, rho_, kappa_, kappa_sum, cl_uint(n_), nb.ff->offsets, nb.ff->indices, gb_, ns_.grid().cell,
              dt_)
        .run(n_);
}

void Dfsph::density_alpha() {
  const Neighbours nb = neighbours();
  if (p_.cache_gradients) pair_grad_.ensure(std::max<size_t>(nb.ff->total, 1));
  density_alpha_
      .args(x_, m_, cl_uint(n_), nb.ff->offsets, nb.ff->indices, *nb.xb, *nb.psi, *nb.fb_off, *nb.fb_idx, *nb.xp,
            *nb.vp, *nb.psip, *nb.fp_off, *nb.fp_idx, porous_invm_ ? *porous_invm_ : no_boundary_psi_,
            cl_uint(porous_invm_ ? 1 : 0), ns_.grid().cell, rho_, alpha_, gb_, gbv_,
            cl_uint(p_.cache_gradients ? 1 : 0), pair_grad_)
      .run(n_);
}

DfsphStepStats Dfsph::solve(uint32_t mode) {
  const Neighbours nb = neighbours();
  Buffer<cl_float>& ksum = mode == 0 ? kappa_sum_div_ : kappa_sum_den_;
  const float h = ns_.grid().cell, dt = dt_;
  const float tol = mode == 1                    ? p_.density_tolerance
                    : p_.divergence_rate > 0.0f ? p_.divergence_rate * dt
                                                : p_.divergence_tolerance;
  DfsphStepStats st;
  uint32_t& iters = mode == 0 ? st.divergence_iterations : st.density_iterations;
  double& error = mode == 0 ? st.divergence_error : st.density_error;
  bool& converged = mode == 0 ? st.divergence_converged : st.density_converged;
  converged = false;
  const cl_uint min_neighbours = mode == 0 ? p_.divergence_min_neighbours : 0u;
  // the density solve removes the compression a step starts with over
  // max(dt, tau): below tau a position error is not turned into a velocity
  // error / dt (cl/dfsph.cl, dfsph_residual)
  const float tau = p_.density_relaxation_time;
  const float beta = mode == 1 && tau > 0.0f && dt < tau ? dt / tau : 1.0f;
  // the projection's relaxation (density solve only); the warm start's residual is the plain one,
  // whose error picks the particles it warms
  float omega = 0.0f;
  auto residual = [&] {
    if (p_.cache_gradients)
      residual_
          .args(v_, rho_, alpha_, cl_uint(n_), nb.ff->offsets, nb.ff->indices, pair_grad_, gb_, gbv_, *nb.fb_off,
                *nb.fp_off, dt, p_.rest_density, beta, mode, min_neighbours, omega, ksum, kappa_, err_)
          .run(n_);
    else
      residual_
          .args(x_, v_, m_, rho_, alpha_, cl_uint(n_), nb.ff->offsets, nb.ff->indices, gb_, gbv_, *nb.fb_off,
                *nb.fp_off, h, dt, p_.rest_density, beta, mode, min_neighbours, omega, ksum, kappa_, err_)
          .run(n_);
  };
  if (p_.warm_start) {
    residual();
    warm_.args(ksum, err_, cl_uint(n_), mode == 1 ? p_.warm_start_scale : 0.5f, kappa_).run(n_);
    correct(nb, ksum);
    if (hook_) hook_(mode);
  } else {
    ksum.fill(0.0f, n_);
  }
  if (mode == 1) omega = p_.projected_jacobi;
  for (uint32_t it = 0;; ++it) {
    residual();
    // the one readback of an iteration: the average error
    error = n_ ? scan_.sum(err_, n_) / double(n_) / p_.rest_density : 0.0;
    if (!std::isfinite(error))
      fail_step("fluid: non-finite solve", "fluid: step " + std::to_string(steps_) + ": the " +
                                     (mode == 0 ? "divergence" : "density") + " solve met a non-finite state (" +
                                     setting() + "); reduce dt or enable the CFL limit");
    // the divergence solve needs one iteration, the density solve min_iterations
    // (as SPlisHSPlasH's TimeStepDFSPH)
    if (error <= tol && it >= (mode == 0 ? std::min<uint32_t>(1, p_.min_iterations) : p_.min_iterations)) {
      converged = true;
      break;
    }
    if (it == p_.max_iterations) break;
    correct(nb, ksum);
    if (hook_) hook_(mode);  // a strong coupling moves the cloth with the pressure so far
    iters = it + 1;
  }
  return st;
}

std::string Dfsph::setting() const {
  char buf[160];
  std::snprintf(buf, sizeof buf, "dt = %.3g s%s, %zu particles", double(dt_), p_.cfl > 0 ? " (CFL)" : "", n_);
  return buf;
}

void Dfsph::nonpressure() {
  if (forces_ && forces_->active()) {
    const Neighbours nb = neighbours();
    forces_->apply({&x_, &v_, &m_, &rho_, n_, nb.ff, nb.xb, nb.psi, nb.fb_off, nb.fb_idx, ns_.grid().cell}, dt_, tmp4_);
    v_.swap(tmp4_);
  }
  if (p_.viscosity > 0.0f) {
    const NeighborLists& ff = ns_.lists(set_, set_);
    viscosity_.args(x_, v_, m_, rho_, cl_uint(n_), ff.offsets, ff.indices, ns_.grid().cell, p_.viscosity, dt_, tmp4_)
        .run(n_);
    v_.swap(tmp4_);
  }
  if (p_.xsph > 0.0f) {
    // a rate: the blend per step grows with dt (at most all of it)
    const float c = std::min(1.0f, p_.xsph * dt_ / p_.xsph_reference_dt);
    const NeighborLists& ff = ns_.lists(set_, set_);
    xsph_.args(x_, v_, m_, rho_, cl_uint(n_), ff.offsets, ff.indices, ns_.grid().cell, c, tmp4_).run(n_);
    v_.swap(tmp4_);
  }
  const cl_float4 g{{p_.gravity[0], p_.gravity[1], p_.gravity[2], 0.0f}};
  accelerate_.args(v_, cl_uint(n_), g, dt_).run(n_);
}

float Dfsph::step_size() const {
  // CFL: dt (v + |g| dt) <= cfl * 2r (r = h / 4), v the last step's max speed,
  // so the speed gravity adds within the step counts too (and a fluid at rest
  // gets a bounded first step): dt = (-v + sqrt(v^2 + 4 |g| cfl 2r)) / (2 |g|).
  if (!(p_.cfl > 0.0f)) return dt_cap_ > 0.0f ? std::min(p_.dt, dt_cap_) : p_.dt;
  // explicit viscosity: dt <= 0.125 h^2 / nu (Morris et al. 1997)
  const double visc = p_.viscosity > 0.0f ? 0.125 * double(ns_.grid().cell) * ns_.grid().cell / p_.viscosity : INFINITY;
  const float diameter = ns_.grid().cell / 2.0f;
  const double g = std::sqrt(double(p_.gravity[0]) * p_.gravity[0] + double(p_.gravity[1]) * p_.gravity[1] +
                             double(p_.gravity[2]) * p_.gravity[2]);
  const double v = last_max_speed_, c = double(p_.cfl) * diameter;
  double limit = g > 0 ? (-v + std::sqrt(v * v + 4 * g * c)) / (2 * g) : (v > 0 ? c / v : double(p_.dt));
  const float dt = float(std::min<double>(std::min<double>(p_.dt, limit), visc));
  return dt_cap_ > 0.0f ? std::min(dt, dt_cap_) : dt;
}

DfsphStepStats Dfsph::step() {
  if (n_ == 0) return {};
  DfsphStepStats st = begin();
  pressure(st);
  advect();
  return st;
}

DfsphStepStats Dfsph::begin() {
  if (boundary_ && ns_.set(boundary_->set()).generation == 0)
    fail(SOAK_ERROR_INVALID_ARGUMENT, "fluid: the boundary has no points yet (Boundary::set_points)");
  ++steps_;
  dt_ = step_size();
  sort_and_list();
  lap(kNeighbors);
  density_alpha();
  lap(kDensity);
  DfsphStepStats st;
  st.step = steps_;
  st.dt = dt_;
  if (p_.divergence_solve) {
    DfsphStepStats d = solve(0);
    st.divergence_iterations = d.divergence_iterations;
    st.divergence_error = d.divergence_error;
    st.divergence_converged = d.divergence_converged;
  }
  lap(kDivergence);
  nonpressure();
  lap(kForces);
  return st;
}

void Dfsph::pressure(DfsphStepStats& st) {
  const float diameter = ns_.grid().cell / 2.0f;
  DfsphStepStats d = solve(1);
  lap(kPressure);
  st.density_iterations = d.density_iterations;
  st.density_error = d.density_error;
  st.density_converged = d.density_converged;
  unconverged_streak_ = st.density_converged ? 0 : unconverged_streak_ + 1;
  st.unconverged_streak = unconverged_streak_;
  // Health before the positions move: one small readback per step.
  const cl_uint W = static_cast<cl_uint>(scan_.chunks_for(n_));
  const cl_uint chunk = static_cast<cl_uint>((n_ + W - 1) / W);
  if (health_partial_.size() < 2 * W) health_partial_ = Buffer<cl_float4>(ctx_, 2 * W, "dfsph.health");
  const Grid& grid = ns_.grid();
  // the box whose crossing is a failure: the container, or a closed domain
  // (an open domain without a container has none: an infinite box)
  const float inf = std::numeric_limits<float>::infinity();
  cl_float4 lo{{-inf, -inf, -inf, 0.0f}}, hi{{inf, inf, inf, 0.0f}};
  if (p_.has_container || !p_.outflow) {
    const float* blo = p_.has_container ? p_.container_min : grid.origin;
    const float* bhi = p_.has_container ? p_.container_max : grid.domain_max;
    lo = cl_float4{{blo[0], blo[1], blo[2], 0.0f}};
    hi = cl_float4{{bhi[0], bhi[1], bhi[2], 0.0f}};
  }
  const cl_float4 dlo{{grid.origin[0], grid.origin[1], grid.origin[2], 0.0f}},
      dhi{{grid.domain_max[0], grid.domain_max[1], grid.domain_max[2], 0.0f}};
  health_.args(x_, v_, rho_, cl_uint(n_), chunk, W, dt_, lo, hi, dlo, dhi, obstacles_, cl_uint(p_.obstacles.size() / 2),
               health_partial_)
      .run(W);
  double vmax = 0, bad = 0, leaving = 0, inside = 0, gone = 0, rho_max = 0;
  std::vector<cl_float4> partial = health_partial_.to_vector(2 * W);
  for (cl_uint w = 0; w < W; ++w) {
    const cl_float4& h = partial[2 * w];
    vmax = std::max<double>(vmax, h.s[0]);
    bad += h.s[1];
    leaving += h.s[2];
    inside += h.s[3];
    gone += partial[2 * w + 1].s[0];
    rho_max = std::max<double>(rho_max, partial[2 * w + 1].s[1]);
  }
  st.leaving_domain = uint32_t(gone);
  st.cfl_number = vmax * dt_ / diameter;
  if (bad > 0)
    fail_step("fluid: non-finite state", "fluid: step " + std::to_string(steps_) + ": " + std::to_string(int64_t(bad)) +
                                   " particles have a non-finite position or velocity (" + setting() +
                                   "); reduce dt or enable the CFL limit");
  if (vmax > speed_limit_)
    fail_step("fluid: speed limit", "fluid: step " + std::to_string(steps_) + ": a particle reached " +
                                   std::to_string(vmax) + " m/s, beyond the limit of " +
                                   std::to_string(speed_limit_) + " m/s (" + setting() + "); the solve blew up");
  st.max_density_ratio = rho_max / p_.rest_density;
  if (st.max_density_ratio > p_.max_density_ratio)
    fail_step("fluid: density limit", "fluid: step " + std::to_string(steps_) + ": a particle's density reached " +
                                   std::to_string(st.max_density_ratio) + " x rest density, beyond the limit of " +
                                   std::to_string(p_.max_density_ratio) + " (" + setting() +
                                   "); particles were compressed far past incompressibility: reduce dt");
  // names one offending particle (a rare path: reads the state back)
  auto culprit = [&](bool obstacle) {
    std::vector<cl_float4> hx = x_.to_vector(n_), hv = v_.to_vector(n_);
    std::vector<cl_uint> hid = id_.to_vector(n_);
    for (size_t i = 0; i < n_; ++i) {
      float nx[3];
      bool hit = false;
      for (int a = 0; a < 3; ++a) nx[a] = hx[i].s[a] + dt_ * hv[i].s[a];
      if (!obstacle) {
        for (int a = 0; a < 3; ++a) hit = hit || nx[a] < lo.s[a] || nx[a] > hi.s[a];
      } else {
        for (size_t o = 0; o + 1 < p_.obstacles.size(); o += 2) {
          const cl_float4 &A = p_.obstacles[o], &B = p_.obstacles[o + 1];
          bool in = true;
          if (A.s[3] == 1.0f) {
            for (int a = 0; a < 3; ++a) in = in && nx[a] > A.s[a] && nx[a] < B.s[a];
          } else {
            double d2 = 0;
            for (int a = 0; a < 3; ++a) d2 += double(nx[a] - A.s[a]) * (nx[a] - A.s[a]);
            in = d2 < double(B.s[0]) * B.s[0];
          }
          hit = hit || in;
        }
      }
      if (!hit) continue;
      char b[200];
      std::snprintf(b, sizeof b, "; e.g. particle id %u at (%.4g, %.4g, %.4g) m moving at (%.3g, %.3g, %.3g) m/s",
                    hid[i], hx[i].s[0], hx[i].s[1], hx[i].s[2], hv[i].s[0], hv[i].s[1], hv[i].s[2]);
      return std::string(b);
    }
    return std::string();
  };
  if (leaving > 0) {
    char cfl[64];
    std::snprintf(cfl, sizeof cfl, "%.2f", st.cfl_number);
    fail_step(p_.has_container ? "fluid: tunnelling (container)" : "fluid: tunnelling (domain)",
              "fluid: step " + std::to_string(steps_) + ": " + std::to_string(int64_t(leaving)) +
                                   (p_.has_container ? " particles would leave the container: they tunnel through its walls ("
                                                      : " particles would leave the domain, through a boundary where it is closed (") +
                                   setting() + ", CFL number " + cfl + "; keep it below ~0.5" + culprit(false) + ")");
  }
  if (inside > 0) {
    char cfl[64];
    std::snprintf(cfl, sizeof cfl, "%.2f", st.cfl_number);
    fail_step("fluid: tunnelling (obstacle)", "fluid: step " + std::to_string(steps_) + ": " + std::to_string(int64_t(inside)) +
                                   " particles would enter an obstacle: they tunnel through its boundary (" +
                                   setting() + ", CFL number " + cfl + "; keep it below ~0.5" + culprit(true) + ")");
  }
  if (!st.density_converged && refuse_capped_)
    fail_step("fluid: density solve at its cap", "fluid: step " + std::to_string(steps_) +
                                                     ": the density solve hit its cap of " +
                                                     std::to_string(p_.max_iterations) + " iterations (" + setting() +
                                                     ", error " + std::to_string(st.density_error) + ")");
  if (unconverged_streak_ >= p_.max_unconverged_steps)
    fail(SOAK_ERROR_NUMERICAL, "fluid: step " + std::to_string(steps_) + ": the density solve hit its cap of " +
                                   std::to_string(p_.max_iterations) + " iterations " +
                                   std::to_string(unconverged_streak_) + " steps in a row (" + setting() +
                                   ", error " + std::to_string(st.density_error) + ")");
  last_max_speed_ = vmax;
  st.max_speed = vmax;
  lap(kIntegrate);
}

void Dfsph::advect() {
  advect_.args(x_, v_, cl_uint(n_), dt_).run(n_);
  lap(kIntegrate);
}

template <class T>
std::vector<T> Dfsph::by_id(const Buffer<T>& b) const {
  // ascending id: sort (id, internal index) pairs, O(n log n) in the active
  // count however many ids were ever handed out
  std::vector<T> sorted = b.to_vector(n_);
  std::vector<cl_uint> id = id_.to_vector(n_);
  std::vector<std::pair<cl_uint, uint32_t>> order(n_);
  for (size_t i = 0; i < n_; ++i) order[i] = {id[i], uint32_t(i)};
  std::sort(order.begin(), order.end());
  std::vector<T> out(n_);
  for (size_t k = 0; k < n_; ++k) out[k] = sorted[order[k].second];
  return out;
}

std::vector<uint32_t> Dfsph::ids() const {
  std::vector<uint32_t> out = id_.to_vector(n_);
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<float> Dfsph::masses() const { return by_id(m_); }

std::vector<cl_uint> Dfsph::quanta_by_id() const { return by_id(quanta_); }

void Dfsph::mark_start() {
  attrs_.mark(n_);
  start_ = {n_, steps_, unconverged_streak_, next_id_, last_max_speed_, speed_limit_, dt_, true};
}

void Dfsph::restore_start() {
  if (!start_.valid) fail(SOAK_ERROR_INTERNAL, "fluid: no step start to restore");
  n_ = start_.n;
  steps_ = start_.steps;
  unconverged_streak_ = start_.unconverged_streak;
  next_id_ = start_.next_id;
  last_max_speed_ = start_.last_max_speed;
  speed_limit_ = start_.speed_limit;
  dt_ = start_.dt;
  attrs_.restore(n_);
}

using namespace bytes;

void Dfsph::save_section(std::vector<uint8_t>& out) const {
  put(out, uint64_t(n_));
  put(out, steps_);
  put(out, unconverged_streak_);
  put(out, last_max_speed_);
  put(out, speed_limit_);
  put(out, dt_);
  put(out, next_id_);
  attrs_.save(out, n_);
}

void Dfsph::load_section(const uint8_t*& p, const uint8_t* end) {
  uint64_t n = 0, steps = 0;
  uint32_t streak = 0, next_id = 0;
  double last_max_speed = 0, speed_limit = 0;
  float dt = 0;
  take(p, end, n);
  if (n > capacity()) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: more particles than the solver holds");
  take(p, end, steps);
  take(p, end, streak);
  take(p, end, last_max_speed);
  take(p, end, speed_limit);
  take(p, end, dt);
  take(p, end, next_id);
  const size_t k = size_t(n);
  // every value checked before any is used: a damaged blob changes nothing
  const Attributes::Staged staged = attrs_.stage(p, end, k);
  check_value(finite(last_max_speed) && last_max_speed >= 0 && finite(speed_limit) && speed_limit >= 0, "speed");
  check_value(finite(dt) && dt >= 0, "time step");
  std::vector<cl_uint> sorted = staged.uints(attrs_, "fluid.id");
  for (cl_uint id : sorted) check_value(id < next_id, "particle id");
  std::sort(sorted.begin(), sorted.end());
  check_value(std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end(), "particle ids (not unique)");
  steps_ = steps, unconverged_streak_ = streak, last_max_speed_ = last_max_speed, speed_limit_ = speed_limit;
  dt_ = dt, next_id_ = next_id;
  n_ = k;
  attrs_.commit(staged);
}

std::vector<Point> Dfsph::positions() const {
  std::vector<Point> out;
  for (const cl_float4& p : by_id(x_)) out.push_back({p.s[0], p.s[1], p.s[2]});
  return out;
}

std::vector<Point> Dfsph::velocities() const {
  std::vector<Point> out;
  for (const cl_float4& p : by_id(v_)) out.push_back({p.s[0], p.s[1], p.s[2]});
  return out;
}

std::vector<float> Dfsph::densities() const { return by_id(rho_); }

std::vector<float> Dfsph::pressures() const {
  // both solves apply kappa through the same pressure acceleration, so the
  // pressure that holds the fluid is rho (kappa_density + kappa_divergence)
  std::vector<float> r = by_id(rho_), k = by_id(kappa_sum_den_), kv = by_id(kappa_sum_div_);
  for (size_t i = 0; i < n_; ++i) r[i] *= k[i] + kv[i];
  return r;
}

double Dfsph::quantum() const {
  const float dx = 2.0f * ns_.grid().cell / 4.0f;
  return double(p_.rest_density * dx * dx * dx) / double(kRestQuanta);
}

uint64_t Dfsph::total_quanta() { return n_ ? scan_.sum64(quanta_, n_) : 0; }

double Dfsph::total_mass() const {
  // whole quanta, summed as integers: the ledger's number in kg (the float
  // masses round each particle's quanta x q)
  uint64_t s = 0;
  for (cl_uint q : by_id(quanta_)) s += q;
  return double(s) * quantum();
}

}  // namespace soak
