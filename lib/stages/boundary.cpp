#include "stages/boundary.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_set>

namespace soak {
namespace {

void check_spacing(float spacing, const char* what) {
  if (!std::isfinite(spacing) || !(spacing > 0.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, std::string(what) + ": spacing must be finite and > 0");
}

// Fewest intervals no longer than `spacing`; the relative slack keeps float
// inputs such as 0.1f / 0.01f (10.0000003 in double) at 10.
int intervals(double length, double spacing) {
  double n = std::ceil(length / spacing * (1.0 - 1e-6));
  if (n > 1e6) fail(SOAK_ERROR_INVALID_ARGUMENT, "shape sampling: more than 1e6 samples along one edge");
  return std::max(1, int(n));
}

// intervals() without its limit, for counting
double spans(double length, double spacing) { return std::max(1.0, std::ceil(length / spacing * (1.0 - 1e-6))); }
double length3(const double* d) { return std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]); }

}  // namespace

double count_box(const float lo[3], const float hi[3], double spacing) {
  double n[3];
  for (int a = 0; a < 3; ++a) n[a] = spans(double(hi[a]) - lo[a], spacing);
  return (n[0] + 1) * (n[1] + 1) * (n[2] + 1) - std::max(0.0, n[0] - 1) * std::max(0.0, n[1] - 1) * std::max(0.0, n[2] - 1);
}

double count_sphere(float radius, double spacing) {
  return std::max(1.0, std::round(4 * 3.14159265358979323846 * double(radius) * radius / (spacing * spacing)));
}

double count_plane(const float u[3], const float v[3], double spacing) {
  const double du[3] = {u[0], u[1], u[2]}, dv[3] = {v[0], v[1], v[2]};
  return (spans(length3(du), spacing) + 1) * (spans(length3(dv), spacing) + 1);
}

double count_triangles(const std::vector<Point>& vertices, const std::vector<std::array<uint32_t, 3>>& triangles,
                       double spacing) {
  // edges, plus rows of interior points: about area / spacing^2 and one per row more
  double total = 0;
  for (const auto& t : triangles) {
    double e[3][3], len[3];
    for (int k = 0; k < 3; ++k) {
      const Point &p = vertices.at(t[k]), &q = vertices.at(t[(k + 1) % 3]);
      for (int a = 0; a < 3; ++a) e[k][a] = double(q[a]) - p[a];
      len[k] = length3(e[k]);
    }
    const double c[3] = {e[0][1] * e[2][2] - e[0][2] * e[2][1], e[0][2] * e[2][0] - e[0][0] * e[2][2],
                         e[0][0] * e[2][1] - e[0][1] * e[2][0]};
    const double area = 0.5 * length3(c), longest = std::max({len[0], len[1], len[2]});
    const double rows = longest > 0 ? spans(2 * area / longest, spacing) : 1;
    total += spans(len[0], spacing) + spans(len[1], spacing) + spans(len[2], spacing) + 3 +
             area / (spacing * spacing) + rows;
  }
  return total;
}

std::vector<Point> sample_plane(const float o[3], const float u[3], const float v[3], float spacing) {
  check_spacing(spacing, "plane");
  double lu = std::sqrt(double(u[0]) * u[0] + double(u[1]) * u[1] + double(u[2]) * u[2]);
  double lv = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
  int nu = intervals(lu, spacing), nv = intervals(lv, spacing);
  std::vector<Point> out;
  out.reserve(size_t(nu + 1) * size_t(nv + 1));
  for (int i = 0; i <= nu; ++i)
    for (int j = 0; j <= nv; ++j) {
      double a = double(i) / nu, b = double(j) / nv;
      out.push_back({float(o[0] + a * u[0] + b * v[0]), float(o[1] + a * u[1] + b * v[1]),
                     float(o[2] + a * u[2] + b * v[2])});
    }
  return out;
}

std::vector<Point> sample_triangles(const std::vector<Point>& vertices,
                                    const std::vector<std::array<uint32_t, 3>>& triangles, float spacing) {
  check_spacing(spacing, "mesh");
  std::vector<Point> out;
  std::unordered_set<std::string> seen;  // exact coordinates already emitted
  auto add = [&](const Point& p) {
    std::string key(reinterpret_cast<const char*>(p.data()), sizeof(Point));
    if (seen.insert(key).second) out.push_back(p);
  };
  using D3 = std::array<double, 3>;
  auto d3 = [](const Point& p) { return D3{p[0], p[1], p[2]}; };
  auto len = [](const D3& p, const D3& q) {
    return std::sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
  };
  auto lerp = [](const D3& p, const D3& q, double t) {
    return D3{p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), p[2] + t * (q[2] - p[2])};
  };
  // points along p -> q at most `spacing` apart; an edge is walked from its
  // lexicographically smaller end, so triangles that share it emit the same floats
  auto segment = [&](D3 p, D3 q, bool canonical) {
    if (canonical && q < p) std::swap(p, q);
    const int n = intervals(len(p, q), spacing);
    for (int i = 0; i <= n; ++i) {
      const D3 x = lerp(p, q, double(i) / n);
      add({float(x[0]), float(x[1]), float(x[2])});
    }
  };
  for (const auto& t : triangles) {
    D3 v[3] = {d3(vertices.at(t[0])), d3(vertices.at(t[1])), d3(vertices.at(t[2]))};
    // rows parallel to the longest edge (a, b), `spacing` apart towards the
    // apex c, each row sampled at `spacing`: isotropic however thin the
    // triangle (a barycentric lattice crowds a sliver's short side)
    int k = 0;
    double best = -1;
    for (int e = 0; e < 3; ++e) {
      const double l = len(v[e], v[(e + 1) % 3]);
      if (l > best) best = l, k = e;
    }
    const D3 a = v[k], b = v[(k + 1) % 3], c = v[(k + 2) % 3];
    segment(a, b, true);
    segment(b, c, true);
    segment(c, a, true);
    const double ab = len(a, b);
    const D3 u{(b[0] - a[0]) / ab, (b[1] - a[1]) / ab, (b[2] - a[2]) / ab};
    const D3 ac{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const double along = ac[0] * u[0] + ac[1] * u[1] + ac[2] * u[2];
    const double height = len(c, D3{a[0] + along * u[0], a[1] + along * u[1], a[2] + along * u[2]});
    const int rows = intervals(height, spacing);
    for (int r = 1; r < rows; ++r) {  // interior rows; the edges are done
      const double f = double(r) / rows;
      const D3 p = lerp(a, c, f), q = lerp(b, c, f);
      const int n = intervals(len(p, q), spacing);
      for (int i = 1; i < n; ++i) {
        const D3 x = lerp(p, q, double(i) / n);
        add({float(x[0]), float(x[1]), float(x[2])});
      }
    }
  }
  return out;
}

