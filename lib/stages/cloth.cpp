#include "stages/cloth.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

namespace soak {
namespace {

double dist(const Point& a, const Point& b) {
  double s = 0;
  for (int k = 0; k < 3; ++k) s += double(a[k] - b[k]) * (a[k] - b[k]);
  return std::sqrt(s);
}

std::pair<uint32_t, uint32_t> edge_key(uint32_t a, uint32_t b) { return {std::min(a, b), std::max(a, b)}; }

float stiffness(const ClothParams& p, SpringKind k) {
  return k == SpringKind::Stretch ? p.k_stretch : k == SpringKind::Shear ? p.k_shear : p.k_bend;
}

}  // namespace

ClothMesh make_grid_mesh(const float o[3], const float u[3], const float v[3], uint32_t nu, uint32_t nv) {
  if (nu < 2 || nv < 2) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth grid: need at least 2 x 2 nodes");
  if (uint64_t(nu) * nv > (1u << 26)) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth grid: more than 2^26 nodes");
  ClothMesh m;
  m.nu = nu, m.nv = nv;
  for (uint32_t j = 0; j < nv; ++j)
    for (uint32_t i = 0; i < nu; ++i) {
      const double a = double(i) / (nu - 1), b = double(j) / (nv - 1);
      m.vertices.push_back({float(o[0] + a * u[0] + b * v[0]), float(o[1] + a * u[1] + b * v[1]),
                            float(o[2] + a * u[2] + b * v[2])});
    }
  for (uint32_t j = 0; j + 1 < nv; ++j)
    for (uint32_t i = 0; i + 1 < nu; ++i) {
      const uint32_t p = j * nu + i;
      m.triangles.push_back({p, p + 1, p + nu + 1});
      m.triangles.push_back({p, p + nu + 1, p + nu});
    }
  return m;
}

void check_cloth_mesh(const ClothMesh& mesh) {
  if (mesh.vertices.size() < 3 || mesh.triangles.empty())
    fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth mesh: needs at least 3 vertices and 1 triangle");
  std::map<std::pair<uint32_t, uint32_t>, int> uses;
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    const auto& tr = mesh.triangles[t];
    const std::string name = "cloth mesh: triangle " + std::to_string(t);
    for (uint32_t k : tr)
      if (k >= mesh.vertices.size())
        fail(SOAK_ERROR_INVALID_ARGUMENT, name + " names vertex " + std::to_string(k) + " of " +
                                              std::to_string(mesh.vertices.size()));
    if (tr[0] == tr[1] || tr[1] == tr[2] || tr[0] == tr[2])
      fail(SOAK_ERROR_INVALID_ARGUMENT, name + " repeats a vertex");
    const Point &a = mesh.vertices[tr[0]], &b = mesh.vertices[tr[1]], &c = mesh.vertices[tr[2]];
    const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
    const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
    const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    const double area2 = std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
    const double scale = dist(a, b) * dist(a, b) + dist(a, c) * dist(a, c);
    if (!(area2 > 1e-10 * scale)) fail(SOAK_ERROR_INVALID_ARGUMENT, name + " is degenerate (zero area)");
    for (int k = 0; k < 3; ++k)
      if (++uses[edge_key(tr[k], tr[(k + 1) % 3])] > 2)
        fail(SOAK_ERROR_INVALID_ARGUMENT, name + " shares edge (" + std::to_string(tr[k]) + ", " +
                                              std::to_string(tr[(k + 1) % 3]) +
                                              ") with two other triangles: the mesh is not manifold");
  }
}

std::vector<Spring> build_springs(const ClothMesh& mesh) {
  std::vector<Spring> s;
  auto add = [&](uint32_t a, uint32_t b, SpringKind k) {
    s.push_back({a, b, float(dist(mesh.vertices[a], mesh.vertices[b])), k});
  };
  if (mesh.nu > 0) {
    const uint32_t nu = mesh.nu, nv = mesh.nv;
    auto id = [&](uint32_t i, uint32_t j) { return j * nu + i; };
    for (uint32_t j = 0; j < nv; ++j)
      for (uint32_t i = 0; i < nu; ++i) {
        if (i + 1 < nu) add(id(i, j), id(i + 1, j), SpringKind::Stretch);
        if (j + 1 < nv) add(id(i, j), id(i, j + 1), SpringKind::Stretch);
        if (i + 1 < nu && j + 1 < nv) {
          add(id(i, j), id(i + 1, j + 1), SpringKind::Shear);
          add(id(i + 1, j), id(i, j + 1), SpringKind::Shear);
        }
        if (i + 2 < nu) add(id(i, j), id(i + 2, j), SpringKind::Bend);
        if (j + 2 < nv) add(id(i, j), id(i, j + 2), SpringKind::Bend);
      }
    return s;
  }
  // general meshes: every edge stretches; across each interior edge the two
  // opposite vertices form a bend spring
  std::map<std::pair<uint32_t, uint32_t>, std::vector<uint32_t>> opposite;
  for (const auto& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) opposite[edge_key(t[k], t[(k + 1) % 3])].push_back(t[(k + 2) % 3]);
  for (const auto& [e, opp] : opposite) {
    add(e.first, e.second, SpringKind::Stretch);
    if (opp.size() == 2 && opp[0] != opp[1]) add(opp[0], opp[1], SpringKind::Bend);
  }
  return s;
}

