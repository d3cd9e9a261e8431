// A shirt-weight hammock settling (issue 11): 0.79 kg of water (a 0.12 m
// square, 5.5 cm deep, r = 4 mm) dropped 1.5 cm onto a 0.3 m sheet of
// `areal` kg/m^2 (31 x 31 nodes, XPBD, k = 1000 / 100 / 1 N/m) pinned on all
// edges, strongly coupled, with spring dashpots of `c` N s/m.  Prints the
// pins' force (Cloth::pin_force) against the weight of cloth + water every
// 50 steps, and at the end, over the last `window` s: the mean pin force,
// and the mean cloth shape against the static solution of the same spring
// network under the mean load (the fluid's node forces + gravity), solved in
// double (tests/spring_reference.hpp), the particles that left the sheet,
// and with PROFILE=1 the centre line (mean z, static z, stretch);
// ITERATIONS=n sets the XPBD (or CG) iterations (default 20), DROP=d the drop (m),
// INTEGRATOR=implicit the implicit integrator (SUBSTEPS=n, default 1).
//   build/bench/soak_bench_light_hammock C END AREAL WINDOW
//   e.g. PROFILE=1 build/bench/soak_bench_light_hammock 50 1.5 0.2 0.3  (docs/benchmarks.md)
#include "core/context.hpp"
#include "pipeline/pipeline.hpp"
#include "pipeline/scene.hpp"
#include "spring_reference.hpp"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

