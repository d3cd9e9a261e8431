// Particle lifecycle on the device: nozzles that emit discs of particles,
// and outflow that removes particles leaving the search domain, booking
// their mass.  Both work on the fluid's state in place (stream compaction
// keeps the order; appended particles get the next ids), with no host round
// trip per particle.
#pragma once

#include "core/stage.hpp"
#include "core/scan.hpp"
#include "pipeline/scene.hpp"
#include "stages/dfsph.hpp"

#include <utility>
#include <vector>

namespace soak {

class Lifecycle : public Stage {
 public:
  const char* name() const override { return "lifecycle"; }
  // r: particle radius; m0: mass of an emitted particle (rounded to whole
  // quanta of the fluid's ledger); [lo, hi]: the domain.
  Lifecycle(Context& ctx, Dfsph& fluid, const std::vector<EmitterSpec>& emitters, float r, float m0,
            const float lo[3], const float hi[3]);

  // Disc of one nozzle: offsets from its centre, square lattice 2r, within radius.
  static std::vector<Point> disc(const EmitterSpec& e, float r);
  // disc()'s size, an upper bound computed without making it
  static double disc_count(const EmitterSpec& e, float r);
  // Discs a nozzle emits at most over its window with steps up to dt_max.
  static double discs(const EmitterSpec& e, float r, double dt_max);
  // Particles the emitters add over their lifetime with steps up to dt_max
  // (an upper bound: capacity).  More than 4e9 is SOAK_ERROR_SCENE.
  static uint64_t max_emitted(const std::vector<EmitterSpec>& emitters, float r, double dt_max);
  // The highest emitter speed active at time t (0 if none).
  double speed_at(double t) const;

  // After a step from t to t + dt: each active nozzle emits a disc whenever
  // its jet has advanced 2r.  Returns the particles added.
  uint32_t emit(double t, double dt);
  // Removes particles outside the domain; returns how many, and adds their
  // masses (read back compacted, summed in double in a fixed order) to
  // mass_removed.
  uint32_t remove_outside(double& mass_removed);

  // Quanta (Dfsph::quantum) the nozzles added and the outflow removed since
  // the last call, exactly, for the liquid ledger; each call zeroes its count.
  uint64_t take_quanta_added() { return std::exchange(quanta_added_, 0); }
  uint64_t take_quanta_removed() { return std::exchange(quanta_removed_, 0); }
  // Checkpoint section (LIFE): the nozzles' carry-over and their counts.
  static constexpr uint32_t kSectionVersion = 1;
  uint32_t section_tag() const override { return bytes::tag("LIFE"); }
  uint32_t section_version() const override { return kSectionVersion; }
  void save_section(std::vector<uint8_t>& out) const override;
  void load_section(const uint8_t*& p, const uint8_t* end) override;

 private:
  struct Nozzle {
    EmitterSpec spec;
    Buffer<cl_float4> disc;
    uint32_t count = 0;
    double travelled = 0;  // jet length since the last disc
    bool started = false;
  };
  Context& ctx_;
  Dfsph& fluid_;
  float r_, m0_;
  cl_float4 lo_, hi_;
  std::vector<Nozzle> nozzles_;
  Kernel emit_, flag_, gone_;
  Scan scan_;
  Buffer<cl_uint> keep_, dst_, gone_flag_, gdst_;
  Buffer<cl_float> gone_mass_;
  Buffer<cl_uint> gone_quanta_;
  uint64_t quanta_added_ = 0, quanta_removed_ = 0;
  cl_uint quanta_each_ = 0;  // an emitted particle's
};

}  // namespace soak
