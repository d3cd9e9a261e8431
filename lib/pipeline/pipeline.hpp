// The orchestrator: plan (pipeline/plan.hpp: which stages the scene needs)
// -> build them, from the host sampling (seeding.hpp) and the specs'
// translation (translate.hpp) -> step, redone with a smaller dt when a check
// refuses it -> save / load (checkpoint.hpp).  Step order: neighbour search
// -> boundary (static, once) -> DFSPH fluid -> cloth -> lifecycle; with fluid
// and a cloth, the coupling stage runs inside the fluid step (see
// stages/coupling.hpp for the order).
#pragma once

#include "core/stage_clock.hpp"
#include "pipeline/ledger.hpp"
#include "pipeline/plan.hpp"
#include "pipeline/scene.hpp"
#include "stages/absorption.hpp"
#include "stages/boundary.hpp"
#include "stages/cloth.hpp"
#include "stages/cloth_contact.hpp"
#include "stages/cloth_porous.hpp"
#include "stages/coupling.hpp"
#include "stages/dfsph.hpp"
#include "stages/diffusion.hpp"
#include "stages/emission.hpp"
#include "stages/reservoir.hpp"
#include "stages/lifecycle.hpp"
#include "stages/neighbor_search.hpp"

#include <functional>
#include <memory>
#include <vector>

namespace soak {

struct StepReport {
  DfsphStepStats fluid;
  double time = 0;  // after the step
  uint32_t emitted = 0, removed = 0;
  double cloth_max_speed = 0, cloth_max_strain = 0;
  uint32_t crossed = 0;  // fluid particles the coupling's no-leak check put back
  uint32_t redos = 0;    // times the step was redone with half the dt
  uint32_t absorbed = 0;         // fluid particles a porous cloth absorbed whole
  uint64_t absorbed_quanta = 0;  // liquid moved into the cloth (ledger quanta)
  uint32_t coupling_trials = 0;  // strong coupling: trial cloth steps inside the pressure solves
  uint32_t spawned = 0;          // fluid particles a porous cloth's emission made
  uint64_t released_quanta = 0;  // liquid emission moved from the cloth into the fluid (merged and spawned)
};

struct ClothTopology {
  std::vector<std::array<uint32_t, 3>> triangles;
};

// Totals of a run, as soak_solver_stats reports them.
struct RunTotals {
  uint64_t steps = 0, particles_initial = 0, emitted = 0, removed = 0, unconverged_steps = 0;
  double mass_initial = 0, mass_emitted = 0, mass_left_domain = 0;
  double density_error_sum = 0, density_error_max = 0;
  uint64_t density_iterations_sum = 0, divergence_iterations_sum = 0;
  uint32_t density_iterations_max = 0, divergence_iterations_max = 0;
  double max_speed = 0;
  uint64_t crossed = 0;  // fluid particles the no-leak check put back, summed over steps
  double cloth_max_speed = 0;
  uint64_t retried_steps = 0, step_redos = 0;  // steps redone with a smaller dt, and the redos
  double dt_min = 0;                           // the smallest step taken
  uint64_t absorbed = 0, absorbed_quanta = 0;  // particles absorbed whole, quanta absorbed
  uint64_t coupling_trials = 0;                // strong coupling: trial cloth steps over the run
  uint32_t strong_coupling = 0;                // 1: the coupled cloth is in the pressure solve
  uint64_t spawned = 0, released_quanta = 0;   // emission: particles made, quanta released into the fluid
};

class Pipeline {
 public:
  Pipeline(Context& ctx, const SceneSpec& scene);

  // One step; throws soak::Error (SOAK_ERROR_NUMERICAL ...) when it fails,
  // after which the pipeline refuses to step again.
  StepReport step();

