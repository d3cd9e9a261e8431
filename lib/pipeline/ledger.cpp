#include "pipeline/ledger.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"

namespace soak {

void Ledger::open(double quantum, uint64_t fluid, uint64_t in_cloth) {
  quantum_ = quantum;
  initial_ = fluid + in_cloth;
  nozzles_ = left_ = res_in_ = res_out_ = 0;
  fluid_ = fluid, cloth_ = in_cloth;
}

void Ledger::check(uint64_t fluid, uint64_t in_cloth, uint64_t step) {
  fluid_ = fluid, cloth_ = in_cloth;
  // unsigned sums: wrap-around would need 2^64 quanta (2^40 particle masses)
  if (closes(fluid, in_cloth)) return;
  fail(SOAK_ERROR_INTERNAL, "liquid ledger: after step " + std::to_string(step) + " the fluid holds " +
                                std::to_string(fluid) + " quanta, the cloth " + std::to_string(in_cloth) + ", " +
                                std::to_string(left_) + " left the domain and reservoirs took " +
                                std::to_string(res_out_) + ", but the run began with " + std::to_string(initial_) +
                                ", the nozzles added " + std::to_string(nozzles_) + " and reservoirs gave " +
                                std::to_string(res_in_) +
                                ": a transfer created or lost liquid (a library defect; please report it)");
}

Ledger::Report Ledger::report() const {
  Report r;
  r.quantum = quantum_;
  r.fluid_quanta = fluid_, r.in_cloth_quanta = cloth_, r.left_quanta = left_, r.nozzle_quanta = nozzles_;
  r.initial_quanta = initial_;
  r.reservoir_in_quanta = res_in_, r.reservoir_out_quanta = res_out_;
  r.reservoirs = (double(res_in_) - double(res_out_)) * quantum_;
  r.fluid = double(fluid_) * quantum_;
  r.in_cloth = double(cloth_) * quantum_;
  r.left_domain = double(left_) * quantum_;
  r.nozzles = double(nozzles_) * quantum_;
  r.initial = double(initial_) * quantum_;
  r.total = double(fluid_ + cloth_) * quantum_;
  r.exact = closes(fluid_, cloth_);
  return r;
}

void Ledger::save(std::vector<uint8_t>& out) const {
  bytes::put(out, quantum_);
  for (uint64_t v : {initial_, nozzles_, left_, fluid_, cloth_, res_in_, res_out_}) bytes::put(out, v);
}

void Ledger::load(const uint8_t*& p, const uint8_t* end) {
  double q = 0;
  uint64_t v[7] = {};
  bytes::take(p, end, q);
  for (uint64_t& x : v) bytes::take(p, end, x);
  bytes::check_value(bytes::finite(q) && q >= 0, "ledger quantum");
  bytes::check_value(v[3] + v[4] + v[2] + v[6] == v[0] + v[1] + v[5], "ledger (its books do not close)");
  quantum_ = q;
  initial_ = v[0], nozzles_ = v[1], left_ = v[2], fluid_ = v[3], cloth_ = v[4], res_in_ = v[5], res_out_ = v[6];
}

}  // namespace soak
