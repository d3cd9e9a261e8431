// Mass-spring cloth: a triangle mesh (generated grid or the caller's),
// stretch / shear / bend springs with rest lengths from the mesh, node mass
// from an areal density plus the liquid a node holds (method.md section 2:
// m_n = m_{n,s} + m_{n,f}, the one mass every cloth kernel uses), pinned
// nodes, and an explicit integrator: semi-implicit Euler with substeps (the
// class of method the seed paper uses).  Stable only below
// dt = 2 / omega_max (omega_max^2 <= max_i 2 sum_j k_ij / m_i, Gershgorin;
// method.md section 5); the step reports when it goes unstable.
#pragma once

#include "core/stage.hpp"
#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "core/scan.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth_implicit.hpp"
#include "stages/neighbor_search.hpp"

#include <memory>

#include <array>
#include <string>
#include <vector>

namespace soak {

struct ClothMesh {
  std::vector<Point> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
  // for generated grids: nodes per side (row-major, index = j * nu + i); 0 otherwise
  uint32_t nu = 0, nv = 0;
};

// A rectangle origin + a u + b v (a, b in [0, 1]) as nu x nv nodes, each
// quad split along the same diagonal.
ClothMesh make_grid_mesh(const float origin[3], const float u[3], const float v[3], uint32_t nu, uint32_t nv);

// Rejects meshes a cloth cannot use, naming the triangle: an index out of
// range, a repeated vertex, zero area, an edge shared by more than two
// triangles (non-manifold).  SOAK_ERROR_INVALID_ARGUMENT.
void check_cloth_mesh(const ClothMesh& mesh);

enum class SpringKind : uint32_t { Stretch = 0, Shear = 1, Bend = 2 };

struct Spring {
  uint32_t a, b;
  float rest;
  SpringKind kind;
};

// Grids (nu, nv > 0): stretch along rows and columns, shear on both quad
// diagonals, bend between nodes two apart along rows and columns (Provot
// 1995).  Other meshes: stretch on every edge, bend across every interior
// edge (the two opposite vertices), no shear.
std::vector<Spring> build_springs(const ClothMesh& mesh);

// Wet adhesion's reach beyond the thickness: the given reach, or the thickness when it is 0
// (the cloth's stages and the budget's pair estimate alike).
inline float adhesion_reach(float reach, float thickness) { return reach > 0.0f ? reach : thickness; }

enum class ClothIntegrator : uint32_t {
  Explicit = 0,  // semi-implicit Euler substeps: stable below 2/omega_max only
  Xpbd = 1,      // XPBD with Jacobi iterations: stable at any step (softer when under-iterated)
  Implicit = 2   // backward Euler, conjugate gradients (stages/cloth_implicit): stable at any step, damping global
};

struct ClothParams {
  ClothIntegrator integrator = ClothIntegrator::Explicit;
  uint32_t xpbd_iterations = 20;  // per substep: XPBD's Jacobi iterations, or Implicit's CG iterations
  float areal_density = 0.2f;  // kg/m^2
  float k_stretch = 1000.0f, k_shear = 100.0f, k_bend = 10.0f;  // N/m
  // N s/m: a dashpot in parallel with each spring (Kelvin-Voigt: the fabric's
  // internal loss), both integrators; a node of mass m on a spring k is
  // critically damped at 2 sqrt(k m).  Springs with k = 0 carry none.
  float spring_damping = 0.0f;
  float air_damping = 0.0f;     // 1/s, on every node's velocity
  float gravity[3] = {0.0f, 0.0f, -9.81f};
  uint32_t substeps = 10;       // per step
  // Static shapes the nodes collide with, two float4 each: (a.xyz, kind),
  // (b.xyz, 0); kind 1 box [a, b], 2 sphere (centre a, radius b.x), 3
  // half-space through a with outward unit normal b, 4 the inside of box
  // [a, b] (a container).  Nodes keep `thickness`
  // from them; `friction` is the Coulomb coefficient.
  std::vector<cl_float4> shapes;
  float thickness = 0.005f, friction = 0.3f;
  // Wet contact (set_capacity; docs/porous.md "Wet contact"): friction_wet
  // at saturation 1 (< 0: the dry one), reached along Chen et al. 2012's
  // logistic about wet_half; a capillary pull of adhesion (Pa) x s x the
  // node's area toward an analytic shape within adhesion_reach (m) beyond
  // the thickness.
  float friction_wet = -1.0f, wet_half = 0.5f, adhesion = 0.0f, adhesion_reach = 0.0f;
  // Static triangles (planes, meshes) the nodes keep `thickness` from, on
  // either side (a two-sided shell), with the same friction.
  std::vector<std::array<Point, 3>> triangles;
  // Self-collision (0: off): nodes that were more than 2d apart at rest keep
  // at least d apart (particle repulsion; d must be about 0.75 of the node
  // spacing or more, or a node slips between the nodes of another layer).
  // Pairs are found once per step within d + self_skin.
  float self_distance = 0.0f, self_skin = 0.0f;  // skin 0: d / 2
  // A step fails (SOAK_ERROR_NUMERICAL) past these: non-finite state, a
  // spring strained beyond max_strain, a node faster than max_speed.
  float max_strain = 10.0f, max_speed = 100.0f;
  // Moving pins: over [start, end) s every pinned node moves at v, m/s; windows add where they
  // overlap (set_time gives the step's start).
  struct PinWindow {
    double start = 0, end = 0;
    float v[3] = {0, 0, 0};
  };
  std::vector<PinWindow> pin_motion;
};

struct ClothStepStats {
  double max_speed = 0, max_strain = 0;
  double residual = 0;  // Implicit: the substeps' largest relative CG residual (0 otherwise)
};

class Cloth : public Stage {
 public:
  const char* name() const override { return "cloth"; }
  // pinned: node indices held in place.  Springs: build_springs(mesh) unless
  // given (a mesh without triangles, a chain, needs them and node_mass).
  // Masses: each triangle's area times the areal density, a third to each
  // corner, unless `node_mass` is given.
  Cloth(Context& ctx, const ClothMesh& mesh, const ClothParams& p, const std::vector<uint32_t>& pinned,
        const std::vector<float>& node_mass = {}, const std::vector<Spring>& springs = {});

