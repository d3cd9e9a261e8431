#include "stages/cloth_contact.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace soak {

float max_circumradius(const ClothMesh& mesh) {
  double r = 0;
  for (const auto& t : mesh.triangles) {
    const Point &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    double ab[3], ac[3], bc[3];
    for (int k = 0; k < 3; ++k) ab[k] = double(b[k]) - a[k], ac[k] = double(c[k]) - a[k], bc[k] = double(c[k]) - b[k];
    const double la = std::sqrt(bc[0] * bc[0] + bc[1] * bc[1] + bc[2] * bc[2]);
    const double lb = std::sqrt(ac[0] * ac[0] + ac[1] * ac[1] + ac[2] * ac[2]);
    const double lc = std::sqrt(ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]);
    const double cx = ab[1] * ac[2] - ab[2] * ac[1], cy = ab[2] * ac[0] - ab[0] * ac[2], cz = ab[0] * ac[1] - ab[1] * ac[0];
    const double area2 = std::sqrt(cx * cx + cy * cy + cz * cz);  // twice the area (check_cloth_mesh: > 0)
    // R = abc / (4 A); for an obtuse triangle (its circumcentre outside it) half its longest edge, which
    // bounds how far a point of it is from its nearest corner
    const double longest = std::max({la, lb, lc});
    const bool obtuse = 2 * longest * longest > la * la + lb * lb + lc * lc;
    r = std::max(r, obtuse ? 0.5 * longest : la * lb * lc / (2 * area2));
  }
  return float(r);
}

ClothContact::ClothContact(Context& ctx, std::vector<Cloth*> cloths, const std::vector<const ClothMesh*>& meshes,
                           const ClothContactParams& p, const std::vector<std::string>& labels)
    : cloths_(std::move(cloths)), labels_(labels), p_(p) {
  if (cloths_.size() < 2 || meshes.size() != cloths_.size())
    fail(SOAK_ERROR_INTERNAL, "cloth_contact: two cloths or more, one mesh each");
  if (!(p.distance > 0.0f) || !std::isfinite(p.distance))
    fail(SOAK_ERROR_INVALID_ARGUMENT, "cloth_contact: distance must be finite and > 0 m");
  labels_.resize(cloths_.size());
  for (size_t c = 0; c < cloths_.size(); ++c)
    if (labels_[c].empty()) labels_[c] = "cloths[" + std::to_string(c) + "]";
  std::vector<Point> rest;  // every cloth's rest shape
  for (size_t c = 0; c < cloths_.size(); ++c) {
    const float R = max_circumradius(*meshes[c]);
    if (p.distance < R) {
      char msg[320];
      std::snprintf(msg, sizeof msg,
                    "cloth_contact: distance %.4g m is below the %.4g m circumradius of %s's largest "
                    "triangle: a node of another cloth would pass between its nodes (take the distance >= %.4g m, "
                    "or a finer mesh)",
                    double(p.distance), double(R), labels_[c].c_str(), double(R));
      fail(SOAK_ERROR_INVALID_ARGUMENT, msg);
    }
    offset_.push_back(uint32_t(n_));
    n_ += cloths_[c]->nodes();
    const ClothParams& q = cloths_[c]->params();
    if (cloths_[c]->wet() && q.adhesion > 0.0f) reach_ = std::max(reach_, cloths_[c]->adhesion_reach());
    rest.insert(rest.end(), meshes[c]->vertices.begin(), meshes[c]->vertices.end());
  }
  ns_ = std::make_unique<NeighborSearch>(ctx, grid_around(rest, p.distance + reach_));
  set_ = ns_->add_set("cloth_contact_nodes");
  ns_->link(set_, set_);
  X_ = Buffer<cl_float4>(ctx, n_, "cloth_contact.x");
  V_ = Buffer<cl_float4>(ctx, n_, "cloth_contact.v");
  P_ = Buffer<cl_float4>(ctx, n_, "cloth_contact.props");
  X2_ = Buffer<cl_float4>(ctx, n_, "cloth_contact.x_out");
  V2_ = Buffer<cl_float4>(ctx, n_, "cloth_contact.v_out");
  count_ = Buffer<cl_uint2>(ctx, n_, "cloth_contact.count");
  count_.fill(cl_uint2{{0, 0}}, n_);  // stats() before a step: no pairs
  std::vector<cl_uint> owner(n_);
  for (size_t c = 0; c < cloths_.size(); ++c)
    std::fill(owner.begin() + offset_[c], owner.begin() + offset_[c] + cloths_[c]->nodes(), cl_uint(c));
  owner_ = Buffer<cl_uint>(ctx, n_, "cloth_contact.owner");
  owner_.write(owner);
  pack_ = Kernel(ctx, "cloth_contact", "cloth_contact_pack");
  count_k_ = Kernel(ctx, "cloth_contact", "cloth_contact_count");
  resolve_ = Kernel(ctx, "cloth_contact", "cloth_contact_resolve");
  unpack_ = Kernel(ctx, "cloth_contact", "cloth_contact_unpack");
}