std::vector<uint32_t> pin_preset(const ClothMesh& mesh, const std::string& name) {
  if (mesh.nu == 0) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth pins: preset '" + name + "' needs a generated grid");
  const uint32_t nu = mesh.nu, nv = mesh.nv;
  std::vector<uint32_t> p;
  if (name == "corners") p = {0, nu - 1, (nv - 1) * nu, nv * nu - 1};
  else if (name == "top_corners") p = {(nv - 1) * nu, nv * nu - 1};
  else if (name == "top_edge")
    for (uint32_t i = 0; i < nu; ++i) p.push_back((nv - 1) * nu + i);
  else if (name == "all_edges") {
    for (uint32_t j = 0; j < nv; ++j)
      for (uint32_t i = 0; i < nu; ++i)
        if (i == 0 || j == 0 || i == nu - 1 || j == nv - 1) p.push_back(j * nu + i);
  } else {
    fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth pins: unknown preset '" + name +
                                          "' (expected corners, top_corners, top_edge or all_edges)");
  }
  return p;
}

std::vector<uint32_t> nodes_in_box(const ClothMesh& mesh, const float lo[3], const float hi[3]) {
  std::vector<uint32_t> p;
  for (uint32_t i = 0; i < mesh.vertices.size(); ++i) {
    bool in = true;
    for (int a = 0; a < 3; ++a) in = in && mesh.vertices[i][a] >= lo[a] && mesh.vertices[i][a] <= hi[a];
    if (in) p.push_back(i);
  }
  return p;
}

std::vector<uint32_t> pin_box(const ClothMesh& mesh, const float lo[3], const float hi[3]) {
  std::vector<uint32_t> p = nodes_in_box(mesh, lo, hi);
  if (p.empty()) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth pins: the box holds no node");
  return p;
}

