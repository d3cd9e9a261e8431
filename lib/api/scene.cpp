// C entry points of scenes: every ABI struct is checked field by field and
// copied into the pipeline's SceneSpec (lib/pipeline/scene.hpp).
#include "api/guard.hpp"
#include "api/handles.hpp"

#include <cmath>
#include <cstdio>

using namespace soak;
using namespace soak::api;

namespace {

[[noreturn]] void bad(const std::string& where, const std::string& what) {
  fail(SOAK_ERROR_INVALID_ARGUMENT, where + ": " + what);
}
bool finite3(const float* v) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }
Vec3f vec(const float* v) { return {v[0], v[1], v[2]}; }
double norm(const float* v) { return std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]); }
void need_finite3(const std::string& where, const char* field, const float* v) {
  if (!finite3(v)) bad(where, std::string(field) + " must be finite");
}
void need_positive(const std::string& where, const char* field, float x) {
  if (!(x > 0.0f) || !std::isfinite(x)) bad(where, std::string(field) + " must be > 0 (got " + std::to_string(x) + ")");
}
void need_nonnegative(const std::string& where, const char* field, float x) {
  if (!(x >= 0.0f) || !std::isfinite(x)) bad(where, std::string(field) + " must be >= 0 (got " + std::to_string(x) + ")");
}
// Cloth `cloth` of the scene (in the order added), or a named refusal.
ClothSpec& cloth_of(soak_scene* scene, uint32_t cloth) {
  if (cloth >= scene->spec.cloths.size())
    bad("cloth " + std::to_string(cloth),
        "no such cloth (the scene has " + std::to_string(scene->spec.cloths.size()) + "; add it first)");
  return scene->spec.cloths[cloth];
}
void need_box(const std::string& where, const float* lo, const float* hi) {
  need_finite3(where, "min", lo);
  need_finite3(where, "max", hi);
  for (int a = 0; a < 3; ++a)
    if (!(lo[a] < hi[a])) bad(where, "min must be below max on every axis (axis " + std::to_string(a) + ")");
}
std::string label_or(const char* label, const std::string& fallback) {
  return label && *label ? std::string(label) : fallback;
}
void need_fluid(soak_scene* s, const std::string& where) {
  if (!s->spec.has_fluid) fail(SOAK_ERROR_INVALID_ARGUMENT, where + ": the scene has no fluid yet (soak_scene_set_fluid)");
}

}  // namespace

soak_scene::~soak_scene() {
  if (ctx) --ctx->live_scenes;
}

