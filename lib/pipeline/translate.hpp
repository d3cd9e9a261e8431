// The scene's specs turned into the stages' parameters: what a stage needs
// to know of the scene and nothing else.  Pure host code.
#pragma once

#include "pipeline/scene.hpp"
#include "stages/absorption.hpp"
#include "stages/emission.hpp"
#include "stages/cloth.hpp"
#include "stages/coupling.hpp"
#include "stages/diffusion.hpp"
#include "stages/dfsph.hpp"

#include <string>
#include <vector>

namespace soak {

// Runs f, its soak::Error prefixed with the scene's label ("cloth: ...").
template <class F>
auto named(const std::string& label, F&& f) {
  try {
    return f();
  } catch (const Error& e) {
    fail(e.status(), label + ": " + e.what());
  }
}

// Every fluid particle's mass, rho0 (2r)^3; not a positive float: SOAK_ERROR_SCENE.
float particle_mass(const FluidSpec& fs);
AkinciForceParams akinci_params(const FluidSpec& fs);
// `container` (or null) closes the fluid; `outflow`: the lifecycle removes what leaves the domain.
DfsphParams dfsph_params(const SceneSpec& scene, const BoundarySpec* container, bool outflow);

// The cloth's parameters, with the scene's shapes as its collision shapes.
ClothParams cloth_params(const SceneSpec& scene, const ClothSpec& c);
// Its pinned nodes: the index list, then the preset's, then the box's.
std::vector<uint32_t> cloth_pins(const ClothSpec& c, const ClothMesh& mesh);
CouplingParams coupling_params(const FluidSpec& fs, const ClothSpec& c);
// A porous cloth's capacity per rest area, kg/m^2: rho0 pore_fraction thickness.
double porous_kg_per_area(const PorousSpec& p, float rho0);
DiffusionParams diffusion_params(const SceneSpec& scene, const PorousSpec& p);
AbsorptionParams absorption_params(const SceneSpec& scene, const PorousSpec& p);
EmissionParams emission_params(const SceneSpec& scene, const PorousSpec& p);
// A porous cloth's node capacities (kg at s = 1) in its mode: physical
// (rest density x pore fraction x thickness x rest area) or the paper's
// (eq. 1: the porous particles' Akinci volumes; SOAK_ERROR_SCENE without fluid).
std::vector<float> porous_capacity(const SceneSpec& scene, const ClothSpec& c, const ClothMesh& mesh);

}  // namespace soak
