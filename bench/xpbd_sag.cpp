// How far under-iterated XPBD is from its spring network (issue 11): a 0.3 m
// sheet of N x N nodes pinned on all edges, k = 1000 / 100 / 1 N/m, air
// damping 8/s, dt 1 ms with 10 substeps, run 3 s to rest, under its weight
// (AREAL kg/m^2, default 78: 69 N on the 0.09 m^2, a heavy sheet)
// and, with CENTRE=kg, that much more mass on the nodes of the central 0.12 m
// square (a concentrated load, as the hammock's water), or with FORCE=kg
// its weight as a force on those nodes (as the coupled hammock's load).  Printed per
// iteration count: the largest sag against the static solution of the same
// network (double, sparse Newton: tests/spring_reference.hpp), the pins'
// force against the weight, the fastest node.  DASHPOT=c sets spring
// dashpots (N s/m), SUBSTEPS=n the substeps of each 1 ms step (default 10).
//   build/bench/soak_bench_xpbd_sag N ITERATIONS...
//   e.g. AREAL=5 build/bench/soak_bench_xpbd_sag 31 20 80
//        AREAL=0.2 CENTRE=0.79 build/bench/soak_bench_xpbd_sag 31 20 80
#include "core/context.hpp"
#include "stages/cloth.hpp"
#include "spring_reference.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

using namespace soak;
using Vec = Eigen::Vector3d;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s NODES ITERATIONS...\n", argv[0]);
    return 2;
  }
  try {
    Context ctx{ContextOptions{}};
    const uint32_t nodes = uint32_t(std::atoi(argv[1]));
    const float o[3] = {-0.15f, -0.15f, 0}, u[3] = {0.3f, 0, 0}, v[3] = {0, 0.3f, 0};
    const ClothMesh mesh = make_grid_mesh(o, u, v, nodes, nodes);
    const std::vector<uint32_t> pins = pin_preset(mesh, "all_edges");
    for (int a = 2; a < argc; ++a) {
      ClothParams p;
      p.integrator = ClothIntegrator::Xpbd;
      p.xpbd_iterations = uint32_t(std::atoi(argv[a]));
      p.areal_density = float(std::getenv("AREAL") ? std::atof(std::getenv("AREAL")) : 78.0);
      p.k_stretch = 1000, p.k_shear = 100, p.k_bend = 1;
      p.air_damping = 8.0f;
      p.substeps = std::getenv("SUBSTEPS") ? uint32_t(std::atoi(std::getenv("SUBSTEPS"))) : 10u;
      if (std::getenv("DASHPOT")) p.spring_damping = float(std::atof(std::getenv("DASHPOT")));
      std::vector<float> nm;
      if (std::getenv("CENTRE")) {
        const Cloth plain(ctx, mesh, p, pins);
        nm = plain.masses();
        std::vector<size_t> in;
        for (size_t i = 0; i < mesh.vertices.size(); ++i)
          if (std::fabs(mesh.vertices[i][0]) <= 0.06f && std::fabs(mesh.vertices[i][1]) <= 0.06f) in.push_back(i);
        for (size_t i : in) nm[i] += float(std::atof(std::getenv("CENTRE")) / double(in.size()));
      }
      Cloth c(ctx, mesh, p, pins, nm);
      // FORCE=kg: the weight of that much as a force on the central square's nodes instead
      std::vector<Vec> fx(mesh.vertices.size(), Vec::Zero());
      if (std::getenv("FORCE")) {
        std::vector<size_t> in;
        for (size_t i = 0; i < mesh.vertices.size(); ++i)
          if (std::fabs(mesh.vertices[i][0]) <= 0.06f && std::fabs(mesh.vertices[i][1]) <= 0.06f) in.push_back(i);
        std::vector<cl_float4> f(mesh.vertices.size(), cl_float4{{0, 0, 0, 0}});
        for (size_t i : in) {
          f[i].s[2] = float(-9.81 * std::atof(std::getenv("FORCE")) / double(in.size()));
          fx[i] = Vec(0, 0, f[i].s[2]);
        }
        c.external_force().write(f);
      }
      const auto t0 = std::chrono::steady_clock::now();
      ClothStepStats last;
      for (int s = 0; s < 3000; ++s) last = c.step(1e-3f);
      const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const std::vector<Point> x = c.positions();
      const std::vector<float> m = c.masses();
      std::vector<bool> pinned(x.size());
      std::vector<Vec> X(x.size()), load(x.size());
      double weight = 0;
      for (size_t i = 0; i < x.size(); ++i) {
        pinned[i] = c.pinned()[i] != 0;
        X[i] = Vec(x[i][0], x[i][1], x[i][2]);
        load[i] = Vec(0, 0, -9.81 * m[i]) + fx[i];
        weight += 9.81 * m[i] - fx[i].z();
      }
      const soak_test::StaticSolution st = soak_test::static_equilibrium(c.springs(), p, pinned, X, load);
      double sag = 0, sag_static = 0;
      for (size_t i = 0; i < x.size(); ++i) sag = std::max(sag, -X[i].z()), sag_static = std::max(sag_static, -st.x[i].z());
      std::printf("%u x %u nodes, %u iterations: sag %.2f mm, static %.2f mm (%+.1f %%); pins %+.2e of the weight; "
                  "fastest node %.1e m/s; %.2f ms a step\n",
                  nodes, nodes, p.xpbd_iterations, 1e3 * sag, 1e3 * sag_static, 100 * (sag / sag_static - 1),
                  c.pin_force()[2] / weight - 1, last.max_speed, wall / 3.0);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