  const Plan& plan() const { return plan_; }
  double time() const { return time_; }
  const RunTotals& totals() const { return totals_; }
  // The liquid ledger (whole quanta), checked after every step.
  const Ledger& ledger() const { return ledger_; }
  // A porous cloth's diffusion stage (its capacities), or null for a dry one.
  const Diffusion* diffusion(size_t cloth) const {
    return cloth < diffusions_.size() ? diffusions_[cloth].get() : nullptr;
  }
  size_t capacity() const { return fluid_ ? fluid_->capacity() : 0; }
  const Dfsph* fluid() const { return fluid_.get(); }  // null in a cloth-only scene
  size_t cloth_count() const { return cloths_.size(); }
  const Cloth& cloth(size_t i) const { return *cloths_.at(i); }
  const ClothTopology& cloth_topology(size_t i) const { return cloth_meshes_.at(i); }
  const std::vector<Point>& boundary_points() const { return boundary_points_; }
  const ClothPorous* porous() const { return porous_.get(); }      // the coupled cloth's, or null
  const Coupling* coupling() const { return coupling_.get(); }
  const Absorption* absorption() const { return absorption_.get(); }
  // The built stages, in plan order (core/stage.hpp): each one's name() is the plan's stage_name.
  const std::vector<Stage*>& stages() const { return stages_; }
  // A porous cloth's reservoirs (its held nodes), or null.
  const Reservoir* reservoir(size_t cloth) const {
    return cloth < reservoirs_.size() ? reservoirs_[cloth].get() : nullptr;
  }
  Absorption* absorption_stage() { return absorption_.get(); }  // tests: one more absorption pass
  const Emission* emission() const { return emission_.get(); }  // null without porous.emission
  // Tests and tracing: called just before (after = false) and after (true) the emission stage of
  // every step, to look at the state it changes alone (its momentum balance).  Empty: not called.
  using StageProbe = std::function<void(StageId, bool after)>;
  void set_probe(StageProbe probe) { probe_ = std::move(probe); }
  // PIPE section: time, totals, cloth speed, dt ceiling, stage times (2: the porous stage's time,
  // absorbed totals; 3: the strong coupling's trial steps; 4: the dt ceiling after a redone step;
  // 5: emission's totals)
  static constexpr uint32_t kPipeSectionVersion = 5;
  static constexpr double kDtRegrowth = 1.02;  // a step, of the dt ceiling after a redone step
  StageClock<kStageCount>& clock() { return clock_; }
  uint64_t device_bytes() const;

  // Checkpoint: the scene's fingerprint, time, totals, fluid, emitters and
  // cloth.  load() is all or nothing: on error the previous state is back.
  std::vector<uint8_t> save() const;
  void load(const uint8_t* data, size_t size);

 private:
  void load_unchecked(const uint8_t* data, size_t size);
  void build_fluid(const SceneSpec& scene);
  void build_cloth(uint32_t i);
  void build_reservoir(uint32_t i, const ClothMesh& mesh, const std::vector<float>& capacity);
  void list_stages();
  StepReport attempt(double cap, bool refuse_capped, double& tried);
  double min_dt() const;
  std::string would_hold(double tried, double floor, const std::function<void()>& restore);
  void step_coupled(StepReport& rep);

  Context& ctx_;
  SceneSpec scene_;
  uint64_t fingerprint_;
  Plan plan_;
  std::unique_ptr<NeighborSearch> ns_;
  std::unique_ptr<Boundary> boundary_;
  std::unique_ptr<Dfsph> fluid_;
  std::unique_ptr<Lifecycle> lifecycle_;
  std::vector<Point> boundary_points_;
  std::vector<std::unique_ptr<Cloth>> cloths_;
  std::unique_ptr<ClothContact> contact_;  // between separate cloths: cloth_contact
  std::vector<ClothTopology> cloth_meshes_;
  std::unique_ptr<ClothPorous> porous_;  // of cloth 0, with fluid
  std::unique_ptr<Coupling> coupling_;
  std::unique_ptr<Absorption> absorption_;  // into the coupled cloth, when porous
  std::unique_ptr<Emission> emission_;      // out of it, with porous.emission
  EmissionAttributes emission_attrs_;
  double cloth_speed_ = 0;  // the last step's, for the fluid's CFL step
  // After a redone step, the CFL step is held below the dt that held and grows
  // back by kDtRegrowth a step (0: no ceiling): a step redone at dt is likely
  // redone at dt again next step, and a refused try costs a capped solve.
  double dt_ceiling_ = 0;
  StageClock<kStageCount> clock_;
  StageProbe probe_;
  double time_ = 0;
  RunTotals totals_;
  Ledger ledger_;
  std::vector<std::unique_ptr<Diffusion>> diffusions_;  // by cloth index (null: dry)
  std::vector<std::unique_ptr<Reservoir>> reservoirs_;  // by cloth index (null: none)
  double cloth_quantum_ = Cloth::kDefaultQuantum;       // the ledger's unit without fluid
  std::vector<Stage*> stages_;                          // what plan_ names, in its order
  uint64_t cloth_quanta();  // the liquid all cloths hold
  bool failed_ = false;
};

}  // namespace soak
