// Contact between separate cloths (stages/cloth_contact): one pass against a
// double reference of the same rule; momentum and the mass-weighted centre
// kept by it; a sheet dropped on another rests on it, of another resolution
// too, and falls through without contact; two wet separate sheets pressed
// together stay together where adhesion beats their pull and part without it
// or dry (the test, which ClothTest runs on two layers of one cloth);
// a step too fast for the distance and bad distances are refused by name.
#include "stages/cloth_contact.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "wet_pull.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>

using namespace soak;
using Vec = Eigen::Vector3d;

namespace {

class ClothContactTest : public soak_test::SoakTest {};

Vec vec(const Point& p) { return Vec(p[0], p[1], p[2]); }

// a third of each triangle's area to each corner (the cloth's own rule)
std::vector<float> node_areas(const ClothMesh& m) {
  std::vector<float> a(m.vertices.size(), 0.0f);
  for (const auto& t : m.triangles) {
    Vec e1 = vec(m.vertices[t[1]]) - vec(m.vertices[t[0]]), e2 = vec(m.vertices[t[2]]) - vec(m.vertices[t[0]]);
    for (uint32_t k : t) a[k] += float(0.5 * e1.cross(e2).norm() / 3);
  }
  return a;
}

// A porous-looking cloth: capacity 0.3 kg/m^2 x area, filled to `s`.
void wet(Cloth& c, const ClothMesh& m, float s) {
  std::vector<float> cap = node_areas(m), liquid(cap.size());
  for (size_t k = 0; k < cap.size(); ++k) cap[k] *= 0.3f, liquid[k] = s * cap[k];
  c.set_capacity(cap);
  c.set_liquid_mass(liquid);
}

struct Node {
  Vec x, v;
  double w, s, area, p, reach, mu;
  uint32_t owner;
};

// The stage's rule in double, every pair of nodes of different cloths.
void reference(std::vector<Node>& n, double d, double h) {
  const size_t N = n.size();
  std::vector<uint32_t> contacts(N, 0), films(N, 0);
  auto film = [&](size_t i, size_t j, double len) {
    return len < d + std::min(n[i].reach, n[j].reach) && n[i].w + n[j].w > 0 && std::min(n[i].s, n[j].s) > 0 &&
           std::min(n[i].p, n[j].p) > 0;
  };
  for (size_t i = 0; i < N; ++i)
    for (size_t j = 0; j < N; ++j) {
      if (n[i].owner == n[j].owner) continue;
      const double len = (n[i].x - n[j].x).norm();
      if (len < d && n[i].w + n[j].w > 0) ++contacts[i];
      if (film(i, j, len)) ++films[i];
    }
  std::vector<Node> out = n;
  for (size_t i = 0; i < N; ++i) {
    if (!(n[i].w > 0)) continue;
    for (size_t j = 0; j < N; ++j) {
      if (n[i].owner == n[j].owner) continue;
      const Vec e = n[i].x - n[j].x;
      const double len = e.norm();
      const Vec nrm = e / len;
      if (len < d) {
        const double share = n[i].w / (n[i].w + n[j].w) / std::max(contacts[i], contacts[j]);
        out[i].x += share * (d - len) * nrm;
        const Vec vr = n[i].v - n[j].v;
        const double vrel = vr.dot(nrm);
        if (vrel < 0) out[i].v -= share * vrel * nrm;
        const Vec vt = vr - vrel * nrm;
        const double t = vt.norm(), normal = share * (std::max(-vrel, 0.0) + (d - len) / h);
        if (t > 0) out[i].v -= std::min(share * t, std::sqrt(n[i].mu * n[j].mu) * normal) * vt / t;
      }
      if (film(i, j, len)) {
        const double a = 0.5 * (n[i].area / films[i] + n[j].area / films[j]);
        const double cap = h * std::min(n[i].p, n[j].p) * std::min(n[i].s, n[j].s) * a;
        const double sep = (n[i].v - n[j].v).dot(nrm);
        const double c = std::max(films[i], films[j]);
        const double need = (std::max(sep, 0.0) + std::max(len - d, 0.0) / h) / ((n[i].w + n[j].w) * c);
        const double J = std::min(need, cap);
        out[i].v -= n[i].w * J * nrm;
        const Vec vt = n[i].v - n[j].v - sep * nrm;
        const double t = vt.norm();
        if (len >= d && t > 0)
          out[i].v -= std::min(n[i].w / (n[i].w + n[j].w) / c * t, std::sqrt(n[i].mu * n[j].mu) * n[i].w * J) * vt / t;
      }
    }
  }
  n = out;
}

ClothParams sheet_params(float adhesion = 0.0f) {
  ClothParams p;
  p.integrator = ClothIntegrator::Xpbd;
  p.k_stretch = 500, p.k_shear = 50, p.k_bend = 1;
  p.thickness = 0.005f;
  p.adhesion = adhesion;
  return p;
}

}  // namespace

