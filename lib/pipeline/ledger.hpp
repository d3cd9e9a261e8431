// The liquid ledger: every owner of liquid (SPH particles, cloth nodes) holds
// whole quanta (Dfsph::quantum, m0 / 2^24), and every transfer moves whole
// quanta from one owner to another, so the books close as integers:
//   fluid + in cloth + left the domain = initial + added by nozzles,
// bit-exact, checked after every step (a named failure if not).  libWetCloth
// instead rescales volumes by old sum / new sum after each transfer, which
// hides local errors.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace soak {

class Ledger {
 public:
  // The books open with what the solver holds at its start.
  void open(double quantum, uint64_t fluid, uint64_t in_cloth);
  void add_from_nozzles(uint64_t quanta) { nozzles_ += quanta; }
  void add_left_domain(uint64_t quanta) { left_ += quanta; }
  // What the owners hold now; SOAK_ERROR_INTERNAL naming every term when the
  // books do not close (a transfer created or lost liquid).
  void check(uint64_t fluid, uint64_t in_cloth, uint64_t step);

  struct Report {
    double fluid = 0, in_cloth = 0, left_domain = 0, nozzles = 0, initial = 0, total = 0;  // kg
    uint64_t fluid_quanta = 0, in_cloth_quanta = 0, left_quanta = 0, nozzle_quanta = 0, initial_quanta = 0;
    double quantum = 0;  // kg
    bool exact = true;   // the last check closed
  };
  Report report() const;

  // Checkpoint section payload (the pipeline frames it).
  static constexpr uint32_t kSectionVersion = 1;
  void save(std::vector<uint8_t>& out) const;
  void load(const uint8_t*& p, const uint8_t* end);

 private:
  double quantum_ = 0;
  uint64_t initial_ = 0, nozzles_ = 0, left_ = 0, fluid_ = 0, cloth_ = 0;
};

}  // namespace soak