  // dt split into `substeps` explicit substeps.
  ClothStepStats step(float dt);
  // The time the next step (and its trials) starts at, s: where the pins are in their motion.
  void set_time(double t) { time_ = t; }
  // The pins' velocity over a step of dt from set_time's t: each window's velocity times the part
  // of the step inside it over dt, so the pins move velocity x (end - start) whatever the steps.
  cl_float4 pin_velocity(float dt) const;
  // Where moving pins are at time t, from where they were built (t = 0): sum of v x the part of
  // [0, t] in each window, in double (a float sum of substeps' moves drifts: 2e-5 m in 4 cm).
  cl_float4 pin_offset(double t) const;
  // sum over the windows of v x the part of [t0, t1] inside each (m), in double
  std::array<double, 3> pin_displacement(double t0, double t1) const;
  // wet adhesion's reach: adhesion_reach, or the thickness when it is 0
  float adhesion_reach() const { return soak::adhesion_reach(p_.adhesion_reach, p_.thickness); }
  // The largest stable substep now: 2 / omega_max with the Gershgorin bound.
  double stable_substep() const;

  size_t nodes() const { return n_; }
  // Per-node external force (N), held for the next step(): what the fluid
  // exerts on the cloth (stages/coupling writes it; zero otherwise).
  Buffer<cl_float4>& external_force() { return f_ext_; }
  // The velocities a step of dt under node forces f would end with, the
  // cloth's state left as it was (no checks, no readback): the cloth's full
  // answer, springs included, within a strong coupling's pressure solve.
  void trial_velocity(float dt, const Buffer<cl_float4>& f, Buffer<cl_float4>& v_out);
  std::vector<Point> external_forces() const;  // a readback
  // The force the pins exert on the cloth in the last substep, N, summed in
  // double (readbacks): minus everything else on the pinned nodes, that is
  // their springs, the fluid and gravity.  XPBD: a spring's force is its
  // multiplier's lambda grad C / h^2 (Macklin et al. 2016 sec. 4) summed
  // over the iterations with their directions, what moved its free end, so
  // it is exact however few the iterations;
  // explicit: k (|x_ab| - L) plus the dashpot, from the state after the
  // step.  Settled, it is the weight the cloth carries.  XPBD before its
  // first step, or after a restore, a set_state or a checkpoint load (no
  // committed step's multipliers): NaN.
  std::array<double, 3> pin_force() const;
  // Device state, node order (the coupling reads it).
  const Buffer<cl_float4>& x() const { return x_; }
  const Buffer<cl_float4>& v() const { return v_; }
  const std::vector<cl_uint>& pinned() const { return pinned_host_; }  // 1 where pinned
  const ClothParams& params() const { return p_; }
  const std::vector<Spring>& springs() const { return springs_; }
  std::vector<Point> positions() const;
  std::vector<Point> velocities() const;
  std::vector<float> masses() const;  // solid + liquid, hanging drops included (a readback)
  // Liquid held by each node, in whole quanta of the liquid ledger (on the
  // device: porous stages move quanta there); m_liquid = quanta * quantum()
  // and every kernel's node mass is m_solid + m_liquid.  After changing the
  // quanta on the device, liquid_changed() recomputes the masses (and XPBD's
  // inverse masses) in a kernel, with no readback.
  Buffer<cl_uint>& liquid_quanta() { return liquid_quanta_; }
  const Buffer<cl_uint>& liquid_quanta() const { return liquid_quanta_; }
  void liquid_changed();
  // Emission's hanging drops, kg per node by the barycentric weights of the porous
  // particles they hang from: part of every kernel's node mass (their weight is on
  // the cloth, and a drop that falls takes its momentum from these nodes), not of
  // the node's liquid (liquid_mass, saturation).  Allocated on the first call.
  Buffer<cl_float>& hang_buffer();
  // For the porous stages' kernels: velocities (a stage that gives a node
  // mass also gives it momentum), the solid and liquid masses, pinned flags.
  Buffer<cl_float4>& velocity_buffer() { return v_; }
  Buffer<cl_float4>& position_buffer() { return x_; }  // contact between cloths moves them apart
  // Wet contact's per-node capacities (0 on a dry cloth) and rest areas; wet(): set_capacity was
  // given with wet friction or adhesion set.
  const Buffer<cl_float>& capacity_buffer() const { return cap_; }
  const Buffer<cl_float>& area_buffer() const { return area_; }
  bool wet() const { return wet_; }
  const Buffer<cl_float>& solid_mass() const { return m_solid_; }
  const Buffer<cl_float>& liquid_mass_buffer() const { return m_liquid_; }
  const Buffer<cl_uint>& pinned_buffer() const { return pinned_; }
  // The fluid's quantum (Dfsph::quantum), set before any liquid is held;
  // a cloth without fluid keeps kDefaultQuantum.
  static constexpr double kDefaultQuantum = 1.0 / (1u << 30);  // kg
  void set_quantum(double q);
  double quantum() const { return quantum_; }
  uint64_t total_liquid_quanta();  // one device sum
  // Host masses converted to whole quanta (rounded): tests, initial saturation.
  void set_liquid_mass(const std::vector<float>& m);
  // A porous cloth's node capacities (kg at s = 1), for wet contact (a dry cloth has none).
  void set_capacity(const std::vector<float>& capacity);
  std::vector<float> liquid_mass() const;  // the nodes' own quanta in kg, no drops (a readback)
  void set_state(const std::vector<Point>& x, const std::vector<Point>& v);
  // The start of a step, kept on the device, for a redo with a smaller dt
  // (as Dfsph::mark_start).
  void mark_start();
  void restore_start();
  // Checkpoint section (CLTH): positions, velocities and liquid quanta;
  // loading checks every value before it sets the state.
  static constexpr uint32_t kSectionVersion = 2;
  uint32_t section_tag() const override { return bytes::tag("CLTH"); }
  uint32_t section_version() const override { return kSectionVersion; }
  void save_section(std::vector<uint8_t>& out) const override;
  void load_section(const uint8_t*& p, const uint8_t* end) override;

