// What every stage shares (docs/architecture.md, "Stages"): its name (the
// plan's stage_name, in errors and stats) and, for a stage with state that
// outlives a step, a checkpoint section of its own (a tag, a version it
// checks on load, a payload).  The pipeline builds the stages the plan names,
// keeps them in plan order and frames their sections in that order.  The
// step parts stay each stage's own named calls, which the pipeline orders:
// a coupled step interleaves the fluid's, the coupling's and the cloth's
// (pipeline/pipeline.cpp, step_coupled).
#pragma once

#include "core/bytes.hpp"  // bytes::tag, and the put / take a section's payload is written with

#include <cstdint>
#include <vector>

namespace soak {

class Stage {
 public:
  virtual ~Stage() = default;
  virtual const char* name() const = 0;
  // 0: nothing to checkpoint (the stage rebuilds what it needs from the others)
  virtual uint32_t section_tag() const { return 0; }
  virtual uint32_t section_version() const { return 0; }
  virtual void save_section(std::vector<uint8_t>& /*out*/) const {}
  // Reads exactly the payload; checks every value before it changes the state.
  virtual void load_section(const uint8_t*& /*p*/, const uint8_t* /*end*/) {}
};

}  // namespace soak
