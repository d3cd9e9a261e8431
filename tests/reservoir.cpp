// Reservoirs (stages/reservoir): held nodes set to their target every step,
// against a reference; the horizontal wicking experiment through the whole
// pipeline (a strip whose end is held at s = 1 wicks as erfc, its front as
// t^0.5, at the cotton numbers) at two resolutions, with the ledger
// exact; a checkpoint that continues bitwise; bad reservoirs refused by name.
#include "stages/reservoir.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>

using namespace soak;

namespace {

class ReservoirTest : public soak_test::SoakTest {};

// A horizontal strip (length L along x, 1 cm wide, `cols` x 3 nodes, every
// node pinned: only the liquid moves) of woven cotton (D = 1.8e-5 m^2/s,
// 0.3 kg/m^2 of room, no drift); the nodes with x <= 1 mm held at s = 1.
SceneSpec strip(uint32_t cols, float L = 0.4f) {
  SceneSpec s;
  s.gravity = {0, 0, -9.81f};
  s.dt = 0.2f;
  ClothSpec c;
  c.origin = {0, 0, 0};
  c.u = {L, 0, 0};
  c.v = {0, 0.01f, 0};
  c.nu = cols, c.nv = 3;
  c.areal_density = 0.2f;
  c.pin_box = true;
  c.pin_box_min = {-1, -1, -1}, c.pin_box_max = {1, 1, 1};
  c.label = "cloths[0]";
  c.porous.on = true;
  c.porous.thickness = 0.5e-3f, c.porous.pore_fraction = 0.6f;
  c.porous.k_d = 1.8e-5f, c.porous.drift_speed = 0;
  ReservoirSpec r;
  r.min = {-1e-3f, -1, -1}, r.max = {1e-3f, 1, 1};
  r.saturation = 1;
  r.label = "cloths[0].porous.reservoirs[0]";
  c.porous.reservoirs.push_back(r);
  s.cloths.push_back(c);
  return s;
}

std::vector<double> saturation(const Pipeline& p) {
  const std::vector<float> m = p.cloth(0).liquid_mass();
  const std::vector<float>& cap = p.diffusion(0)->capacity();
  std::vector<double> s(m.size());
  for (size_t i = 0; i < m.size(); ++i) s[i] = double(m[i]) / cap[i];
  return s;
}

}  // namespace

TEST_F(ReservoirTest, HeldNodesAreSetToTheirTargetAndTheChangeIsCounted) {
  // a 6 x 4 sheet with random liquid; four nodes held at targets above and
  // below what they hold: the rest is untouched, in and out as the reference says
  const float o[3] = {0, 0, 0}, u[3] = {0.05f, 0, 0}, v[3] = {0, 0.03f, 0};
  ClothMesh mesh = make_grid_mesh(o, u, v, 6, 4);
  std::vector<uint32_t> pins(mesh.vertices.size());
  std::iota(pins.begin(), pins.end(), 0u);
  Cloth cloth(ctx(), mesh, ClothParams{}, pins);
  cloth.set_quantum(1e-9);
  std::mt19937 rng(3);
  std::vector<cl_uint> q(mesh.vertices.size());
  for (cl_uint& x : q) x = cl_uint(rng() % 100000);
  cloth.liquid_quanta().write(q);
  cloth.liquid_changed();
  const std::vector<uint32_t> nodes = {0, 7, 13, 23};
  const std::vector<cl_uint> target = {q[0] + 500, q[7] > 300 ? q[7] - 300 : 0, q[13], 4000000};
  uint64_t in = 0, out = 0;
  for (size_t k = 0; k < nodes.size(); ++k) {
    const int64_t d = int64_t(target[k]) - int64_t(q[nodes[k]]);
    (d > 0 ? in : out) += uint64_t(d > 0 ? d : -d);
  }
  Reservoir r(ctx(), cloth, nodes, target);
  const Reservoir::Flow f = r.step();
  EXPECT_EQ(f.in, in);
  EXPECT_EQ(f.out, out);
  std::vector<cl_uint> want = q;
  for (size_t k = 0; k < nodes.size(); ++k) want[nodes[k]] = target[k];
  EXPECT_EQ(cloth.liquid_quanta().to_vector(q.size()), want);
  const std::vector<float> m = cloth.masses(), liquid = cloth.liquid_mass();
  EXPECT_NEAR(liquid[23], 4000000 * 1e-9, 1e-9) << "the node's mass follows its quanta";
  EXPECT_NEAR(m[23] - liquid[23], cloth.solid_mass().to_vector(q.size())[23], 1e-7);
  // held again: nothing moves
  const Reservoir::Flow g = r.step();
  EXPECT_EQ(g.in + g.out, 0u);
}

