// The scene as the pipeline sees it: plain C++ copies of what the C API
// received (lib/api converts and validates the ABI structs; nothing here
// knows them).  Units SI.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace soak {

using Vec3f = std::array<float, 3>;

struct FluidSpec {
  bool divergence_solve = true, warm_start = true;
  float radius = 0.005f, rest_density = 1000.0f;
  float density_tolerance = 1e-4f, divergence_tolerance = 1e-3f;
  uint32_t min_iterations = 2, max_iterations = 100;
  float xsph = 0.1f, viscosity = 0, surface_tension = 0, adhesion = 0, boundary_viscosity = 0;
  float boundary_spacing = 0;  // 0: r
  uint32_t capacity = 0;       // 0: initial + emitters
  float max_speed = 0;
  uint32_t max_unconverged_steps = 10;
  float divergence_rate = 0;  // 1/s; 0: divergence_tolerance per step (DfsphParams)
  float projected_jacobi = 0;    // the density solve's relaxation (DfsphParams); 0: DFSPH's
  float warm_start_scale = 0.5f;
};

struct BlockSpec {
  Vec3f min{}, max{}, velocity{};
  std::string label;
};

enum class Shape { Box = 1, Sphere = 2, Plane = 3, Mesh = 4 };

struct BoundarySpec {
  Shape shape = Shape::Box;
  bool container = false;
  Vec3f min{}, max{}, center{}, origin{}, u{}, v{};
  float radius = 0;
  std::vector<Vec3f> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
  std::string label;
};

struct EmitterSpec {
  Vec3f position{}, direction{0, 0, 1};
  float radius = 0, speed = 0, start = 0, end = 0;
  std::string label;
};

// Nodes of a porous cloth held at a saturation (soak_reservoir_desc, stages/reservoir.hpp).
struct ReservoirSpec {
  Vec3f min{}, max{};  // the nodes of the rest mesh inside, inclusive
  float saturation = 1;
  std::string label;
};

// Liquid inside a cloth (soak_porous_desc, docs/porous.md).
struct PorousSpec {
  bool on = false;
  float thickness = 0.5e-3f, pore_fraction = 0.6f, k_d = 1.8e-5f, drift_speed = 1.8e-4f, initial_saturation = 0;
  // absorption (stages/absorption.hpp): rate per second, s_max, k_p, m_min / m0, side (0 literal, 1 inflow)
  float k_a = 10.0f, s_max = 1.18f, k_p = 16.8f, min_mass = 0.25f;
  uint32_t absorb_side = 0;
  uint32_t capacity_mode = 0;  // 0 physical, 1 the paper's (eq. 1; needs a fluid)
  // emission (soak_emission_desc, stages/emission.hpp): off unless set
  bool emission = false;
  float cone_angle = 80.0f, max_mass = 1.0f;
  uint32_t fresh_steps = 10;
  // Darcy's rate instead of eq. 7's (soak_darcy_desc): permeability K (m^2, 0: off), viscosity mu (Pa s)
  float permeability = 0.0f, viscosity = 1.0e-3f;
  // wet contact (soak_wet_contact_desc): off unless set
  bool wet_contact = false;
  float friction_wet = -1.0f, wet_half = 0.5f, adhesion = 0.0f, adhesion_reach = 0.0f;
  std::vector<ReservoirSpec> reservoirs;
};

// Pinned nodes moving at `velocity` over [start, end) (soak_pin_motion_desc).
struct PinMotionSpec {
  float start = 0, end = 0;
  Vec3f velocity{};
};

struct ClothSpec {
  uint32_t integrator = 0;  // 0 explicit, 1 XPBD, 2 implicit (soak_cloth_integrator)
  bool grid = true;
  Vec3f origin{}, u{}, v{};
  uint32_t nu = 0, nv = 0;
  std::vector<Vec3f> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;
  float areal_density = 0.2f, k_stretch = 1000, k_shear = 100, k_bend = 10, spring_damping = 0, air_damping = 0;
  uint32_t substeps = 10, xpbd_iterations = 20;
  float thickness = 0.005f, friction = 0.3f, self_distance = 0;
  uint32_t pin_preset = 0;  // soak_cloth_pins
  std::vector<uint32_t> pins;
  bool pin_box = false;
  uint32_t coupling = 2;  // soak_cloth_coupling: 0 weak, 1 strong (the cloth in the pressure solve), 2 auto
  Vec3f pin_box_min{}, pin_box_max{};
  std::vector<PinMotionSpec> pin_motion;  // windows; they add where they overlap
  PorousSpec porous;
  std::string label;
};

// The most particles, boundary samples and cloth nodes a solver holds when
// soak_scene_desc.max_particles is 0.
constexpr uint64_t kDefaultMaxParticles = 10000000;

struct SceneSpec {
  uint64_t max_particles = 0;  // 0: kDefaultMaxParticles
  Vec3f gravity{0, 0, -9.81f};
  Vec3f domain_min{}, domain_max{};  // equal: fitted
  float dt = 1e-3f, cfl = 0;
  float min_dt = 0;  // floor of the redo with a smaller dt (0: dt / 1024)
  bool has_fluid = false;
  FluidSpec fluid;
  std::vector<BlockSpec> blocks;
  std::vector<BoundarySpec> boundaries;
  std::vector<EmitterSpec> emitters;
  std::vector<ClothSpec> cloths;
  // Contact between separate cloths (soak_cloth_contact_desc): the distance
  // nodes of different cloths keep, m (0: off, they pass through each other).
  float cloth_contact = 0;
};

// Its fingerprint, for checkpoints: pipeline/checkpoint.hpp.

}  // namespace soak