using namespace soak;
using Vec = Eigen::Vector3d;

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s SPRING_DAMPING END AREAL_DENSITY WINDOW\n", argv[0]);
    return 2;
  }
  const float c = float(std::atof(argv[1])), t_end = float(std::atof(argv[2])), areal = float(std::atof(argv[3]));
  const double window = std::atof(argv[4]);
  if (!(t_end > 0) || !(window > 0) || window > t_end) {
    std::fprintf(stderr, "END must be > 0 and WINDOW in (0, END]\n");
    return 2;
  }
  try {
    Context ctx{ContextOptions{}};
    SceneSpec s;
    s.has_fluid = true;
    s.dt = 1e-3f;
    s.cfl = 0.4f;
    s.fluid.radius = 0.004f;
    s.fluid.xsph = 0.1f;
    BlockSpec b;
    // DROP=d (m) sets the gap under the water's lowest particle centres (default 1.5 cm)
    const float drop = std::getenv("DROP") ? float(std::atof(std::getenv("DROP"))) : 0.015f;
    b.min = {-0.06f, -0.06f, 0.2f + drop}, b.max = {0.06f, 0.06f, 0.2f + drop + 0.055f};
    b.label = "fluid.blocks[0]";
    s.blocks.push_back(b);
    ClothSpec cl;
    // INTEGRATOR=implicit: the implicit integrator with SUBSTEPS (default 1) substeps
    const bool implicit = std::getenv("INTEGRATOR") && std::string(std::getenv("INTEGRATOR")) == "implicit";
    cl.integrator = implicit ? 2 : 1;
    if (implicit) cl.substeps = std::getenv("SUBSTEPS") ? uint32_t(std::atoi(std::getenv("SUBSTEPS"))) : 1u;
    cl.origin = {-0.15f, -0.15f, 0.2f};
    cl.u = {0.3f, 0, 0}, cl.v = {0, 0.3f, 0};
    cl.nu = cl.nv = 31;
    cl.areal_density = areal;
    cl.pin_preset = 4;
    cl.label = "cloths[0]";
    cl.k_stretch = 1000, cl.k_shear = 100, cl.k_bend = 1;
    cl.air_damping = 0.5f;
    cl.spring_damping = c;
    if (std::getenv("ITERATIONS")) cl.xpbd_iterations = uint32_t(std::atoi(std::getenv("ITERATIONS")));
    s.cloths.push_back(cl);
    Pipeline p(ctx, s);
    const Cloth& cloth = p.cloth(0);
    const size_t n = cloth.nodes();
    double mc = 0;
    for (float q : cloth.masses()) mc += q;
    const double weight = (mc + p.fluid()->total_mass()) * 9.81;
    std::printf("cloth %.4f kg, water %.4f kg: weight %.4f N; strong coupling %s\n", mc, p.fluid()->total_mass(), weight,
                p.totals().strong_coupling ? "yes" : "no");
    double sum = 0, tsum = 0, wsum = 0, wt = 0;
    std::vector<Vec> xm(n, Vec::Zero()), fm(n, Vec::Zero());
    const auto t0 = std::chrono::steady_clock::now();
    while (p.time() < t_end) {
      const StepReport r = p.step();
      const double f = cloth.pin_force()[2];
      sum += f * r.fluid.dt, tsum += r.fluid.dt;
      if (p.time() > t_end - window) {
        wsum += f * r.fluid.dt, wt += r.fluid.dt;
        const std::vector<Point> x = cloth.positions(), fe = cloth.external_forces();
        for (size_t i = 0; i < n; ++i)
          xm[i] += r.fluid.dt * Vec(x[i][0], x[i][1], x[i][2]), fm[i] += r.fluid.dt * Vec(fe[i][0], fe[i][1], fe[i][2]);
      }
      if (p.totals().steps % 50 == 0) {
        double sag_now = 0;
        for (const Point& q : cloth.positions()) sag_now = std::max(sag_now, 0.2 - double(q[2]));
        std::printf("t %.3f  pins (mean of 50 steps) %.4f N  %+.2f %%  sag %.1f mm, strain %.3f, fastest node %.3f, "
                    "water %.3f m/s, %.1f density iterations a step\n",
                    p.time(), sum / tsum, 100 * (sum / tsum / weight - 1), 1e3 * sag_now, r.cloth_max_strain,
                    r.cloth_max_speed, r.fluid.max_speed, double(p.totals().density_iterations_sum) / double(p.totals().steps));
        std::fflush(stdout);
        sum = tsum = 0;
      }
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::vector<bool> pinned(n);
    const std::vector<float> m = cloth.masses();
    std::vector<Vec> load(n);
    for (size_t i = 0; i < n; ++i) {
      xm[i] /= wt, fm[i] /= wt;
      pinned[i] = cloth.pinned()[i] != 0;
      load[i] = fm[i] + m[i] * Vec(cloth.params().gravity[0], cloth.params().gravity[1], cloth.params().gravity[2]);
    }
    const soak_test::StaticSolution st = soak_test::static_equilibrium(cloth.springs(), cloth.params(), pinned, xm, load);
    double sag = 0, sag_static = 0, worst = 0, rest_z = 0.2;
    for (size_t i = 0; i < n; ++i) {
      sag = std::max(sag, rest_z - xm[i].z());
      sag_static = std::max(sag_static, rest_z - st.x[i].z());
      worst = std::max(worst, (xm[i] - st.x[i]).norm());
    }
    if (std::getenv("PROFILE")) {  // the centre line y = 0 (row 15): mean and static z, and the stretch of each spring
      const std::vector<Spring>& sp = cloth.springs();
      for (int i = 0; i < 31; ++i) {
        const size_t a = size_t(15) * 31 + size_t(i);
        double ks = 0;
        for (const Spring& q : sp)
          if (q.kind == SpringKind::Stretch && ((q.a == a && q.b == a + 1) || (q.b == a && q.a == a + 1)))
            ks = (xm[q.a] - xm[q.b]).norm() / q.rest - 1;
        std::printf("  node %2d  x %+.3f  z %.4f  static z %.4f  strain to the next %.4f  load %.2e N\n", i, xm[a].x(),
                    xm[a].z(), st.x[a].z(), ks, load[a].z());
      }
    }
    size_t off = 0;  // water that left the sheet: below its lowest node by more than a particle
    double low = 1e9;
    for (const Point& q : cloth.positions()) low = std::min(low, double(q[2]));
    for (const Point& q : p.fluid()->positions()) off += double(q[2]) < low - 2 * s.fluid.radius;
    std::printf("at the end %zu of %zu particles are below the sheet (off it)\n", off, p.fluid()->positions().size());
    std::printf("over the last %.2f s: pins %.4f N of %.4f N (%+.3f %%); sag %.2f mm, static solution %.2f mm (%+.2f %%), "
                "largest node distance %.2f mm (static residual %.1e N); %llu steps in %.0f s, %llu removed\n",
                window, wsum / wt, weight, 100 * (wsum / wt / weight - 1), 1e3 * sag, 1e3 * sag_static,
                100 * (sag / sag_static - 1), 1e3 * worst, st.residual, (unsigned long long)p.totals().steps, wall,
                (unsigned long long)p.totals().removed);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
