#include "pipeline/pipeline.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <functional>
#include <unordered_map>

namespace soak {
using namespace bytes;
namespace {

constexpr float kQuietGap = 2.2f;   // fluid-to-boundary-sample distance that starts at rho0 (tests/boundary.cpp)
constexpr float kWallOffset = 1.2f; // container walls sit this many r outside their box: gap 2.2r from the first layer
constexpr float kStableLayerRatio = 0.5f;  // coupled cloth areal density / (rho0 2r) the force exchange needs
// Porous particles sit this many r apart on the cloth: denser than the fluid's
// 2r lattice (every point of the sheet within 1.5 r of one), half the count of
// spacing r; the no-leak check holds what slips (tests/coupling.cpp).
constexpr float kPorousSpacing = 1.5f;

struct Fnv {
  uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, size_t n) {
    const uint8_t* b = static_cast<const uint8_t*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  template <class T>
  void pod(const T& v) {
    bytes(&v, sizeof(T));
  }
  void str(const std::string& s) {
    pod(s.size());
    bytes(s.data(), s.size());
  }
};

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
    // a bad mesh: build_cloth names the triangle
  } catch (const Error& e) {
    fail(e.status(), c.label + ": " + e.what());
  }
  return out;
}

std::string count_text(double n, const char* format = nullptr) {
  char b[32];
  std::snprintf(b, sizeof b, format ? format : n < 1e15 ? "%.0f" : "%.3g", n);
  return b;
}

// Every particle, sample and node a solver would hold, counted before anything
// is sampled or allocated, so a scene beyond the limit is refused at once,
// naming the element that crosses it and the keys that size it.
// Self-collision tests each node against the nodes within 1.5 d: about
// pi (1.5 d)^2 / (area per node) of them on a sheet.  d far beyond the node
// spacing makes that quadratic (a 0.03 m distance on a 0.67 mm mesh: 9,500
// each, 2 GB of lists), so more than kMaxSelfPairs each is refused.
constexpr double kMaxSelfPairs = 1000;

void check_self_pairs(const ClothSpec& c, double nodes) {
  if (!(c.self_distance > 0)) return;
  auto tri_area = [](const Vec3f& p, const Vec3f& q, const Vec3f& r) {
    const double e1[3] = {double(q[0]) - p[0], double(q[1]) - p[1], double(q[2]) - p[2]};
    const double e2[3] = {double(r[0]) - p[0], double(r[1]) - p[1], double(r[2]) - p[2]};
    const double x = e1[1] * e2[2] - e1[2] * e2[1], y = e1[2] * e2[0] - e1[0] * e2[2], z = e1[0] * e2[1] - e1[1] * e2[0];
    return 0.5 * std::sqrt(x * x + y * y + z * z);
  };
  double area = 0;
  if (c.grid) {
    area = 2 * tri_area({0, 0, 0}, c.u, {c.u[0] + c.v[0], c.u[1] + c.v[1], c.u[2] + c.v[2]});
  } else {
    for (const auto& t : c.triangles)
      if (t[0] < c.vertices.size() && t[1] < c.vertices.size() && t[2] < c.vertices.size())
        area += tri_area(c.vertices[t[0]], c.vertices[t[1]], c.vertices[t[2]]);
  }
  if (!(area > 0)) return;  // a degenerate mesh: build_cloth names the triangle
  const double spacing = std::sqrt(area / nodes), reach = 1.5 * double(c.self_distance);
  const double pairs = 3.14159265358979 * reach * reach / (spacing * spacing);
  if (pairs > kMaxSelfPairs) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  ": self_collision %.3g m is %.0f node spacings (%.3g m): each node would test about %.0f others "
                  "(at most %.0f); keep self_collision near the node spacing",
                  double(c.self_distance), double(c.self_distance) / spacing, spacing, pairs, kMaxSelfPairs);
    fail(SOAK_ERROR_SCENE, c.label + msg);
  }
}

// Device bytes per element the solver surely needs: half of what was
// measured (docs/dam_break_sizes.csv: 840 B a fluid particle, 120 B a
// boundary sample, neighbour lists included), so only what cannot fit is refused.
constexpr double kFluidBytes = 420, kSampleBytes = 60, kNodeBytes = 100;

