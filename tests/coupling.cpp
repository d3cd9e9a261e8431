// Two-way fluid-cloth coupling through the porous particles: the exchange
// against a double reference, momentum closure, a hammock's support, and no
// leak for jets.
#include "stages/coupling.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"
#include "sph_reference.hpp"

#include <cmath>
#include <cstdio>

using namespace soak;

namespace {

class CouplingTest : public soak_test::SoakTest {};

// Water resting in a square sheet pinned on all four edges.
SceneSpec hammock(float areal_density, uint32_t integrator) {
  SceneSpec s;
  s.has_fluid = true;
  s.dt = 1e-3f;
  s.cfl = 0.4f;
  s.fluid.radius = 0.004f;
  s.fluid.xsph = 0.1f;
  s.fluid.boundary_viscosity = getenv("HM_NU") ? atof(getenv("HM_NU")) : 0.0f;
  BlockSpec b;
  b.min = {-0.06f, -0.06f, 0.215f};
  b.max = {0.06f, 0.06f, 0.27f};
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  ClothSpec c;
  c.integrator = integrator;
  c.origin = {-0.15f, -0.15f, 0.2f};
  c.u = {0.3f, 0, 0};
  c.v = {0, 0.3f, 0};
  c.nu = c.nv = 31;
  c.areal_density = areal_density;
  c.k_stretch = 1000, c.k_shear = 100, c.k_bend = 1;
  c.air_damping = 0.5f;
  c.pin_preset = 4;  // all edges
  c.label = "cloths[0]";
  s.cloths.push_back(c);
  return s;
}

}  // namespace

// The vertical force the pins exert on the cloth: minus everything else on
// the pinned nodes (their springs, the fluid, gravity), in double.
double pin_support_z(const Pipeline& p) {
  const Cloth& c = p.cloth(0);
  std::vector<Point> x = c.positions(), f = c.external_forces();
  std::vector<float> m = c.masses();
  const ClothParams& cp = c.params();
  double fz = 0;
  for (const Spring& s : c.springs()) {
    const bool pa = c.pinned()[s.a], pb = c.pinned()[s.b];
    if (pa == pb) continue;
    const double k = s.kind == SpringKind::Stretch ? cp.k_stretch : s.kind == SpringKind::Shear ? cp.k_shear : cp.k_bend;
    double d[3], len = 0;
    for (int a = 0; a < 3; ++a) d[a] = double(x[s.b][a]) - x[s.a][a], len += d[a] * d[a];
    len = std::sqrt(len);
    const double t = k * (len - s.rest);          // tension
    fz += (pa ? 1.0 : -1.0) * t * d[2] / len;     // on the pinned end, towards the other
  }
  for (size_t i = 0; i < x.size(); ++i)
    if (c.pinned()[i]) fz += f[i][2] + double(m[i]) * cp.gravity[2];
  return -fz;
}

TEST_F(CouplingTest, DiagnoseHammock) {
  const float areal = getenv("HM_A") ? atof(getenv("HM_A")) : 0.2f;
  const int integ = getenv("HM_I") ? atoi(getenv("HM_I")) : 1;
  const int steps = getenv("HM_N") ? atoi(getenv("HM_N")) : 400;
  Pipeline p(ctx(), hammock(areal, integ));
  double mc = 0;
  for (float q : p.cloth(0).masses()) mc += q;
  const double weight = (mc + p.fluid()->total_mass()) * 9.81;
  double vmaxf = 0, vmaxc = 0;
  for (int k = 0; k < steps; ++k) {
    StepReport r = p.step();
    vmaxf = std::max(vmaxf, r.fluid.max_speed);
    vmaxc = std::max(vmaxc, r.cloth_max_speed);
    if (k % 50 == 0)
      std::printf("step %d t %.4f dt %.2e fluid vmax %.3f cloth vmax %.3f support/weight %.4f iters %u/%u crossed %u\n", k,
                  r.time, r.fluid.dt, r.fluid.max_speed, r.cloth_max_speed, pin_support_z(p) / weight, r.fluid.density_iterations,
                  r.fluid.divergence_iterations, r.crossed);
  }
  std::printf("RESULT areal %g integ %d t %.3f vmax fluid %.3f cloth %.3f support/weight %.4f\n", areal, integ, p.time(), vmaxf, vmaxc, pin_support_z(p) / weight);
}