Cloth::Cloth(Context& ctx, const ClothMesh& mesh, const ClothParams& p, const std::vector<uint32_t>& pinned,
             const std::vector<float>& node_mass, const std::vector<Spring>& springs)
    : ctx_(ctx),
      p_(p),
      n_(mesh.vertices.size()),
      substep_(ctx, "cloth", "cloth_substep"),
      health_(ctx, "cloth", "cloth_health"),
      scan_(ctx) {
  if (!mesh.triangles.empty() || springs.empty()) check_cloth_mesh(mesh);
  if (mesh.triangles.empty() && node_mass.empty())
    fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: a mesh without triangles needs node masses");
  for (float k : {p.k_stretch, p.k_shear, p.k_bend, p.spring_damping, p.air_damping})
    if (!(k >= 0.0f) || !std::isfinite(k))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: stiffness and damping must be finite and >= 0");
  if (!(p.areal_density > 0.0f) || !std::isfinite(p.areal_density))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: areal density must be > 0");
  if (p.substeps < 1) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: substeps must be >= 1");
  for (const ClothParams::PinWindow& w : p.pin_motion)
    if (!(std::isfinite(w.start) && std::isfinite(w.end) && w.end > w.start && std::isfinite(w.v[0]) &&
          std::isfinite(w.v[1]) && std::isfinite(w.v[2])))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: a pin motion needs a finite window, end after start, and a finite velocity");
  if (!p.pin_motion.empty()) {
    if (pinned.empty()) fail(SOAK_ERROR_SCENE, "cloth: moving pins need pinned nodes (the cloth has none)");
    pin_velocity_ = Kernel(ctx, "cloth", "cloth_pin_velocity");
  }
  std::vector<cl_uint> pin(n_, 0);
  for (uint32_t i : pinned) {
    if (i >= n_)
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth pins: node " + std::to_string(i) + " does not exist (the mesh has " +
                                            std::to_string(n_) + " nodes)");
    pin[i] = 1;
  }
  springs_ = springs.empty() ? build_springs(mesh) : springs;
  for (const Spring& sp : springs_)
    if (sp.a >= n_ || sp.b >= n_ || sp.a == sp.b || !(sp.rest > 0.0f))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: a spring joins missing or equal nodes, or has no rest length");
  solid_.assign(n_, 0.0f);
  std::vector<float> area(n_, 0.0f);  // a third of each triangle's rest area to each corner (wet contact)
  if (!node_mass.empty()) {
    if (node_mass.size() != n_) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: node masses and nodes differ in count");
    solid_ = node_mass;
  } else {
    for (const auto& t : mesh.triangles) {
      const Point &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
      const double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
      const double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
      const double cr[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                            e1[0] * e2[1] - e1[1] * e2[0]};
      const double ta = 0.5 * std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
      for (uint32_t k : t) solid_[k] += float(ta * p.areal_density / 3.0), area[k] += float(ta / 3.0);
    }
  }
  for (size_t i = 0; i < n_; ++i)
    if (!(solid_[i] > 0.0f))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: node " + std::to_string(i) + " has no mass (it is in no triangle)");
  // per-node CSR of springs, each listed at both ends in spring order
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> adj(n_);  // (other node, spring)
  for (uint32_t s = 0; s < springs_.size(); ++s) {
    adj[springs_[s].a].push_back({springs_[s].b, s});
    adj[springs_[s].b].push_back({springs_[s].a, s});
  }
  std::vector<cl_uint> node, adj_spring;
  std::vector<cl_float> rest;
  adj_off_host_.assign(1, 0);
  for (size_t i = 0; i < n_; ++i) {
    for (auto [j, s] : adj[i]) {
      const Spring& sp = springs_[s];
      node.push_back(j);
      adj_spring.push_back(s);
      rest.push_back(sp.rest);
      adj_k_host_.push_back(stiffness(p, sp.kind));
    }
    adj_off_host_.push_back(cl_uint(node.size()));
  }
  std::vector<cl_float4> x(n_);
  for (size_t i = 0; i < n_; ++i) x[i] = {{mesh.vertices[i][0], mesh.vertices[i][1], mesh.vertices[i][2], 0.0f}};
  auto up1 = [&](Buffer<cl_float>& b, const std::vector<cl_float>& h, const char* name) {
    b = Buffer<cl_float>(ctx, std::max<size_t>(h.size(), 1), name);
    b.write(h.data(), h.size());
  };
  auto upu = [&](Buffer<cl_uint>& b, const std::vector<cl_uint>& h, const char* name) {
    b = Buffer<cl_uint>(ctx, std::max<size_t>(h.size(), 1), name);
    b.write(h.data(), h.size());
  };
  x_ = Buffer<cl_float4>(ctx, n_, "cloth.x");
  v_ = Buffer<cl_float4>(ctx, n_, "cloth.v");
  x2_ = Buffer<cl_float4>(ctx, n_, "cloth.x2");
  v2_ = Buffer<cl_float4>(ctx, n_, "cloth.v2");
  x_.write(x);
  v_.fill(cl_float4{{0, 0, 0, 0}}, n_);
  if (!p.pin_motion.empty()) {  // moving pins are placed from here (a state set later keeps them on their path)
    pin_x0_ = Buffer<cl_float4>(ctx, n_, "cloth.pin_x0");
    pin_x0_.write(x);
  }
  f_ext_ = Buffer<cl_float4>(ctx, n_, "cloth.external_force");
  f_ext_.fill(cl_float4{{0, 0, 0, 0}}, n_);
  up1(m_solid_, solid_, "cloth.m_solid");
  m_liquid_ = Buffer<cl_float>(ctx, n_, "cloth.m_liquid");
  m_liquid_.fill(0.0f, n_);
  hang_ = Buffer<cl_float>(ctx, 1, "cloth.hang_unused");
  up1(area_, area, "cloth.area");
  cap_ = Buffer<cl_float>(ctx, n_, "cloth.capacity");
  cap_.fill(0.0f, n_);
  liquid_quanta_ = Buffer<cl_uint>(ctx, n_, "cloth.liquid_quanta");
  liquid_quanta_.fill(0u, n_);
  up1(adj_rest_, rest, "cloth.adj_rest");
  up1(adj_k_, adj_k_host_, "cloth.adj_k");
  upu(adj_off_, adj_off_host_, "cloth.adj_off");
  upu(adj_node_, node, "cloth.adj_node");
  upu(pinned_, pin, "cloth.pinned");
  pinned_host_ = pin;
  if (!p.shapes.empty()) {
    if (p.shapes.size() % 2) fail(SOAK_ERROR_INTERNAL, "cloth: shapes come in pairs of float4");
    for (size_t k = 0; k < p.shapes.size(); k += 2) {
      const float kind = p.shapes[k].s[3];
      if (kind != 1.0f && kind != 2.0f && kind != 3.0f && kind != 4.0f)
        fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: shape " + std::to_string(k / 2) + " has an unknown kind");
    }
    if (!(p.thickness >= 0.0f) || !(p.friction >= 0.0f))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: thickness and friction must be >= 0");
    collide_ = Kernel(ctx, "cloth", "cloth_collide");
    shapes_ = Buffer<cl_float4>(ctx, p.shapes.size(), "cloth.shapes");
    shapes_.write(p.shapes);
  }
  if (!p.triangles.empty()) {
    if (!(p.thickness > 0.0f) || !(p.friction >= 0.0f))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: collision triangles need a thickness > 0 and friction >= 0");
    build_triangle_grid();
  }
  if (p.self_distance != 0.0f) {
    if (!(p.self_distance > 0.0f) || !(p.self_skin >= 0.0f))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: self_distance must be > 0 and self_skin >= 0");
    if (p_.self_skin == 0.0f) p_.self_skin = 0.5f * p.self_distance;
    // cloth-cloth adhesion reaches its partners through the step's pairs
    if (p_.adhesion > 0.0f) p_.self_skin = std::max(p_.self_skin, adhesion_reach());
    self_ns_ = std::make_unique<NeighborSearch>(ctx, grid_around(mesh.vertices, p_.self_distance + p_.self_skin));
    self_set_ = self_ns_->add_set("cloth_nodes");
    self_ns_->link(self_set_, self_set_);
    self_ = Kernel(ctx, "cloth", "cloth_self_repel");
    rest_x_ = Buffer<cl_float4>(ctx, n_, "cloth.rest_x");
    rest_x_.write(x);
  }
  if (p.integrator == ClothIntegrator::Xpbd) {
    if (p.xpbd_iterations < 1) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: xpbd_iterations must be >= 1");
    predict_ = Kernel(ctx, "cloth", "cloth_xpbd_predict");
    xpbd_springs_ = Kernel(ctx, "cloth", "cloth_xpbd_springs");
    xpbd_gather_ = Kernel(ctx, "cloth", "cloth_xpbd_gather");
    xpbd_velocity_ = Kernel(ctx, "cloth", "cloth_xpbd_velocity");
    if (p.spring_damping > 0) xpbd_dashpots_ = Kernel(ctx, "cloth", "cloth_xpbd_dashpots");
    const size_t S = springs_.size();
    km1_x_ = Buffer<cl_float4>(ctx, n_, "cloth.xpbd_x_km1");  // Chebyshev: the iteration before
    km1_lambda_ = Buffer<cl_float>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_lambda_km1");
    km1_moved_ = Buffer<cl_float4>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_moved_km1");
    if (p.spring_damping > 0) {
      jsum_ = Buffer<cl_float>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_dashpot_impulse");
      jsum_km1_ = Buffer<cl_float>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_dashpot_impulse_km1");
      km1_v_ = Buffer<cl_float4>(ctx, n_, "cloth.xpbd_v_km1");
    }
    std::vector<cl_uint2> ends(S);
    std::vector<cl_float> srest(S), comp(S), beta(S);
    for (size_t k = 0; k < S; ++k) {
      const Spring& sp = springs_[k];
      ends[k] = {{sp.a, sp.b}};
      srest[k] = sp.rest;
      const float ks = stiffness(p, sp.kind);
      comp[k] = ks > 0 ? 1.0f / ks : INFINITY;  // k = 0: no constraint (cloth_xpbd_springs)
      beta[k] = 1.0f / float(std::max(adj[sp.a].size(), adj[sp.b].size()));
    }
    ends_ = Buffer<cl_uint2>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_ends");
    ends_.write(ends.data(), S);
    up1(spring_rest_, srest, "cloth.xpbd_rest");
    up1(compliance_, comp, "cloth.xpbd_compliance");
    up1(beta_, beta, "cloth.xpbd_beta");
    lambda_ = Buffer<cl_float>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_lambda");
    corr_ = Buffer<cl_float4>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_corr");
    spring_ab0_ = Buffer<cl_float4>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_ab0");
    moved_sum_ = Buffer<cl_float4>(ctx, std::max<size_t>(S, 1), "cloth.xpbd_moved_sum");
    upu(adj_spring_, adj_spring, "cloth.adj_spring");
    inv_mass_ = Buffer<cl_float>(ctx, n_, "cloth.inv_mass");
  } else {
    inv_mass_ = Buffer<cl_float>(ctx, 1, "cloth.inv_mass_unused");
  }
  if (p.integrator == ClothIntegrator::Implicit) {
    if (p.xpbd_iterations < 1) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: the implicit solve needs >= 1 iteration");
    implicit_ = std::make_unique<ClothImplicit>(ctx, n_, p.xpbd_iterations);
    any_pinned_ = std::find(pin.begin(), pin.end(), 1u) != pin.end();
  }
  liquid_mass_ = Kernel(ctx, "cloth", "cloth_liquid_mass");
  liquid_changed();
}