// Two jittered sheets 1 cm apart, some nodes within d = 1.5 cm of the other
// sheet's, some within the adhesion reach beyond it, random velocities, a few
// pinned nodes, wet at different saturations and pressures: one pass.
TEST_F(ClothContactTest, OnePassMatchesTheDoubleReference) {
  const float u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0}, o0[3] = {0, 0, 0}, o1[3] = {0.004f, 0.003f, 0.01f};
  ClothMesh m0 = make_grid_mesh(o0, u, v, 8, 8), m1 = make_grid_mesh(o1, u, v, 9, 7);
  ClothParams p0 = sheet_params(6.0f), p1 = sheet_params(9.0f);
  p0.adhesion_reach = 0.006f, p1.adhesion_reach = 0.004f;
  p0.friction = 0.2f, p1.friction = 0.5f;
  Cloth c0(ctx(), m0, p0, {0, 5}), c1(ctx(), m1, p1, {62});
  wet(c0, m0, 0.8f);
  wet(c1, m1, 0.5f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jit(-0.004f, 0.004f), vel(-0.5f, 0.5f);
  std::vector<Node> ref;
  Cloth* cloths[2] = {&c0, &c1};
  const ClothMesh* meshes[2] = {&m0, &m1};
  for (uint32_t c = 0; c < 2; ++c) {
    std::vector<Point> x = meshes[c]->vertices, vv(x.size());
    for (size_t k = 0; k < x.size(); ++k) {
      for (int a = 0; a < 3; ++a) x[k][a] += jit(rng), vv[k][a] = vel(rng);
      if (cloths[c]->pinned()[k]) vv[k] = {0, 0, 0};
    }
    cloths[c]->set_state(x, vv);
    const std::vector<float> m = cloths[c]->masses(), liq = cloths[c]->liquid_mass(), area = node_areas(*meshes[c]);
    for (size_t k = 0; k < x.size(); ++k) {
      const double cap = 0.3 * double(area[k]);
      ref.push_back({vec(x[k]), vec(vv[k]), cloths[c]->pinned()[k] ? 0.0 : 1.0 / m[k],
                     std::clamp(double(liq[k]) / cap, 0.0, 1.0), area[k], cloths[c]->params().adhesion,
                     cloths[c]->adhesion_reach(), cloths[c]->params().friction, c});
    }
  }
  const float d = 0.015f, h = 2e-3f;
  ClothContact contact(ctx(), {&c0, &c1}, {&m0, &m1}, ClothContactParams{d});
  contact.step(h, {0.0, 0.0});
  const ClothContactStats st = contact.stats();
  const std::vector<Node> before = ref;
  reference(ref, d, h);
  double dx_max = 0, dv_max = 0, ex = 0, ev = 0;
  size_t k = 0;
  for (Cloth* c : cloths) {
    const std::vector<Point> x = c->positions(), vv = c->velocities();
    for (size_t i = 0; i < x.size(); ++i, ++k) {
      ex = std::max(ex, (vec(x[i]) - ref[k].x).norm());
      ev = std::max(ev, (vec(vv[i]) - ref[k].v).norm());
      dx_max = std::max(dx_max, (ref[k].x - before[k].x).norm());
      dv_max = std::max(dv_max, (ref[k].v - before[k].v).norm());
    }
  }
  std::printf("%llu contacts, %llu films; largest change %.3g m, %.3g m/s; off the reference by %.3g and %.3g of it\n",
              (unsigned long long)st.contacts, (unsigned long long)st.films, dx_max, dv_max, ex / dx_max,
              ev / dv_max);
  EXPECT_GT(st.contacts, 20u);
  EXPECT_GT(st.films, 20u);
  EXPECT_LT(ex, 1e-5 * dx_max);  // measured 1.5e-6 (float positions)
  EXPECT_LT(ev, 1e-6 * dv_max);  // measured 2.4e-7
}

