#include "pipeline/plan.hpp"

#include "core/error.hpp"
#include "pipeline/seeding.hpp"
#include "pipeline/translate.hpp"
#include "stages/akinci_forces.hpp"

#include <algorithm>
#include <utility>

namespace soak {

const char* stage_name(StageId id) {
  switch (id) {
    case StageId::NeighborSearch: return "neighbor_search";
    case StageId::Boundary: return "boundary";
    case StageId::Fluid: return "fluid";
    case StageId::AkinciForces: return "akinci_forces";
    case StageId::Cloth: return "cloth";
    case StageId::ClothPorous: return "cloth_porous";
    case StageId::Coupling: return "coupling";
    case StageId::Absorption: return "absorption";
    case StageId::Emission: return "emission";
    case StageId::Diffusion: return "diffusion";
    case StageId::Lifecycle: return "lifecycle";
    case StageId::Reservoir: return "reservoir";
    case StageId::ClothContact: return "cloth_contact";
  }
  return "?";
}

bool Plan::has(StageId id) const {
  return std::any_of(stages.begin(), stages.end(), [&](const PlannedStage& s) { return s.id == id; });
}

bool Plan::has(StageId id, uint32_t cloth) const {
  return std::any_of(stages.begin(), stages.end(),
                     [&](const PlannedStage& s) { return s.id == id && s.cloth == cloth; });
}

std::string Plan::describe() const {
  std::string out;
  for (const PlannedStage& s : stages) {
    if (!out.empty()) out += ", ";
    out += stage_name(s.id);
    if (s.id == StageId::Cloth || s.id == StageId::ClothPorous || s.id == StageId::Coupling ||
        s.id == StageId::Absorption || s.id == StageId::Emission || s.id == StageId::Diffusion || s.id == StageId::Reservoir)
      out += "[" + std::to_string(s.cloth) + "]";
  }
  return out;
}

Plan plan(const SceneSpec& scene) {
  if (!scene.has_fluid && scene.cloths.empty())
    fail(SOAK_ERROR_SCENE, "the scene has neither fluid nor cloth: nothing to simulate");
  if (scene.has_fluid && scene.cloths.size() > 1)
    fail(SOAK_ERROR_SCENE, scene.cloths[1].label +
                               ": a scene with fluid couples one cloth (" + std::to_string(scene.cloths.size()) +
                               " given); more than one is not supported yet");
  Plan p;
  auto add = [&](StageId id, uint32_t cloth = 0) { p.stages.push_back({id, cloth}); };
  const bool fluid = scene.has_fluid;
  if (fluid) {
    add(StageId::NeighborSearch);
    if (std::any_of(scene.boundaries.begin(), scene.boundaries.end(), samples_points)) add(StageId::Boundary);
    add(StageId::Fluid);
    if (AkinciForces::needed(akinci_params(scene.fluid))) add(StageId::AkinciForces);
  }
  for (uint32_t i = 0; i < scene.cloths.size(); ++i) add(StageId::Cloth, i);
  if (scene.cloth_contact > 0) {  // after every cloth's step
    if (scene.cloths.size() < 2)
      fail(SOAK_ERROR_SCENE, "cloth_contact: contact between separate cloths needs two cloths or more (the scene has " +
                                 std::to_string(scene.cloths.size()) + "; a cloth's own layers: its self_collision)");
    add(StageId::ClothContact);
  }
  if (fluid && !scene.cloths.empty()) {  // two-way coupling of cloth 0 through its porous particles
    add(StageId::ClothPorous, 0);
    add(StageId::Coupling, 0);
    // a porous coupled cloth soaks the fluid up (unless its rate is 0)
    // (or Darcy's, with a permeability)
    if (scene.cloths[0].porous.on && (scene.cloths[0].porous.k_a > 0 || scene.cloths[0].porous.permeability > 0))
      add(StageId::Absorption, 0);
    // and gives its excess back (the paper's order: absorption, emission, diffusion)
    if (scene.cloths[0].porous.on && scene.cloths[0].porous.emission) add(StageId::Emission, 0);
  }
  for (uint32_t i = 0; i < scene.cloths.size(); ++i) {
    if (scene.cloths[i].porous.emission && (!fluid || i > 0))
      fail(SOAK_ERROR_SCENE, scene.cloths[i].label + ".porous.emission: a cloth gives liquid back to a fluid it is "
                                                     "coupled to, and " + scene.cloths[i].label +
                                 (fluid ? " is not the coupled cloth (cloth 0)" : " has no fluid in its scene"));
    if (scene.cloths[i].porous.permeability > 0 && (!fluid || i > 0))
      fail(SOAK_ERROR_SCENE, scene.cloths[i].label + ".porous.darcy: Darcy's law draws a fluid the cloth is "
                                                     "coupled to through it, and " + scene.cloths[i].label +
                                 (fluid ? " is not the coupled cloth (cloth 0)" : " has no fluid in its scene"));
  }
  // a dry cloth builds no porous stage
  for (uint32_t i = 0; i < scene.cloths.size(); ++i) {
    const PorousSpec& q = scene.cloths[i].porous;
    if (!q.on && !q.reservoirs.empty())
      fail(SOAK_ERROR_SCENE, q.reservoirs[0].label + ": a reservoir holds liquid in a porous cloth, and " +
                                 scene.cloths[i].label + " has no porous description");
    for (auto [set, key] : {std::pair<bool, const char*>{q.emission, "emission"}, {q.wet_contact, "wet_contact"},
                            {q.permeability > 0, "darcy"}})
      if (!q.on && set)
        fail(SOAK_ERROR_SCENE, scene.cloths[i].label + ".porous." + key + ": it acts on the liquid a porous cloth "
                               "holds, and " + scene.cloths[i].label + " has no porous description");
    if (q.on) add(StageId::Diffusion, i);
  }
  // an open domain (no container walls) lets fluid out; nozzles let it in
  const bool container = std::any_of(scene.boundaries.begin(), scene.boundaries.end(),
                                     [](const BoundarySpec& b) { return b.container; });
  if (fluid && (!container || !scene.emitters.empty())) add(StageId::Lifecycle);
  // after everything that moves liquid in a step: the held nodes are the next step's boundary condition
  for (uint32_t i = 0; i < scene.cloths.size(); ++i)
    if (!scene.cloths[i].porous.reservoirs.empty()) add(StageId::Reservoir, i);
  return p;
}

}  // namespace soak
