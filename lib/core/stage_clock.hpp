// Wall time per pipeline stage.  With timing on, each lap waits for the
// queue (clFinish) so the time lands on the stage that spent it; laps fall at
// stage boundaries only, never inside a solver iteration.  Off: no waits.
#pragma once

#include "core/context.hpp"

#include <array>
#include <chrono>

namespace soak {

// The clock's slots (the timed parts of a step), in the order of soak_stage (lib/api checks it).
enum ClockSlot : size_t { kNeighbors, kDensity, kDivergence, kForces, kPressure, kIntegrate, kLifecycle, kCloth, kCoupling, kPorous, kStageCount };

template <size_t N>
class StageClock {
 public:
  explicit StageClock(Context& ctx) : ctx_(ctx) {}
  void enable(bool on) { on_ = on; }
  bool enabled() const { return on_; }
  void start() {
    if (on_) t0_ = std::chrono::steady_clock::now();
  }
  // Charges the time since the last lap (or start) to `stage`.
  void lap(size_t stage) {
    if (!on_) return;
    ctx_.finish();
    auto t = std::chrono::steady_clock::now();
    seconds_[stage] += std::chrono::duration<double>(t - t0_).count();
    t0_ = t;
  }
  const std::array<double, N>& seconds() const { return seconds_; }
  void set(const std::array<double, N>& s) { seconds_ = s; }

 private:
  Context& ctx_;
  bool on_ = false;
  std::chrono::steady_clock::time_point t0_{};
  std::array<double, N> seconds_{};
};

}  // namespace soak
