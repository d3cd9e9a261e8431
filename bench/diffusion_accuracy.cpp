// Diffusion speed against accuracy (issue 10): a Gaussian pulse (sigma0 =
// 2 cm) on a flat 61 x 61 sheet (5 mm nodes) with a fast k_d = 0.01 m^2/s
// (500x woven cotton, a tenth of the paper's), stepped at dt = 2 ms (a coupled
// scene's step) with n substeps per step, from below the stable count to 8x
// it, until the variance doubles (10 steps). Prints CSV: substeps, substep / stable bound, wall ms per
// step, sigma^2 error and peak error against the continuum (sigma^2 = sigma0^2
// + 2 D t, peak x sigma0^2 / sigma^2), the largest saturation seen over the
// start's peak (> 1: the maximum principle broke), and the ledger's change.
//   build/bench/soak_bench_diffusion > docs/diffusion_accuracy.csv
#include "core/context.hpp"
#include "stages/cloth.hpp"
#include "stages/diffusion.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>

using namespace soak;

int main() {
  try {
    ContextOptions o;
    Context ctx(o);
    const uint32_t n = 61;
    const float L = 0.3f, kd = 0.01f, dt = 2e-3f;
    const float origin[3] = {0, 0, 0}, u[3] = {L, 0, 0}, v[3] = {0, L, 0};
    const ClothMesh mesh = make_grid_mesh(origin, u, v, n, n);
    std::vector<uint32_t> pins(mesh.vertices.size());
    std::iota(pins.begin(), pins.end(), 0u);
    const std::vector<float> cap = physical_capacity(mesh, 0.3);
    const double a = L / (n - 1), sigma0 = 4 * a, c = L / 2;
    std::printf("substeps,substep_over_bound,ms_per_step,sigma2_error,peak_error,max_over_start,ledger_change\n");
    for (uint32_t sub : {1u, 2u, 3u, 4u, 5u, 6u, 8u, 10u, 12u, 16u, 20u, 24u, 32u, 40u}) {
      ClothParams cp;
      Cloth cloth(ctx, mesh, cp, pins);
      cloth.set_quantum(*std::min_element(cap.begin(), cap.end()) / double(1u << 22));
      DiffusionParams p;
      p.k_d = kd;
      p.gravity[2] = 0;
      Diffusion d(ctx, cloth, mesh, cap, p);
      std::vector<float> m(cap.size());
      for (size_t i = 0; i < m.size(); ++i) {
        const double dx = mesh.vertices[i][0] - c, dy = mesh.vertices[i][1] - c;
        m[i] = float(0.9 * std::exp(-(dx * dx + dy * dy) / (2 * sigma0 * sigma0)) * cap[i]);
      }
      cloth.set_liquid_mass(m);
      auto moments = [&](double& var, double& peak) {
        const std::vector<float> lm = cloth.liquid_mass();
        double w = 0, mx = 0, mxx = 0;
        peak = 0;
        for (size_t i = 0; i < lm.size(); ++i) {
          const double x = mesh.vertices[i][0];
          w += lm[i], mx += lm[i] * x, mxx += lm[i] * x * x;
          peak = std::max(peak, double(lm[i]) / cap[i]);
        }
        var = mxx / w - (mx / w) * (mx / w);
      };
      double var0, peak0;
      moments(var0, peak0);
      const uint64_t before = cloth.total_liquid_quanta();
      const double t_end = var0 / (2 * kd);  // the continuum's variance doubles (D = k_d on this grid)
      double t = 0, seen = peak0;
      int steps = 0;
      double wall = 0;
      while (t < t_end - 1e-12) {
        const auto t0 = std::chrono::steady_clock::now();
        d.step_substeps(dt, sub);
        ctx.finish();
        wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        t += dt, ++steps;
        double var, peak;
        moments(var, peak);
        seen = std::max(seen, peak);
      }
      double var, peak;
      moments(var, peak);
      const double want = var0 + 2 * kd * t, peak_want = peak0 * var0 / want;
      std::printf("%u,%.4f,%.4f,%.6g,%.6g,%.6f,%lld\n", sub, (dt / sub) / d.stable_substep(), 1e3 * wall / steps,
                  (var - want) / want, (peak - peak_want) / peak_want, seen / peak0,
                  (long long)(cloth.total_liquid_quanta() - before));
      std::fflush(stdout);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "soak_bench_diffusion: %s\n", e.what());
    return 1;
  }
}
