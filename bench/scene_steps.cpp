// Per-step trace of a scene file through the public C API: where a run slows
// down, which step retried, and what the solves and the strong coupling cost.
//   build/bench/soak_bench_scene_steps SCENE END EVERY [key.path=value ...]
// prints every EVERY-th step (and every step that retried or warned): t, dt,
// density and divergence iterations, trial cloth steps, redos, the fluid's and
// the cloth's fastest speed so far, wall ms per step over the lines' span, and
// the fluid's centre of mass: height and vertical speed (thrown up, or caught),
// cloth 0's lowest node and the fluid particles below it (spilt or leaked).
#include "io/scene_file.hpp"
#include "soak/soak.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s SCENE END EVERY [key.path=value ...]\n", argv[0]);
    return 2;
  }
  const double t_end = std::atof(argv[2]);
  const long every = std::atol(argv[3]);
  if (!(t_end > 0) || every < 1) {
    std::fprintf(stderr, "END must be > 0 and EVERY >= 1\n");
    return 2;
  }
  std::vector<std::string> sets(argv + 4, argv + argc);
  soak_context_desc cd;
  soak_context_desc_init(&cd);
  soak_context* ctx = nullptr;
  if (soak_context_create(&cd, &ctx) != SOAK_OK) {
    std::fprintf(stderr, "no context: %s\n", soak_context_last_error(ctx));
    soak_context_destroy(ctx);
    return 1;
  }
  int rc = 0;
  try {
    soak::io::LoadedScene scene = soak::io::load_scene(ctx, argv[1], sets);
    soak_solver* sv = soak::io::create_solver(ctx, scene);
    soak_solver_stats prev, now;
    soak_solver_stats_init(&prev), soak_solver_stats_init(&now);
    soak_solver_get_stats(sv, &prev);
    std::printf("# step t dt density_it divergence_it trials redos fluid_max cloth_max_run ms_per_step com_z com_vz "
                "cloth_min_z below_cloth\n");
    std::vector<float> x, v;
    auto centre = [&](double& z, double& vz) {  // the fluid's centre of mass (masses equal up to absorption)
      soak_particles q;
      soak_particles_init(&q);
      soak_solver_get_particles(sv, &q);  // the count
      x.resize(3 * size_t(q.count)), v.resize(3 * size_t(q.count));
      q.capacity = q.count, q.positions = x.data(), q.velocities = v.data();
      soak_solver_get_particles(sv, &q);
      z = vz = 0;
      for (uint32_t i = 0; i < q.count; ++i) z += x[3 * size_t(i) + 2], vz += v[3 * size_t(i) + 2];
      if (q.count) z /= q.count, vz /= q.count;
    };
    std::vector<float> cx;
    auto below = [&](double& zmin) {  // cloth 0's lowest node, and the fluid particles below it (spilt or leaked)
      uint32_t nc = 0;
      soak_solver_cloth_count(sv, &nc);
      zmin = NAN;
      if (nc == 0) return 0u;
      soak_cloth_state cs;
      soak_cloth_state_init(&cs);
      soak_solver_get_cloth(sv, 0, &cs);
      cx.resize(3 * size_t(cs.node_count));
      cs.capacity = cs.node_count, cs.positions = cx.data();
      soak_solver_get_cloth(sv, 0, &cs);
      zmin = INFINITY;
      for (uint32_t i = 0; i < cs.node_count; ++i) zmin = std::min<double>(zmin, cx[3 * size_t(i) + 2]);
      uint32_t k = 0;
      for (size_t i = 0; i + 2 < x.size(); i += 3) k += x[i + 2] < zmin;
      return k;
    };
    auto t0 = std::chrono::steady_clock::now();
    uint64_t last_line = 0;
    for (;;) {
      soak_step_info info;
      soak_step_info_init(&info);
      const soak_status s = soak_solver_step(sv, &info);
      if (s < 0) {
        std::printf("step failed: %s\n", soak_context_last_error(ctx));
        rc = 1;
        break;
      }
      soak_solver_get_stats(sv, &now);
      const uint64_t trials = now.coupling_trial_steps - prev.coupling_trial_steps;
      const uint64_t redos = now.step_redos - prev.step_redos;
      prev = now;
      const bool done = info.time >= t_end;
      if (info.step % uint64_t(every) == 0 || redos > 0 || s > 0 || done) {
        const auto t1 = std::chrono::steady_clock::now();
        const double ms = 1e3 * std::chrono::duration<double>(t1 - t0).count() / double(info.step - last_line);
        t0 = t1, last_line = info.step;
        double z = 0, vz = 0;
        centre(z, vz);
        double zmin = 0;
        const uint32_t under = below(zmin);
        std::printf("%llu %.5f %.3e %u %u %llu %llu %.3f %.3f %.1f %.4f %+.3f %.4f %u%s\n", (unsigned long long)info.step,
                    info.time, info.dt, info.density_iterations, info.divergence_iterations, (unsigned long long)trials,
                    (unsigned long long)redos, info.max_speed, now.cloth_max_speed, ms, z, vz, zmin, under,
                    s > 0 ? "  (not converged)" : "");
        std::fflush(stdout);
      }
      if (done) break;
    }
    soak_solver_destroy(sv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    rc = 1;
  }
  soak_context_destroy(ctx);
  return rc;
}