// No pins: the pass changes neither the momentum nor the mass-weighted centre
// (each pair's push and pull equal and opposite).
TEST_F(ClothContactTest, MomentumAndTheCentreOfMassAreKept) {
  const float u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0}, o0[3] = {0, 0, 0}, o1[3] = {0.003f, 0.005f, 0.008f};
  ClothMesh m0 = make_grid_mesh(o0, u, v, 8, 8), m1 = make_grid_mesh(o1, u, v, 10, 9);
  Cloth c0(ctx(), m0, sheet_params(5.0f), {}), c1(ctx(), m1, sheet_params(5.0f), {});
  wet(c0, m0, 1.0f);
  wet(c1, m1, 0.7f);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> jit(-0.003f, 0.003f), vel(-0.5f, 0.5f);
  Cloth* cloths[2] = {&c0, &c1};
  const ClothMesh* meshes[2] = {&m0, &m1};
  for (int c = 0; c < 2; ++c) {
    std::vector<Point> x = meshes[c]->vertices, vv(x.size());
    for (size_t k = 0; k < x.size(); ++k)
      for (int a = 0; a < 3; ++a) x[k][a] += jit(rng), vv[k][a] = vel(rng);
    cloths[c]->set_state(x, vv);
  }
  auto state = [&](std::vector<double>& m, std::vector<Vec>& x, std::vector<Vec>& vv) {
    m.clear(), x.clear(), vv.clear();
    for (Cloth* c : cloths) {
      for (float mk : c->masses()) m.push_back(mk);
      for (const Point& q : c->positions()) x.push_back(vec(q));
      for (const Point& q : c->velocities()) vv.push_back(vec(q));
    }
  };
  std::vector<double> m;
  std::vector<Vec> xa, va, xb, vb;
  state(m, xa, va);
  ClothContact contact(ctx(), {&c0, &c1}, {&m0, &m1}, ClothContactParams{0.015f});
  contact.step(2e-3f, {0.0, 0.0});
  state(m, xb, vb);
  const ClothContactStats st = contact.stats();
  // the change of the momentum and of sum m x, against what the pass moved (sum m |dv|, sum m |dx|)
  Vec dp = Vec::Zero(), dmx = Vec::Zero();
  double moved_v = 0, moved_x = 0;
  for (size_t k = 0; k < m.size(); ++k) {
    dp += m[k] * (vb[k] - va[k]), dmx += m[k] * (xb[k] - xa[k]);
    moved_v += m[k] * (vb[k] - va[k]).norm(), moved_x += m[k] * (xb[k] - xa[k]).norm();
  }
  std::printf("%llu contacts, %llu films: momentum changed by %.3g of the %.3g kg m/s moved, sum m x by %.3g of the "
              "%.3g kg m moved\n",
              (unsigned long long)st.contacts, (unsigned long long)st.films, dp.norm() / moved_v, moved_v,
              dmx.norm() / moved_x, moved_x);
  EXPECT_GT(st.contacts, 20u);
  EXPECT_GT(st.films, 20u);
  EXPECT_LT(dp.norm(), 3e-8 * moved_v);  // measured 6.3e-9
  EXPECT_LT(dmx.norm(), 1e-6 * moved_x);  // measured 2.8e-7
}

