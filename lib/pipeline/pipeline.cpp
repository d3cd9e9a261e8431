#include "pipeline/pipeline.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"
#include "pipeline/budget.hpp"
#include "pipeline/checkpoint.hpp"
#include "pipeline/seeding.hpp"
#include "pipeline/translate.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <utility>

namespace soak {
using namespace bytes;

Pipeline::Pipeline(Context& ctx, const SceneSpec& scene)
    : ctx_(ctx), scene_(scene), fingerprint_(fingerprint(scene)), plan_(soak::plan(scene)), clock_(ctx) {
  check_budget(scene, ctx.info().global_memory_bytes);
  if (plan_.has(StageId::Fluid)) build_fluid(scene);
  if (!fluid_) {
    // without fluid the ledger's unit is set by the porous cloths: 2^22 quanta
    // in the smallest node's capacity (room for a saturation of 1024)
    double smallest = INFINITY;
    for (const ClothSpec& c : scene.cloths)
      if (c.porous.on)
        for (float cap : porous_capacity(scene, c, cloth_mesh(c)))
          smallest = std::min(smallest, double(cap));
    if (std::isfinite(smallest) && smallest > 0) cloth_quantum_ = smallest / double(1u << 22);
  }
  for (const PlannedStage& s : plan_.stages)
    if (s.id == StageId::Cloth) build_cloth(s.cloth);
  if (plan_.has(StageId::ClothContact)) {
    std::vector<ClothMesh> meshes;
    for (const ClothSpec& c : scene.cloths) meshes.push_back(cloth_mesh(c));
    std::vector<Cloth*> cs;
    std::vector<const ClothMesh*> ms;
    std::vector<std::string> labels;
    for (size_t i = 0; i < cloths_.size(); ++i)
      cs.push_back(cloths_[i].get()), ms.push_back(&meshes[i]), labels.push_back(scene.cloths[i].label);
    contact_ = std::make_unique<ClothContact>(ctx_, cs, ms, ClothContactParams{scene.cloth_contact}, labels);
  }
  // the books open with what the solver holds (docs/porous.md)
  ledger_.open(fluid_ ? fluid_->quantum() : cloth_quantum_, fluid_ ? fluid_->total_quanta() : 0,
               cloth_quanta());
  list_stages();
}

void Pipeline::list_stages() {
  // every stage the plan names, built, in plan order; nothing else was built
  // (tests/pipeline_plan.cpp)
  auto at = [](auto& v, uint32_t i) -> Stage* { return i < v.size() ? v[i].get() : nullptr; };
  for (const PlannedStage& s : plan_.stages) {
    Stage* st = nullptr;
    switch (s.id) {
      case StageId::NeighborSearch: st = ns_.get(); break;
      case StageId::Boundary: st = boundary_.get(); break;
      case StageId::Fluid: st = fluid_.get(); break;
      case StageId::AkinciForces: st = fluid_ ? fluid_->forces() : nullptr; break;
      case StageId::Cloth: st = at(cloths_, s.cloth); break;
      case StageId::ClothPorous: st = porous_.get(); break;
      case StageId::Coupling: st = coupling_.get(); break;
      case StageId::Absorption: st = absorption_.get(); break;
      case StageId::Emission: st = emission_.get(); break;
      case StageId::Diffusion: st = at(diffusions_, s.cloth); break;
      case StageId::Lifecycle: st = lifecycle_.get(); break;
      case StageId::Reservoir: st = at(reservoirs_, s.cloth); break;
      case StageId::ClothContact: st = contact_.get(); break;
    }
    if (!st || std::string(st->name()) != stage_name(s.id))
      fail(SOAK_ERROR_INTERNAL, std::string("pipeline: the plan names ") + stage_name(s.id) + " and the pipeline " +
                                    (st ? std::string("built ") + st->name() : std::string("built none")));
    stages_.push_back(st);
  }
}

uint64_t Pipeline::cloth_quanta() {
  uint64_t q = 0;
  for (auto& c : cloths_) q += c->total_liquid_quanta();
  if (emission_) q += emission_->drop_quanta();  // drops hanging on the cloth are its liquid
  return q;
}

void Pipeline::build_cloth(uint32_t i) {
  const ClothSpec& c = scene_.cloths.at(i);
  ClothMesh mesh = cloth_mesh(c);
  named(c.label, [&] {
    check_cloth_mesh(mesh);
    return 0;
  });
  const std::vector<uint32_t> pins = cloth_pins(c, mesh);
  if (!c.pin_motion.empty() && pins.empty())
    fail(SOAK_ERROR_SCENE, c.label + ".pin_motion: moving pins need pinned nodes, and the cloth has none (pins)");
  const ClothParams p = cloth_params(scene_, c);
  ClothTopology topo;
  topo.triangles = mesh.triangles;
  cloth_meshes_.push_back(topo);
  cloths_.push_back(named(c.label, [&] { return std::make_unique<Cloth>(ctx_, mesh, p, pins); }));
  Cloth& built = *cloths_.back();
  built.set_quantum(fluid_ ? fluid_->quantum() : cloth_quantum_);  // one ledger unit for every owner
  diffusions_.resize(cloths_.size());
  std::vector<float> cap;  // kg each node holds at s = 1 (porous cloths)
  if (plan_.has(StageId::Diffusion, i)) {
    cap = porous_capacity(scene_, c, mesh);
    diffusions_.back() = named(c.label + ".porous", [&] {
      return std::make_unique<Diffusion>(ctx_, built, mesh, cap, diffusion_params(scene_, c.porous));
    });
    if (c.porous.wet_contact) built.set_capacity(cap);  // wet friction and adhesion read the saturation
    if (c.porous.initial_saturation > 0) {
      std::vector<float> m(cap.size());
      for (size_t k = 0; k < cap.size(); ++k) m[k] = c.porous.initial_saturation * cap[k];
      named(c.label + ".porous.initial_saturation", [&] {
        built.set_liquid_mass(m);
        return 0;
      });
    }
  }
  reservoirs_.resize(cloths_.size());
  if (plan_.has(StageId::Reservoir, i)) build_reservoir(i, mesh, cap);
  if (!plan_.has(StageId::ClothPorous, i)) return;
  // two-way coupling through the porous particles (stages/coupling.hpp)
  const FluidSpec& fs = scene_.fluid;
  Cloth& cloth = *cloths_.back();
  porous_ = named(c.label, [&] {
    return std::make_unique<ClothPorous>(ctx_, *ns_, mesh, kPorousSpacing * fs.radius, fs.rest_density);
  });
  porous_->interpolate(cloth.x(), cloth.v());
  const CouplingParams cparams = coupling_params(fs, c);
  if (!cparams.strong) {  // a light cloth asked to be coupled weakly
    const std::string light = light_cloth_warning(c.label, c.areal_density, fs.rest_density, fs.radius);
    if (!light.empty()) ctx_.log(SOAK_LOG_WARNING, light);
  }
  if (plan_.has(StageId::Coupling, i)) {
    coupling_ = std::make_unique<Coupling>(ctx_, *ns_, *fluid_, cloth, *porous_, fs.radius, cparams);
    totals_.strong_coupling = cparams.strong ? 1u : 0u;
  }
  if (plan_.has(StageId::Absorption, i))
    absorption_ = named(c.label + ".porous", [&] {
      return std::make_unique<Absorption>(ctx_, *ns_, *fluid_, boundary_.get(), cloth, *porous_, cap, fs.radius,
                                          particle_mass(fs), absorption_params(scene_, c.porous));
    });
  if (absorption_ && coupling_) absorption_->set_fluid_force(&coupling_->particle_force_buffer());
  if (plan_.has(StageId::Emission, i)) {
    emission_ = named(c.label + ".porous.emission", [&] {
      return std::make_unique<Emission>(ctx_, *ns_, *fluid_, boundary_.get(), cloth, *porous_, cap, fs.radius,
                                        particle_mass(fs), emission_params(scene_, c.porous), emission_attrs_);
    });
    if (absorption_) absorption_->set_emission(&emission_->fresh());
  }
}

void Pipeline::build_reservoir(uint32_t i, const ClothMesh& mesh, const std::vector<float>& cap) {
  const ClothSpec& c = scene_.cloths.at(i);
  Cloth& cloth = *cloths_.at(i);
  std::vector<uint32_t> nodes;
  std::vector<cl_uint> target;
  std::vector<char> held(mesh.vertices.size(), 0);  // a node in two boxes: the first one holds it
  for (const ReservoirSpec& r : c.porous.reservoirs) {
    if (!(r.saturation >= 0 && r.saturation <= c.porous.s_max))
      fail(SOAK_ERROR_SCENE, r.label + ": saturation " + std::to_string(r.saturation) + " is outside [0, s_max = " +
                                 std::to_string(c.porous.s_max) + "]");
    const std::vector<uint32_t> in = nodes_in_box(mesh, r.min.data(), r.max.data());
    if (in.empty())
      fail(SOAK_ERROR_SCENE, r.label + ": the box holds no node of " + c.label +
                                 " (inclusive, against the nodes' rest positions)");
    for (uint32_t k : in)
      if (!held[k]) {
        held[k] = 1;
        nodes.push_back(k);
        target.push_back(cl_uint(std::llround(double(r.saturation) * cap[k] / cloth.quantum())));
      }
  }
  reservoirs_[i] = std::make_unique<Reservoir>(ctx_, cloth, nodes, target);
  reservoirs_[i]->step();  // the held nodes start at their saturation, before the books open
}

void Pipeline::build_fluid(const SceneSpec& scene) {
  const FluidSpec& fs = scene.fluid;
  const float r = fs.radius, h = 4.0f * r;
  const float spacing = fs.boundary_spacing > 0 ? fs.boundary_spacing : r;
  const float m0 = particle_mass(fs);  // every particle's
  // boundaries sampled on the host once; fluid sites less those too close to them (quiet start)
  BoundarySamples samples = sample_boundaries(scene, r, spacing);
  const FluidSites sites = sample_fluid(scene, samples.points, r);
  const std::vector<Point>& x = sites.x;
  if (x.empty() && scene.emitters.empty())
    fail(SOAK_ERROR_SCENE, "the fluid has no particles: give it a block or an emitter");
  const Domain d = fit_domain(scene, x, samples, r);
  boundary_points_ = std::move(samples.points);
  if (plan_.has(StageId::Boundary) == boundary_points_.empty())
    fail(SOAK_ERROR_INTERNAL, "pipeline: the plan and the boundary samples disagree");

  ns_ = std::make_unique<NeighborSearch>(ctx_, make_grid(d.lo, d.hi, h));
  if (plan_.has(StageId::Boundary)) boundary_ = std::make_unique<Boundary>(ctx_, *ns_, fs.rest_density);
  const bool open = plan_.has(StageId::Lifecycle);
  fluid_ = std::make_unique<Dfsph>(ctx_, *ns_, boundary_.get(), dfsph_params(scene, samples.container, open));
  if (plan_.has(StageId::Emission)) emission_attrs_ = Emission::register_attributes(fluid_->state().attributes);
  if (boundary_) boundary_->set_points(boundary_points_);
  const uint64_t cap = fluid_capacity(scene, x.size());
  fluid_->set_particles(x, sites.v, std::vector<float>(x.size(), m0), size_t(cap));
  fluid_->set_clock(&clock_);
  if (open) lifecycle_ = std::make_unique<Lifecycle>(ctx_, *fluid_, scene.emitters, r, m0, d.lo, d.hi);
  totals_.particles_initial = x.size();
  totals_.mass_initial = fluid_->total_mass();  // whole quanta x q, as every term of the budget
}

uint64_t Pipeline::device_bytes() const { return ctx_.device_bytes(); }

StepReport Pipeline::step() {
  if (failed_) fail(SOAK_ERROR_NUMERICAL, "the run failed at an earlier step; create a new solver");
  try {
    // The step's start, kept on the device: a check the step goes beyond
    // (StepTooLarge) redoes it from here with half the dt, down to the floor.
    if (fluid_) fluid_->mark_start();
    for (auto& c : cloths_) c->mark_start();
    if (emission_) emission_->mark_start();
    if (absorption_) absorption_->mark_start();
    const double cloth_speed0 = cloth_speed_;
    const bool adaptive = scene_.cfl > 0;
    const double floor = min_dt();
    auto restore = [&] {
      if (fluid_) fluid_->restore_start();
      for (auto& c : cloths_) c->restore_start();
      if (emission_) emission_->restore_start();
      if (absorption_) absorption_->restore_start();
      if (porous_) porous_->interpolate(cloths_.front()->x(), cloths_.front()->v());
      cloth_speed_ = cloth_speed0;
    };
    StepReport rep;
    uint32_t redos = 0;
    double cap = adaptive ? dt_ceiling_ : 0;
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
    if (redos) {
      dt_ceiling_ = dt;
    } else if (dt_ceiling_ > 0) {
      dt_ceiling_ *= kDtRegrowth;
      if (dt_ceiling_ >= double(scene_.dt)) dt_ceiling_ = 0;
    }
    cloth_speed_ = rep.cloth_max_speed;
    if (lifecycle_) {
      double removed_mass = 0;  // float masses summed; the budget books the exact quanta instead
      if (rep.fluid.leaving_domain > 0) rep.removed = lifecycle_->remove_outside(removed_mass);
      rep.emitted = lifecycle_->emit(time_, dt);
      const uint64_t added = lifecycle_->take_quanta_added(), left = lifecycle_->take_quanta_removed();
      ledger_.add_from_nozzles(added);
      ledger_.add_left_domain(left);
      // the mass budget in kg from the same whole quanta (absorbed particles have
      // any mass, so float masses no longer sum exactly)
      totals_.mass_emitted += double(added) * fluid_->quantum();
      totals_.mass_left_domain += double(left) * fluid_->quantum();
      clock_.lap(kLifecycle);
    }
    // reservoirs hold their nodes for the next step; the books take what that moved
    bool held = false;
    for (auto& r : reservoirs_)
      if (r) {
        const Reservoir::Flow f = r->step();
        ledger_.add_reservoirs(f.in, f.out);
        held = true;
      }
    if (held) clock_.lap(kPorous);
    // the books close every step, as integers (one device sum per owner)
    ledger_.check(fluid_ ? fluid_->total_quanta() : 0, cloth_quanta(), totals_.steps + 1);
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
    t.absorbed += rep.absorbed;
    t.absorbed_quanta += rep.absorbed_quanta;
    t.released_quanta += rep.released_quanta;
    t.spawned += rep.spawned;
    t.coupling_trials += rep.coupling_trials;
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
  double cloth_speed = cloth_speed_;  // the last step's, or moving pins' now when faster
  for (auto& c : cloths_) {
    c->set_time(time_);  // where moving pins are
    const cl_float4 u = c->pin_velocity(float(scene_.dt));
    cloth_speed = std::max(cloth_speed, std::sqrt(double(u.s[0]) * u.s[0] + double(u.s[1]) * u.s[1] +
                                                  double(u.s[2]) * u.s[2]));
  }
  if (lifecycle_) fluid_->raise_speed(lifecycle_->speed_at(time_));
  if (fluid_) fluid_->raise_speed(cloth_speed);
  if (coupling_ && scene_.cfl > 0) {
    // the CFL step also keeps within the no-leak reach at the last speeds
    const double v = fluid_->last_speed() + cloth_speed;
    if (v > 0) cap = cap > 0 ? std::min(cap, coupling_->dt_cap(v)) : coupling_->dt_cap(v);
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
    std::vector<double> speeds;
    for (auto& c : cloths_) {
      ClothStepStats cs = c->step(float(dt));
      rep.cloth_max_speed = std::max(rep.cloth_max_speed, cs.max_speed);
      rep.cloth_max_strain = std::max(rep.cloth_max_strain, cs.max_strain);
      speeds.push_back(cs.max_speed);
    }
    if (contact_) contact_->step(float(dt), speeds);  // separate cloths, after every cloth's step
    if (!cloths_.empty()) clock_.lap(kCloth);
  }
  // liquid spreading inside each porous cloth, over the step's dt (its
  // substeps from the stability bound; too many is StepTooLarge: a redo)
  bool diffused = false;
  for (auto& d : diffusions_)
    if (d) d->step(float(dt)), diffused = true;
  if (diffused) clock_.lap(kPorous);
  return rep;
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
    coupling_->check_reach(rep.fluid.max_speed, cloth_speed_, rep.fluid.dt, 0.0, totals_.steps + 1);
  } else {
    rep.fluid.dt = fluid_->step_size();  // nothing to exchange: zero node forces
  }
  coupling_->exchange();
  rep.coupling_trials = coupling_->take_trials();
  clock_.lap(kCoupling);
  ClothStepStats cs;
  try {
    cs = cloth.step(float(rep.fluid.dt));
  } catch (const StepTooLarge& e) {
    if (!coupling_->light()) throw;
    fail_step(e.check(), e.what() + coupling_->light_cloth_hint());
  }
  rep.cloth_max_speed = cs.max_speed;
  rep.cloth_max_strain = cs.max_strain;
  porous_->interpolate(cloth.x(), cloth.v());
  clock_.lap(kCloth);
  if (fluid)  // with this step's cloth
    coupling_->check_reach(rep.fluid.max_speed, cs.max_speed, rep.fluid.dt, cs.max_strain, totals_.steps + 1);
  bool darcy_now = false;  // Darcy's directions computed this step (emission follows them only then)
  if (fluid) {
    if (emission_) emission_->limit_fresh(float(rep.fluid.dt));  // new particles' speed caps
    fluid_->advect();
    rep.crossed = coupling_->resolve().crossed;
    clock_.lap(kCoupling);
    if (absorption_) {  // fluid into the cloth, at the step's end (stages/absorption.hpp)
      const AbsorptionStepStats a = absorption_->step(float(rep.fluid.dt));
      rep.absorbed_quanta = a.quanta;
      rep.absorbed = a.removed;
      darcy_now = a.darcy;
      // the nodes took the liquid's momentum: the porous particles' velocities follow
      // (as a loaded checkpoint computes them)
      porous_->interpolate(cloth.x(), cloth.v());
      clock_.lap(kPorous);
    }
  }
  if (emission_) {  // the excess back out, on the step's lists (stages/emission.hpp)
    if (absorption_ && absorption_->darcy()) emission_->set_darcy(darcy_now ? &absorption_->darcy_buffer() : nullptr);
    if (probe_) probe_(StageId::Emission, false);
    const EmissionStepStats e = emission_->step(float(rep.fluid.dt), rep.absorbed > 0);
    if (probe_) probe_(StageId::Emission, true);
    rep.released_quanta = e.merged + e.spawned_quanta;
    rep.spawned = e.spawned;
    clock_.lap(kPorous);
  }
}

std::vector<uint8_t> Pipeline::save() const {
  std::vector<uint8_t> out = checkpoint::begin(fingerprint_);
  size_t at = begin_section(out, tag("PIPE"), kPipeSectionVersion);
  put(out, time_);
  put(out, totals_);
  put(out, cloth_speed_);
  put(out, dt_ceiling_);
  put(out, clock_.seconds());
  end_section(out, at);
  at = begin_section(out, tag("LEDG"), Ledger::kSectionVersion);
  ledger_.save(out);
  end_section(out, at);
  for (const Stage* st : stages_)  // each stage with state, in plan order
    if (st->section_tag()) {
      at = begin_section(out, st->section_tag(), st->section_version());
      st->save_section(out);
      end_section(out, at);
    }
  checkpoint::finish(out);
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
  const uint8_t* p = nullptr;
  const uint8_t* end = checkpoint::open(data, size, fingerprint_, p);
  const uint8_t* sec = open_section(p, end, tag("PIPE"), kPipeSectionVersion, "PIPE");
  double t = 0;
  RunTotals tot;
  std::array<double, kStageCount> secs{};
  take(p, sec, t);
  take(p, sec, tot);
  double cloth_speed = 0;
  take(p, sec, cloth_speed);
  double ceiling = 0;
  take(p, sec, ceiling);
  take(p, sec, secs);
  close_section(p, sec, "PIPE");
  check_value(finite(t) && t >= 0, "time");
  check_value(finite(cloth_speed) && cloth_speed >= 0, "cloth speed");
  check_value(finite(ceiling) && ceiling >= 0, "dt ceiling");
  check_value(finite(tot.mass_initial) && finite(tot.mass_emitted) && finite(tot.mass_left_domain) &&
                  tot.mass_initial >= 0 && tot.mass_emitted >= 0 && tot.mass_left_domain >= 0,
              "mass totals");
  for (double v : secs) check_value(finite(v) && v >= 0, "stage time");
  Ledger ledger;
  sec = open_section(p, end, tag("LEDG"), Ledger::kSectionVersion, "LEDG");
  ledger.load(p, sec);
  close_section(p, sec, "LEDG");
  for (Stage* st : stages_)
    if (st->section_tag()) {
      sec = open_section(p, end, st->section_tag(), st->section_version(), st->name());
      st->load_section(p, sec);
      close_section(p, sec, st->name());
    }
  if (p != end) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: trailing bytes");
  // the loaded books must hold what the loaded owners hold
  const Ledger::Report lr = ledger.report();
  check_value(lr.fluid_quanta == (fluid_ ? fluid_->total_quanta() : 0) && lr.in_cloth_quanta == cloth_quanta() &&
                  lr.quantum == ledger_.report().quantum,
              "ledger (it does not match the particles and nodes)");
  ledger_ = ledger;
  if (porous_) porous_->interpolate(cloths_.front()->x(), cloths_.front()->v());
  time_ = t;
  totals_ = tot;
  cloth_speed_ = cloth_speed;
  dt_ceiling_ = ceiling;
  clock_.set(secs);
}

}  // namespace soak