void Cloth::liquid_changed() {
  liquid_mass_
      .args(liquid_quanta_, hang_, cl_uint(hang_.size() == n_ ? 1 : 0), m_solid_, pinned_, cl_uint(n_),
            float(quantum_),
            cl_uint(p_.integrator == ClothIntegrator::Xpbd ? 1 : 0), m_liquid_, inv_mass_)
      .run(n_);
}

void Cloth::set_quantum(double q) {
  if (!(q > 0) || !std::isfinite(q)) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: the liquid quantum must be > 0");
  if (total_liquid_quanta() != 0) fail(SOAK_ERROR_INTERNAL, "cloth: the quantum changes only while the cloth is dry");
  quantum_ = q;
}

uint64_t Cloth::total_liquid_quanta() { return scan_.sum64(liquid_quanta_, n_); }

void Cloth::set_capacity(const std::vector<float>& capacity) {
  if (capacity.size() != n_) fail(SOAK_ERROR_INTERNAL, "cloth: one capacity per node");
  cap_.write(capacity);
  wet_ = p_.friction_wet >= 0.0f || p_.adhesion > 0.0f;
}

void Cloth::collide() {
  const float mu_wet = p_.friction_wet >= 0.0f ? p_.friction_wet : p_.friction;
  const float reach = adhesion_reach();
  if (!p_.shapes.empty())
    collide_
        .args(x_, v_, pinned_, cl_uint(n_), shapes_, cl_uint(p_.shapes.size() / 2), p_.thickness, p_.friction,
              cl_uint(wet_ ? 1 : 0), m_liquid_, m_solid_, cap_, area_, mu_wet, p_.wet_half, p_.adhesion, reach,
              last_h_)
        .run(n_);
  if (!p_.triangles.empty())
    collide_mesh_
        .args(x_, v_, pinned_, cl_uint(n_), tri_, tri_cell_off_, tri_cell_idx_, tri_origin_, tri_cell_, tri_dims_,
              p_.thickness, p_.friction, cl_uint(wet_ ? 1 : 0), m_liquid_, m_solid_, cap_, area_, mu_wet,
              p_.wet_half, p_.adhesion, reach, last_h_)
        .run(n_);
}

void Cloth::build_triangle_grid() {
  // a uniform grid over the triangles' box grown by the thickness; the cell
  // is at least the thickness and the mean edge, and grows until the grid has
  // at most 2^22 cells
  const auto& T = p_.triangles;
  double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, edges = 0;
  for (const auto& t : T)
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(t[k][a])) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: a collision triangle is not finite");
        lo[a] = std::min<double>(lo[a], t[k][a]), hi[a] = std::max<double>(hi[a], t[k][a]);
      }
      double e = 0;
      for (int a = 0; a < 3; ++a) e += double(t[(k + 1) % 3][a] - t[k][a]) * (t[(k + 1) % 3][a] - t[k][a]);
      edges += std::sqrt(e);
    }
  // grown by the adhesion's reach too, when wet adhesion pulls toward them
  const double pad = p_.thickness + (p_.adhesion > 0.0f ? adhesion_reach() : 0.0f);
  double cell = std::max({double(p_.thickness), edges / (3.0 * T.size()), 1e-6});
  uint64_t dims[3];
  for (;;) {
    for (int a = 0; a < 3; ++a) dims[a] = uint64_t(std::ceil((hi[a] - lo[a] + 2 * pad) / cell)) + 1;
    if (dims[0] * dims[1] * dims[2] <= (1u << 22)) break;
    cell *= 1.5;
  }
  const size_t cells = size_t(dims[0] * dims[1] * dims[2]);
  std::vector<std::vector<uint32_t>> in(cells);
  for (uint32_t t = 0; t < T.size(); ++t) {
    uint64_t c0[3], c1[3];
    for (int a = 0; a < 3; ++a) {
      const double mn = std::min({T[t][0][a], T[t][1][a], T[t][2][a]}) - pad, mx = std::max({T[t][0][a], T[t][1][a], T[t][2][a]}) + pad;
      c0[a] = uint64_t(std::max(0.0, std::floor((mn - (lo[a] - pad)) / cell)));
      c1[a] = std::min<uint64_t>(dims[a] - 1, uint64_t(std::floor((mx - (lo[a] - pad)) / cell)));
    }
    for (uint64_t z = c0[2]; z <= c1[2]; ++z)
      for (uint64_t y = c0[1]; y <= c1[1]; ++y)
        for (uint64_t x = c0[0]; x <= c1[0]; ++x) in[(z * dims[1] + y) * dims[0] + x].push_back(t);
  }
  std::vector<cl_uint> off(1, 0), idx;
  for (const auto& c : in) {
    idx.insert(idx.end(), c.begin(), c.end());
    off.push_back(cl_uint(idx.size()));
  }
  std::vector<cl_float4> tri;
  for (const auto& t : T)
    for (int k = 0; k < 3; ++k) tri.push_back({{t[k][0], t[k][1], t[k][2], 0.0f}});
  tri_ = Buffer<cl_float4>(ctx_, tri.size(), "cloth.collision_triangles");
  tri_.write(tri);
  tri_cell_off_ = Buffer<cl_uint>(ctx_, off.size(), "cloth.collision_cell_offsets");
  tri_cell_off_.write(off);
  tri_cell_idx_ = Buffer<cl_uint>(ctx_, std::max<size_t>(idx.size(), 1), "cloth.collision_cell_triangles");
  tri_cell_idx_.write(idx.data(), idx.size());
  tri_origin_ = {{float(lo[0] - pad), float(lo[1] - pad), float(lo[2] - pad), 0.0f}};
  tri_cell_ = float(cell);
  tri_dims_ = {{cl_uint(dims[0]), cl_uint(dims[1]), cl_uint(dims[2]), 0u}};
  collide_mesh_ = Kernel(ctx_, "cloth", "cloth_collide_mesh");
}