void ClothContact::step(float dt, const std::vector<double>& max_speeds) {
  // a node pair that crossed within the step is not seen at its end: two cloths whose speeds could
  // have carried them past each other (by more than the distance) must not have been near
  for (size_t a = 0; a < cloths_.size(); ++a)
    for (size_t b = a + 1; b < cloths_.size(); ++b) {
      const double reach = (max_speeds.at(a) + max_speeds.at(b)) * dt;
      if (reach <= p_.distance) continue;
      auto box = [](const std::vector<Point>& x, float lo[3], float hi[3]) {
        for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
        for (const Point& q : x)
          for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
      };
      float la[3], ha[3], lb[3], hb[3];
      box(cloths_[a]->positions(), la, ha);  // readbacks, only for fast cloths
      box(cloths_[b]->positions(), lb, hb);
      bool meet = true;
      const double grow = reach + p_.distance + reach_;
      for (int k = 0; k < 3; ++k) meet = meet && la[k] - grow <= hb[k] && lb[k] - grow <= ha[k];
      if (!meet) continue;
      char msg[400];
      std::snprintf(msg, sizeof msg,
                    "cloth_contact: %s and %s may have moved up to %.3g m past each other in a step (%.3g + %.3g "
                    "m/s, dt = %.3g s), beyond the %.3g m contact distance: use a CFL limit (time.cfl) or a smaller dt",
                    labels_[a].c_str(), labels_[b].c_str(), reach, max_speeds[a], max_speeds[b], double(dt),
                    double(p_.distance));
      throw StepTooLarge("cloth_contact", msg);
    }
  for (size_t c = 0; c < cloths_.size(); ++c) {
    Cloth& k = *cloths_[c];
    const ClothParams& q = k.params();
    pack_
        .args(k.x(), k.v(), k.solid_mass(), k.liquid_mass_buffer(), k.capacity_buffer(), k.area_buffer(),
              k.pinned_buffer(), cl_uint(k.nodes()), cl_uint(offset_[c]), cl_uint(k.wet() ? 1 : 0), q.adhesion,
              k.adhesion_reach(), q.friction, X_, V_, P_)
        .run(k.nodes());
  }
  ns_->update(set_, X_, n_);
  const NeighborLists& l = ns_->build_lists(set_, set_);
  const Buffer<cl_uint>& perm = ns_->set(set_).perm;
  count_k_.args(X_, V_, P_, owner_, perm, l.offsets, l.indices, cl_uint(n_), p_.distance, count_).run(n_);
  resolve_.args(X_, V_, P_, owner_, count_, perm, l.offsets, l.indices, cl_uint(n_), p_.distance, dt, X2_, V2_)
      .run(n_);
  for (size_t c = 0; c < cloths_.size(); ++c) {
    Cloth& k = *cloths_[c];
    unpack_.args(X2_, V2_, cl_uint(k.nodes()), cl_uint(offset_[c]), k.position_buffer(), k.velocity_buffer())
        .run(k.nodes());
  }
}

ClothContactStats ClothContact::stats() const {
  ClothContactStats s;
  for (const cl_uint2& c : count_.to_vector(n_)) s.contacts += c.s[0], s.films += c.s[1];
  s.contacts /= 2, s.films /= 2;  // each pair counted at both ends
  return s;
}

}  // namespace soak
