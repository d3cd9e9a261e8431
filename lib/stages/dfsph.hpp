// DFSPH fluid stage (Bender & Koschier 2015, 2017): densities and alpha,
// divergence-free solve, gravity, constant-density solve, advection, against
// Akinci 2012 boundary particles.  State lives on the device in the sorted
// order of the fluid set and is re-sorted (gathered) every step; ids keep the
// caller's order visible.
#pragma once

#include "core/stage.hpp"
#include "core/attributes.hpp"
#include "core/scan.hpp"
#include "core/stage_clock.hpp"
#include "stages/akinci_forces.hpp"
#include "stages/boundary.hpp"
#include "stages/neighbor_search.hpp"

#include <algorithm>
#include <array>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace soak {

struct DfsphParams {
  float rest_density = 1000.0f;
  float gravity[3] = {0.0f, 0.0f, -9.81f};
  float dt = 1e-3f;          // fixed step, or the largest one with a CFL factor
  float cfl = 0.0f;          // > 0: dt = min(dt, cfl * 2r / max speed) each step (SPlisHSPlasH: 0.4 * 0.5)
  float density_tolerance = 1e-4f;     // average density error / rho0 (0.01 %)
  // The compression a step starts with is removed over max(dt, this), in s
  // (0: within the step, as Bender & Koschier 2017).  Without it a position
  // error e becomes a velocity e / dt, unbounded as dt -> 0.
  float density_relaxation_time = 1e-3f;
  float divergence_tolerance = 1e-3f;  // average dt Drho/Dt / rho0 (0.1 %)
  // > 0: the divergence solve's tolerance as a rate instead, average Drho/Dt / rho0 in 1/s (a
  // step's tolerance divergence_rate * dt): a tolerance per step is a looser rate at every
  // halving of dt, and the dam-break front did not converge with it (docs/architecture.md)
  float divergence_rate = 0.0f;
  uint32_t min_iterations = 2, max_iterations = 100;  // min: of the density solve; the divergence solve needs 1
  bool divergence_solve = true;
  // XSPH smoothing c per reference step: each step blends min(1, c dt / xsph_reference_dt)
  // of the neighbours' velocity in, a rate, so dt -> 0 converges (0: off).
  float xsph = 0.0f;
  float xsph_reference_dt = 1e-3f;
  // Kinematic viscosity nu, m^2/s (Morris et al. 1997 Laplacian, explicit:
  // dt <= 0.125 h^2 / nu, which the step size keeps); 0: off.
  float viscosity = 0.0f;
  // Warm start: each solve begins with last step's kappa sum times a scale,
  // for particles compressed at the start of the solve only (as SPlisHSPlasH,
  // whose scale is 0.5): the density solve's warm_start_scale, the divergence
  // solve's 0.5 (its warm start makes no difference to a settled tank).
  bool warm_start = true;
  float warm_start_scale = 0.5f;
  // The density solve: 0, DFSPH's Jacobi iteration, where each iteration only
  // adds pressure (kappa increments >= 0, Bender & Koschier 2017); (0, 1], a
  // projected Jacobi iteration on the step's kappa sum relaxed by this,
  // kappa_sum <- max(kappa_sum + omega e alpha / dt^2, 0) with the signed error
  // e, as SPlisHSPlasH's TimeStepDFSPH (omega 0.5): a particle's pressure may
  // fall too, so one the warm start pushed too hard is taken back.  With
  // positive increments only, a settled tank's lowest rows buzz against its
  // walls at ~75 Hz (84 % of the shipped tank's kinetic power above 30 Hz, 9 %
  // with 0.5 and a warm start of 0.8; docs/architecture.md).
  float projected_jacobi = 0.0f;
  // The divergence solve leaves alone particles with fewer neighbours
  // (fluid and boundary, i excluded): free-surface particles.
  uint32_t divergence_min_neighbours = 20;
  // Failure detection, each SOAK_ERROR_NUMERICAL: a non-finite state; a speed
  // above max_speed (0: 10 sqrt(2 |g| L), L the largest domain extent); a
  // particle about to leave the domain (with the domain closed by walls, it
  // tunnelled through one); this many consecutive density solves at the cap.
  float max_speed = 0.0f;
  uint32_t max_unconverged_steps = 10;
  // A density beyond this multiple of rho0 (at the start of a step) is a
  // failure: no incompressible flow gets there.
  float max_density_ratio = 2.0f;
  // The box the walls close, if any: leaving it is tunnelling through a wall
  // (without it, only leaving the search domain is caught).
  bool has_container = false;
  float container_min[3] = {0, 0, 0}, container_max[3] = {0, 0, 0};
  // Solid obstacles: a particle about to enter one tunnelled through its
  // boundary particles.  Two float4 each: (a.xyz, kind), (b.xyz, 0) with
  // kind 1 a box [a, b], kind 2 a sphere of centre a and radius b.x.
  std::vector<cl_float4> obstacles;
  // Open domain: a particle whose position leaves the search domain is
  // removed by the caller (outflow, see Lifecycle) instead of failing.
  bool outflow = false;
  // Keep m_j gradW_ij per fluid pair from the density pass for the solver
  // iterations (16 B per pair, ~480 B per particle at 30 neighbours) instead
  // of evaluating the kernel gradient in every iteration.
  bool cache_gradients = true;
  // Surface tension, adhesion and boundary friction (stages/akinci_forces).
  AkinciForceParams forces;
};

