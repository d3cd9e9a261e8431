#include "pipeline/budget.hpp"

#include "core/error.hpp"
#include "pipeline/seeding.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/coupling.hpp"
#include "stages/lifecycle.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace soak {

std::string count_text(double n, const char* format) {
  char b[32];
  std::snprintf(b, sizeof b, format ? format : n < 1e15 ? "%.0f" : "%.3g", n);
  return b;
}

namespace {

// Self-collision tests each node against the nodes within 1.5 d: about
// pi (1.5 d)^2 / (area per node) of them on a sheet.  d far beyond the node
// spacing makes that quadratic (a 0.03 m distance on a 0.67 mm mesh: 9,500
// each, 2 GB of lists), so more than kMaxSelfPairs each is refused.
constexpr double kMaxSelfPairs = 1000;

// The mean node spacing of a cloth, sqrt(area per node); 0 for a degenerate mesh (build_cloth names the triangle).
double node_spacing(const ClothSpec& c, double nodes) {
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
  return area > 0 && nodes > 0 ? std::sqrt(area / nodes) : 0.0;
}

// The nodes a node of a sheet at `spacing` finds within `reach` (a disc of them), the pair budget's count.
double nodes_within(double reach, double spacing) { return 3.14159265358979 * reach * reach / (spacing * spacing); }

void check_self_pairs(const ClothSpec& c, double nodes) {
  if (!(c.self_distance > 0)) return;
  const double spacing = node_spacing(c, nodes), reach = 1.5 * double(c.self_distance);
  if (!(spacing > 0)) return;
  const double pairs = nodes_within(reach, spacing);
  if (pairs > kMaxSelfPairs) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  ": self_collision %.3g m is %.0f node spacings (%.3g m): each node would test about %.0f others "
                  "(at most %.0f); keep self_collision near the node spacing",
                  double(c.self_distance), double(c.self_distance) / spacing, spacing, pairs, kMaxSelfPairs);
    fail(SOAK_ERROR_SCENE, c.label + msg);
  }
}

// Contact between cloths lists every node's neighbours within the distance +
// the largest adhesion reach, of its own cloth too: the same bound per node.
void check_contact_pairs(const SceneSpec& s) {
  if (!(s.cloth_contact > 0)) return;
  double reach = 0;
  for (const ClothSpec& c : s.cloths)
    if (c.porous.on && c.porous.wet_contact && c.porous.adhesion > 0)
      reach = std::max(reach, double(adhesion_reach(c.porous.adhesion_reach, c.thickness)));
  const double h = double(s.cloth_contact) + reach;
  for (const ClothSpec& c : s.cloths) {
    const double nodes = c.grid ? double(c.nu) * c.nv : double(c.vertices.size());
    const double spacing = node_spacing(c, nodes);
    if (!(spacing > 0)) continue;
    const double pairs = nodes_within(h, spacing);
    if (pairs > kMaxSelfPairs) {
      char msg[400];
      std::snprintf(msg, sizeof msg,
                    "cloth_contact: distance %.3g m (+ %.3g m of adhesion reach) is %.0f node spacings of %s "
                    "(%.3g m): each node would test about %.0f others (at most %.0f); keep the distance near the "
                    "node spacing",
                    double(s.cloth_contact), reach, h / spacing, c.label.c_str(), spacing, pairs, kMaxSelfPairs);
      fail(SOAK_ERROR_SCENE, msg);
    }
  }
}

// Device bytes per element the solver surely needs: half of what was
// measured (docs/dam_break_sizes.csv: 840 B a fluid particle, 120 B a
// boundary sample, neighbour lists included), so only what cannot fit is refused.
constexpr double kFluidBytes = 420, kSampleBytes = 60, kNodeBytes = 100;

}  // namespace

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
  check_contact_pairs(s);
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

uint64_t fluid_capacity(const SceneSpec& s, size_t initial) {
  const uint64_t emitted_max = Lifecycle::max_emitted(s.emitters, s.fluid.radius, s.dt);
  uint64_t cap = s.fluid.capacity ? s.fluid.capacity : initial + emitted_max;
  // a cloth's emission makes particles of at least m_min from liquid it absorbed: room for as
  // many again (when it is full, drops wait on the cloth and a warning says so)
  const bool emits = std::any_of(s.cloths.begin(), s.cloths.end(), [](const ClothSpec& c) { return c.porous.emission; });
  if (emits && !s.fluid.capacity) cap = 2 * (initial + emitted_max) + 4096;
  if (cap < initial)
    fail(SOAK_ERROR_SCENE, "fluid.capacity (" + std::to_string(cap) + ") is below the " + std::to_string(initial) +
                               " particles the blocks hold");
  if (cap > 0xFFFFFFF0ull) fail(SOAK_ERROR_SCENE, "more than 2^32 fluid particles");
  return cap;
}

}  // namespace soak