namespace {

// Both cloths' steps, then the contact, as the pipeline runs them.
struct Pair {
  Cloth &a, &b;
  ClothContact* contact;
  double t = 0;
  void run(int steps, float dt) {
    for (int s = 0; s < steps; ++s, t += dt) {
      a.set_time(t), b.set_time(t);
      const double va = a.step(dt).max_speed, vb = b.step(dt).max_speed;
      if (contact) contact->step(dt, {va, vb});
    }
  }
};

// A 0.1 m sheet (n x n nodes, free) dropped from 3 cm onto a 0.2 m sheet of
// 15 x 15 nodes pinned on its edges, gravity, 0.6 s at dt = 1 ms; returns the
// upper sheet's centre height above the lower one's, and its nodes' closest
// distance to the lower sheet's nodes at the end.
struct Drop {
  double centre_gap, closest, speed;
};
Drop drop(Context& ctx, uint32_t n, bool contact_on) {
  const float d = 0.012f;
  const float U[3] = {0.2f, 0, 0}, V[3] = {0, 0.2f, 0}, lo[3] = {-0.1f, -0.1f, 0}, u[3] = {0.1f, 0, 0},
              v[3] = {0, 0.1f, 0}, up[3] = {-0.05f, -0.05f, 0.03f};
  ClothMesh m0 = make_grid_mesh(lo, U, V, 15, 15), m1 = make_grid_mesh(up, u, v, n, n);
  ClothParams p = sheet_params();
  p.k_stretch = 2000, p.k_shear = 200;
  p.air_damping = 0.5f;
  Cloth c0(ctx, m0, p, pin_preset(m0, "all_edges")), c1(ctx, m1, p, {});
  std::unique_ptr<ClothContact> contact;
  if (contact_on) contact = std::make_unique<ClothContact>(ctx, std::vector<Cloth*>{&c0, &c1},
                                                           std::vector<const ClothMesh*>{&m0, &m1}, ClothContactParams{d});
  Pair pr{c0, c1, contact.get()};
  pr.run(600, 1e-3f);
  const std::vector<Point> x0 = c0.positions(), x1 = c1.positions(), v1 = c1.velocities();
  Drop r{vec(x1[(n / 2) * n + n / 2])[2] - vec(x0[7 * 15 + 7])[2], INFINITY, 0};
  for (size_t i = 0; i < x1.size(); ++i) {
    for (const Point& q : x0) r.closest = std::min(r.closest, (vec(x1[i]) - vec(q)).norm());
    r.speed = std::max(r.speed, vec(v1[i]).norm());
  }
  return r;
}

}  // namespace

// The upper sheet lands and rests on the lower one, with its nodes at a spacing
// of 1.25 cm and of 0.91 cm (finer than the lower's 1.43 cm, so its nodes meet
// the lower sheet between its nodes); without contact it falls through.
// (Both sheets still sway at 0.03-0.08 m/s at 0.6 s; with contact, by 4.8 s
// the upper one is at 0.011 / 0.027 m/s, the lower one at 0.008 / 0.015.)
TEST_F(ClothContactTest, ASheetDroppedOnAnotherRestsOnIt) {
  const double d = 0.012;
  for (uint32_t n : {9u, 12u}) {
    const Drop on = drop(ctx(), n, true), off = drop(ctx(), n, false);
    std::printf("%u x %u nodes: with contact the centre rests %.4f m above the lower one's (closest node pair %.4f m, "
                "fastest node %.3f m/s); without, %.4f m\n",
                n, n, on.centre_gap, on.closest, on.speed, off.centre_gap);
    EXPECT_NEAR(on.centre_gap, d, 0.2 * d);
    EXPECT_GT(on.closest, 0.8 * d);
    EXPECT_LT(off.centre_gap, -0.1);
  }
}

namespace {

// soak_test::press_and_pull (wet_pull.hpp) with two cloths, in contact at
// d = 1.5 cm.
double pull_apart(Context& ctx, float adhesion, float saturation, bool lift = false) {
  const float d = soak_test::kWetPullDistance;
  const float u[3] = {0.2f, 0, 0}, v[3] = {0, 0.2f, 0};
  const float top[3] = {-0.1f, -0.1f, 0.5f}, low[3] = {-0.1f, -0.1f, 0.5f - 3 * d};
  ClothMesh up = make_grid_mesh(top, u, v, 11, 11), down = make_grid_mesh(low, u, v, 11, 11);
  std::vector<uint32_t> pins(up.vertices.size());
  for (uint32_t k = 0; k < pins.size(); ++k) pins[k] = k;
  Cloth a(ctx, up, soak_test::wet_pull_params(adhesion, lift, true), pins);
  Cloth b(ctx, down, soak_test::wet_pull_params(adhesion, lift, false), {});
  wet(a, up, saturation);
  wet(b, down, saturation);
  const std::vector<float> area = node_areas(down);
  auto push = [&](float sign) {
    std::vector<cl_float4> f(b.nodes(), cl_float4{{0, 0, 0, 0}});
    for (size_t k = 0; k < f.size(); ++k) f[k].s[2] = sign * (0.2f + 0.3f * saturation) * area[k] * 9.81f;
    b.external_force().write(f);
  };
  ClothContact contact(ctx, {&a, &b}, {&up, &down}, ClothContactParams{d});
  Pair pr{a, b, &contact};
  auto run = [&](int steps) { pr.run(steps, 1e-3f); };
  auto centres = [&] { return std::pair<double, double>(a.positions()[60][2], b.positions()[60][2]); };
  return soak_test::press_and_pull(push, run, centres, lift);
}

}  // namespace

