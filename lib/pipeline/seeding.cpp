#include "pipeline/seeding.hpp"

#include "core/error.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/coupling.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unordered_map>

namespace soak {
namespace {

// Host hash of boundary samples, to keep fluid sites 2.2r away from them.
class PointHash {
 public:
  PointHash(const std::vector<Point>& pts, float cell) : pts_(pts), cell_(cell) {
    for (size_t i = 0; i < pts.size(); ++i) cells_[key(cell_of(pts[i]))].push_back(uint32_t(i));
  }
  bool any_within(const Point& p, float d) const {
    auto c = cell_of(p);
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = cells_.find(key({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it == cells_.end()) continue;
          for (uint32_t i : it->second) {
            const Point& q = pts_[i];
            double s = 0;
            for (int a = 0; a < 3; ++a) s += double(p[a] - q[a]) * (p[a] - q[a]);
            if (s < double(d) * d) return true;
          }
        }
    return false;
  }

 private:
  std::array<int64_t, 3> cell_of(const Point& p) const {
    return {int64_t(std::floor(p[0] / cell_)), int64_t(std::floor(p[1] / cell_)), int64_t(std::floor(p[2] / cell_))};
  }
  static uint64_t key(const std::array<int64_t, 3>& c) {
    return uint64_t(c[0] & 0x1FFFFF) | uint64_t(c[1] & 0x1FFFFF) << 21 | uint64_t(c[2] & 0x1FFFFF) << 42;
  }
  const std::vector<Point>& pts_;
  float cell_;
  std::unordered_map<uint64_t, std::vector<uint32_t>> cells_;
};

bool inside_obstacle(const BoundarySpec& b, const Point& p) {
  if (b.shape == Shape::Box && !b.container) {
    for (int a = 0; a < 3; ++a)
      if (p[a] < b.min[a] || p[a] > b.max[a]) return false;
    return true;
  }
  if (b.shape == Shape::Sphere) {
    double s = 0;
    for (int a = 0; a < 3; ++a) s += double(p[a] - b.center[a]) * (p[a] - b.center[a]);
    return s < double(b.radius) * b.radius;
  }
  return false;
}

std::vector<Point> sample(const BoundarySpec& b, float r, float spacing) {
  switch (b.shape) {
    case Shape::Box: {
      if (!b.container) return sample_box(b.min.data(), b.max.data(), spacing);
      float lo[3], hi[3];
      for (int a = 0; a < 3; ++a) lo[a] = b.min[a] - kWallOffset * r, hi[a] = b.max[a] + kWallOffset * r;
      return sample_box(lo, hi, spacing);
    }
    case Shape::Sphere: return sample_sphere(b.center.data(), b.radius, spacing);
    case Shape::Plane: return sample_plane(b.origin.data(), b.u.data(), b.v.data(), spacing);
    case Shape::Mesh: return sample_triangles(b.vertices, b.triangles, spacing);
  }
  return {};
}

// Porous particle positions of a cloth at rest, for the quiet start and the domain.
std::vector<Point> porous_points(const ClothSpec& c, float spacing) {
  ClothMesh mesh = cloth_mesh(c);
  std::vector<Point> out;
  try {
    for (const PorousSample& s : sample_porous(mesh, spacing)) {
      Point q{};
      for (int k = 0; k < 3; ++k)
        for (int a = 0; a < 3; ++a) q[a] += s.weight[k] * mesh.vertices.at(s.corner[k])[a];
      out.push_back(q);
    }
  } catch (const std::out_of_range&) {
    // a bad mesh: the cloth's build names the triangle
  } catch (const Error& e) {
    fail(e.status(), c.label + ": " + e.what());
  }
  return out;
}

}  // namespace

bool samples_points(const BoundarySpec& b) {
  // boxes, spheres and planes give at least one point or throw; a mesh one per vertex it uses
  switch (b.shape) {
    case Shape::Box:
    case Shape::Sphere:
    case Shape::Plane: return true;
    case Shape::Mesh: return !b.triangles.empty();
  }
  return false;
}

std::vector<Point> sample_block(const BlockSpec& b, float r) {
  const double dx = 2.0 * r;
  int n[3];
  for (int a = 0; a < 3; ++a) {
    double c = std::floor((double(b.max[a]) - b.min[a]) / dx * (1 + 1e-6));
    if (c > 1e5) fail(SOAK_ERROR_INVALID_ARGUMENT, b.label + ": more than 1e5 particles along one axis");
    n[a] = std::max(1, int(c));
  }
  if (double(n[0]) * n[1] * n[2] > 1e8) fail(SOAK_ERROR_INVALID_ARGUMENT, b.label + ": more than 1e8 particles");
  std::vector<Point> out;
  out.reserve(size_t(n[0]) * n[1] * n[2]);
  for (int k = 0; k < n[2]; ++k)
    for (int j = 0; j < n[1]; ++j)
      for (int i = 0; i < n[0]; ++i)
        out.push_back({float(b.min[0] + r + dx * i), float(b.min[1] + r + dx * j), float(b.min[2] + r + dx * k)});
  return out;
}

ClothMesh cloth_mesh(const ClothSpec& c) {
  ClothMesh mesh;
  if (c.grid) {
    mesh = make_grid_mesh(c.origin.data(), c.u.data(), c.v.data(), c.nu, c.nv);
  } else {
    mesh.vertices = c.vertices;
    mesh.triangles = c.triangles;
  }
  return mesh;
}

BoundarySamples sample_boundaries(const SceneSpec& scene, float r, float spacing) {
  BoundarySamples out;
  for (const BoundarySpec& b : scene.boundaries) {
    if (b.container) {
      if (out.container)
        fail(SOAK_ERROR_SCENE, b.label + ": a scene has at most one container (" + out.container->label + ")");
      out.container = &b;
    }
    std::vector<Point> pts;
    try {
      pts = sample(b, r, spacing);
    } catch (const Error& e) {
      fail(e.status(), b.label + ": " + e.what());
    }
    out.points.insert(out.points.end(), pts.begin(), pts.end());
    out.sampled_by.push_back({out.points.size(), &b.label});
  }
  return out;
}

FluidSites sample_fluid(const SceneSpec& scene, const std::vector<Point>& boundary, float r) {
  FluidSites out;
  std::vector<Point> solid = boundary;  // and the cloths' porous particles at rest
  for (const ClothSpec& c : scene.cloths) {
    std::vector<Point> q = porous_points(c, kPorousSpacing * r);
    solid.insert(solid.end(), q.begin(), q.end());
  }
  PointHash near(solid, kQuietGap * r);
  const float keep_gap = kQuietGap * r * 0.98f;  // the first layer of a container sits at 2.2r exactly
  for (const BlockSpec& b : scene.blocks) {
    size_t before = out.x.size();
    for (const Point& p : sample_block(b, r)) {
      bool drop = near.any_within(p, keep_gap);
      for (const BoundarySpec& o : scene.boundaries) drop = drop || inside_obstacle(o, p);
      if (drop) continue;
      out.x.push_back(p);
      out.v.push_back(b.velocity);
    }
    if (out.x.size() == before)
      fail(SOAK_ERROR_SCENE,
           b.label + ": no particle is left once sites within 2.2r of a boundary or inside an obstacle are removed");
  }
  return out;
}

Domain fit_domain(const SceneSpec& scene, const std::vector<Point>& x, const BoundarySamples& boundary, float r) {
  const float h = 4.0f * r;
  Domain d;
  float *lo = d.lo, *hi = d.hi;
  const std::vector<Point>& samples = boundary.points;
  if (scene.domain_min == scene.domain_max) {  // fitted
    for (int a = 0; a < 3; ++a) lo[a] = INFINITY, hi[a] = -INFINITY;
    auto grow = [&](const Point& p) {
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    };
    for (const Point& p : x) grow(p);
    for (const Point& p : samples) grow(p);
    for (const EmitterSpec& e : scene.emitters) grow(e.position);
    // a cloth, with room to sag or swing: its size each way (only occupied
    // cells cost memory)
    for (const ClothSpec& c : scene.cloths) {
      ClothMesh m = cloth_mesh(c);
      float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
      for (const Point& q : m.vertices)
        for (int a = 0; a < 3; ++a) clo[a] = std::min(clo[a], q[a]), chi[a] = std::max(chi[a], q[a]);
      float ext = 0;
      for (int a = 0; a < 3; ++a) ext = std::max(ext, chi[a] - clo[a]);
      for (int a = 0; a < 3 && !m.vertices.empty(); ++a)
        lo[a] = std::min(lo[a], clo[a] - ext), hi[a] = std::max(hi[a], chi[a] + ext);
    }
    for (int a = 0; a < 3; ++a) lo[a] -= 4 * h, hi[a] += 4 * h;
    return d;
  }
  for (int a = 0; a < 3; ++a) lo[a] = scene.domain_min[a], hi[a] = scene.domain_max[a];
  auto outside = [&](const Point& p) {
    for (int a = 0; a < 3; ++a)
      if (p[a] < lo[a] || p[a] > hi[a]) return true;
    return false;
  };
  for (const BlockSpec& b : scene.blocks)
    for (const Point& p : sample_block(b, r))
      if (outside(p)) fail(SOAK_ERROR_SCENE, b.label + ": the block reaches outside the domain");
  for (size_t i = 0, k = 0; i < samples.size(); ++i) {
    while (i >= boundary.sampled_by[k].first) ++k;
    if (outside(samples[i]))
      fail(SOAK_ERROR_SCENE, *boundary.sampled_by[k].second +
                                 ": the boundary reaches outside the domain (a container's walls sit 1.2r outside "
                                 "its box)");
  }
  for (const EmitterSpec& e : scene.emitters)
    if (outside(e.position)) fail(SOAK_ERROR_SCENE, e.label + ": the nozzle lies outside the domain");
  for (const ClothSpec& c : scene.cloths)
    for (const Point& q : cloth_mesh(c).vertices)
      if (outside(q)) fail(SOAK_ERROR_SCENE, c.label + ": the cloth reaches outside the domain");
  return d;
}

}  // namespace soak