void Cloth::self_collide() {
  if (!self_ns_) return;
  const NeighborLists& l = self_ns_->lists(self_set_, self_set_);
  const float reach = adhesion_reach();
  self_.args(x_, v_, rest_x_, pinned_, self_ns_->set(self_set_).perm, l.offsets, l.indices, cl_uint(n_),
             p_.self_distance, cl_uint(wet_ ? 1 : 0), m_liquid_, m_solid_, cap_, area_, p_.adhesion, reach, last_h_,
             x2_, v2_)
      .run(n_);
  x_.swap(x2_);
  v_.swap(v2_);
}

double Cloth::stable_substep() const {
  // omega_max^2 <= max_i 2 sum_j k_ij / m_i (Gershgorin on M^-1 K; method.md section 5)
  const std::vector<float> liquid = m_liquid_.to_vector(n_);  // a readback: tests and failure messages only
  double w2 = 0;
  for (size_t i = 0; i < n_; ++i) {
    double k = 0;
    for (uint32_t o = adj_off_host_[i]; o < adj_off_host_[i + 1]; ++o) k += adj_k_host_[o];
    w2 = std::max(w2, 2.0 * k / (double(solid_[i]) + liquid[i]));
  }
  return w2 > 0 ? 2.0 / std::sqrt(w2) : INFINITY;
}

ClothStepStats Cloth::step(float dt) {
  if (!(dt > 0.0f) || !std::isfinite(dt)) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: dt must be > 0");
  ++steps_;
  build_self_lists();
  integrate(dt, f_ext_);
  implicit_warm_ = false;  // the state moved on: the next solve starts cold
  xpbd_forces_ = true;
  return health(dt);
}

void Cloth::trial_velocity(float dt, const Buffer<cl_float4>& f, Buffer<cl_float4>& v_out) {
  if (trial_x_.size() != n_) {
    trial_x_ = Buffer<cl_float4>(ctx_, n_, "cloth.trial_x");
    trial_v_ = Buffer<cl_float4>(ctx_, n_, "cloth.trial_v");
  }
  if (self_ns_ && !self_lists_) build_self_lists();  // else the last step's pairs (within d + skin)
  trial_x_.copy_from(x_, n_);
  trial_v_.copy_from(v_, n_);
  integrate(dt, f, true);
  // the implicit solve's velocity change is the next solve's start: the next trial and the step itself
  // start from this x, v under nearby forces (one substep only: later substeps start elsewhere)
  implicit_warm_ = implicit_ && p_.substeps == 1;
  xpbd_forces_ = false;  // the multipliers are the trial's, not the state's
  v_out.copy_from(v_, n_);
  x_.copy_from(trial_x_, n_);
  v_.copy_from(trial_v_, n_);
}

void Cloth::build_self_lists() {
  if (!self_ns_) return;
  self_ns_->update(self_set_, x_, n_);  // pairs for the whole step, within d + skin
  self_ns_->build_lists(self_set_, self_set_);
  self_lists_ = true;
}

// XPBD's Jacobi iterations are Chebyshev-accelerated (Wang 2015, "A Chebyshev semi-iterative
// approach for accelerating projective and position-based dynamics"): omega_1 = 1,
// omega_2 = 2 / (2 - rho^2), omega_k+1 = 4 / (4 - rho^2 omega_k).  Safe for any rho in (0, 1)
// here: the Jacobi step's iteration matrix has its eigenvalues in [0, 1) (Gershgorin, with
// beta = 1 / M), where the scaled Chebyshev polynomial p stays within (-1, 1): no mode grows, and
// a mode is at most 1 + 1 / T_n(1 / rho) times as stiff as converged (1.02 at 10 Chebyshev
// iterations), never unstable.  A 0.2 kg/m^2 sheet under 7.75 N on its centre, 20 iterations
// (bench/xpbd_sag.cpp): 11 x 11 +8.0 % sag beyond its springs without, +0.3 % with (+0.4 % on
// displacements); 31 x 31 +18.6 % without, +4.0 % with.  Chebyshev from the first iteration on 31 x 31: +3.4 % at rho 0.9,
// -0.3 % at 0.97, +1.7 % at 0.99 (nodes still moving at 8e-3 m/s): 0.9 leaves a resting sheet quiet.
constexpr float kXpbdChebyshevRho = 0.9f;
constexpr uint32_t kXpbdChebyshevStart = 2;

