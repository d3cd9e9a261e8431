// The liquid ledger: every owner of liquid (SPH particles, cloth nodes) holds
// whole quanta (Dfsph::quantum, m0 / 2^24), and every transfer moves whole
// quanta from one owner to another, so the books close as integers:
//   fluid + in cloth + left the domain + to reservoirs
//     = initial + added by nozzles + from reservoirs,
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
  // What reservoirs (stages/reservoir.hpp) gave the cloth and took from it.
  void add_reservoirs(uint64_t in, uint64_t out) { res_in_ += in, res_out_ += out; }
  // What the owners hold now; SOAK_ERROR_INTERNAL naming every term when the
  // books do not close (a transfer created or lost liquid).
  void check(uint64_t fluid, uint64_t in_cloth, uint64_t step);

  struct Report {
    double fluid = 0, in_cloth = 0, left_domain = 0, nozzles = 0, initial = 0, total = 0;  // kg
    double reservoirs = 0;  // kg, net: from them less to them
    uint64_t fluid_quanta = 0, in_cloth_quanta = 0, left_quanta = 0, nozzle_quanta = 0, initial_quanta = 0;
    uint64_t reservoir_in_quanta = 0, reservoir_out_quanta = 0;
    double quantum = 0;  // kg
    bool exact = true;   // the last check closed
  };
  Report report() const;

  // Checkpoint section payload (the pipeline frames it).
  // 2: the reservoirs' in and out
  static constexpr uint32_t kSectionVersion = 2;
  void save(std::vector<uint8_t>& out) const;
  void load(const uint8_t*& p, const uint8_t* end);

 private:
  double quantum_ = 0;
  uint64_t initial_ = 0, nozzles_ = 0, left_ = 0, fluid_ = 0, cloth_ = 0, res_in_ = 0, res_out_ = 0;
  bool closes(uint64_t fluid, uint64_t cloth) const {
    return fluid + cloth + left_ + res_out_ == initial_ + nozzles_ + res_in_;
  }
};

}  // namespace soak
