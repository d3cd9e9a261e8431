// C entry points of solvers: build the pipeline from a scene, step it, read
// its state in the caller's (id) order, checkpoints.
#include "api/guard.hpp"
#include "api/handles.hpp"
#include "pipeline/pipeline.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdio>
#include <cstring>

using namespace soak;
using namespace soak::api;

static_assert(size_t(SOAK_STAGE_NEIGHBORS) == size_t(kNeighbors) && size_t(SOAK_STAGE_DENSITY) == size_t(kDensity) &&
                  size_t(SOAK_STAGE_DIVERGENCE) == size_t(kDivergence) && size_t(SOAK_STAGE_FORCES) == size_t(kForces) &&
                  size_t(SOAK_STAGE_PRESSURE) == size_t(kPressure) && size_t(SOAK_STAGE_INTEGRATE) == size_t(kIntegrate) &&
                  size_t(SOAK_STAGE_LIFECYCLE) == size_t(kLifecycle) && size_t(SOAK_STAGE_CLOTH) == size_t(kCloth) &&
                  size_t(SOAK_STAGE_COUPLING) == size_t(kCoupling) && size_t(SOAK_STAGE_POROUS) == size_t(kPorous) &&
                  size_t(kStageCount) <= SOAK_STAGE_SLOTS,
              "soak_stage and soak::ClockSlot must agree");

soak_solver::~soak_solver() {
  impl.reset();  // the pipeline's buffers go back to the context first
  if (ctx) --ctx->live_solvers;
}

namespace {
soak_context* ctx_of(const soak_solver* s) { return s ? s->ctx : nullptr; }
}  // namespace

