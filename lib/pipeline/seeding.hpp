// Host sampling of a scene, once, before a stage is built: boundary shapes
// into Akinci samples, fluid blocks into 2r lattices less the sites too close
// to a boundary (quiet start), cloth meshes, and the search domain around
// all of it.  Pure host code: no OpenCL calls.
#pragma once

#include "pipeline/scene.hpp"
#include "stages/cloth.hpp"

#include <string>
#include <utility>
#include <vector>

namespace soak {

constexpr float kQuietGap = 2.2f;    // fluid-to-boundary-sample distance that starts at rho0 (tests/boundary.cpp)
constexpr float kWallOffset = 1.2f;  // container walls sit this many r outside their box: gap 2.2r from the first layer

// Whether sampling `b` gives any point (every shape does but an empty mesh).
bool samples_points(const BoundarySpec& b);

// Fluid lattice of one block: spacing 2r from min + r, inside [min, max].
std::vector<Point> sample_block(const BlockSpec& b, float r);

// The cloth's mesh: its generated grid, or its own triangles.
ClothMesh cloth_mesh(const ClothSpec& c);

// Every boundary sampled at `spacing` (a container 1.2 r outside its box),
// in scene order; errors name the boundary.
struct BoundarySamples {
  std::vector<Point> points;
  std::vector<std::pair<size_t, const std::string*>> sampled_by;  // (end of its points, label) per boundary
  const BoundarySpec* container = nullptr;                        // at most one, else SOAK_ERROR_SCENE
};
BoundarySamples sample_boundaries(const SceneSpec& scene, float r, float spacing);

// The blocks' sites less those within 2.2 r of a boundary sample or of a
// cloth's porous particles at rest, or inside an obstacle.
struct FluidSites {
  std::vector<Point> x, v;
};
FluidSites sample_fluid(const SceneSpec& scene, const std::vector<Point>& boundary, float r);

// The search domain: the scene's, with everything checked to lie inside, or
// fitted around fluid, samples, nozzles and cloths (grown by each cloth's
// size each way: room to sag or swing) with a margin of 4h, h = 4r.
struct Domain {
  float lo[3], hi[3];
};
Domain fit_domain(const SceneSpec& scene, const std::vector<Point>& fluid, const BoundarySamples& boundary, float r);

}  // namespace soak