void check_budget(const SceneSpec& s, uint64_t device_bytes) {
  const double limit = double(s.max_particles ? s.max_particles : kDefaultMaxParticles);
  double total = 0, fluid = 0, samples = 0, nodes = 0;  // the last three: for the device memory
  auto add = [&](double n, const std::string& who, const char* what, const char* keys) {
    total += n;
    if (!(total <= limit))
      fail(SOAK_ERROR_SCENE, who + ": " + count_text(n) + " " + what + " bring the scene to " + count_text(total) +
                                 " particles, samples and nodes, above the limit of " + count_text(limit) +
                                 " (max_particles): " + keys);
  };
  const FluidSpec& fs = s.fluid;
  const double r = fs.radius, spacing = fs.boundary_spacing > 0 ? fs.boundary_spacing : r;
  if (s.has_fluid) {
    double blocks = 0;
    for (const BlockSpec& b : s.blocks) {
      double n = 1;
      for (int a = 0; a < 3; ++a) n *= std::max(1.0, std::floor((double(b.max[a]) - b.min[a]) / (2 * r) * (1 + 1e-6)));
      add(n, b.label, "particles", "raise fluid.particle_radius or shrink the block");
      blocks += n, fluid += n;
    }
    if (fs.capacity > blocks) {
      add(fs.capacity - blocks, "fluid.capacity", "particles of room beyond the blocks'", "lower fluid.capacity");
      fluid += fs.capacity - blocks;
    }
    for (const EmitterSpec& e : s.emitters) {
      const double n = Lifecycle::disc_count(e, fs.radius) * (fs.capacity ? 1 : Lifecycle::discs(e, fs.radius, s.dt));
      fluid += fs.capacity ? 0 : n;
      add(n, e.label, "particles emitted over its window",
          "shrink its radius, shorten its window (start, end) or slow it (speed), raise fluid.particle_radius, or "
          "give fluid.capacity");
    }
    const char* coarser = "coarsen fluid.boundary_spacing (0: fluid.particle_radius) or shrink the shape";
    for (const BoundarySpec& b : s.boundaries) {
      double n = 0;
      if (b.shape == Shape::Box) {
        float lo[3], hi[3];
        const float g = b.container ? kWallOffset * fs.radius : 0.0f;
        for (int a = 0; a < 3; ++a) lo[a] = b.min[a] - g, hi[a] = b.max[a] + g;
        n = count_box(lo, hi, spacing);
      } else if (b.shape == Shape::Sphere) {
        n = count_sphere(b.radius, spacing);
      } else if (b.shape == Shape::Plane) {
        n = count_plane(b.u.data(), b.v.data(), spacing);
      } else {
        n = count_triangles(b.vertices, b.triangles, spacing);
      }
      add(n, b.label, "boundary samples", coarser);
      samples += n;
    }
  }
  for (const ClothSpec& c : s.cloths) {
    const double cn = c.grid ? double(c.nu) * c.nv : double(c.vertices.size());
    add(cn, c.label, "nodes", "give the cloth fewer nodes (grid.nodes or a coarser mesh)");
    nodes += cn;
    check_self_pairs(c, cn);
    if (!s.has_fluid) continue;
    const double ps = kPorousSpacing * r;
    double n = 0;
    if (c.grid) {  // make_grid_mesh's faces: 2 per cell, all of one size
      Point o{}, ou{}, ouv{};
      for (int a = 0; a < 3; ++a)
        ou[a] = c.u[a] / float(c.nu - 1), ouv[a] = ou[a] + c.v[a] / float(c.nv - 1);
      n = 2.0 * (c.nu - 1) * (c.nv - 1) * porous_face_count(o, ou, ouv, ps);
    } else {
      for (const auto& t : c.triangles)
        if (t[0] < c.vertices.size() && t[1] < c.vertices.size() && t[2] < c.vertices.size())
          n += porous_face_count(c.vertices[t[0]], c.vertices[t[1]], c.vertices[t[2]], ps);
    }
    add(n, c.label, "porous particles (1.5 fluid.particle_radius apart)",
        "raise fluid.particle_radius or make the cloth smaller");
    samples += n;
  }
  const double need = fluid * kFluidBytes + samples * kSampleBytes + nodes * kNodeBytes;
  if (device_bytes && need > double(device_bytes)) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  "the scene needs at least %.3g GiB of device memory (%.0f fluid particles, %.0f boundary and porous "
                  "samples, %.0f cloth nodes), more than the device's %.3g GiB: raise fluid.particle_radius, make the "
                  "scene smaller or choose a larger device",
                  need / 1073741824.0, fluid, samples, nodes, double(device_bytes) / 1073741824.0);
    fail(SOAK_ERROR_OUT_OF_DEVICE_MEMORY, msg);
  }
}

constexpr char kMagic[8] = {'S', 'O', 'A', 'K', 'C', 'K', 'P', 'T'};
// 2: stage slots, coupling totals, the cloth's last speed; 3: total size, sections
// with their own version and CRC-64, a CRC-64 over the whole blob
constexpr uint32_t kCheckpointVersion = 3;
constexpr size_t kHeader = 8 + 4 + 8 + 8;  // magic, version, total size, scene fingerprint

}  // namespace