extern "C" {

uint32_t soak_stage_count(void) { return uint32_t(kStageCount); }

const char* soak_stage_name(soak_stage stage) {
  switch (stage) {
    case SOAK_STAGE_NEIGHBORS: return "neighbors";
    case SOAK_STAGE_DENSITY: return "density";
    case SOAK_STAGE_DIVERGENCE: return "divergence";
    case SOAK_STAGE_FORCES: return "forces";
    case SOAK_STAGE_PRESSURE: return "pressure";
    case SOAK_STAGE_INTEGRATE: return "integrate";
    case SOAK_STAGE_LIFECYCLE: return "lifecycle";
    case SOAK_STAGE_CLOTH: return "cloth";
    case SOAK_STAGE_COUPLING: return "coupling";
    case SOAK_STAGE_POROUS: return "porous";
    default: return nullptr;
  }
}

soak_status soak_solver_create(soak_context* ctx, const soak_scene* scene, soak_solver** out) {
  return guard(ctx, "soak_solver_create", [&] {
    if (!out) fail(SOAK_ERROR_INVALID_ARGUMENT, "out is NULL");
    *out = nullptr;
    if (!scene) fail(SOAK_ERROR_INVALID_ARGUMENT, "scene is NULL");
    if (scene->ctx != ctx) fail(SOAK_ERROR_INVALID_ARGUMENT, "the scene belongs to another context");
    auto s = std::make_unique<soak_solver>();
    s->impl = std::make_unique<Pipeline>(*ctx->impl, scene->spec);
    s->impl->clock().enable(true);
    s->ctx = ctx;  // complete: it counts
    ++ctx->live_solvers;
    *out = s.release();
    return soak_status(SOAK_OK);
  });
}

void soak_solver_destroy(soak_solver* solver) { delete solver; }

soak_status soak_solver_step(soak_solver* solver, soak_step_info* info) {
  return guard(ctx_of(solver), "soak_solver_step", [&] {
    if (info && info->struct_size < sizeof(uint32_t) * 4)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "info->struct_size is too small (use soak_step_info_init)");
    StepReport r = solver->impl->step();
    const DfsphStepStats& f = r.fluid;
    if (info) {
      soak_step_info o;
      soak_step_info_init(&o);
      o.density_iterations = f.density_iterations;
      o.divergence_iterations = f.divergence_iterations;
      o.particles = solver->impl->fluid() ? uint32_t(solver->impl->fluid()->count()) : 0;
      o.step = solver->impl->totals().steps;
      o.time = r.time;
      o.dt = f.dt;
      o.density_error = f.density_error;
      o.divergence_error = f.divergence_error;
      o.max_speed = f.max_speed;
      o.cfl_number = f.cfl_number;
      copy_out(info, o, "info");
    }
    if (!f.density_converged || !f.divergence_converged) {
      char msg[256];
      std::snprintf(msg, sizeof msg, "step %llu: the %s solve stopped at its cap of iterations (error %.3g)",
                    (unsigned long long)solver->impl->totals().steps,
                    !f.density_converged ? "density" : "divergence",
                    !f.density_converged ? f.density_error : f.divergence_error);
      return solver->ctx->record("soak_solver_step", SOAK_NOT_CONVERGED, msg);
    }
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_get_stats(const soak_solver* solver, soak_solver_stats* stats) {
  return guard(ctx_of(solver), "soak_solver_get_stats", [&] {
    const Pipeline& p = *solver->impl;
    const RunTotals& t = p.totals();
    soak_solver_stats o;
    soak_solver_stats_init(&o);
    o.steps = t.steps;
    o.time = p.time();
    o.particles_initial = t.particles_initial;
    o.particles_active = p.fluid() ? p.fluid()->count() : 0;
    o.particles_emitted = t.emitted;
    o.particles_removed = t.removed;
    o.capacity = p.capacity();
    o.boundary_particles = p.boundary_points().size();
    o.mass_initial = t.mass_initial;
    o.mass_active = p.fluid() ? p.fluid()->total_mass() : 0.0;
    o.mass_from_nozzles = t.mass_emitted;
    o.mass_left_domain = t.mass_left_domain;
    const double n = t.steps ? double(t.steps) : 1.0;
    o.density_error_avg = t.density_error_sum / n;
    o.density_error_max = t.density_error_max;
    o.density_iterations_avg = double(t.density_iterations_sum) / n;
    o.divergence_iterations_avg = double(t.divergence_iterations_sum) / n;
    o.density_iterations_max = t.density_iterations_max;
    o.divergence_iterations_max = t.divergence_iterations_max;
    o.unconverged_steps = t.unconverged_steps;
    o.max_speed = t.max_speed;
    for (size_t i = 0; i < kStageCount; ++i) o.stage_seconds[i] = solver->impl->clock().seconds()[i];
    o.device_bytes = p.device_bytes();
    o.cloth_max_speed = t.cloth_max_speed;
    o.no_leak_corrections = t.crossed;
    o.retried_steps = t.retried_steps;
    o.step_redos = t.step_redos;
    o.dt_min = t.dt_min;
    const Ledger::Report l = p.ledger().report();
    o.ledger_quantum = l.quantum;
    o.ledger_fluid = l.fluid_quanta, o.ledger_in_cloth = l.in_cloth_quanta, o.ledger_left_domain = l.left_quanta;
    o.ledger_from_nozzles = l.nozzle_quanta, o.ledger_initial = l.initial_quanta;
    o.mass_in_cloth = l.in_cloth;
    o.ledger_exact = l.exact ? 1u : 0u;
    o.ledger_reservoir_in = l.reservoir_in_quanta, o.ledger_reservoir_out = l.reservoir_out_quanta;
    o.mass_from_reservoirs = l.reservoirs;
    o.strong_coupling = t.strong_coupling;
    o.coupling_trial_steps = t.coupling_trials;
    double sum = 0, top = 0;
    uint64_t nodes = 0;
    for (size_t k = 0; k < p.cloth_count(); ++k) {
      const Diffusion* d = p.diffusion(k);
      if (!d) continue;
      const std::vector<float> liquid = p.cloth(k).liquid_mass();
      for (size_t i = 0; i < liquid.size(); ++i) {
        const double s = double(liquid[i]) / d->capacity()[i];
        sum += s, top = std::max(top, s), ++nodes;
      }
    }
    o.porous_nodes = uint32_t(nodes);
    o.saturation_avg = nodes ? sum / double(nodes) : 0.0;
    o.saturation_max = top;
    o.absorbed_particles = t.absorbed;
    o.mass_absorbed = double(t.absorbed_quanta) * l.quantum;
    o.particles_from_cloth = t.spawned;
    o.mass_released = double(t.released_quanta) * l.quantum;
    o.mass_in_drops = p.emission() ? double(p.emission()->drop_quanta()) * l.quantum : 0.0;
    copy_out(stats, o, "stats");
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_get_particles(const soak_solver* solver, soak_particles* out) {
  return guard(ctx_of(solver), "soak_solver_get_particles", [&] {
    soak_particles d = copy_in(out, soak_particles_init, "particles");
    if (!solver->impl->fluid()) {
      out->count = 0;
      return soak_status(SOAK_OK);
    }
    const Dfsph& f = *solver->impl->fluid();
    const size_t n = f.count();
    out->count = uint32_t(n);
    const size_t k = std::min<size_t>(n, d.capacity);
    auto vec3 = [&](float* dst, const std::vector<Point>& src) {
      for (size_t i = 0; i < k; ++i) std::memcpy(dst + 3 * i, src[i].data(), 3 * sizeof(float));
    };
    if (d.positions) vec3(d.positions, f.positions());
    if (d.velocities) vec3(d.velocities, f.velocities());
    if (d.densities) std::copy_n(f.densities().begin(), k, d.densities);
    if (d.masses) std::copy_n(f.masses().begin(), k, d.masses);
    if (d.ids) std::copy_n(f.ids().begin(), k, d.ids);
    if (d.radii) {  // r (q / 2^24)^(1/3): m0 is 2^24 quanta (Dfsph::quantum), as the kernels size particles
      const std::vector<cl_uint> q = f.quanta_by_id();
      const double r = double(f.support()) / 4.0;
      for (size_t i = 0; i < k; ++i) d.radii[i] = float(r * std::cbrt(double(q[i]) / 16777216.0));
    }
    if (d.capacity < n)
      return solver->ctx->truncated("soak_solver_get_particles",
                                    "capacity " + std::to_string(d.capacity) + " < " + std::to_string(n) + " particles",
                                    d.capacity == 0);
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_get_boundary(const soak_solver* solver, float* positions, uint32_t capacity, uint32_t* count) {
  return guard(ctx_of(solver), "soak_solver_get_boundary", [&] {
    if (!count) fail(SOAK_ERROR_INVALID_ARGUMENT, "count is NULL");
    if (capacity > 0 && !positions) fail(SOAK_ERROR_INVALID_ARGUMENT, "positions is NULL with capacity > 0");
    const std::vector<Point>& b = solver->impl->boundary_points();
    *count = uint32_t(b.size());
    for (size_t i = 0; i < std::min<size_t>(capacity, b.size()); ++i)
      std::memcpy(positions + 3 * i, b[i].data(), 3 * sizeof(float));
    if (capacity < b.size())
      return solver->ctx->truncated("soak_solver_get_boundary",
                                    "capacity " + std::to_string(capacity) + " < " + std::to_string(b.size()),
                                    capacity == 0);
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_checkpoint_size(const soak_solver* solver, size_t* size) {
  return guard(ctx_of(solver), "soak_solver_checkpoint_size", [&] {
    if (!size) fail(SOAK_ERROR_INVALID_ARGUMENT, "size is NULL");
    *size = solver->impl->save().size();
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_save_checkpoint(const soak_solver* solver, void* data, size_t size) {
  return guard(ctx_of(solver), "soak_solver_save_checkpoint", [&] {
    if (!data) fail(SOAK_ERROR_INVALID_ARGUMENT, "data is NULL");
    std::vector<uint8_t> blob = solver->impl->save();
    if (size < blob.size())
      fail(SOAK_ERROR_INVALID_ARGUMENT, "size " + std::to_string(size) + " < the checkpoint's " +
                                            std::to_string(blob.size()) + " bytes (soak_solver_checkpoint_size)");
    std::memcpy(data, blob.data(), blob.size());
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_load_checkpoint(soak_solver* solver, const void* data, size_t size) {
  return guard(ctx_of(solver), "soak_solver_load_checkpoint", [&] {
    if (!data) fail(SOAK_ERROR_INVALID_ARGUMENT, "data is NULL");
    solver->impl->load(static_cast<const uint8_t*>(data), size);
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_cloth_count(const soak_solver* solver, uint32_t* count) {
  return guard(ctx_of(solver), "soak_solver_cloth_count", [&] {
    if (!count) fail(SOAK_ERROR_INVALID_ARGUMENT, "count is NULL");
    *count = uint32_t(solver->impl->cloth_count());
    return soak_status(SOAK_OK);
  });
}

soak_status soak_solver_get_cloth(const soak_solver* solver, uint32_t index, soak_cloth_state* state) {
  return guard(ctx_of(solver), "soak_solver_get_cloth", [&] {
    soak_cloth_state d = copy_in(state, soak_cloth_state_init, "state");
    if (index >= solver->impl->cloth_count())
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth " + std::to_string(index) + " does not exist (the scene has " +
                                            std::to_string(solver->impl->cloth_count()) + ")");
    const Cloth& c = solver->impl->cloth(index);
    const auto& tris = solver->impl->cloth_topology(index).triangles;
    const size_t n = c.nodes();
    state->node_count = uint32_t(n);
    state->triangle_count = uint32_t(tris.size());
    const size_t k = std::min<size_t>(n, d.capacity);
    auto vec3 = [&](float* dst, const std::vector<Point>& src) {
      for (size_t i = 0; i < k; ++i) std::memcpy(dst + 3 * i, src[i].data(), 3 * sizeof(float));
    };
    if (d.positions) vec3(d.positions, c.positions());
    if (d.velocities) vec3(d.velocities, c.velocities());
    if (d.masses) std::copy_n(c.masses().begin(), k, d.masses);
    if (d.liquid_masses || d.saturations) {
      const std::vector<float> liquid = c.liquid_mass();
      if (d.liquid_masses) std::copy_n(liquid.begin(), k, d.liquid_masses);
      if (d.saturations) {
        const Diffusion* porous = solver->impl->diffusion(index);
        for (size_t i = 0; i < k; ++i) d.saturations[i] = porous ? liquid[i] / porous->capacity()[i] : 0.0f;
      }
    }
    if (state->struct_size >= offsetof(soak_cloth_state, pin_force) + sizeof state->pin_force) {
      const std::array<double, 3> f = c.pin_force();
      std::copy(f.begin(), f.end(), state->pin_force);
    }
    if (d.triangles)
      for (size_t t = 0; t < std::min<size_t>(tris.size(), d.triangle_capacity); ++t)
        std::memcpy(d.triangles + 3 * t, tris[t].data(), 3 * sizeof(uint32_t));
    if (d.capacity < n || (d.triangles && d.triangle_capacity < tris.size()))
      return solver->ctx->truncated("soak_solver_get_cloth", "capacity too small for the cloth",
                                    d.capacity == 0 && (!d.triangles || d.triangle_capacity == 0));
    return soak_status(SOAK_OK);
  });
}

}  // extern "C"
