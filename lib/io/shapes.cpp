#include "io/shapes.hpp"

#include <cmath>

namespace soak::io {
namespace {

struct Builder {
  Mesh& m;
  uint32_t base;
  explicit Builder(Mesh& out) : m(out), base(uint32_t(out.vertex_count())) {}
  void vertex(float x, float y, float z) { m.vertices.insert(m.vertices.end(), {x, y, z}); }
  void tri(uint32_t a, uint32_t b, uint32_t c) { m.indices.insert(m.indices.end(), {base + a, base + b, base + c}); }
  void quad(uint32_t a, uint32_t b, uint32_t c, uint32_t d) { tri(a, b, c), tri(a, c, d); }
};

}  // namespace

void append_surface(const soak_boundary_desc& d, Mesh& out) {
  Builder b(out);
  switch (d.shape) {
    case SOAK_SHAPE_BOX: {
      for (int k = 0; k < 8; ++k)  // corner k: bit 0 x, bit 1 y, bit 2 z at max
        b.vertex(k & 1 ? d.max[0] : d.min[0], k & 2 ? d.max[1] : d.min[1], k & 4 ? d.max[2] : d.min[2]);
      b.quad(0, 2, 3, 1), b.quad(4, 5, 7, 6);  // z min, z max (outward)
      b.quad(0, 1, 5, 4), b.quad(2, 6, 7, 3);  // y min, y max
      b.quad(0, 4, 6, 2), b.quad(1, 3, 7, 5);  // x min, x max
      break;
    }
    case SOAK_SHAPE_SPHERE: {
      constexpr int kLon = 24, kLat = 12;
      const double pi = std::acos(-1.0);
      for (int i = 0; i <= kLat; ++i)
        for (int j = 0; j < kLon; ++j) {
          const double th = pi * i / kLat, ph = 2 * pi * j / kLon;
          b.vertex(d.center[0] + d.radius * float(std::sin(th) * std::cos(ph)),
                   d.center[1] + d.radius * float(std::sin(th) * std::sin(ph)), d.center[2] + d.radius * float(std::cos(th)));
        }
      for (int i = 0; i < kLat; ++i)
        for (int j = 0; j < kLon; ++j) {
          const uint32_t a = uint32_t(i * kLon + j), c = uint32_t(i * kLon + (j + 1) % kLon);
          b.quad(a, a + kLon, c + kLon, c);  // the poles' degenerate triangles are harmless to a viewer
        }
      break;
    }
    case SOAK_SHAPE_PLANE:
      for (int k = 0; k < 4; ++k) {
        const float s = k == 1 || k == 2 ? 1.f : 0.f, t = k >= 2 ? 1.f : 0.f;
        b.vertex(d.origin[0] + s * d.u[0] + t * d.v[0], d.origin[1] + s * d.u[1] + t * d.v[1],
                 d.origin[2] + s * d.u[2] + t * d.v[2]);
      }
      b.quad(0, 1, 2, 3);
      break;
    case SOAK_SHAPE_MESH:
      out.vertices.insert(out.vertices.end(), d.vertices, d.vertices + 3 * size_t(d.vertex_count));
      for (size_t i = 0; i < 3 * size_t(d.triangle_count); ++i) out.indices.push_back(b.base + d.indices[i]);
      break;
    default:
      break;
  }
}

}  // namespace soak::io