uint64_t fingerprint(const SceneSpec& s) {
  Fnv f;
  f.pod(s.gravity);
  f.pod(s.domain_min);
  f.pod(s.domain_max);
  f.pod(s.dt);
  f.pod(s.cfl);
  f.pod(s.has_fluid);
  const FluidSpec& x = s.fluid;
  f.pod(x.divergence_solve);
  f.pod(x.warm_start);
  for (float v : {x.radius, x.rest_density, x.density_tolerance, x.divergence_tolerance, x.xsph, x.viscosity, x.surface_tension,
                  x.adhesion, x.boundary_viscosity, x.boundary_spacing, x.max_speed})
    f.pod(v);
  for (uint32_t v : {x.min_iterations, x.max_iterations, x.capacity, x.max_unconverged_steps}) f.pod(v);
  for (const BlockSpec& b : s.blocks) f.pod(b.min), f.pod(b.max), f.pod(b.velocity);
  for (const BoundarySpec& b : s.boundaries) {
    f.pod(b.shape), f.pod(b.container), f.pod(b.min), f.pod(b.max), f.pod(b.center), f.pod(b.radius);
    f.pod(b.origin), f.pod(b.u), f.pod(b.v);
    f.bytes(b.vertices.data(), b.vertices.size() * sizeof(Vec3f));
    f.bytes(b.triangles.data(), b.triangles.size() * sizeof(b.triangles[0]));
  }
  for (const EmitterSpec& e : s.emitters)
    f.pod(e.position), f.pod(e.direction), f.pod(e.radius), f.pod(e.speed), f.pod(e.start), f.pod(e.end);
  for (const ClothSpec& c : s.cloths) {
    f.pod(c.integrator), f.pod(c.grid), f.pod(c.origin), f.pod(c.u), f.pod(c.v), f.pod(c.nu), f.pod(c.nv);
    f.bytes(c.vertices.data(), c.vertices.size() * sizeof(Vec3f));
    f.bytes(c.triangles.data(), c.triangles.size() * sizeof(c.triangles[0]));
    for (float v : {c.areal_density, c.k_stretch, c.k_shear, c.k_bend, c.spring_damping, c.air_damping, c.thickness,
                    c.friction, c.self_distance})
      f.pod(v);
    f.pod(c.substeps), f.pod(c.xpbd_iterations), f.pod(c.pin_preset), f.pod(c.pin_box), f.pod(c.pin_box_min),
        f.pod(c.pin_box_max);
    f.bytes(c.pins.data(), c.pins.size() * sizeof(uint32_t));
  }
  return f.h;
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

Pipeline::Pipeline(Context& ctx, const SceneSpec& scene)
    : ctx_(ctx), scene_(scene), fingerprint_(fingerprint(scene)), clock_(ctx) {
  if (!scene.has_fluid && scene.cloths.empty())
    fail(SOAK_ERROR_SCENE, "the scene has neither fluid nor cloth: nothing to simulate");
  if (scene.has_fluid && scene.cloths.size() > 1)
    fail(SOAK_ERROR_SCENE, scene.cloths[1].label +
                               ": a scene with fluid couples one cloth (" + std::to_string(scene.cloths.size()) +
                               " given); more than one is not supported yet");
  check_budget(scene, ctx.info().global_memory_bytes);
  if (scene.has_fluid) build_fluid(scene);
  for (const ClothSpec& c : scene.cloths) build_cloth(c);
}

void Pipeline::build_cloth(const ClothSpec& c) {
  ClothMesh mesh = cloth_mesh(c);
  auto named = [&](auto&& f) {
    try {
      return f();
    } catch (const Error& e) {
      fail(e.status(), c.label + ": " + e.what());
    }
  };
  named([&] {
    check_cloth_mesh(mesh);
    return 0;
  });
  std::vector<uint32_t> pins = c.pins;
  static const char* presets[] = {"", "corners", "top_corners", "top_edge", "all_edges"};
  if (c.pin_preset) {
    std::vector<uint32_t> p = named([&] { return pin_preset(mesh, presets[c.pin_preset]); });
    pins.insert(pins.end(), p.begin(), p.end());
  }
  if (c.pin_box) {
    std::vector<uint32_t> p = named([&] { return pin_box(mesh, c.pin_box_min.data(), c.pin_box_max.data()); });
    pins.insert(pins.end(), p.begin(), p.end());
  }
  ClothParams p;
  p.integrator = c.integrator == 1 ? ClothIntegrator::Xpbd : ClothIntegrator::Explicit;
  p.xpbd_iterations = c.xpbd_iterations;
  p.areal_density = c.areal_density;
  p.k_stretch = c.k_stretch, p.k_shear = c.k_shear, p.k_bend = c.k_bend;
  p.spring_damping = c.spring_damping, p.air_damping = c.air_damping;
  for (int a = 0; a < 3; ++a) p.gravity[a] = scene_.gravity[a];
  p.substeps = c.substeps;
  p.thickness = c.thickness, p.friction = c.friction;
  p.self_distance = c.self_distance;
  // the scene's analytic shapes, as the cloth's collision shapes
  for (const BoundarySpec& b : scene_.boundaries) {
    if (b.shape == Shape::Box) {
      p.shapes.push_back(cl_float4{{b.min[0], b.min[1], b.min[2], b.container ? 4.0f : 1.0f}});
      p.shapes.push_back(cl_float4{{b.max[0], b.max[1], b.max[2], 0.0f}});
    } else if (b.shape == Shape::Sphere) {
      p.shapes.push_back(cl_float4{{b.center[0], b.center[1], b.center[2], 2.0f}});
      p.shapes.push_back(cl_float4{{b.radius, 0.0f, 0.0f, 0.0f}});
    } else if (b.shape == Shape::Plane) {  // the rectangle origin + a u + b v as two triangles
      Point o, ou, ouv, ov;
      for (int a = 0; a < 3; ++a)
        o[a] = b.origin[a], ou[a] = b.origin[a] + b.u[a], ouv[a] = ou[a] + b.v[a], ov[a] = b.origin[a] + b.v[a];
      p.triangles.push_back({o, ou, ouv});
      p.triangles.push_back({o, ouv, ov});
    } else if (b.shape == Shape::Mesh) {
      for (const auto& t : b.triangles) p.triangles.push_back({b.vertices[t[0]], b.vertices[t[1]], b.vertices[t[2]]});
    }
  }
  ClothTopology topo;
  topo.triangles = mesh.triangles;
  cloth_meshes_.push_back(topo);
  cloths_.push_back(named([&] { return std::make_unique<Cloth>(ctx_, mesh, p, pins); }));
  if (!fluid_) return;
  // two-way coupling through the porous particles (stages/coupling.hpp)
  const FluidSpec& fs = scene_.fluid;
  const float spacing = kPorousSpacing * fs.radius;
  Cloth& cloth = *cloths_.back();
  porous_ = named([&] { return std::make_unique<ClothPorous>(ctx_, *ns_, mesh, spacing, fs.rest_density); });
  porous_->interpolate(cloth.x(), cloth.v());
  // The force exchange is explicit (weak coupling): stable only for a cloth
  // heavy against one layer of fluid particles, rho0 2r per area (measured,
  // docs/benchmarks.md: a ratio of 1/8 blows up, 1/4 shakes, 1/2 holds at
  // r = 3, 4 and 6 mm).
  layer_ratio_ = c.areal_density / (fs.rest_density * 2.0f * fs.radius);
  if (layer_ratio_ < kStableLayerRatio) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  "%s: areal density %.3g kg/m^2 is %.2f of one fluid layer (rest density x 2r = %.3g kg/m^2); below "
                  "%.1f the explicit exchange of forces with the water can shake the cloth apart: raise areal_density "
                  "or refine the fluid",
                  c.label.c_str(), double(c.areal_density), double(layer_ratio_),
                  double(fs.rest_density * 2.0f * fs.radius), double(kStableLayerRatio));
    ctx_.log(SOAK_LOG_WARNING, msg);
  }
  CouplingParams cp;
  cp.friction = fs.boundary_viscosity;
  coupling_ = std::make_unique<Coupling>(ctx_, *ns_, *fluid_, cloth, *porous_, fs.radius, cp);
}

