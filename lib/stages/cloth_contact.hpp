// Contact between separate cloths: two sheets of a scene collide, and wet
// ones stick (Lin 2014's saturation-gated attraction, as the layers of one
// cloth do through its self-collision: docs/porous.md "Wet contact").
// After every cloth's step, nodes of different cloths closer than `distance`
// are pushed apart (mass-weighted, a position projection) and lose their
// approaching normal velocity (inelastic), with Coulomb friction
// sqrt(mu_a mu_b) of their dry coefficients against that normal change.
// Two wet nodes within the distance plus the pair's adhesion reach are held
// by a film: the impulse that stops their separation and closes the gap
// beyond the distance within the step, at most the capillary force (the
// smaller adhesion pressure x the smaller saturation x the mean of their
// areas per film) x dt, with friction against it (a film cannot be slid
// along for free: without it the lower of two hanging sheets slid off the
// upper one's sag).  Each pair's share is divided by the larger of its two
// nodes' counts, so every pair's impulse is equal and opposite (momentum
// kept) and no node moves by more than its deepest contact (Jacobi without
// overshoot).  Node against node: a node reaches the other cloth's surface
// between its nodes unless `distance` covers that cloth's largest
// triangle's circumradius (0.71 of a grid's spacing), which the constructor
// requires.
#pragma once

#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "core/stage.hpp"
#include "stages/cloth.hpp"
#include "stages/neighbor_search.hpp"

#include <memory>
#include <string>
#include <vector>

namespace soak {

struct ClothContactParams {
  float distance = 0.0f;  // m, > 0: the closest two nodes of different cloths come
};

struct ClothContactStats {
  uint64_t contacts = 0;  // node pairs of different cloths closer than the distance at the step's end
  uint64_t films = 0;     // wet pairs pulling each other
};

class ClothContact : public Stage {
 public:
  const char* name() const override { return "cloth_contact"; }
  // cloths: at least two, alive as long as this stage; meshes: theirs (the
  // distance must cover each one's max_circumradius); labels: their names in
  // messages (none: cloths[i]).
  ClothContact(Context& ctx, std::vector<Cloth*> cloths, const std::vector<const ClothMesh*>& meshes,
               const ClothContactParams& p, const std::vector<std::string>& labels = {});

  // After every cloth's step of dt (and its checks and shape collisions: a
  // push here is seen by the shapes at the next step): finds the pairs at
  // the step's end and resolves them (four kernels, no readback).  A step
  // that moved two nodes of different cloths past each other is beyond what
  // it sees: where the cloths' largest speeds (ClothStepStats::max_speed)
  // give a relative motion (v_a + v_b) dt above the distance, their bounding
  // boxes grown by it are read back, and if they meet the step is
  // StepTooLarge (cloths far apart move as fast as they like).
  void step(float dt, const std::vector<double>& max_speeds);
  // The last step's pair counts (a readback; tests and diagnostics).
  ClothContactStats stats() const;
  const ClothContactParams& params() const { return p_; }

 private:
  std::vector<Cloth*> cloths_;
  std::vector<std::string> labels_;
  ClothContactParams p_;
  size_t n_ = 0;
  std::vector<uint32_t> offset_;
  float reach_ = 0.0f;  // the largest adhesion reach of a wet cloth (0: none)
  std::unique_ptr<NeighborSearch> ns_;
  size_t set_ = 0;
  Buffer<cl_float4> X_, V_, P_, X2_, V2_;
  Buffer<cl_uint> owner_;
  Buffer<cl_uint2> count_;
  Kernel pack_, count_k_, resolve_, unpack_;
};

// The largest circumradius of the mesh's triangles at rest, m: the farthest a
// point of a triangle is from its nearest corner (0 without triangles).
float max_circumradius(const ClothMesh& mesh);

}  // namespace soak