// The wet adhesion test with two separate cloths: pulled by its own
// wet weight (4.9 Pa), the lower sheet stays at 6 Pa of adhesion, comes off
// at 4 Pa or none, and dry at 6 Pa.
TEST_F(ClothContactTest, TwoSeparateWetSheetsStayTogetherWhereAdhesionBeatsTheirPull) {
  soak_test::expect_pulled([&](float adhesion, float s, bool lift) { return pull_apart(ctx(), adhesion, s, lift); });
}

// Lifted slowly by the upper sheet's pins, the wet lower one rises with it at
// 6 Pa and is left behind without adhesion or dry.
TEST_F(ClothContactTest, AWetSheetLiftedSlowlyCarriesASeparateOneStuckUnderIt) {
  soak_test::expect_lifted([&](float adhesion, float s, bool lift) { return pull_apart(ctx(), adhesion, s, lift); });
}

// A distance that is not > 0, one a node of the other cloth would slip
// through (below its largest triangle's circumradius), fewer than two
// cloths, and a step whose relative motion passes the distance are refused,
// each saying why.
TEST_F(ClothContactTest, BadDistancesAndTooFastStepsAreRefused) {
  const float u[3] = {0.1f, 0, 0}, v[3] = {0, 0.1f, 0}, o0[3] = {0, 0, 0}, o1[3] = {0, 0, 0.02f};
  ClothMesh m0 = make_grid_mesh(o0, u, v, 11, 11), m1 = make_grid_mesh(o1, u, v, 6, 6);  // 1 cm and 2 cm spacing
  EXPECT_NEAR(max_circumradius(m0), 0.01 * std::sqrt(0.5), 1e-7);
  Cloth c0(ctx(), m0, sheet_params(), {}), c1(ctx(), m1, sheet_params(), {});
  auto refused = [&](std::vector<Cloth*> cs, std::vector<const ClothMesh*> ms, float d, const char* says) {
    try {
      ClothContact c(ctx(), cs, ms, ClothContactParams{d});
      ADD_FAILURE() << "distance " << d << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
    }
  };
  refused({&c0, &c1}, {&m0, &m1}, 0.0f, "distance must be finite and > 0");
  refused({&c0, &c1}, {&m0, &m1}, -0.01f, "distance must be finite and > 0");
  refused({&c0, &c1}, {&m0, &m1}, NAN, "distance must be finite and > 0");
  refused({&c0, &c1}, {&m0, &m1}, 0.012f, "circumradius of cloths[1]'s largest triangle");  // 2 cm grid: 1.41 cm
  refused({&c0}, {&m0}, 0.02f, "two cloths or more");
  ClothContact ok(ctx(), {&c0, &c1}, {&m0, &m1}, ClothContactParams{0.015f}, {"lower", "upper"});
  ok.step(1e-3f, {5.0, 9.0});  // 1.4 cm in the step: within 1.5 cm
  try {
    ok.step(1e-3f, {6.0, 9.5});  // 1.55 cm
    ADD_FAILURE() << "a step beyond the distance was accepted";
  } catch (const StepTooLarge& e) {
    EXPECT_EQ(e.check(), "cloth_contact");
    EXPECT_NE(std::string(e.what()).find("lower and upper may have moved up to 0.0155 m past each other"),
              std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("beyond the 0.015 m contact distance"), std::string::npos) << e.what();
  }
  // the same speeds with the cloths 1 m apart: nothing to pass
  std::vector<Point> far = m1.vertices;
  for (Point& q : far) q[2] += 1.0f;
  c1.set_state(far, std::vector<Point>(far.size(), Point{0, 0, 0}));
  EXPECT_NO_THROW(ok.step(1e-3f, {6.0, 9.5}));
}