void Pipeline::build_fluid(const SceneSpec& scene) {
  Context& ctx = ctx_;
  const FluidSpec& fs = scene.fluid;
  const float r = fs.radius, h = 4.0f * r;
  const float spacing = fs.boundary_spacing > 0 ? fs.boundary_spacing : r;
  const float m0 = fs.rest_density * 8.0f * r * r * r;  // every particle's mass
  if (!(m0 > 0) || !std::isfinite(m0))
    fail(SOAK_ERROR_SCENE, "fluid.particle_radius: a particle's mass, fluid.rest_density (2r)^3 = " +
                               count_text(double(fs.rest_density) * 8.0 * r * r * r, "%.3g") +
                               " kg, is not a positive float: raise fluid.particle_radius or fluid.rest_density");

  // boundaries, sampled on the host once
  std::vector<std::pair<size_t, const std::string*>> sampled_by;  // (end of its points, label) per boundary
  const BoundarySpec* container = nullptr;
  std::vector<cl_float4> obstacles;
  for (const BoundarySpec& b : scene.boundaries) {
    if (b.container) {
      if (container) fail(SOAK_ERROR_SCENE, b.label + ": a scene has at most one container (" + container->label + ")");
      container = &b;
    }
    std::vector<Point> pts;
    try {
      pts = sample(b, r, spacing);
    } catch (const Error& e) {
      fail(e.status(), b.label + ": " + e.what());
    }
    boundary_points_.insert(boundary_points_.end(), pts.begin(), pts.end());
    sampled_by.push_back({boundary_points_.size(), &b.label});
    if (b.shape == Shape::Box && !b.container) {
      obstacles.push_back(cl_float4{{b.min[0], b.min[1], b.min[2], 1.0f}});
      obstacles.push_back(cl_float4{{b.max[0], b.max[1], b.max[2], 0.0f}});
    } else if (b.shape == Shape::Sphere) {
      obstacles.push_back(cl_float4{{b.center[0], b.center[1], b.center[2], 2.0f}});
      obstacles.push_back(cl_float4{{b.radius, 0.0f, 0.0f, 0.0f}});
    }
  }

  // fluid: block lattices, less the sites too close to a boundary (quiet start)
  std::vector<Point> x, v;
  std::vector<Point> solid = boundary_points_;  // and the cloths' porous particles at rest
  for (const ClothSpec& c : scene.cloths) {
    std::vector<Point> q = porous_points(c, kPorousSpacing * r);
    solid.insert(solid.end(), q.begin(), q.end());
  }
  PointHash near(solid, kQuietGap * r);
  const float keep_gap = kQuietGap * r * 0.98f;  // the first layer of a container sits at 2.2r exactly
  for (const BlockSpec& b : scene.blocks) {
    size_t before = x.size();
    for (const Point& p : sample_block(b, r)) {
      bool drop = near.any_within(p, keep_gap);
      for (const BoundarySpec& o : scene.boundaries) drop = drop || inside_obstacle(o, p);
      if (drop) continue;
      x.push_back(p);
      v.push_back(b.velocity);
    }
    if (x.size() == before)
      fail(SOAK_ERROR_SCENE, b.label + ": no particle is left once sites within 2.2r of a boundary or inside an obstacle are removed");
  }
  if (x.empty() && scene.emitters.empty())
    fail(SOAK_ERROR_SCENE, "the fluid has no particles: give it a block or an emitter");

  // the domain: given, or fitted around everything with a margin of 4h
  float lo[3], hi[3];
  bool fitted = scene.domain_min == scene.domain_max;
  if (fitted) {
    for (int a = 0; a < 3; ++a) lo[a] = INFINITY, hi[a] = -INFINITY;
    auto grow = [&](const Point& p) {
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    };
    for (const Point& p : x) grow(p);
    for (const Point& p : boundary_points_) grow(p);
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
  } else {
    for (int a = 0; a < 3; ++a) lo[a] = scene.domain_min[a], hi[a] = scene.domain_max[a];
    auto outside = [&](const Point& p) {
      for (int a = 0; a < 3; ++a)
        if (p[a] < lo[a] || p[a] > hi[a]) return true;
      return false;
    };
    for (const BlockSpec& b : scene.blocks)
      for (const Point& p : sample_block(b, r))
        if (outside(p)) fail(SOAK_ERROR_SCENE, b.label + ": the block reaches outside the domain");
    for (size_t i = 0, k = 0; i < boundary_points_.size(); ++i) {
      while (i >= sampled_by[k].first) ++k;
      if (outside(boundary_points_[i]))
        fail(SOAK_ERROR_SCENE, *sampled_by[k].second +
                                   ": the boundary reaches outside the domain (a container's walls sit 1.2r outside "
                                   "its box)");
    }
    for (const EmitterSpec& e : scene.emitters)
      if (outside(e.position)) fail(SOAK_ERROR_SCENE, e.label + ": the nozzle lies outside the domain");
    for (const ClothSpec& c : scene.cloths)
      for (const Point& q : cloth_mesh(c).vertices)
        if (outside(q)) fail(SOAK_ERROR_SCENE, c.label + ": the cloth reaches outside the domain");
  }
  ns_ = std::make_unique<NeighborSearch>(ctx, make_grid(lo, hi, h));
  if (!boundary_points_.empty()) boundary_ = std::make_unique<Boundary>(ctx, *ns_, fs.rest_density);

  DfsphParams p;
  p.rest_density = fs.rest_density;
  for (int a = 0; a < 3; ++a) p.gravity[a] = scene.gravity[a];
  p.dt = scene.dt;
  p.cfl = scene.cfl;
  p.density_tolerance = fs.density_tolerance;
  p.divergence_tolerance = fs.divergence_tolerance;
  p.min_iterations = fs.min_iterations;
  p.max_iterations = fs.max_iterations;
  p.divergence_solve = fs.divergence_solve;
  p.warm_start = fs.warm_start;
  p.xsph = fs.xsph;
  p.viscosity = fs.viscosity;
  p.max_speed = fs.max_speed;
  p.max_unconverged_steps = fs.max_unconverged_steps;
  if (container) {
    p.has_container = true;
    for (int a = 0; a < 3; ++a)
      p.container_min[a] = container->min[a] - kWallOffset * r, p.container_max[a] = container->max[a] + kWallOffset * r;
  }
  p.obstacles = obstacles;
  const bool open = !container || !scene.emitters.empty();
  p.outflow = open;
  p.forces.rest_density = fs.rest_density;
  p.forces.surface_tension = fs.surface_tension;
  p.forces.adhesion = fs.adhesion;
  p.forces.boundary_viscosity = fs.boundary_viscosity;
  fluid_ = std::make_unique<Dfsph>(ctx, *ns_, boundary_.get(), p);
  if (boundary_) boundary_->set_points(boundary_points_);

  const uint64_t emitted_max = Lifecycle::max_emitted(scene.emitters, r, scene.dt);
  uint64_t cap = fs.capacity ? fs.capacity : x.size() + emitted_max;
  if (cap < x.size())
    fail(SOAK_ERROR_SCENE, "fluid.capacity (" + std::to_string(cap) + ") is below the " + std::to_string(x.size()) +
                               " particles the blocks hold");
  if (cap > 0xFFFFFFF0ull) fail(SOAK_ERROR_SCENE, "more than 2^32 fluid particles");
  fluid_->set_particles(x, v, std::vector<float>(x.size(), m0), size_t(cap));
  fluid_->set_clock(&clock_);
  if (open) lifecycle_ = std::make_unique<Lifecycle>(ctx, *fluid_, scene.emitters, r, m0, lo, hi);
  totals_.particles_initial = x.size();
  totals_.mass_initial = double(m0) * double(x.size());
}

