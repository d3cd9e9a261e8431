#include "pipeline/translate.hpp"

#include "core/error.hpp"
#include "pipeline/budget.hpp"
#include "pipeline/seeding.hpp"

#include <cmath>

namespace soak {

float particle_mass(const FluidSpec& fs) {
  const float r = fs.radius;
  const float m0 = fs.rest_density * 8.0f * r * r * r;
  if (!(m0 > 0) || !std::isfinite(m0))
    fail(SOAK_ERROR_SCENE, "fluid.particle_radius: a particle's mass, fluid.rest_density (2r)^3 = " +
                               count_text(double(fs.rest_density) * 8.0 * r * r * r, "%.3g") +
                               " kg, is not a positive float: raise fluid.particle_radius or fluid.rest_density");
  return m0;
}

AkinciForceParams akinci_params(const FluidSpec& fs) {
  AkinciForceParams f;
  f.rest_density = fs.rest_density;
  f.surface_tension = fs.surface_tension;
  f.adhesion = fs.adhesion;
  f.boundary_viscosity = fs.boundary_viscosity;
  return f;
}

DfsphParams dfsph_params(const SceneSpec& scene, const BoundarySpec* container, bool outflow) {
  const FluidSpec& fs = scene.fluid;
  const float r = fs.radius;
  DfsphParams p;
  p.rest_density = fs.rest_density;
  for (int a = 0; a < 3; ++a) p.gravity[a] = scene.gravity[a];
  p.dt = scene.dt;
  p.cfl = scene.cfl;
  p.density_tolerance = fs.density_tolerance;
  p.divergence_tolerance = fs.divergence_tolerance;
  p.divergence_rate = fs.divergence_rate;
  p.projected_jacobi = fs.projected_jacobi;
  p.warm_start_scale = fs.warm_start_scale;
  p.min_iterations = fs.min_iterations;
  p.max_iterations = fs.max_iterations;
  p.divergence_solve = fs.divergence_solve;
  p.warm_start = fs.warm_start;
  p.xsph = fs.xsph;
  p.viscosity = fs.viscosity;
  p.max_speed = fs.max_speed;
  p.max_unconverged_steps = fs.max_unconverged_steps;
  if (container) {
    p.has_container = true;
    for (int a = 0; a < 3; ++a)
      p.container_min[a] = container->min[a] - kWallOffset * r, p.container_max[a] = container->max[a] + kWallOffset * r;
  }
  for (const BoundarySpec& b : scene.boundaries) {  // what a particle must not enter
    if (b.shape == Shape::Box && !b.container) {
      p.obstacles.push_back(cl_float4{{b.min[0], b.min[1], b.min[2], 1.0f}});
      p.obstacles.push_back(cl_float4{{b.max[0], b.max[1], b.max[2], 0.0f}});
    } else if (b.shape == Shape::Sphere) {
      p.obstacles.push_back(cl_float4{{b.center[0], b.center[1], b.center[2], 2.0f}});
      p.obstacles.push_back(cl_float4{{b.radius, 0.0f, 0.0f, 0.0f}});
    }
  }
  p.outflow = outflow;
  p.forces = akinci_params(fs);
  return p;
}

ClothParams cloth_params(const SceneSpec& scene, const ClothSpec& c) {
  ClothParams p;
  p.integrator = c.integrator == 2 ? ClothIntegrator::Implicit : c.integrator == 1 ? ClothIntegrator::Xpbd : ClothIntegrator::Explicit;
  p.xpbd_iterations = c.xpbd_iterations;
  p.areal_density = c.areal_density;
  p.k_stretch = c.k_stretch, p.k_shear = c.k_shear, p.k_bend = c.k_bend;
  p.spring_damping = c.spring_damping, p.air_damping = c.air_damping;
  for (int a = 0; a < 3; ++a) p.gravity[a] = scene.gravity[a];
  p.substeps = c.substeps;
  p.thickness = c.thickness, p.friction = c.friction;
  if (c.porous.on && c.porous.wet_contact)
    p.friction_wet = c.porous.friction_wet, p.wet_half = c.porous.wet_half, p.adhesion = c.porous.adhesion,
    p.adhesion_reach = c.porous.adhesion_reach;
  p.self_distance = c.self_distance;
  for (const PinMotionSpec& m : c.pin_motion) {
    ClothParams::PinWindow w;
    w.start = m.start, w.end = m.end;
    for (int a = 0; a < 3; ++a) w.v[a] = m.velocity[a];
    p.pin_motion.push_back(w);
  }
  // the scene's analytic shapes, as the cloth's collision shapes
  for (const BoundarySpec& b : scene.boundaries) {
    if (b.shape == Shape::Box) {
      p.shapes.push_back(cl_float4{{b.min[0], b.min[1], b.min[2], b.container ? 4.0f : 1.0f}});
      p.shapes.push_back(cl_float4{{b.max[0], b.max[1], b.max[2], 0.0f}});
    } else if (b.shape == Shape::Sphere) {
      p.shapes.push_back(cl_float4{{b.center[0], b.center[1], b.center[2], 2.0f}});
      p.shapes.push_back(cl_float4{{b.radius, 0.0f, 0.0f, 0.0f}});
    } else if (b.shape == Shape::Plane) {  // the rectangle origin + a u + b v as two triangles
      Point o, ou, ouv, ov;
      for (int a = 0; a < 3; ++a)
        o[a] = b.origin[a], ou[a] = b.origin[a] + b.u[a], ouv[a] = ou[a] + b.v[a], ov[a] = b.origin[a] + b.v[a];
      p.triangles.push_back({o, ou, ouv});
      p.triangles.push_back({o, ouv, ov});
    } else if (b.shape == Shape::Mesh) {
      for (const auto& t : b.triangles) p.triangles.push_back({b.vertices[t[0]], b.vertices[t[1]], b.vertices[t[2]]});
    }
  }
  return p;
}

std::vector<uint32_t> cloth_pins(const ClothSpec& c, const ClothMesh& mesh) {
  std::vector<uint32_t> pins = c.pins;
  static const char* presets[] = {"", "corners", "top_corners", "top_edge", "all_edges"};
  if (c.pin_preset) {
    std::vector<uint32_t> p = named(c.label, [&] { return pin_preset(mesh, presets[c.pin_preset]); });
    pins.insert(pins.end(), p.begin(), p.end());
  }
  if (c.pin_box) {
    std::vector<uint32_t> p = named(c.label, [&] { return pin_box(mesh, c.pin_box_min.data(), c.pin_box_max.data()); });
    pins.insert(pins.end(), p.begin(), p.end());
  }
  return pins;
}

CouplingParams coupling_params(const FluidSpec& fs, const ClothSpec& c) {
  CouplingParams cp;
  cp.friction = fs.boundary_viscosity;
  cp.layer_ratio = layer_ratio(c.areal_density, fs.rest_density, fs.radius);
  // auto: strong where the weak exchange is not stable (kStableLayerRatio)
  cp.strong = c.coupling == 1 || (c.coupling == 2 && !(cp.layer_ratio >= kStableLayerRatio));
  return cp;
}

double porous_kg_per_area(const PorousSpec& p, float rho0) {
  return double(rho0) * p.pore_fraction * p.thickness;
}

DiffusionParams diffusion_params(const SceneSpec& scene, const PorousSpec& p) {
  DiffusionParams d;
  d.k_d = p.k_d;
  d.drift_speed = p.drift_speed;
  d.max_saturation = 2.0f * p.s_max - 1.0f;  // s*_max, as the absorption's (stages/absorption.hpp)
  for (int a = 0; a < 3; ++a) d.gravity[a] = scene.gravity[a];
  return d;
}

}  // namespace soak