std::vector<Point> sample_box(const float lo[3], const float hi[3], float spacing) {
  check_spacing(spacing, "box");
  for (int a = 0; a < 3; ++a)
    if (!(lo[a] < hi[a])) fail(SOAK_ERROR_INVALID_ARGUMENT, "box: min must be below max on every axis");
  int n[3];
  for (int a = 0; a < 3; ++a) n[a] = intervals(double(hi[a]) - lo[a], spacing);
  // lattice points (i, j, k) with at least one index on its extreme, each
  // once; for inner (i, j) only k = 0 and k = n[2], so the work is O(surface)
  std::vector<Point> out;
  auto emit = [&](int i, int j, int k) {
    int idx[3] = {i, j, k};
    Point p;
    for (int a = 0; a < 3; ++a) p[a] = float(lo[a] + (double(hi[a]) - lo[a]) * idx[a] / n[a]);
    out.push_back(p);
  };
  for (int i = 0; i <= n[0]; ++i)
    for (int j = 0; j <= n[1]; ++j) {
      if (i == 0 || i == n[0] || j == 0 || j == n[1]) {
        for (int k = 0; k <= n[2]; ++k) emit(i, j, k);
      } else {
        emit(i, j, 0);
        emit(i, j, n[2]);
      }
    }
  return out;
}

std::vector<Point> sample_sphere(const float c[3], float radius, float spacing) {
  check_spacing(spacing, "sphere");
  if (!std::isfinite(radius) || !(radius > 0.0f)) fail(SOAK_ERROR_INVALID_ARGUMENT, "sphere: radius must be > 0");
  const double pi = 3.14159265358979323846;
  size_t n = std::max<size_t>(1, size_t(std::lround(4 * pi * double(radius) * radius / (double(spacing) * spacing))));
  const double golden = pi * (3.0 - std::sqrt(5.0));
  std::vector<Point> out(n);
  for (size_t i = 0; i < n; ++i) {
    double z = 1.0 - 2.0 * (double(i) + 0.5) / double(n);
    double rr = std::sqrt(std::max(0.0, 1.0 - z * z)), phi = golden * double(i);
    out[i] = {float(c[0] + radius * rr * std::cos(phi)), float(c[1] + radius * rr * std::sin(phi)),
              float(c[2] + radius * z)};
  }
  return out;
}

Boundary::Boundary(Context& ctx, NeighborSearch& ns, float rest_density)
    : ctx_(ctx),
      ns_(ns),
      rho0_(rest_density),
      set_(ns.add_set("boundary")),
      psi_kernel_(ctx, "boundary", "boundary_psi") {
  if (!std::isfinite(rest_density) || !(rest_density > 0.0f))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "boundary: rest density must be > 0");
  ns_.link(set_, set_);
}

void Boundary::set_points(const std::vector<Point>& points) {
  const Grid& g = ns_.grid();  // points must lie in the search domain
  std::vector<cl_float4> host(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(points[i][a]) || points[i][a] < g.origin[a] || points[i][a] > g.domain_max[a])
        fail(SOAK_ERROR_INVALID_ARGUMENT, "boundary particle " + std::to_string(i) +
                                              " lies outside the domain or is not finite");
    host[i] = cl_float4{{points[i][0], points[i][1], points[i][2], 0.0f}};
  }
  count_ = points.size();
  if (positions_.size() < count_) positions_ = Buffer<cl_float4>(ctx_, count_, "boundary.positions");
  if (psi_.size() < count_) psi_ = Buffer<cl_float>(ctx_, count_, "boundary.psi");
  positions_.write(host.data(), count_);
  ns_.update(set_, positions_, count_);
  if (count_ == 0) return;
  Buffer<cl_float> ones(ctx_, count_, "boundary.unit_mass"), sum(ctx_, count_, "boundary.kernel_sum");
  ones.fill(1.0f, count_);
  ns_.density(set_, set_, ones, sum);  // sum_k W_bk
  psi_kernel_.args(sum, static_cast<cl_uint>(count_), rho0_, psi_).run(count_);
}

}  // namespace soak
