#include "stages/cloth_porous.hpp"

#include "core/error.hpp"
#include "stages/boundary.hpp"

#include <algorithm>
#include <cmath>
#include <map>

namespace soak {

namespace {
// sample_porous's subdivisions of a face: about one sample per spacing^2 of
// area (n^2 = area / spacing^2), and no fewer than one per two spacings along
// the longest edge (slivers)
double subdivisions(const Point& a, const Point& b, const Point& c, double spacing) {
  double longest = 0;
  const Point* v[3] = {&a, &b, &c};
  for (int k = 0; k < 3; ++k) {
    const Point &p = *v[k], &q = *v[(k + 1) % 3];
    longest = std::max(longest, std::sqrt(double(p[0] - q[0]) * (p[0] - q[0]) + double(p[1] - q[1]) * (p[1] - q[1]) +
                                          double(p[2] - q[2]) * (p[2] - q[2])));
  }
  const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
  const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
  const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
  const double area = 0.5 * std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
  return std::ceil(std::max(std::sqrt(area), 0.5 * longest) / spacing * (1 - 1e-9));
}
}  // namespace

double porous_face_count(const Point& a, const Point& b, const Point& c, double spacing) {
  const double n = std::max(1.0, subdivisions(a, b, c, spacing));
  return n * n;
}

std::vector<PorousSample> sample_porous(const ClothMesh& mesh, float spacing, double* margin) {
  if (margin) *margin = 0;
  if (!(spacing > 0.0f) || !std::isfinite(spacing))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "porous particles: spacing must be > 0");
  std::vector<PorousSample> out;
  for (uint32_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    const Point &a = mesh.vertices.at(t[0]), &b = mesh.vertices.at(t[1]), &c = mesh.vertices.at(t[2]);
    const double nd = subdivisions(a, b, c, spacing);
    if (nd > 4096)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "porous particles: more than 4096 subdivisions of face " + std::to_string(f) +
                                            " (it is over 4096 porous spacings, 1.5 fluid.particle_radius, across)");
    const int n = std::max(1, int(nd));
    if (margin) {  // a sub-triangle is the face scaled by 1/n: its vertices lie 2/3 of a median from the centroid
      double med = 0;
      const Point* v[3] = {&a, &b, &c};
      for (int k = 0; k < 3; ++k) {
        double m2 = 0;
        for (int ax = 0; ax < 3; ++ax) {
          const double mid = 0.5 * (double((*v[(k + 1) % 3])[ax]) + (*v[(k + 2) % 3])[ax]);
          m2 += (mid - (*v[k])[ax]) * (mid - (*v[k])[ax]);
        }
        med = std::max(med, std::sqrt(m2));
      }
      *margin = std::max(*margin, 2.0 / 3.0 * med / n);
    }
    // centroids of the upward (i, j) and downward sub-triangles, in barycentric (b1, b2)
    auto add = [&](double b1, double b2) {
      const double b0 = 1.0 - b1 - b2;
      out.push_back({f, {t[0], t[1], t[2]}, {float(b0), float(b1), float(b2)}});
    };
    for (int i = 0; i < n; ++i)
      for (int j = 0; i + j < n; ++j) {
        add((i + 1.0 / 3) / n, (j + 1.0 / 3) / n);
        if (i + j < n - 1) add((i + 2.0 / 3) / n, (j + 2.0 / 3) / n);
      }
  }
  return out;
}

std::vector<float> paper_capacity(const ClothMesh& rest, const std::vector<PorousSample>& samples, double h,
                                  double kg_per_volume) {
  const size_t n = samples.size();
  std::vector<std::array<double, 3>> x(n);
  for (size_t i = 0; i < n; ++i) {
    x[i] = {0, 0, 0};
    for (int k = 0; k < 3; ++k)
      for (int a = 0; a < 3; ++a) x[i][a] += double(samples[i].weight[k]) * rest.vertices[samples[i].corner[k]][a];
  }
  // the rest state's kernel sums over a cell hash of side h
  auto cell = [&](const std::array<double, 3>& p) {
    return std::array<int64_t, 3>{int64_t(std::floor(p[0] / h)), int64_t(std::floor(p[1] / h)),
                                  int64_t(std::floor(p[2] / h))};
  };
  std::map<std::array<int64_t, 3>, std::vector<uint32_t>> cells;
  for (uint32_t i = 0; i < n; ++i) cells[cell(x[i])].push_back(i);
  const double sigma = 8.0 / (M_PI * h * h * h);
  auto w = [&](double r) {
    const double q = r / h;
    if (q <= 0.5) return sigma * (6 * q * q * (q - 1) + 1);
    if (q <= 1.0) return sigma * 2 * (1 - q) * (1 - q) * (1 - q);
    return 0.0;
  };
  std::vector<float> cap(rest.vertices.size(), 0.0f);
  std::vector<double> acc(rest.vertices.size(), 0.0);
  for (size_t i = 0; i < n; ++i) {
    const std::array<int64_t, 3> c = cell(x[i]);
    double sum = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == cells.end()) continue;
          for (uint32_t j : it->second) {
            const double d0 = x[i][0] - x[j][0], d1 = x[i][1] - x[j][1], d2 = x[i][2] - x[j][2];
            sum += w(std::sqrt(d0 * d0 + d1 * d1 + d2 * d2));
          }
        }
    const double volume = 1.0 / sum;  // Akinci 2012: the particle's share of the sheet
    for (int k = 0; k < 3; ++k) acc[samples[i].corner[k]] += double(samples[i].weight[k]) * volume * kg_per_volume;
  }
  for (size_t k = 0; k < acc.size(); ++k) cap[k] = float(acc[k]);
  return cap;
}