uint64_t Pipeline::device_bytes() const { return ctx_.device_bytes(); }

StepReport Pipeline::step() {
  if (failed_) fail(SOAK_ERROR_NUMERICAL, "the run failed at an earlier step; create a new solver");
  try {
    // The step's start, kept on the device: a check the step goes beyond
    // (StepTooLarge) redoes it from here with half the dt, down to the floor.
    if (fluid_) fluid_->mark_start();
    for (auto& c : cloths_) c->mark_start();
    const double cloth_speed0 = cloth_speed_;
    const bool adaptive = scene_.cfl > 0;
    const double floor = min_dt();
    auto restore = [&] {
      if (fluid_) fluid_->restore_start();
      for (auto& c : cloths_) c->restore_start();
      if (porous_) porous_->interpolate(cloths_.front()->x(), cloths_.front()->v());
      cloth_speed_ = cloth_speed0;
    };
    StepReport rep;
    uint32_t redos = 0;
    double cap = 0;
    for (;;) {
      // a capped density solve is redone twice at most (then accepted, as a fixed step is)
      const bool refuse_capped = adaptive && redos < 2;
      double tried = 0;
      try {
        rep = attempt(cap, refuse_capped, tried);
        break;
      } catch (const StepTooLarge& e) {
        restore();
        const double next = tried / 2;
        if (!adaptive) fail(SOAK_ERROR_NUMERICAL, e.what() + would_hold(tried, floor, restore));
        if (next < floor) {
          char msg[240];
          std::snprintf(msg, sizeof msg,
                        "; the step was redone %u times down to dt = %.3g s, and half of it is below the floor of "
                        "%.3g s (time.min_dt)",
                        redos, tried, floor);
          fail(SOAK_ERROR_NUMERICAL, e.what() + std::string(msg));
        }
        cap = next;
        ++redos;
      }
    }
    if (fluid_) fluid_->cap_dt(0), fluid_->refuse_capped(false);
    const double dt = rep.fluid.dt;
    cloth_speed_ = rep.cloth_max_speed;
    if (lifecycle_) {
      if (rep.fluid.leaving_domain > 0) rep.removed = lifecycle_->remove_outside(totals_.mass_left_domain);
      rep.emitted = lifecycle_->emit(time_, dt);
      clock_.lap(kLifecycle);
    }
    time_ += dt;
    rep.time = time_;
    rep.redos = redos;
    RunTotals& t = totals_;
    ++t.steps;
    t.emitted += rep.emitted;
    t.removed += rep.removed;
    if (redos) ++t.retried_steps;
    t.step_redos += redos;
    t.dt_min = t.steps == 1 ? dt : std::min(t.dt_min, dt);
    if (lifecycle_) t.mass_emitted += double(lifecycle_->mass_per_particle()) * rep.emitted;
    const DfsphStepStats& f = rep.fluid;
    if (!f.density_converged) ++t.unconverged_steps;
    t.density_error_sum += f.density_error;
    t.density_error_max = std::max(t.density_error_max, f.density_error);
    t.density_iterations_sum += f.density_iterations;
    t.divergence_iterations_sum += f.divergence_iterations;
    t.density_iterations_max = std::max(t.density_iterations_max, f.density_iterations);
    t.divergence_iterations_max = std::max(t.divergence_iterations_max, f.divergence_iterations);
    t.max_speed = std::max(t.max_speed, f.max_speed);
    t.crossed += rep.crossed;
    t.cloth_max_speed = std::max(t.cloth_max_speed, rep.cloth_max_speed);
    return rep;
  } catch (...) {
    failed_ = true;
    throw;
  }
}