std::array<double, 3> Cloth::pin_displacement(double t0, double t1) const {
  std::array<double, 3> d{0, 0, 0};
  for (const ClothParams::PinWindow& w : p_.pin_motion) {
    const double inside = std::min(t1, double(w.end)) - std::max(t0, double(w.start));
    if (inside > 0)
      for (int a = 0; a < 3; ++a) d[a] += double(w.v[a]) * inside;
  }
  return d;
}

cl_float4 Cloth::pin_offset(double t) const {
  const std::array<double, 3> d = pin_displacement(-INFINITY, t);
  return cl_float4{{float(d[0]), float(d[1]), float(d[2]), 0.0f}};
}

cl_float4 Cloth::pin_velocity(float dt) const {
  const std::array<double, 3> d = pin_displacement(time_, time_ + double(dt));
  return cl_float4{{float(d[0] / dt), float(d[1] / dt), float(d[2] / dt), 0.0f}};
}

void Cloth::integrate(float dt, const Buffer<cl_float4>& f, bool trial) {
  const float h = dt / float(p_.substeps);
  last_h_ = h;
  const cl_float4 g{{p_.gravity[0], p_.gravity[1], p_.gravity[2], 0.0f}};
  const bool moving = !p_.pin_motion.empty();
  const cl_float4 pin_v = moving ? pin_velocity(dt) : cl_float4{};
  // the pins at the end of substep s: where they were built + their motion to then (else they stay)
  auto pin_d = [&](uint32_t s) {
    return moving ? pin_offset(time_ + double(dt) * double(s + 1) / double(p_.substeps)) : cl_float4{};
  };
  if (!p_.pin_motion.empty()) {  // the pins' velocity for the whole step, before its first substep
    pin_velocity_.args(v_, pinned_, cl_uint(n_), pin_v).run(n_);
  }
  const cl_uint S = cl_uint(springs_.size());
  for (uint32_t s = 0; s < p_.substeps && p_.integrator == ClothIntegrator::Xpbd; ++s) {
    // x stays the substep's start while the iterations move its displacement (x2_)
    predict_.args(x_, v_, x2_, pinned_, f, inv_mass_, cl_uint(n_), g, moving ? pin_x0_ : x_, pin_d(s), pin_v,
                  p_.air_damping, h).run(n_);
    lambda_.fill(0.0f, std::max<size_t>(S, 1));
    moved_sum_.fill(cl_float4{}, std::max<size_t>(S, 1));
    const float rho = kXpbdChebyshevRho;
    float omega = 1.0f;
    for (uint32_t it = 0; it < p_.xpbd_iterations; ++it) {
      // plain Jacobi for the first kXpbdChebyshevStart iterations (a single spring's mode is then
      // converged, and extrapolating from the start would undo that), Chebyshev after
      const uint32_t k = it < kXpbdChebyshevStart ? 0u : it - kXpbdChebyshevStart;
      omega = k == 0 ? 1.0f : k == 1 ? 2.0f / (2.0f - rho * rho) : 4.0f / (4.0f - rho * rho * omega);
      xpbd_springs_.args(x_, x2_, spring_ab0_, cl_uint(it == 0), ends_, spring_rest_, compliance_, beta_,
                         inv_mass_, lambda_, corr_, moved_sum_, S, h, omega, km1_lambda_, km1_moved_)
          .run(S);
      xpbd_gather_.args(x2_, adj_off_, adj_spring_, ends_, corr_, inv_mass_, cl_uint(n_), omega, km1_x_).run(n_);
    }
    xpbd_velocity_.args(x_, x2_, v_, pinned_, moving ? pin_x0_ : x_, pin_d(s), pin_v, cl_uint(n_), h).run(n_);
    // the dashpots: their backward-Euler solve on the velocities, as many iterations as the springs'
    for (uint32_t it = 0; p_.spring_damping > 0 && S > 0 && it < p_.xpbd_iterations; ++it) {
      const uint32_t k = it < kXpbdChebyshevStart ? 0u : it - kXpbdChebyshevStart;
      omega = k == 0 ? 1.0f : k == 1 ? 2.0f / (2.0f - rho * rho) : 4.0f / (4.0f - rho * rho * omega);
      xpbd_dashpots_.args(x_, v_, ends_, compliance_, beta_, inv_mass_, corr_, moved_sum_, S, h, p_.spring_damping,
                          jsum_, jsum_km1_, cl_uint(it == 0), cl_uint(it + 1 == p_.xpbd_iterations), omega)
          .run(S);
      xpbd_gather_.args(v_, adj_off_, adj_spring_, ends_, corr_, inv_mass_, cl_uint(n_), omega, km1_v_)
          .run(n_);
    }
    collide();
    self_collide();
  }
  if (implicit_) implicit_->begin_step();
  for (uint32_t s = 0; s < p_.substeps && implicit_; ++s) {
    const ClothImplicitArgs a{&x_, &v_, &m_solid_, &m_liquid_, &adj_off_, &adj_node_, &adj_rest_, &adj_k_, &pinned_};
    // warm-started trials take a quarter of the iterations; a cold solve and the committed step all of them
    const uint32_t its = implicit_warm_ && trial ? std::max(1u, p_.xpbd_iterations / kImplicitTrialFraction) : 0u;
    implicit_->substep(a, f, g, p_.spring_damping, p_.air_damping, h, !any_pinned_, implicit_warm_, its,
                       ClothPinMove{moving ? &pin_x0_ : nullptr, pin_d(s), pin_v});
    collide();
    self_collide();
  }
  for (uint32_t s = 0; s < p_.substeps && p_.integrator == ClothIntegrator::Explicit; ++s) {
    substep_.args(x_, v_, m_solid_, m_liquid_, adj_off_, adj_node_, adj_rest_, adj_k_, pinned_, f, cl_uint(n_), g,
                  moving ? pin_x0_ : x_, pin_d(s), pin_v, p_.spring_damping, p_.air_damping, h, x2_, v2_)
        .run(n_);
    x_.swap(x2_);
    v_.swap(v2_);
    collide();
    self_collide();
  }
}