ClothPorous::ClothPorous(Context& ctx, NeighborSearch& ns, const ClothMesh& mesh, float spacing, float rest_density)
    : ctx_(ctx),
      ns_(ns),
      set_(ns.add_set("porous")),
      nodes_(mesh.vertices.size()),
      rho0_(rest_density),
      samples_(sample_porous(mesh, spacing, &margin_)),
      interpolate_(ctx, "cloth_porous", "porous_interpolate"),
      to_nodes_(ctx, "cloth_porous", "porous_to_nodes"),
      psi_kernel_(ctx, "cloth_porous", "porous_psi"),
      velocity_sorted_(ctx, "cloth_porous", "porous_velocity_sorted"),
      inverse_mass_(ctx, "cloth_porous", "porous_inverse_mass_sorted") {
  ns_.link(set_, set_);
  const size_t n = samples_.size();
  no_lists_ = Buffer<cl_uint>(ctx, n + 1, "porous.no_wall_lists");
  no_lists_.fill(0u, n + 1);
  no_x_ = Buffer<cl_float4>(ctx, 1, "porous.no_wall_points");
  no_x_.fill(cl_float4{{0, 0, 0, 0}}, 1);
  no_psi_ = Buffer<cl_float>(ctx, 1, "porous.no_wall_psi");
  no_psi_.fill(0.0f, 1);
  // each particle's share of the rest area: its face's area over the face's n^2 particles
  {
    std::vector<uint32_t> per_face(mesh.triangles.size(), 0);
    for (const PorousSample& s : samples_) ++per_face[s.face];
    area_.resize(n);
    for (size_t p = 0; p < n; ++p) {
      const std::array<uint32_t, 3>& t = mesh.triangles[samples_[p].face];
      const Point &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
      double u[3], v[3];
      for (int k = 0; k < 3; ++k) u[k] = double(b[k]) - a[k], v[k] = double(c[k]) - a[k];
      const double cx = u[1] * v[2] - u[2] * v[1], cy = u[2] * v[0] - u[0] * v[2], cz = u[0] * v[1] - u[1] * v[0];
      area_[p] = float(0.5 * std::sqrt(cx * cx + cy * cy + cz * cz) / per_face[samples_[p].face]);
    }
  }
  // node -> (particle, weight), particles in sampling order within a node
  std::vector<std::vector<std::pair<uint32_t, float>>> per(nodes_);
  std::vector<cl_uint4> corner(n);
  std::vector<cl_float4> weight(n);
  for (uint32_t p = 0; p < n; ++p) {
    const PorousSample& s = samples_[p];
    corner[p] = {{s.corner[0], s.corner[1], s.corner[2], 0u}};
    weight[p] = {{s.weight[0], s.weight[1], s.weight[2], 0.0f}};
    for (int k = 0; k < 3; ++k) per[s.corner[k]].push_back({p, s.weight[k]});
  }
  off_.assign(1, 0);
  for (const auto& v : per) {
    for (auto [p, w] : v) part_.push_back(p), w_.push_back(w);
    off_.push_back(uint32_t(part_.size()));
  }
  corner_ = Buffer<cl_uint4>(ctx, std::max<size_t>(n, 1), "porous.corner");
  weight_ = Buffer<cl_float4>(ctx, std::max<size_t>(n, 1), "porous.weight");
  x_ = Buffer<cl_float4>(ctx, std::max<size_t>(n, 1), "porous.x");
  v_ = Buffer<cl_float4>(ctx, std::max<size_t>(n, 1), "porous.v");
  v_sorted_ = Buffer<cl_float4>(ctx, std::max<size_t>(n, 1), "porous.v_sorted");
  ones_ = Buffer<cl_float>(ctx, std::max<size_t>(n, 1), "porous.unit_mass");
  sum_ = Buffer<cl_float>(ctx, std::max<size_t>(n, 1), "porous.kernel_sum");
  psi_sorted_ = Buffer<cl_float>(ctx, std::max<size_t>(n, 1), "porous.psi");
  psi_ = Buffer<cl_float>(ctx, std::max<size_t>(n, 1), "porous.psi_user");
  map_off_ = Buffer<cl_uint>(ctx, off_.size(), "porous.map_offsets");
  map_part_ = Buffer<cl_uint>(ctx, std::max<size_t>(part_.size(), 1), "porous.map_particles");
  map_w_ = Buffer<cl_float>(ctx, std::max<size_t>(w_.size(), 1), "porous.map_weights");
  corner_.write(corner.data(), n);
  weight_.write(weight.data(), n);
  ones_.fill(1.0f, std::max<size_t>(n, 1));
  map_off_.write(off_.data(), off_.size());
  map_part_.write(part_.data(), part_.size());
  map_w_.write(w_.data(), w_.size());
  std::vector<float> wsum(nodes_, 0.0f);
  for (size_t i = 0; i < nodes_; ++i)
    for (uint32_t o = off_[i]; o < off_[i + 1]; ++o) wsum[i] += w_[o];
  wsum_ = Buffer<cl_float>(ctx, std::max<size_t>(nodes_, 1), "porous.node_weight_sum");
  wsum_.write(wsum.data(), nodes_);
}

