// Porous particles of a cloth: sampled once on its triangles (a face and
// barycentric weights each), moved with the nodes every step, and given
// Akinci volumes (psi = rho0 / sum_k W over the porous particles) from their
// own neighbourhood every step, as the cloth moves.  The node -> (particle,
// weight) map is a CSR, so each node gathers what its particles carry
// (forces now; absorbed mass with the porous stages) without atomics.
#pragma once

#include "core/stage.hpp"
#include "stages/cloth.hpp"
#include "stages/neighbor_search.hpp"

#include <array>
#include <vector>

namespace soak {

class Boundary;

// The rigid walls as the porous stages read them (ClothPorous::walls): the
// porous -> boundary lists with the boundary's sorted points and volumes, or
// empty lists and one-element stand-ins when there are none (`on` false).
struct PorousWalls {
  const Buffer<cl_uint>& offsets;
  const Buffer<cl_uint>& indices;
  const Buffer<cl_float4>& x;
  const Buffer<cl_float>& psi;
  bool on;
};

struct PorousSample {
  uint32_t face;
  std::array<uint32_t, 3> corner;
  std::array<float, 3> weight;  // barycentric, sum 1, each > 0
};

// The centroids of the n^2 sub-triangles of each face, n = ceil(max(sqrt(area),
// longest edge / 2) / spacing): about one per spacing^2 of area, strictly
// inside the face, none shared between faces, every point of a regular
// sheet within one spacing of one.
std::vector<PorousSample> sample_porous(const ClothMesh& mesh, float spacing, double* margin = nullptr);
// sample_porous's count for the face (a, b, c), without sampling: n^2.
double porous_face_count(const Point& a, const Point& b, const Point& c, double spacing);
// margin (if given): the farthest any point of a face lies from the porous
// particle of its own sub-triangle (2/3 of the longest median of the face,
// over n), over the faces at rest.

// Each node's capacity in the seed paper's mode (eq. 1): sum over the
// porous particles on its faces of w (1 - Phi) V rho0, with V = 1 / sum_q W
// the particles' Akinci volume at rest (cubic kernel, support h) and
// `kg_per_volume` = (1 - Phi) rho0.  On a flat sheet that is (1 - Phi) rho0
// per area times an effective thickness 1 / int W dA (0.714 h): far more than
// real fabric unless (1 - Phi) is small (method.md eq. 1).
std::vector<float> paper_capacity(const ClothMesh& rest, const std::vector<PorousSample>& samples, double h,
                                  double kg_per_volume);

class ClothPorous : public Stage {
 public:
  const char* name() const override { return "cloth_porous"; }
  // Adds a point set named "porous" to `ns` (linked to itself).
  ClothPorous(Context& ctx, NeighborSearch& ns, const ClothMesh& mesh, float spacing, float rest_density);

  // Positions and velocities from the cloth's nodes, then psi.
  void update(const Buffer<cl_float4>& node_x, const Buffer<cl_float4>& node_v);
  // The parts of update(): positions and velocities (sampling order); the
  // sort of the set and sorted velocities; psi (of every particle, or with
  // `wet` (offsets of the porous -> fluid lists) only of those with fluid
  // near: the others' psi is 0, and nothing reads it).
  void interpolate(const Buffer<cl_float4>& node_x, const Buffer<cl_float4>& node_v);
  void sort();
  void compute_psi(const Buffer<cl_uint>* wet = nullptr);
  // node_f = sum over each node's particles of w * f (f: one float4 per particle).
  void to_nodes(const Buffer<cl_float4>& f, Buffer<cl_float4>& node_f);
  // For a strong coupling's pressure iterations (stages/coupling): the sorted
  // velocities from node velocities (positions untouched), and each sorted
  // particle's mobility, sum over its free corners of w W_n / m_n (W_n the
  // node's weight sum over its particles), from the nodes' masses and pins.
  void velocities_sorted_from(const Buffer<cl_float4>& node_v);
  void inverse_masses_sorted(const Buffer<cl_float>& m_solid, const Buffer<cl_float>& m_liquid,
                             const Buffer<cl_uint>& pinned, Buffer<cl_float>& inv_m);

  // The walls for the particles `mask` selects (another list's offsets, as
  // NeighborSearch::build_lists), building their lists now; with no boundary
  // (or `use` false) the stand-ins, which kernels loop over as no neighbours.
  PorousWalls walls(const Boundary* boundary, const Buffer<cl_uint>* mask, bool use = true);

  size_t count() const { return samples_.size(); }
  double reach_margin() const { return margin_; }  // sample_porous's margin
  size_t set() const { return set_; }
  const std::vector<PorousSample>& samples() const { return samples_; }
  // Each particle's share of the rest area (m^2, sampling order): its face's over the face's particles.
  const std::vector<float>& rest_areas() const { return area_; }
  const Buffer<cl_float4>& positions() const { return x_; }  // sampling order
  const Buffer<cl_float4>& velocities() const { return v_; }
  std::vector<float> psi();  // sampling order (a readback)
  const Buffer<cl_float>& psi_sorted() const { return psi_sorted_; }  // the porous set's sorted order
  const Buffer<cl_float4>& velocities_sorted() const { return v_sorted_; }
  const Buffer<cl_uint4>& corners() const { return corner_; }  // the face's three nodes, sampling order
  const Buffer<cl_float4>& weights() const { return weight_; }  // barycentric, sampling order
  // The node -> (particle, weight) CSR on the device (porous stages gather through it).
  const Buffer<cl_uint>& map_offsets_buffer() const { return map_off_; }
  const Buffer<cl_uint>& map_particles_buffer() const { return map_part_; }
  const Buffer<cl_float>& map_weights_buffer() const { return map_w_; }
  // The CSR, for tests: offsets (nodes + 1), particle indices, weights.
  const std::vector<uint32_t>& map_offsets() const { return off_; }
  const std::vector<uint32_t>& map_particles() const { return part_; }
  const std::vector<float>& map_weights() const { return w_; }

 private:
  Context& ctx_;
  NeighborSearch& ns_;
  size_t set_, nodes_;
  float rho0_;
  double margin_ = 0;
  std::vector<PorousSample> samples_;
  std::vector<float> area_;
  std::vector<uint32_t> off_, part_;
  std::vector<float> w_;
  Kernel interpolate_, to_nodes_, psi_kernel_, velocity_sorted_, inverse_mass_;
  Buffer<cl_uint4> corner_;
  Buffer<cl_float4> weight_, x_, v_, v_sorted_;
  Buffer<cl_uint> map_off_, map_part_;
  Buffer<cl_float> map_w_, ones_, sum_, psi_sorted_, psi_, wsum_;
  Buffer<cl_uint> no_lists_;  // walls(): stand-ins without a boundary
  Buffer<cl_float4> no_x_;
  Buffer<cl_float> no_psi_;
};

}  // namespace soak