double Pipeline::min_dt() const {
  // the scene's floor, else 1/1024 of its largest step (10 halvings)
  return scene_.min_dt > 0 ? double(scene_.min_dt) : double(scene_.dt) / 1024.0;
}

std::string Pipeline::would_hold(double tried, double floor, const std::function<void()>& restore) {
  // a fixed step fails, as it always did, but first finds the dt that would
  // have held this step (halving from the one that failed); the state is
  // the step's start again after each try
  for (double dt = tried / 2; dt >= floor; dt /= 2) {
    try {
      double used = 0;
      attempt(dt, false, used);
      restore();
      char msg[160];
      std::snprintf(msg, sizeof msg, "; dt = %.3g s would have held this step (time.dt, or a CFL limit: time.cfl)",
                    used);
      return msg;
    } catch (const StepTooLarge&) {
      restore();
    }
  }
  char msg[160];
  std::snprintf(msg, sizeof msg, "; no dt down to %.3g s (time.min_dt) holds this step", floor);
  return msg;
}

StepReport Pipeline::attempt(double cap, bool refuse_capped, double& tried) {
  StepReport rep;
  clock_.start();
  if (lifecycle_) fluid_->raise_speed(lifecycle_->speed_at(time_));
  if (fluid_) fluid_->raise_speed(cloth_speed_);
  if (coupling_ && scene_.cfl > 0) {
    // the CFL step also keeps within the no-leak reach at the last speeds
    // (a redo catches a cloth that speeds up or stretches within the step;
    // the rest margin keeps this a function of the checkpointed state)
    const double reach = fluid_->support() - porous_->reach_margin();
    const double v = fluid_->last_speed() + cloth_speed_;
    if (v > 0) cap = cap > 0 ? std::min(cap, 0.9 * reach / v) : 0.9 * reach / v;
  }
  if (fluid_) fluid_->cap_dt(float(cap)), fluid_->refuse_capped(refuse_capped);
  double dt = cap > 0 ? std::min<double>(scene_.dt, cap) : scene_.dt;
  tried = fluid_ ? fluid_->step_size() : dt;
  if (coupling_) {
    step_coupled(rep);
    dt = rep.fluid.dt;
  } else {
    if (fluid_ && fluid_->count() > 0) {
      rep.fluid = fluid_->step();
      dt = rep.fluid.dt;
    } else if (fluid_) {
      dt = fluid_->step_size();
      rep.fluid.dt = dt;
    } else {
      rep.fluid.dt = dt;
    }
    for (auto& c : cloths_) {
      ClothStepStats cs = c->step(float(dt));
      rep.cloth_max_speed = std::max(rep.cloth_max_speed, cs.max_speed);
      rep.cloth_max_strain = std::max(rep.cloth_max_strain, cs.max_strain);
    }
    if (!cloths_.empty()) clock_.lap(kCloth);
  }
  return rep;
}