struct DfsphStepStats {
  uint64_t step = 0;       // 1-based index of this step
  double dt = 0;           // the step size used
  double max_speed = 0;    // after the step
  double cfl_number = 0;
  double max_density_ratio = 0;  // max rho / rho0 at the start of the step   // max speed * dt / particle diameter (SPlisHSPlasH keeps it <= 0.2)
  uint32_t unconverged_streak = 0;  // consecutive steps whose density solve hit the cap
  uint32_t density_iterations = 0, divergence_iterations = 0;
  uint32_t leaving_domain = 0;  // particles whose position left the domain this step (outflow)
  double density_error = 0, divergence_error = 0;  // average, / rho0, at exit
  bool density_converged = true, divergence_converged = true;
};

class Dfsph : public Stage {
 public:
  const char* name() const override { return "fluid"; }
  // `boundary` may be null (no walls).  Its set must belong to `ns`.
  Dfsph(Context& ctx, NeighborSearch& ns, const Boundary* boundary, const DfsphParams& params);

  // Caller's order; velocities and masses may be empty (zero / uniform mass).
  // Buffers hold max(capacity, count) particles; ids are 0..count-1.
  void set_particles(const std::vector<Point>& x, const std::vector<Point>& v, const std::vector<float>& m,
                     size_t capacity = 0);
  // Throws SOAK_ERROR_NUMERICAL, naming the step and the setting, when the
  // step produced a non-finite or runaway state or the density solve kept
  // failing; positions are then not advanced (the caller's last frame stays
  // the last good one), but velocities hold the failed step: the run is over.
  DfsphStepStats step();
  // step() = begin(), pressure(), advect(): a coupled cloth acts between them
  // (friction after begin, its own step before advect).
  DfsphStepStats begin();             // sort, lists, density, divergence solve, non-pressure forces
  void pressure(DfsphStepStats& st);  // density solve and the health checks (throws on failure)
  void advect();                      // x += dt v

  // A moving boundary: a cloth's porous particles, set `set` of the search,
  // with their velocities and psi in that set's sorted order (ClothPorous).
  // They enter the densities and alpha, and the divergence with their
  // velocity: Drho/Dt gains sum_k psi_k (v_i - v_k) . gradW_ik.
  // `after_lists` runs once the step's lists are built, before the densities
  // (the coupling computes psi there, only where fluid is near).
  void set_porous(size_t set, const Buffer<cl_float4>* v_sorted, const Buffer<cl_float>* psi_sorted,
                  std::function<void()> after_lists = {});
  // A strong coupling (stages/coupling): the porous particles' mobility
  // (sorted order, 1/kg; set it before begin(): alpha takes it), a hook
  // called after every pressure correction of both solves (mode 0 divergence,
  // 1 density) that may move them, and refresh_porous_rate() for it to call
  // once it has: the solve then sees their new velocities.
  void set_porous_mobility(const Buffer<cl_float>* inv_mass_sorted);
  void set_iteration_hook(std::function<void(uint32_t mode)> hook);
  void refresh_porous_rate();
  float dt() const { return dt_; }    // the current step's size
  double last_speed() const { return last_max_speed_; }  // what the next CFL step sees
  Buffer<cl_float4>& scratch4() { return tmp4_; }  // capacity-sized, free between the stage's kernels
  float rest_density() const { return p_.rest_density; }
  float support() const { return ns_.grid().cell; }