void ClothPorous::update(const Buffer<cl_float4>& node_x, const Buffer<cl_float4>& node_v) {
  interpolate(node_x, node_v);
  sort();
  compute_psi();
}

void ClothPorous::interpolate(const Buffer<cl_float4>& node_x, const Buffer<cl_float4>& node_v) {
  const size_t n = samples_.size();
  if (n == 0) return;
  interpolate_.args(node_x, node_v, corner_, weight_, cl_uint(n), x_, v_).run(n);
}

void ClothPorous::sort() {
  const size_t n = samples_.size();
  if (n == 0) return;
  // Akinci 2012 volumes of the moved particles: psi = rho0 / sum_k W_pk
  ns_.update(set_, x_, n);
  ns_.to_sorted(set_, v_, v_sorted_);
}

void ClothPorous::compute_psi(const Buffer<cl_uint>* wet) {
  const size_t n = samples_.size();
  if (n == 0) return;
  // unit masses: the kernel sum, sorted order
  if (wet)
    ns_.density_masked(set_, set_, ones_, *wet, sum_);
  else
    ns_.density(set_, set_, ones_, sum_);
  psi_kernel_.args(sum_, cl_uint(n), rho0_, psi_sorted_).run(n);
}


std::vector<float> ClothPorous::psi() {
  ns_.to_user(set_, psi_sorted_, psi_);
  return psi_.to_vector(samples_.size());
}

void ClothPorous::to_nodes(const Buffer<cl_float4>& f, Buffer<cl_float4>& node_f) {
  to_nodes_.args(f, map_off_, map_part_, map_w_, cl_uint(nodes_), node_f).run(nodes_);
}

void ClothPorous::velocities_sorted_from(const Buffer<cl_float4>& node_v) {
  const size_t n = samples_.size();
  if (n == 0) return;
  velocity_sorted_.args(node_v, corner_, weight_, ns_.set(set_).perm, cl_uint(n), v_sorted_).run(n);
}

void ClothPorous::inverse_masses_sorted(const Buffer<cl_float>& m_solid, const Buffer<cl_float>& m_liquid,
                                        const Buffer<cl_uint>& pinned, Buffer<cl_float>& inv_m) {
  const size_t n = samples_.size();
  if (n == 0) return;
  inverse_mass_.args(m_solid, m_liquid, pinned, wsum_, corner_, weight_, ns_.set(set_).perm, cl_uint(n), inv_m).run(n);
}

PorousWalls ClothPorous::walls(const Boundary* boundary, const Buffer<cl_uint>* mask, bool use) {
  if (!boundary || !use) return {no_lists_, no_lists_, no_x_, no_psi_, false};
  const NeighborLists& pb = ns_.build_lists(set_, boundary->set(), mask);
  return {pb.offsets, pb.indices, ns_.set(boundary->set()).sorted_pos, boundary->psi(), true};
}

}  // namespace soak