void Pipeline::check_reach(double fluid_speed, double cloth_speed, double dt, double strain) const {
  // the no-leak check sees the faces with a porous particle within h of a
  // fluid particle's start: a step moving it (relative to the cloth) further
  // than h less the farthest a face point lies from its own porous particle
  // could cross a face it does not see (the margin is the rest shape's,
  // grown with the largest spring strain once the cloth has stepped)
  const double reach = fluid_->support() - porous_->reach_margin() * (1.0 + strain);
  const double moved = (fluid_speed + cloth_speed) * dt;
  if (moved <= reach) return;
  char msg[300];
  std::snprintf(msg, sizeof msg,
                "coupling: step %llu moves fluid up to %.3g m against the cloth (%.3g m/s fluid, %.3g m/s cloth, "
                "dt = %.3g s), beyond the %.3g m the no-leak check covers: use the CFL limit (time.cfl) or a "
                "smaller dt",
                (unsigned long long)(totals_.steps + 1), moved, fluid_speed, cloth_speed, dt, reach);
  fail_step("coupling: no-leak reach", msg + light_cloth_hint());
}

std::string Pipeline::light_cloth_hint() const {
  if (layer_ratio_ >= kStableLayerRatio) return "";
  char msg[200];
  std::snprintf(msg, sizeof msg,
                " (the cloth is coupled to water it weighs %.2f of a fluid layer against, below the %.1f the force "
                "exchange needs: raise areal_density)",
                double(layer_ratio_), double(kStableLayerRatio));
  return msg;
}

void Pipeline::step_coupled(StepReport& rep) {
  Cloth& cloth = *cloths_.front();
  porous_->sort();  // positions at t (interpolated at the end of the last step)
  const bool fluid = fluid_->count() > 0;
  if (fluid) {
    clock_.lap(kCoupling);
    rep.fluid = fluid_->begin();
    coupling_->begin();
    clock_.lap(kCoupling);
    fluid_->pressure(rep.fluid);
    check_reach(rep.fluid.max_speed, cloth_speed_, rep.fluid.dt, 0.0);
  } else {
    rep.fluid.dt = fluid_->step_size();  // nothing to exchange: zero node forces
  }
  coupling_->exchange();
  clock_.lap(kCoupling);
  ClothStepStats cs;
  try {
    cs = cloth.step(float(rep.fluid.dt));
  } catch (const StepTooLarge& e) {
    if (layer_ratio_ >= kStableLayerRatio) throw;
    fail_step(e.check(), e.what() + light_cloth_hint());
  }
  rep.cloth_max_speed = cs.max_speed;
  rep.cloth_max_strain = cs.max_strain;
  porous_->interpolate(cloth.x(), cloth.v());
  clock_.lap(kCloth);
  if (fluid) check_reach(rep.fluid.max_speed, cs.max_speed, rep.fluid.dt, cs.max_strain);  // with this step's cloth
  if (fluid) {
    fluid_->advect();
    rep.crossed = coupling_->resolve().crossed;
    clock_.lap(kCoupling);
  }
}