// Horizontal wicking (the test, through the pipeline and a scene's
// reservoir): s = erfc(x / (2 sqrt(D t))), the s = 0.5 front at
// 0.954 sqrt(D t): 3.13, 6.26 and 9.90 cm after 60, 240 and 600 s (the
// issue's 3.2, 6.3, 10 cm), and t^n with n = 0.50; at 5 mm and 10 mm node
// spacing.  What the reservoir gave is what the cloth gained, and the
// continuum's amount.
TEST_F(ReservoirTest, AStripHeldAtOneEndWicksAsTheSquareRootOfTime) {
  const float L = 0.4f;
  for (uint32_t cols : {81u, 41u}) {
    Pipeline p(ctx(), strip(cols, L));
    ASSERT_NE(p.reservoir(0), nullptr);
    EXPECT_EQ(p.reservoir(0)->nodes(), 3u);
    const uint64_t start = p.ledger().report().in_cloth_quanta;
    EXPECT_GT(start, 0u) << "the held end starts full";
    auto front = [&](const std::vector<double>& s) {  // where the middle row crosses 0.5
      for (uint32_t i = 1; i < cols; ++i) {
        const double a = s[cols + i - 1], b = s[cols + i];
        if (a >= 0.5 && b < 0.5) return L / (cols - 1) * ((i - 1) + (a - 0.5) / (a - b));
      }
      return -1.0;
    };
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0, worst = 0;
    for (double mark : {60.0, 120.0, 240.0, 420.0, 600.0}) {
      while (p.time() < mark - 1e-6) p.step();
      const double x = front(saturation(p)), want = 2 * 0.476936 * std::sqrt(1.8e-5 * p.time());
      std::printf("%u nodes: t = %3.0f s: front %.2f cm (erfc %.2f cm, %+.2f %%)\n", cols, p.time(), 100 * x,
                  100 * want, 100 * (x - want) / want);
      if (mark == 60 || mark == 240 || mark == 600) worst = std::max(worst, std::fabs(x - want) / want);
      const double lx = std::log(p.time()), ly = std::log(x);
      n += 1, sx += lx, sy += ly, sxx += lx * lx, sxy += lx * ly;
    }
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    std::printf("%u nodes: front ~ t^%.4f, worst %.2f %% from erfc\n", cols, slope, 100 * worst);
    // the issue asks 5 % and n = 0.50 +- 0.03; measured 0.20 % / 0.30 % and
    // n = 0.4993 / 0.4987 (81 / 41 nodes): held at about 3x those
    EXPECT_LT(worst, 0.01);
    EXPECT_NEAR(slope, 0.5, 0.004);
    const Ledger::Report r = p.ledger().report();
    EXPECT_TRUE(r.exact);
    EXPECT_EQ(r.reservoir_out_quanta, 0u) << "a wicking strip only draws";
    EXPECT_EQ(r.in_cloth_quanta, start + r.reservoir_in_quanta);
    // what it drew against the continuum's 2 C s0 sqrt(D t / pi) per width
    // (kg), less the half cell the held nodes own from the start (C a / 2)
    const double c = 1000.0 * 0.6 * 0.5e-3, a = L / (cols - 1), drawn = r.reservoirs;
    const double want = (2 * c * std::sqrt(1.8e-5 * p.time() / M_PI) - c * a / 2) * 0.01;
    std::printf("%u nodes: drew %.5g kg (continuum less the held half cell %.5g kg, %+.2f %%)\n", cols, drawn, want,
                100 * (drawn / want - 1));
    EXPECT_NEAR(drawn, want, 0.002 * want);  // measured +0.02 % / +0.06 %
  }
}

TEST_F(ReservoirTest, ACheckpointedRunContinuesBitwise) {
  SceneSpec s = strip(41);
  Pipeline a(ctx(), s);
  for (int k = 0; k < 50; ++k) a.step();
  const std::vector<uint8_t> blob = a.save();
  for (int k = 0; k < 50; ++k) a.step();
  Pipeline b(ctx(), s);
  b.load(blob.data(), blob.size());
  for (int k = 0; k < 50; ++k) b.step();
  EXPECT_EQ(a.cloth(0).liquid_quanta().to_vector(a.cloth(0).nodes()),
            b.cloth(0).liquid_quanta().to_vector(b.cloth(0).nodes()));
  EXPECT_EQ(a.ledger().report().reservoir_in_quanta, b.ledger().report().reservoir_in_quanta);
  EXPECT_TRUE(b.ledger().report().exact);
}

TEST_F(ReservoirTest, BadReservoirsAreRefusedByName) {
  soak_test::ExpectErrors quiet;
  auto refused = [&](SceneSpec s, const std::string& what) {
    try {
      Pipeline p(ctx(), s);
      ADD_FAILURE() << "accepted: " << what;
    } catch (const Error& e) {
      EXPECT_EQ(e.status(), SOAK_ERROR_SCENE) << e.what();
      EXPECT_NE(std::string(e.what()).find("cloths[0].porous.reservoirs[0]"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  SceneSpec s = strip(21);
  s.cloths[0].porous.reservoirs[0].min = {0.1f, 0.1f, 0.1f};
  s.cloths[0].porous.reservoirs[0].max = {0.2f, 0.2f, 0.2f};
  refused(s, "holds no node");
  s = strip(21);
  s.cloths[0].porous.reservoirs[0].saturation = 1.5f;  // s_max is 1.18
  refused(s, "outside [0, s_max");
  s = strip(21);
  s.cloths[0].porous.on = false;
  refused(s, "no porous description");
}