 private:
  Context& ctx_;
  ClothParams p_;
  size_t n_;
  std::vector<Spring> springs_;
  std::vector<float> solid_;
  double quantum_ = kDefaultQuantum;
  Buffer<cl_uint> liquid_quanta_, start_quanta_;
  Buffer<cl_float> hang_;  // hang_buffer(); size 1 without emission
  Buffer<cl_float> cap_, area_;  // wet contact: capacities (set_capacity) and rest areas per node
  bool wet_ = false;
  Kernel liquid_mass_;
  std::vector<uint32_t> adj_off_host_;
  std::vector<float> adj_k_host_;
  Kernel substep_, health_;
  Kernel pin_velocity_;  // with moving pins only
  Buffer<cl_float4> pin_x0_;  // with moving pins only: where the nodes were built
  double time_ = 0;
  Buffer<cl_float4> trial_x_, trial_v_;
  // the substeps of a step under node forces f, no checks (`trial`: a strong coupling's trial step)
  void integrate(float dt, const Buffer<cl_float4>& f, bool trial = false);
  // Implicit: a warm-started trial step's share of the CG iterations (the first trial of a step and the
  // committed step take all of them)
  static constexpr uint32_t kImplicitTrialFraction = 4;
  bool implicit_warm_ = false;  // Implicit: the last solve was from the current x, v (a trial's)
  void build_self_lists();            // self-collision pairs, once a step
  bool self_lists_ = false;
  ClothStepStats health(float dt);    // the step's checks (one readback)
  Kernel predict_, xpbd_springs_, xpbd_gather_, xpbd_velocity_;  // XPBD only
  Kernel xpbd_dashpots_;                                         // XPBD with dashpots only
  Buffer<cl_float4> km1_x_, km1_moved_;                          // XPBD only (Chebyshev)
  Buffer<cl_float> km1_lambda_;
  Buffer<cl_float> jsum_, jsum_km1_;                             // XPBD with dashpots only
  Buffer<cl_float4> km1_v_;
  std::unique_ptr<ClothImplicit> implicit_;                      // Implicit only
  bool any_pinned_ = false;                                      // Implicit: no momentum shift with pins
  Kernel collide_;                                               // with shapes only
  Kernel collide_mesh_;                                          // with triangles only
  Buffer<cl_float4> tri_;
  Buffer<cl_uint> tri_cell_off_, tri_cell_idx_;
  cl_float4 tri_origin_{};
  float tri_cell_ = 0;
  cl_uint4 tri_dims_{};
  void build_triangle_grid();
  Kernel self_;                                                  // with self-collision only
  std::unique_ptr<NeighborSearch> self_ns_;
  size_t self_set_ = 0;
  Buffer<cl_float4> rest_x_;
  void self_collide();
  Buffer<cl_float4> shapes_;
  void collide();
  Buffer<cl_uint2> ends_;
  Buffer<cl_float> spring_rest_, compliance_, beta_, inv_mass_, lambda_;
  Buffer<cl_float4> moved_sum_;  // XPBD: per spring, the last substep's corrections summed (pin_force)
  Buffer<cl_float4> corr_;
  Buffer<cl_float4> spring_ab0_;  // XPBD: x_a - x_b at the substep's start (its iterations move displacements)
  Buffer<cl_uint> adj_spring_;
  std::vector<cl_uint> pinned_host_;
  Scan scan_;
  // x2_, v2_: the explicit and implicit steps' scratch; XPBD keeps each substep's displacement in x2_
  Buffer<cl_float4> x_, v_, x2_, v2_, partial_, f_ext_;
  Buffer<cl_float> m_solid_, m_liquid_, adj_rest_, adj_k_;
  Buffer<cl_uint> adj_off_, adj_node_, pinned_;
  uint64_t steps_ = 0, start_steps_ = 0;
  float last_h_ = 0;          // the last substep (pin_force)
  bool xpbd_forces_ = false;  // moved_sum_ is the committed last step's (not a trial's, nor before a restore)
  Buffer<cl_float4> start_x_, start_v_;
};

// A neighbour grid of cell h around points (a cloth's rest shape), grown by
// max(4h, half its extent) each way: nodes that leave it are clamped into its
// border cells, which stays exact (self-collision, contact between cloths).
Grid grid_around(const std::vector<Point>& points, float h);

// Pin presets of a grid: "corners" (4), "top_corners" (the 2 of the last
// row), "top_edge" (the last row), "all_edges"; any mesh: nodes inside a box.
std::vector<uint32_t> pin_preset(const ClothMesh& mesh, const std::string& name);
// The nodes of `mesh` inside [lo, hi] (inclusive; none is an empty list).
std::vector<uint32_t> nodes_in_box(const ClothMesh& mesh, const float lo[3], const float hi[3]);
std::vector<uint32_t> pin_box(const ClothMesh& mesh, const float lo[3], const float hi[3]);

}  // namespace soak