ClothStepStats Cloth::health(float dt) {
  const float h = dt / float(p_.substeps);
  // one small readback per step: max speed, non-finite nodes, max strain
  const cl_uint W = cl_uint(scan_.chunks_for(n_)), chunk = cl_uint((n_ + W - 1) / W);
  if (partial_.size() < W) partial_ = Buffer<cl_float4>(ctx_, W, "cloth.health");
  health_.args(x_, v_, adj_off_, adj_node_, adj_rest_, cl_uint(n_), chunk, W, partial_).run(W);
  ClothStepStats st;
  if (implicit_) st.residual = implicit_->residual();
  double bad = 0;
  for (const cl_float4& q : partial_.to_vector(W)) {
    st.max_speed = std::max<double>(st.max_speed, q.s[0]);
    bad += q.s[1];
    st.max_strain = std::max<double>(st.max_strain, q.s[2]);
  }
  if ((bad > 0 || st.max_strain > p_.max_strain || st.max_speed > p_.max_speed) &&
      p_.integrator == ClothIntegrator::Xpbd) {
    char msg[300];
    std::snprintf(msg, sizeof msg,
                  "cloth: step %llu failed (%s) with the XPBD integrator (substep %.3g s, %u iterations); a "
                  "collision shape or the pins may be pulling it apart: check them, or raise xpbd_iterations",
                  (unsigned long long)steps_,
                  bad > 0 ? "non-finite nodes"
                  : st.max_strain > p_.max_strain ? "a spring strained beyond max_strain"
                                                  : "a node beyond max_speed",
                  double(h), p_.xpbd_iterations);
    fail_step("cloth: XPBD health", msg);
  }
  if ((bad > 0 || st.max_strain > p_.max_strain || st.max_speed > p_.max_speed) && implicit_) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  "cloth: step %llu failed (%s) with the implicit integrator (substep %.3g s, %u CG iterations, "
                  "relative residual %.3g); a collision shape or the pins may be pulling it apart: check them, "
                  "or raise the iterations",
                  (unsigned long long)steps_,
                  bad > 0 ? "non-finite nodes"
                  : st.max_strain > p_.max_strain ? "a spring strained beyond max_strain"
                                                  : "a node beyond max_speed",
                  double(h), p_.xpbd_iterations, st.residual);
    fail_step("cloth: implicit health", msg);
  }
  if (bad > 0 || st.max_strain > p_.max_strain || st.max_speed > p_.max_speed) {
    char msg[400];
    std::snprintf(msg, sizeof msg,
                  "cloth: step %llu went unstable (%s): substep %.3g s against the explicit bound 2/omega_max = "
                  "%.3g s (stiffest spring sum over lightest node); raise substeps, lower the stiffness, or use "
                  "the XPBD integrator",
                  (unsigned long long)steps_,
                  bad > 0 ? "non-finite nodes"
                  : st.max_strain > p_.max_strain ? "a spring strained beyond max_strain"
                                                  : "a node beyond max_speed",
                  double(h), stable_substep());
    fail_step("cloth: explicit stability", msg);
  }
  return st;
}

std::vector<Point> Cloth::positions() const {
  std::vector<Point> out;
  for (const cl_float4& p : x_.to_vector(n_)) out.push_back({p.s[0], p.s[1], p.s[2]});
  return out;
}

std::vector<Point> Cloth::velocities() const {
  std::vector<Point> out;
  for (const cl_float4& p : v_.to_vector(n_)) out.push_back({p.s[0], p.s[1], p.s[2]});
  return out;
}

std::vector<Point> Cloth::external_forces() const {
  std::vector<Point> out;
  for (const cl_float4& p : f_ext_.to_vector(n_)) out.push_back({p.s[0], p.s[1], p.s[2]});
  return out;
}

Grid grid_around(const std::vector<Point>& points, float h) {
  float lo[3], hi[3];
  for (int a = 0; a < 3; ++a) lo[a] = INFINITY, hi[a] = -INFINITY;
  for (const Point& q : points)
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], q[a]), hi[a] = std::max(hi[a], q[a]);
  for (int a = 0; a < 3; ++a) {
    const float grow = std::max(4 * h, 0.5f * (hi[a] - lo[a]));
    lo[a] -= grow, hi[a] += grow;
  }
  return make_grid(lo, hi, h);
}

