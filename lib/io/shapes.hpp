// The static collision shapes of a scene as triangle surfaces, for output
// (the solver samples them into particles; a viewer wants the surface).
#pragma once

#include "io/mesh.hpp"

#include <soak/soak.h>

namespace soak::io {

// Appends `d`'s surface to `out`: a box's 6 faces (12 triangles), a sphere
// as a 24 x 12 latitude-longitude mesh, a plane's parallelogram (2
// triangles), a mesh as given.
void append_surface(const soak_boundary_desc& d, Mesh& out);

}  // namespace soak::io