extern "C" {

soak_status soak_scene_create(soak_context* ctx, const soak_scene_desc* desc, soak_scene** out) {
  return guard(ctx, "soak_scene_create", [&] {
    if (!out) fail(SOAK_ERROR_INVALID_ARGUMENT, "out is NULL");
    *out = nullptr;
    soak_scene_desc d = copy_in(desc, soak_scene_desc_init, "desc");
    const std::string w = "scene";
    need_finite3(w, "gravity", d.gravity);
    need_finite3(w, "domain_min", d.domain_min);
    need_finite3(w, "domain_max", d.domain_max);
    bool fitted = true;
    for (int a = 0; a < 3; ++a) fitted = fitted && d.domain_min[a] == d.domain_max[a];
    if (!fitted) need_box("scene domain", d.domain_min, d.domain_max);
    need_positive(w, "time_step", d.time_step);
    need_nonnegative(w, "cfl", d.cfl);
    if (d.cfl > 1.0f) bad(w, "cfl must be at most 1 (DFSPH needs a step that moves a particle less than its diameter)");
    need_nonnegative(w, "min_time_step", d.min_time_step);
    if (d.min_time_step > d.time_step) bad(w, "min_time_step must be at most time_step");
    auto s = std::make_unique<soak_scene>();
    s->spec.gravity = vec(d.gravity);
    s->spec.domain_min = vec(d.domain_min);
    s->spec.domain_max = vec(d.domain_max);
    s->spec.dt = d.time_step;
    s->spec.cfl = d.cfl;
    s->spec.min_dt = d.min_time_step;
    s->spec.max_particles = d.max_particles;
    *out = s.release();
    ++ctx->live_scenes;
    (*out)->ctx = ctx;
    return soak_status(SOAK_OK);
  });
}

void soak_scene_destroy(soak_scene* scene) { delete scene; }

soak_status soak_scene_set_fluid(soak_scene* scene, const soak_fluid_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_fluid", [&] {
    soak_fluid_desc d = copy_in(desc, soak_fluid_desc_init, "desc");
    const std::string w = "fluid";
    if (scene->spec.has_fluid) bad(w, "the scene has a fluid already");
    if (d.flags & ~uint32_t(SOAK_FLUID_NO_DIVERGENCE_SOLVE | SOAK_FLUID_NO_WARM_START))
      bad(w, "unknown flags " + std::to_string(d.flags));
    need_positive(w, "particle_radius", d.particle_radius);
    need_positive(w, "rest_density", d.rest_density);
    need_positive(w, "density_tolerance", d.density_tolerance);
    need_positive(w, "divergence_tolerance", d.divergence_tolerance);
    if (d.max_iterations < 1 || d.min_iterations > d.max_iterations)
      bad(w, "need 1 <= max_iterations and min_iterations <= max_iterations");
    need_nonnegative(w, "xsph", d.xsph);
    if (d.xsph > 1.0f) bad(w, "xsph must be at most 1 (it blends a particle's velocity with its neighbours')");
    need_nonnegative(w, "viscosity", d.viscosity);
    need_nonnegative(w, "divergence_rate", d.divergence_rate);
    if (!(d.projected_jacobi >= 0.0f && d.projected_jacobi <= 1.0f))
      bad(w, "projected_jacobi must be in [0, 1] (0: off; SPlisHSPlasH's relaxation is 0.5)");
    if (!(d.warm_start_scale >= 0.0f && d.warm_start_scale <= 1.0f)) bad(w, "warm_start_scale must be in [0, 1]");
    need_nonnegative(w, "surface_tension", d.surface_tension);
    need_nonnegative(w, "adhesion", d.adhesion);
    need_nonnegative(w, "boundary_viscosity", d.boundary_viscosity);
    need_nonnegative(w, "boundary_spacing", d.boundary_spacing);
    if (d.boundary_spacing > 2.0f * d.particle_radius)
      bad(w, "boundary_spacing must be at most 2 particle radii, or fluid leaks between the samples");
    need_nonnegative(w, "max_speed", d.max_speed);
    if (d.max_unconverged_steps < 1) bad(w, "max_unconverged_steps must be >= 1");
    FluidSpec& f = scene->spec.fluid;
    f.divergence_solve = !(d.flags & SOAK_FLUID_NO_DIVERGENCE_SOLVE);
    f.warm_start = !(d.flags & SOAK_FLUID_NO_WARM_START);
    f.radius = d.particle_radius;
    f.rest_density = d.rest_density;
    f.density_tolerance = d.density_tolerance;
    f.divergence_tolerance = d.divergence_tolerance;
    f.divergence_rate = d.divergence_rate;
    f.projected_jacobi = d.projected_jacobi;
    f.warm_start_scale = d.warm_start_scale;
    f.min_iterations = d.min_iterations;
    f.max_iterations = d.max_iterations;
    f.xsph = d.xsph;
    f.viscosity = d.viscosity;
    f.surface_tension = d.surface_tension;
    f.adhesion = d.adhesion;
    f.boundary_viscosity = d.boundary_viscosity;
    f.boundary_spacing = d.boundary_spacing;
    f.capacity = d.capacity;
    f.max_speed = d.max_speed;
    f.max_unconverged_steps = d.max_unconverged_steps;
    scene->spec.has_fluid = true;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_fluid_block(soak_scene* scene, const soak_fluid_block_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_fluid_block", [&] {
    soak_fluid_block_desc d = copy_in(desc, soak_fluid_block_desc_init, "desc");
    const std::string w = label_or(d.label, "fluid block " + std::to_string(scene->spec.blocks.size()));
    need_fluid(scene, w);
    need_box(w, d.min, d.max);
    need_finite3(w, "velocity", d.velocity);
    const float dx = 2.0f * scene->spec.fluid.radius;
    for (int a = 0; a < 3; ++a)
      if (d.max[a] - d.min[a] < dx)
        bad(w, "thinner than one particle (2r = " + std::to_string(dx) + " m) on axis " + std::to_string(a));
    // overlapping blocks would put particles on top of each other: a density
    // many times rho0, and neighbour lists that grow with the square of it
    for (const BlockSpec& o : scene->spec.blocks) {
      bool overlap = true;
      for (int a = 0; a < 3; ++a) overlap = overlap && d.min[a] < o.max[a] && o.min[a] < d.max[a];
      if (overlap) bad(w, "overlaps " + o.label + ": two blocks would put particles on top of each other");
    }
    scene->spec.blocks.push_back({vec(d.min), vec(d.max), vec(d.velocity), w});
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_boundary(soak_scene* scene, const soak_boundary_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_boundary", [&] {
    soak_boundary_desc d = copy_in(desc, soak_boundary_desc_init, "desc");
    const std::string w = label_or(d.label, "boundary " + std::to_string(scene->spec.boundaries.size()));
    BoundarySpec b;
    b.label = w;
    if (d.flags & ~uint32_t(SOAK_BOUNDARY_CONTAINER)) bad(w, "unknown flags " + std::to_string(d.flags));
    b.container = (d.flags & SOAK_BOUNDARY_CONTAINER) != 0;
    if (b.container && d.shape != SOAK_SHAPE_BOX) bad(w, "only a box can be a container");
    switch (d.shape) {
      case SOAK_SHAPE_BOX:
        need_box(w, d.min, d.max);
        b.shape = Shape::Box;
        b.min = vec(d.min);
        b.max = vec(d.max);
        break;
      case SOAK_SHAPE_SPHERE:
        need_finite3(w, "center", d.center);
        need_positive(w, "radius", d.radius);
        b.shape = Shape::Sphere;
        b.center = vec(d.center);
        b.radius = d.radius;
        break;
      case SOAK_SHAPE_PLANE: {
        need_finite3(w, "origin", d.origin);
        need_finite3(w, "u", d.u);
        need_finite3(w, "v", d.v);
        const float c[3] = {d.u[1] * d.v[2] - d.u[2] * d.v[1], d.u[2] * d.v[0] - d.u[0] * d.v[2],
                            d.u[0] * d.v[1] - d.u[1] * d.v[0]};
        if (!(norm(c) > 1e-6 * norm(d.u) * norm(d.v)) || norm(d.u) == 0)
          bad(w, "u and v must be non-zero and not parallel");
        b.shape = Shape::Plane;
        b.origin = vec(d.origin);
        b.u = vec(d.u);
        b.v = vec(d.v);
        break;
      }
      case SOAK_SHAPE_MESH: {
        if (d.vertex_count < 3 || d.triangle_count < 1) bad(w, "a mesh needs at least 3 vertices and 1 triangle");
        if (!d.vertices || !d.indices) bad(w, "vertices or indices is NULL");
        b.shape = Shape::Mesh;
        b.vertices.resize(d.vertex_count);
        for (uint32_t i = 0; i < d.vertex_count; ++i) {
          if (!finite3(d.vertices + 3 * size_t(i))) bad(w, "vertex " + std::to_string(i) + " is not finite");
          b.vertices[i] = vec(d.vertices + 3 * size_t(i));
        }
        b.triangles.resize(d.triangle_count);
        for (uint32_t t = 0; t < d.triangle_count; ++t) {
          const uint32_t* ix = d.indices + 3 * size_t(t);
          for (int k = 0; k < 3; ++k)
            if (ix[k] >= d.vertex_count)
              bad(w, "triangle " + std::to_string(t) + " names vertex " + std::to_string(ix[k]) + " of " +
                         std::to_string(d.vertex_count));
          const Vec3f &p = b.vertices[ix[0]], &q = b.vertices[ix[1]], &r = b.vertices[ix[2]];
          const float e1[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]}, e2[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
          const float c[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
          if (!(norm(c) > 1e-12 * (norm(e1) * norm(e1) + norm(e2) * norm(e2))))
            bad(w, "triangle " + std::to_string(t) + " is degenerate (zero area)");
          b.triangles[t] = {ix[0], ix[1], ix[2]};
        }
        break;
      }
      default: bad(w, "unknown shape " + std::to_string(d.shape));
    }
    scene->spec.boundaries.push_back(std::move(b));
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_emitter(soak_scene* scene, const soak_emitter_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_emitter", [&] {
    soak_emitter_desc d = copy_in(desc, soak_emitter_desc_init, "desc");
    const std::string w = label_or(d.label, "emitter " + std::to_string(scene->spec.emitters.size()));
    need_fluid(scene, w);
    need_finite3(w, "position", d.position);
    need_finite3(w, "direction", d.direction);
    if (!(norm(d.direction) > 0)) bad(w, "direction must be non-zero");
    need_positive(w, "radius", d.radius);
    if (d.radius < scene->spec.fluid.radius)
      bad(w, "radius must be at least the particle radius (" + std::to_string(scene->spec.fluid.radius) + " m)");
    need_positive(w, "speed", d.speed);
    need_nonnegative(w, "start_time", d.start_time);
    if (!(d.end_time > d.start_time) || !std::isfinite(d.end_time)) bad(w, "end_time must be finite and after start_time");
    EmitterSpec e;
    const double n = norm(d.direction);
    e.position = vec(d.position);
    e.direction = {float(d.direction[0] / n), float(d.direction[1] / n), float(d.direction[2] / n)};
    e.radius = d.radius;
    e.speed = d.speed;
    e.start = d.start_time;
    e.end = d.end_time;
    e.label = w;
    scene->spec.emitters.push_back(e);
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_cloth(soak_scene* scene, const soak_cloth_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_cloth", [&] {
    soak_cloth_desc d = copy_in(desc, soak_cloth_desc_init, "desc");
    const std::string w = label_or(d.label, "cloth " + std::to_string(scene->spec.cloths.size()));
    ClothSpec c;
    c.label = w;
    if (d.integrator != SOAK_CLOTH_EXPLICIT && d.integrator != SOAK_CLOTH_XPBD && d.integrator != SOAK_CLOTH_IMPLICIT)
      bad(w, "unknown integrator " + std::to_string(d.integrator));
    c.integrator = d.integrator;
    if (d.coupling != SOAK_CLOTH_COUPLING_WEAK && d.coupling != SOAK_CLOTH_COUPLING_STRONG &&
        d.coupling != SOAK_CLOTH_COUPLING_AUTO)
      bad(w, "coupling must be SOAK_CLOTH_COUPLING_WEAK (0), _STRONG (1) or _AUTO (2) (got " +
                 std::to_string(d.coupling) + ")");
    c.coupling = d.coupling;
    if (d.mesh_vertices) {
      if (d.vertex_count < 3 || d.triangle_count < 1 || !d.mesh_indices)
        bad(w, "a mesh needs at least 3 vertices, 1 triangle and its indices");
      c.grid = false;
      for (uint32_t i = 0; i < d.vertex_count; ++i) {
        if (!finite3(d.mesh_vertices + 3 * size_t(i))) bad(w, "vertex " + std::to_string(i) + " is not finite");
        c.vertices.push_back(vec(d.mesh_vertices + 3 * size_t(i)));
      }
      for (uint32_t t = 0; t < d.triangle_count; ++t) {
        const uint32_t* ix = d.mesh_indices + 3 * size_t(t);
        c.triangles.push_back({ix[0], ix[1], ix[2]});
      }
      if (d.pin_preset != SOAK_CLOTH_PIN_NONE) bad(w, "pin presets need a generated grid; give pin indices or a box");
    } else {
      need_finite3(w, "origin", d.origin);
      need_finite3(w, "u", d.u);
      need_finite3(w, "v", d.v);
      if (!(norm(d.u) > 0) || !(norm(d.v) > 0)) bad(w, "u and v must be non-zero");
      if (d.grid_nu < 2 || d.grid_nv < 2) bad(w, "grid_nu and grid_nv must be at least 2");
      if (uint64_t(d.grid_nu) * d.grid_nv > (1u << 26)) bad(w, "more than 2^26 grid nodes");
      c.origin = vec(d.origin), c.u = vec(d.u), c.v = vec(d.v);
      c.nu = d.grid_nu, c.nv = d.grid_nv;
    }
    need_positive(w, "areal_density", d.areal_density);
    need_nonnegative(w, "k_stretch", d.k_stretch);
    need_nonnegative(w, "k_shear", d.k_shear);
    need_nonnegative(w, "k_bend", d.k_bend);
    need_nonnegative(w, "spring_damping", d.spring_damping);
    need_nonnegative(w, "air_damping", d.air_damping);
    need_nonnegative(w, "thickness", d.thickness);
    need_nonnegative(w, "friction", d.friction);
    need_nonnegative(w, "self_distance", d.self_distance);
    if (d.substeps < 1 || d.substeps > 100000) bad(w, "substeps must be in [1, 100000]");
    if (d.xpbd_iterations < 1 || d.xpbd_iterations > 10000) bad(w, "xpbd_iterations must be in [1, 10000]");
    if (d.pin_preset > SOAK_CLOTH_PIN_ALL_EDGES) bad(w, "unknown pin preset " + std::to_string(d.pin_preset));
    if (d.pin_count && !d.pin_indices) bad(w, "pin_indices is NULL with pin_count > 0");
    c.areal_density = d.areal_density, c.k_stretch = d.k_stretch, c.k_shear = d.k_shear, c.k_bend = d.k_bend;
    c.spring_damping = d.spring_damping, c.air_damping = d.air_damping;
    c.substeps = d.substeps, c.xpbd_iterations = d.xpbd_iterations;
    c.thickness = d.thickness, c.friction = d.friction, c.self_distance = d.self_distance;
    c.pin_preset = d.pin_preset;
    c.pins.assign(d.pin_indices, d.pin_indices + d.pin_count);
    need_finite3(w, "pin_box_min", d.pin_box_min);
    need_finite3(w, "pin_box_max", d.pin_box_max);
    c.pin_box = d.pin_box_min[0] < d.pin_box_max[0] || d.pin_box_min[1] < d.pin_box_max[1] ||
                d.pin_box_min[2] < d.pin_box_max[2];
    c.pin_box_min = vec(d.pin_box_min), c.pin_box_max = vec(d.pin_box_max);
    scene->spec.cloths.push_back(std::move(c));
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_set_cloth_porous(soak_scene* scene, uint32_t cloth, const soak_porous_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_cloth_porous", [&] {
    soak_porous_desc d = copy_in(desc, soak_porous_desc_init, "desc");
    const std::string w = cloth_of(scene, cloth).label + ".porous";
    need_positive(w, "thickness", d.thickness);
    need_positive(w, "pore_fraction", d.pore_fraction);
    if (d.pore_fraction > 1.0f) bad(w, "pore_fraction must be at most 1 (got " + std::to_string(d.pore_fraction) + ")");
    need_nonnegative(w, "diffusivity", d.diffusivity);
    need_nonnegative(w, "drift_speed", d.drift_speed);
    need_nonnegative(w, "initial_saturation", d.initial_saturation);
    need_nonnegative(w, "absorption_rate", d.absorption_rate);
    if (!(d.s_max >= 1.0f && d.s_max <= 2.0f)) bad(w, "s_max must be in [1, 2] (got " + std::to_string(d.s_max) + ")");
    need_nonnegative(w, "pressure_coefficient", d.pressure_coefficient);
    if (!(d.min_mass_fraction > 0.0f && d.min_mass_fraction < 1.0f))
      bad(w, "min_mass_fraction must be in (0, 1) (got " + std::to_string(d.min_mass_fraction) + ")");
    if (d.absorb_side != SOAK_ABSORB_SIDE_LITERAL && d.absorb_side != SOAK_ABSORB_SIDE_INFLOW)
      bad(w, "absorb_side must be SOAK_ABSORB_SIDE_LITERAL (0) or SOAK_ABSORB_SIDE_INFLOW (1) (got " +
                 std::to_string(d.absorb_side) + ")");
    if (d.capacity_mode != SOAK_POROUS_CAPACITY_PHYSICAL && d.capacity_mode != SOAK_POROUS_CAPACITY_PAPER)
      bad(w, "capacity_mode must be SOAK_POROUS_CAPACITY_PHYSICAL (0) or SOAK_POROUS_CAPACITY_PAPER (1) (got " +
                 std::to_string(d.capacity_mode) + ")");
    PorousSpec& p = scene->spec.cloths[cloth].porous;
    p.on = true;
    p.thickness = d.thickness, p.pore_fraction = d.pore_fraction, p.k_d = d.diffusivity;
    p.drift_speed = d.drift_speed, p.initial_saturation = d.initial_saturation;
    p.k_a = d.absorption_rate, p.s_max = d.s_max, p.k_p = d.pressure_coefficient;
    p.min_mass = d.min_mass_fraction, p.absorb_side = d.absorb_side, p.capacity_mode = d.capacity_mode;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_set_cloth_emission(soak_scene* scene, uint32_t cloth, const soak_emission_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_cloth_emission", [&] {
    soak_emission_desc d = copy_in(desc, soak_emission_desc_init, "desc");
    ClothSpec& c = cloth_of(scene, cloth);
    const std::string w = c.label + ".porous.emission";
    if (!(d.cone_angle > 0.0f && d.cone_angle < 90.0f))
      bad(w, "cone_angle must be in (0, 90) degrees (got " + std::to_string(d.cone_angle) + ")");
    if (!(d.max_mass_fraction > 0.0f && d.max_mass_fraction <= 1.0f))
      bad(w, "max_mass_fraction must be in (0, 1] (got " + std::to_string(d.max_mass_fraction) + ")");
    if (d.fresh_steps < 1 || d.fresh_steps > 4096) bad(w, "fresh_steps must be in [1, 4096]");
    c.porous.emission = true;
    c.porous.cone_angle = d.cone_angle, c.porous.max_mass = d.max_mass_fraction;
    c.porous.fresh_steps = d.fresh_steps;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_set_cloth_darcy(soak_scene* scene, uint32_t cloth, const soak_darcy_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_cloth_darcy", [&] {
    soak_darcy_desc d = copy_in(desc, soak_darcy_desc_init, "desc");
    ClothSpec& c = cloth_of(scene, cloth);
    const std::string w = c.label + ".porous.darcy";
    auto g = [](float v) {
      char b[32];
      std::snprintf(b, sizeof b, "%.3g", double(v));
      return std::string(b);
    };
    if (!(d.permeability > 0.0f) || !std::isfinite(d.permeability))
      bad(w, "permeability must be finite and > 0 m^2 (got " + g(d.permeability) + ")");
    if (!(d.viscosity > 0.0f) || !std::isfinite(d.viscosity))
      bad(w, "viscosity must be finite and > 0 Pa s (got " + g(d.viscosity) + ")");
    c.porous.permeability = d.permeability, c.porous.viscosity = d.viscosity;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_set_cloth_contact(soak_scene* scene, const soak_cloth_contact_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_cloth_contact", [&] {
    soak_cloth_contact_desc d = copy_in(desc, soak_cloth_contact_desc_init, "desc");
    need_positive("cloth_contact", "distance", d.distance);
    scene->spec.cloth_contact = d.distance;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_set_cloth_wet_contact(soak_scene* scene, uint32_t cloth, const soak_wet_contact_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_set_cloth_wet_contact", [&] {
    soak_wet_contact_desc d = copy_in(desc, soak_wet_contact_desc_init, "desc");
    ClothSpec& c = cloth_of(scene, cloth);
    const std::string w = c.label + ".porous.wet_contact";
    if (!std::isfinite(d.friction_wet)) bad(w, "friction_wet must be finite");
    if (!(d.saturation_half > 0.0f && d.saturation_half < 1.0f))
      bad(w, "saturation_half must be in (0, 1) (got " + std::to_string(d.saturation_half) + ")");
    if (!(d.adhesion_pressure >= 0.0f) || !std::isfinite(d.adhesion_pressure))
      bad(w, "adhesion_pressure must be finite and >= 0");
    if (!(d.adhesion_reach >= 0.0f) || !std::isfinite(d.adhesion_reach)) bad(w, "adhesion_reach must be finite and >= 0");
    c.porous.wet_contact = true;
    c.porous.friction_wet = d.friction_wet, c.porous.wet_half = d.saturation_half;
    c.porous.adhesion = d.adhesion_pressure, c.porous.adhesion_reach = d.adhesion_reach;
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_cloth_pin_motion(soak_scene* scene, uint32_t cloth, const soak_pin_motion_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_cloth_pin_motion", [&] {
    soak_pin_motion_desc d = copy_in(desc, soak_pin_motion_desc_init, "desc");
    ClothSpec& c = cloth_of(scene, cloth);
    const std::string w = c.label + ".pin_motion[" + std::to_string(c.pin_motion.size()) + "]";
    if (!std::isfinite(d.start) || !(d.start >= 0.0f)) bad(w, "start must be finite and >= 0 s");
    if (!std::isfinite(d.end) || !(d.end > d.start))
      bad(w, "end must be finite and after start (" + std::to_string(d.start) + " s)");
    need_finite3(w, "velocity", d.velocity);
    c.pin_motion.push_back({d.start, d.end, vec(d.velocity)});
    return soak_status(SOAK_OK);
  });
}

soak_status soak_scene_add_cloth_reservoir(soak_scene* scene, uint32_t cloth, const soak_reservoir_desc* desc) {
  return guard(scene ? scene->ctx : nullptr, "soak_scene_add_cloth_reservoir", [&] {
    soak_reservoir_desc d = copy_in(desc, soak_reservoir_desc_init, "desc");
    ClothSpec& c = cloth_of(scene, cloth);
    const std::string w = c.label + ".porous.reservoirs[" + std::to_string(c.porous.reservoirs.size()) + "]";
    need_finite3(w, "box_min", d.box_min);
    need_finite3(w, "box_max", d.box_max);
    for (int a = 0; a < 3; ++a)
      if (!(d.box_min[a] <= d.box_max[a]))
        bad(w, "box_min must not exceed box_max on any axis (axis " + std::to_string(a) + ")");
    if (!(d.saturation >= 0.0f && d.saturation <= 2.0f))
      bad(w, "saturation must be in [0, 2] (got " + std::to_string(d.saturation) + ")");
    ReservoirSpec r;
    r.min = vec(d.box_min), r.max = vec(d.box_max), r.saturation = d.saturation, r.label = w;
    c.porous.reservoirs.push_back(r);
    return soak_status(SOAK_OK);
  });
}

}  // extern "C"