std::vector<uint8_t> Pipeline::save() const {
  std::vector<uint8_t> out(kMagic, kMagic + 8);
  put(out, kCheckpointVersion);
  put(out, uint64_t(0));  // total size, filled in below
  put(out, fingerprint_);
  size_t at = begin_section(out, tag("PIPE"), 1);
  put(out, time_);
  put(out, totals_);
  put(out, cloth_speed_);
  put(out, clock_.seconds());
  end_section(out, at);
  if (fluid_) {
    at = begin_section(out, tag("DFSP"), 1);
    fluid_->save(out);
    end_section(out, at);
  }
  if (lifecycle_) {
    at = begin_section(out, tag("LIFE"), 1);
    lifecycle_->save(out);
    end_section(out, at);
  }
  for (const auto& c : cloths_) {
    at = begin_section(out, tag("CLTH"), 1);
    for (const Point& q : c->positions()) put(out, q);
    for (const Point& q : c->velocities()) put(out, q);
    end_section(out, at);
  }
  const uint64_t total = out.size() + sizeof(uint64_t);
  std::memcpy(out.data() + 12, &total, sizeof total);
  put(out, crc64(out.data(), out.size()));
  return out;
}

void Pipeline::load(const uint8_t* data, size_t size) {
  // all or nothing: a blob that fails part-way puts the state saved here back
  const std::vector<uint8_t> backup = save();
  try {
    load_unchecked(data, size);
  } catch (...) {
    try {
      load_unchecked(backup.data(), backup.size());
    } catch (...) {
      failed_ = true;  // could not even restore: refuse to step
    }
    throw;
  }
}

void Pipeline::load_unchecked(const uint8_t* data, size_t size) {
  const uint8_t *p = data, *end = data + size;
  if (size < 8 || std::memcmp(p, kMagic, 8) != 0) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: not a soak checkpoint");
  p += 8;
  uint32_t version = 0;
  uint64_t total = 0, fp = 0, crc = 0;
  take(p, end, version);
  if (version != kCheckpointVersion)
    fail(SOAK_ERROR_VERSION_MISMATCH, "checkpoint: format " + std::to_string(version) + ", this library reads " +
                                          std::to_string(kCheckpointVersion));
  take(p, end, total);
  if (size < total || total < kHeader + sizeof crc) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  if (size > total) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: trailing bytes");
  end = data + size - sizeof crc;  // the whole blob's checksum follows the sections
  std::memcpy(&crc, end, sizeof crc);
  if (crc != crc64(data, size - sizeof crc)) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: damaged (checksum mismatch)");
  take(p, end, fp);
  if (fp != fingerprint_) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: made from a different scene");
  const uint8_t* sec = open_section(p, end, tag("PIPE"), 1, "PIPE");
  double t = 0;
  RunTotals tot;
  std::array<double, kStageCount> secs{};
  take(p, sec, t);
  take(p, sec, tot);
  double cloth_speed = 0;
  take(p, sec, cloth_speed);
  take(p, sec, secs);
  close_section(p, sec, "PIPE");
  check_value(finite(t) && t >= 0, "time");
  check_value(finite(cloth_speed) && cloth_speed >= 0, "cloth speed");
  check_value(finite(tot.mass_initial) && finite(tot.mass_emitted) && finite(tot.mass_left_domain) &&
                  tot.mass_initial >= 0 && tot.mass_emitted >= 0 && tot.mass_left_domain >= 0,
              "mass totals");
  for (double v : secs) check_value(finite(v) && v >= 0, "stage time");
  if (fluid_) {
    sec = open_section(p, end, tag("DFSP"), 1, "DFSP");
    fluid_->load(p, sec);
    close_section(p, sec, "DFSP");
  }
  if (lifecycle_) {
    sec = open_section(p, end, tag("LIFE"), 1, "LIFE");
    lifecycle_->load(p, sec);
    close_section(p, sec, "LIFE");
  }
  for (auto& c : cloths_) {
    sec = open_section(p, end, tag("CLTH"), 1, "CLTH");
    std::vector<Point> x(c->nodes()), v(c->nodes());
    for (Point& q : x) take(p, sec, q);
    for (Point& q : v) take(p, sec, q);
    close_section(p, sec, "CLTH");
    for (const auto* w : {&x, &v})
      for (const Point& q : *w) check_value(finite(q[0]) && finite(q[1]) && finite(q[2]), "cloth node");
    c->set_state(x, v);
  }
  if (p != end) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: trailing bytes");
  if (porous_) porous_->interpolate(cloths_.front()->x(), cloths_.front()->v());
  time_ = t;
  totals_ = tot;
  cloth_speed_ = cloth_speed;
  clock_.set(secs);
}

}  // namespace soak