  size_t count() const { return n_; }
  size_t capacity() const { return x_.size(); }
  // Per-particle state for the lifecycle stage (emission, removal), in the
  // current internal order, capacity-sized; set_count() after changing it.
  // Every attribute is in `attributes` (compaction, append); the ones other
  // stages' kernels read or write are named.
  struct State {
    Attributes& attributes;
    Buffer<cl_float4>&x, &v;
    Buffer<cl_float>&m, &kappa_sum_div, &kappa_sum_den, &rho;
    Buffer<cl_uint>& id;
    Buffer<cl_uint>& quanta;
  };
  State state() { return {attrs_, x_, v_, m_, kappa_sum_div_, kappa_sum_den_, rho_, id_, quanta_}; }
  // The liquid ledger's unit: a particle's mass is a whole number of quanta,
  // kRestQuanta of them at rest mass rho0 (2r)^3, and m = quanta * quantum()
  // (rounded to float for the kernels).  Every transfer of liquid moves whole
  // quanta, so the totals are exact integers (pipeline/ledger).
  static constexpr cl_uint kRestQuanta = 1u << 24;
  double quantum() const;           // kg
  uint64_t total_quanta();          // of the active particles (one device sum)
  std::vector<cl_uint> quanta_by_id() const;  // each particle's whole quanta, user order
  // Checkpoint section format of save_section()/load_section().
  static constexpr uint32_t kSectionVersion = 2;
  void set_count(size_t n);
  uint32_t next_id() const { return next_id_; }
  void set_next_id(uint32_t id) { next_id_ = id; }
  void set_clock(StageClock<kStageCount>* clock) { clock_ = clock; }
  // The next step's size: dt, or with a CFL factor the CFL-limited one.
  float step_size() const;
  // Particles about to enter (a jet) count in the next CFL step and the
  // runaway-speed limit.
  void raise_speed(double v) {
    last_max_speed_ = std::max(last_max_speed_, v);
    speed_limit_ = std::max(speed_limit_, 10.0 * v);
  }
  // Host scalars and device state [0, count) in internal order, for
  // checkpoints: a loaded solver continues bitwise as the saved one.
  AkinciForces* forces() { return forces_.get(); }  // null unless a coefficient is set
  uint32_t section_tag() const override { return bytes::tag("DFSP"); }
  uint32_t section_version() const override { return kSectionVersion; }
  void save_section(std::vector<uint8_t>& out) const override;
  void load_section(const uint8_t*& p, const uint8_t* end) override;
  // The start of a step, kept on the device (buffer copies, no readback) so
  // that a step refused by one of its checks (StepTooLarge) can be redone
  // from it with a smaller dt (Pipeline::step).
  void mark_start();
  void restore_start();
  // The next steps' dt is at most `cap` (a redo); 0: no cap.
  void cap_dt(float cap) { dt_cap_ = cap; }
  // A density solve that ends at the iteration cap is refused (StepTooLarge)
  // instead of accepted with a warning: the pipeline redoes it with a smaller dt.
  void refuse_capped(bool on) { refuse_capped_ = on; }
  size_t set() const { return set_; }
  // Ascending id (the caller's order while nothing was emitted or removed).
  std::vector<uint32_t> ids() const;
  std::vector<Point> positions() const;
  std::vector<Point> velocities() const;
  std::vector<float> densities() const;   // as computed at the start of the last step
  std::vector<float> pressures() const;   // p_i = rho_i (kappa sums of both solves, last step)
  std::vector<float> masses() const;
  double total_mass() const;              // whole quanta x quantum(), in double (the ledger's fluid in kg)

