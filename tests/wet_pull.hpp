// The press-and-pull protocol of the wet adhesion tests (docs/porous.md "Wet
// contact"), shared by ClothTest (two layers of one cloth, self-collision)
// and ClothContactTest (two separate cloths): two wet 11 x 11 sheets (0.2 m,
// 2 cm spacing, 0.2 kg/m^2 of fabric + 0.3 kg/m^2 of water at s = 1), the
// upper pinned 3d above the lower, d = 1.5 cm.  No gravity: a force on the
// lower sheet presses it against the upper one (0.2 s), then pulls it away
// with its wet weight (0.3 s).  lift: gravity, the lower held up by twice its
// weight for the press, then the upper's pins rise 1.5 cm at 5 cm/s.
#pragma once

#include "stages/cloth.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <utility>

namespace soak_test {

constexpr float kWetPullDistance = 0.015f;

// The sheets' parameters (XPBD), with the upper's lift when lifted.
inline soak::ClothParams wet_pull_params(float adhesion, bool lift, bool upper) {
  soak::ClothParams p;
  p.integrator = soak::ClothIntegrator::Xpbd;
  p.k_stretch = 500, p.k_shear = 50, p.k_bend = 1;
  p.substeps = 10;
  p.thickness = 0.005f;
  p.gravity[2] = lift ? -9.81f : 0.0f;
  p.adhesion = adhesion;
  if (lift && upper) {
    soak::ClothParams::PinWindow w;
    w.start = 0.2, w.end = 0.5, w.v[2] = 0.05f;
    p.pin_motion.push_back(w);
  }
  return p;
}

// push(sign) sets the lower sheet's force to sign x its wet weight; run(steps)
// steps 1 ms at a time; centres() gives (upper centre z, lower centre z).
// Returns how far the lower sheet's centre moved away after the press, or
// (lift) the gap between the centres.
template <class Push, class Run, class Centres>
double press_and_pull(Push push, Run run, Centres centres, bool lift) {
  const double d = kWetPullDistance;
  push(lift ? 2.0f : 1.0f);  // with gravity: its weight up, net
  run(200);
  const double pressed = centres().second;
  EXPECT_NEAR(0.5 - pressed, d, 0.2 * d) << "the press did not bring the sheets together";
  push(lift ? 0.0f : -1.0f);  // lifted: only its weight pulls it off
  run(300);
  const std::pair<double, double> z = centres();
  return lift ? z.first - z.second : pressed - z.second;
}

// The assertions on pull(adhesion, saturation, lift): pulled by its
// own wet weight (4.9 Pa), the lower sheet stays at 6 Pa of adhesion and
// comes off at 4 Pa, without adhesion and dry at 6 Pa; lifted, it rises with
// the upper one at 6 Pa (the gap stays d) and is left behind without or dry.
template <class Pull>
void expect_pulled(Pull pull) {
  const double holds = pull(6.0f, 1.0f, false), weak = pull(4.0f, 1.0f, false);
  const double off = pull(0.0f, 1.0f, false), dry = pull(6.0f, 0.0f, false);
  std::printf("pulled for 0.3 s after the press: 6 Pa wet %.5f m, 4 Pa wet %.4f m, no adhesion %.4f m, 6 Pa dry %.4f m "
              "(free 0.441)\n", holds, weak, off, dry);
  EXPECT_LT(holds, 5e-5);  // measured 1e-5 (two cloths) and 0 (one cloth's layers)
  EXPECT_GT(weak, 0.05);
  EXPECT_GT(off, 0.3);
  EXPECT_GT(dry, 0.3);
}
template <class Pull>
void expect_lifted(Pull pull) {
  const double d = kWetPullDistance;
  const double holds = pull(6.0f, 1.0f, true), off = pull(0.0f, 1.0f, true), dry = pull(6.0f, 0.0f, true);
  std::printf("gap between the centres after the lift: 6 Pa wet %.4f m, no adhesion %.4f m, 6 Pa dry %.4f m "
              "(d = %.3f)\n", holds, off, dry, d);
  EXPECT_NEAR(holds, d, 0.05 * d);  // measured d to 0.1 mm
  EXPECT_GT(off, 10 * d);
  EXPECT_GT(dry, 10 * d);
}

}  // namespace soak_test