std::array<double, 3> Cloth::pin_force() const {
  std::array<double, 3> f{0, 0, 0};
  if (std::find(pinned_host_.begin(), pinned_host_.end(), 1u) == pinned_host_.end()) return f;
  const std::vector<Point> x = positions(), v = velocities(), fe = external_forces();
  const std::vector<float> m = masses();
  const bool xpbd = p_.integrator == ClothIntegrator::Xpbd;
  if (xpbd && !xpbd_forces_) return {NAN, NAN, NAN};  // no committed step's multipliers to read
  std::vector<cl_float4> moved;  // XPBD: what each spring moved its end a by in the last substep
  if (xpbd && !springs_.empty()) moved = moved_sum_.to_vector(springs_.size());
  const double h2 = double(last_h_) * last_h_;
  for (size_t s = 0; s < springs_.size(); ++s) {
    const Spring& sp = springs_[s];
    const bool pa = pinned_host_[sp.a] != 0, pb = pinned_host_[sp.b] != 0;
    if (pa == pb) continue;
    if (xpbd) {  // on a: moved / h^2, the sum of the iterations' lambda grad C (with their directions)
      for (int a = 0; a < 3; ++a) f[a] -= (pa ? 1.0 : -1.0) * double(moved[s].s[a]) / h2;
      continue;
    }
    double e[3], len = 0;  // from a to b
    for (int a = 0; a < 3; ++a) e[a] = double(x[sp.b][a]) - x[sp.a][a], len += e[a] * e[a];
    len = std::sqrt(len);
    if (len <= 0) continue;
    for (double& q : e) q /= len;
    const double k = stiffness(p_, sp.kind);
    if (k == 0) continue;  // no spring, no dashpot (cloth_substep)
    double rate = 0;
    for (int a = 0; a < 3; ++a) rate += (double(v[sp.b][a]) - v[sp.a][a]) * e[a];
    const double pull = k * (len - sp.rest) + p_.spring_damping * rate;  // along e on end a: the tension
    for (int a = 0; a < 3; ++a) f[a] -= (pa ? 1.0 : -1.0) * pull * e[a];  // minus the spring on the pinned end
  }
  for (size_t i = 0; i < n_; ++i)
    if (pinned_host_[i])
      for (int a = 0; a < 3; ++a) f[a] -= double(fe[i][a]) + double(m[i]) * p_.gravity[a];
  return f;
}

std::vector<float> Cloth::masses() const {
  std::vector<float> m(n_);
  const std::vector<float> liquid = m_liquid_.to_vector(n_);  // with the hanging drops
  for (size_t i = 0; i < n_; ++i) m[i] = solid_[i] + liquid[i];
  return m;
}

std::vector<float> Cloth::liquid_mass() const {
  // the node's own quanta, as cloth_liquid_mass converts them (float q * float quantum)
  const std::vector<cl_uint> q = liquid_quanta_.to_vector(n_);
  std::vector<float> m(n_);
  for (size_t i = 0; i < n_; ++i) m[i] = float(q[i]) * float(quantum_);
  return m;
}

Buffer<cl_float>& Cloth::hang_buffer() {
  if (hang_.size() != n_) {
    hang_ = Buffer<cl_float>(ctx_, n_, "cloth.hang");
    hang_.fill(0.0f, n_);
  }
  return hang_;
}

void Cloth::set_liquid_mass(const std::vector<float>& m) {
  if (m.size() != n_) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: liquid masses and nodes differ in count");
  std::vector<cl_uint> q(n_);
  for (size_t i = 0; i < n_; ++i) {
    const double k = std::round(double(m[i]) / quantum_);
    if (!(k >= 0 && k <= 4294967295.0))
      fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: node " + std::to_string(i) + ": a liquid mass must be finite, >= 0 "
                                        "and at most 2^32 quanta (" + std::to_string(4294967295.0 * quantum_) + " kg)");
    q[i] = cl_uint(k);
  }
  liquid_quanta_.write(q);
  liquid_changed();
}

void Cloth::mark_start() {
  if (start_x_.size() != n_) {
    start_x_ = Buffer<cl_float4>(ctx_, n_, "cloth.start_x");
    start_v_ = Buffer<cl_float4>(ctx_, n_, "cloth.start_v");
  }
  if (start_quanta_.size() != n_) start_quanta_ = Buffer<cl_uint>(ctx_, n_, "cloth.start_quanta");
  start_x_.copy_from(x_, n_);
  start_v_.copy_from(v_, n_);
  start_quanta_.copy_from(liquid_quanta_, n_);
  start_steps_ = steps_;
}

void Cloth::restore_start() {
  if (start_x_.size() != n_) fail(SOAK_ERROR_INTERNAL, "cloth: no step start to restore");
  xpbd_forces_ = false;
  implicit_warm_ = false;
  x_.copy_from(start_x_, n_);
  v_.copy_from(start_v_, n_);
  liquid_quanta_.copy_from(start_quanta_, n_);
  liquid_changed();
  steps_ = start_steps_;
}

void Cloth::set_state(const std::vector<Point>& x, const std::vector<Point>& v) {
  if (x.size() != n_ || v.size() != n_) fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth: state and nodes differ in count");
  xpbd_forces_ = false;
  implicit_warm_ = false;
  std::vector<cl_float4> hx(n_), hv(n_);
  for (size_t i = 0; i < n_; ++i) {
    hx[i] = {{x[i][0], x[i][1], x[i][2], 0.0f}};
    hv[i] = {{v[i][0], v[i][1], v[i][2], 0.0f}};
  }
  x_.write(hx);
  v_.write(hv);
}

void Cloth::save_section(std::vector<uint8_t>& out) const {
  for (const Point& q : positions()) bytes::put(out, q);
  for (const Point& q : velocities()) bytes::put(out, q);
  bytes::put_buffer(out, liquid_quanta_, n_);
}

void Cloth::load_section(const uint8_t*& p, const uint8_t* end) {
  std::vector<Point> x(n_), v(n_);
  for (Point& q : x) bytes::take(p, end, q);
  for (Point& q : v) bytes::take(p, end, q);
  const std::vector<cl_uint> quanta = bytes::take_vector<cl_uint>(p, end, n_);
  for (const auto* w : {&x, &v})
    for (const Point& q : *w)
      bytes::check_value(bytes::finite(q[0]) && bytes::finite(q[1]) && bytes::finite(q[2]), "cloth node");
  set_state(x, v);
  liquid_quanta_.write(quanta);
  liquid_changed();
}

}  // namespace soak
