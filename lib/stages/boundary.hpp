// Static boundaries as Akinci et al. 2012 boundary particles: shapes sampled
// into points on the host, sorted once by the neighbour search, and given the
// volume-weighted mass psi_b = rho0 / sum_k W_bk on the device.
#pragma once

#include "core/stage.hpp"
#include "stages/neighbor_search.hpp"

#include <array>
#include <vector>

namespace soak {

using Point = std::array<float, 3>;

// Surface of the box [lo, hi]: each face a grid whose spacing is at most
// `spacing`, edges and corners once.  Used for containers and obstacles alike.
std::vector<Point> sample_box(const float lo[3], const float hi[3], float spacing);
// Sphere surface: a Fibonacci lattice of round(4 pi R^2 / spacing^2) points.
std::vector<Point> sample_sphere(const float center[3], float radius, float spacing);
// The parallelogram origin + a u + b v, a, b in [0, 1], at most `spacing` apart.
std::vector<Point> sample_plane(const float origin[3], const float u[3], const float v[3], float spacing);

// Triangle surfaces: each triangle a barycentric lattice with edges at most
// `spacing` long; points shared by neighbouring triangles (welded vertices,
// common edges sampled alike) are kept once.  Duplicates that remain only
// raise the local sample density, which psi compensates (Akinci 2012).
std::vector<Point> sample_triangles(const std::vector<Point>& vertices,
                                    const std::vector<std::array<uint32_t, 3>>& triangles, float spacing);

// How many points the samplers above make (meshes: an upper bound before the
// welding), computed without sampling, so a solver can refuse a scene that
// would not fit before it allocates.  Doubles: the counts can pass 2^64.
double count_box(const float lo[3], const float hi[3], double spacing);
double count_sphere(float radius, double spacing);
double count_plane(const float u[3], const float v[3], double spacing);
double count_triangles(const std::vector<Point>& vertices, const std::vector<std::array<uint32_t, 3>>& triangles,
                       double spacing);

class Boundary : public Stage {
 public:
  const char* name() const override { return "boundary"; }
  // Adds a point set named "boundary" to `ns` and links it to itself.
  Boundary(Context& ctx, NeighborSearch& ns, float rest_density);
  // Uploads the points (sorted once) and computes psi.  Non-finite points or a
  // point outside the search domain are SOAK_ERROR_INVALID_ARGUMENT.
  void set_points(const std::vector<Point>& points);

  size_t set() const { return set_; }
  size_t count() const { return count_; }
  const Buffer<cl_float>& psi() const { return psi_; }  // sorted order of the boundary set

 private:
  Context& ctx_;
  NeighborSearch& ns_;
  float rho0_;
  size_t set_, count_ = 0;
  Kernel psi_kernel_;
  Buffer<cl_float4> positions_;
  Buffer<cl_float> psi_;
};

}  // namespace soak
