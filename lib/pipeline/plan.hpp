// Which stages a scene builds, decided from the scene alone (no device, no
// sampling), in the order a step runs them: neighbour search, boundary,
// fluid, Akinci forces, each cloth, the coupled cloth's porous particles and
// the coupling, absorption into it, emission out of it, diffusion in each porous cloth, lifecycle.  With a coupled cloth the fluid, coupling and
// cloth interleave within the step (stages/coupling.hpp); the list keeps
// this order.  The Pipeline builds what the plan names and nothing else.
#pragma once

#include "pipeline/scene.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace soak {

enum class StageId : uint8_t {
  NeighborSearch,  // with fluid: the grid every point set shares
  Boundary,        // with fluid and a boundary that gives samples
  Fluid,           // DFSPH, with fluid
  AkinciForces,    // surface tension, adhesion, boundary friction: any coefficient set
  Cloth,           // one per cloth
  ClothPorous,     // the coupled cloth's porous particles: fluid and a cloth
  Coupling,        // the fluid-cloth exchange, with them
  Absorption,      // fluid into the coupled cloth: with a porous desc and absorption_rate > 0
  Emission,        // the coupled cloth's excess liquid back into the fluid: with porous.emission
  Diffusion,       // liquid spreading inside a cloth: one per cloth with a porous desc
  Lifecycle,       // outflow and nozzles: fluid with emitters or an open domain (no container)
  Reservoir,       // nodes held at a saturation: one per porous cloth with reservoirs
  ClothContact,    // contact between separate cloths: cloth_contact set, two cloths or more, no fluid
};

const char* stage_name(StageId id);  // "neighbor_search", "boundary", ...

struct PlannedStage {
  StageId id;
  uint32_t cloth = 0;  // Cloth, ClothPorous, Coupling, Absorption, Emission, Diffusion, Reservoir: the cloth's index
};

struct Plan {
  std::vector<PlannedStage> stages;  // in step order
  bool has(StageId id) const;
  bool has(StageId id, uint32_t cloth) const;
  // "neighbor_search, boundary, fluid, cloth[0], cloth_porous[0], coupling[0]"
  std::string describe() const;
};

// A scene with neither fluid nor cloth, or fluid with more than one cloth,
// is SOAK_ERROR_SCENE.
Plan plan(const SceneSpec& scene);

}  // namespace soak
