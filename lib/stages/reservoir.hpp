// Reservoirs: nodes of a porous cloth held at a saturation, a Dirichlet
// condition on the liquid (the end of a strip dipped in a bath that never
// runs dry: the horizontal wicking, or Washburn, experiment).  After each
// committed step every held node is set to round(s_r C_i / q) whole quanta;
// what that adds or takes is booked in the ledger as from or to the
// reservoirs, so fluid + in cloth + left + to reservoirs = initial + nozzles +
// from reservoirs still closes exactly.  The liquid comes and goes at the
// node's velocity (a source moving with the cloth).  docs/porous.md.
#pragma once

#include "core/stage.hpp"
#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "stages/cloth.hpp"

#include <cstdint>
#include <vector>

namespace soak {

class Reservoir : public Stage {
 public:
  const char* name() const override { return "reservoir"; }
  // nodes: distinct node indices; target: each one's held content in whole quanta.
  Reservoir(Context& ctx, Cloth& cloth, const std::vector<uint32_t>& nodes, const std::vector<cl_uint>& target);

  struct Flow {
    uint64_t in = 0, out = 0;  // quanta the reservoirs gave the nodes, and took from them
  };
  // Holds every node at its target (one kernel, one readback of the held
  // nodes' changes) and recomputes the cloth's masses.
  Flow step();
  size_t nodes() const { return n_; }

 private:
  Cloth& cloth_;
  size_t n_;
  Buffer<cl_uint> nodes_, target_;
  Buffer<cl_long> delta_;
  Kernel hold_;
};

}  // namespace soak