namespace soak {

AbsorptionParams absorption_params(const SceneSpec& scene, const PorousSpec& p) {
  AbsorptionParams a;
  a.k_a = p.k_a;
  a.s_max = p.s_max;
  a.k_p = p.k_p;
  a.min_mass = p.min_mass;
  a.side = AbsorbSide(p.absorb_side);
  a.permeability = p.permeability, a.viscosity = p.viscosity, a.layer = p.thickness;
  for (int k = 0; k < 3; ++k) a.gravity[k] = scene.gravity[k];
  return a;
}

EmissionParams emission_params(const SceneSpec& scene, const PorousSpec& p) {
  EmissionParams e;
  e.cone_angle = p.cone_angle;
  e.min_mass = p.min_mass;
  e.max_mass = p.max_mass;
  e.fresh_steps = p.fresh_steps;
  e.k_p = p.k_p;
  for (int k = 0; k < 3; ++k) e.gravity[k] = scene.gravity[k];
  return e;
}

}  // namespace soak

namespace soak {

std::vector<float> porous_capacity(const SceneSpec& scene, const ClothSpec& c, const ClothMesh& mesh) {
  const float rho0 = scene.has_fluid ? scene.fluid.rest_density : 1000.0f;
  if (c.porous.capacity_mode == 0) return physical_capacity(mesh, porous_kg_per_area(c.porous, rho0));
  if (!scene.has_fluid)
    fail(SOAK_ERROR_SCENE, c.label + ".porous.capacity: \"paper\" needs a fluid (the porous particles' volumes "
                                     "follow its particle radius); use \"physical\" for a cloth alone");
  const float r = scene.fluid.radius;
  return paper_capacity(mesh, sample_porous(mesh, kPorousSpacing * r), 4.0 * r,
                        double(rho0) * c.porous.pore_fraction);
}

}  // namespace soak