  // Device state, sorted order (for tests).
  const Buffer<cl_float>& rho() const { return rho_; }
  const Buffer<cl_float>& alpha() const { return alpha_; }

  // The pieces of step(), exposed so tests can compare each with a reference.
  void sort_and_list();
  void density_alpha();
  DfsphStepStats solve(uint32_t mode);  // 0 divergence, 1 density
  void nonpressure();                    // Akinci 2013 forces, XSPH, gravity: v += dt a
  std::string setting() const;           // "dt = ..., N particles" for messages

 private:
  template <class T>
  std::vector<T> by_id(const Buffer<T>& b) const;
  // The neighbour lists and boundary arguments every kernel takes; without
  // a boundary, empty lists over one-element dummies.
  struct Neighbours {
    const NeighborLists* ff;
    const Buffer<cl_float4>* xb;
    const Buffer<cl_float>* psi;
    const Buffer<cl_uint>* fb_off;
    const Buffer<cl_uint>* fb_idx;
    const Buffer<cl_float4>* xp;  // moving boundary (porous), as the static one
    const Buffer<cl_float4>* vp;
    const Buffer<cl_float>* psip;
    const Buffer<cl_uint>* fp_off;
    const Buffer<cl_uint>* fp_idx;
  };
  Neighbours neighbours() const;
  void correct(const Neighbours& nb, Buffer<cl_float>& kappa_sum);

  Context& ctx_;
  // Per-particle state, each registered once (core/attributes): the re-sort,
  // compaction, append, checkpoint and a step's start iterate the list.
  Attributes attrs_;
  Buffer<cl_float4>& x_;
  Buffer<cl_float4>& v_;
  Buffer<cl_float>& m_;
  Buffer<cl_float>& kappa_sum_div_;
  Buffer<cl_float>& kappa_sum_den_;
  Buffer<cl_float>& rho_;
  Buffer<cl_uint>& id_;
  Buffer<cl_uint>& quanta_;
  NeighborSearch& ns_;
  const Boundary* boundary_;
  DfsphParams p_;
  size_t set_, n_ = 0;
  Kernel density_alpha_, porous_rate_, residual_, correct_, accelerate_, advect_, warm_, xsph_, health_, viscosity_;
  std::unique_ptr<AkinciForces> forces_;  // built only when a coefficient is set
  StageClock<kStageCount>* clock_ = nullptr;
  void lap(ClockSlot s) {
    if (clock_) clock_->lap(s);
  }
  uint32_t next_id_ = 0;
  Buffer<cl_float4> obstacles_;
  Buffer<cl_float4> health_partial_;
  uint64_t steps_ = 0;
  uint32_t unconverged_streak_ = 0;
  double last_max_speed_ = 0;
  double speed_limit_ = 0;  // max_speed, raised to 10x the initial speeds
  float dt_ = 0;  // the current step
  float dt_cap_ = 0;
  bool refuse_capped_ = false;
  struct Start {
    size_t n = 0;
    uint64_t steps = 0;
    uint32_t unconverged_streak = 0, next_id = 0;
    double last_max_speed = 0, speed_limit = 0;
    float dt = 0;
    bool valid = false;
  } start_;
  Scan scan_;
  Buffer<cl_float4> tmp4_, gb_, pair_grad_;  // gb: sum_k psi_k gradW_ik, fixed within a step
  size_t porous_set_ = 0;
  const Buffer<cl_float4>* porous_v_ = nullptr;
  const Buffer<cl_float>* porous_psi_ = nullptr;
  std::function<void()> porous_after_lists_;
  const Buffer<cl_float>* porous_invm_ = nullptr;  // strong coupling: the porous particles' mobility
  std::function<void(uint32_t)> hook_;             // strong coupling: after each pressure correction

  Buffer<cl_float> gbv_;  // -sum_k psi_k v_k . gradW_ik over the moving boundary (0 without one)
  Buffer<cl_float> alpha_, kappa_, err_;
  Buffer<cl_float4> no_boundary_x_;
  Buffer<cl_float> no_boundary_psi_;
  Buffer<cl_uint> no_boundary_off_;
};

}  // namespace soak
