// plan(scene): which stages a scene builds, from the scene alone, and the
// Pipeline building exactly those.
#include "pipeline/plan.hpp"

#include "core/error.hpp"
#include "fixture.hpp"
#include "pipeline/checkpoint.hpp"
#include "pipeline/pipeline.hpp"

#include <gtest/gtest.h>

#include <vector>

using namespace soak;

namespace {

std::vector<StageId> ids(const Plan& p) {
  std::vector<StageId> out;
  for (const PlannedStage& s : p.stages) out.push_back(s.id);
  return out;
}

// Water (r = 5 mm) in a 0.1 m closed container.
SceneSpec tank() {
  SceneSpec s;
  s.has_fluid = true;
  s.fluid.radius = 0.005f;
  BoundarySpec box;
  box.shape = Shape::Box;
  box.container = true;
  box.min = {0, 0, 0}, box.max = {0.1f, 0.1f, 0.1f};
  box.label = "boundaries[0]";
  s.boundaries.push_back(box);
  BlockSpec b;
  b.min = {0, 0, 0}, b.max = {0.1f, 0.1f, 0.05f};
  b.label = "fluid.blocks[0]";
  s.blocks.push_back(b);
  return s;
}

ClothSpec sheet(float z) {
  ClothSpec c;
  c.origin = {0.01f, 0.01f, z};
  c.u = {0.08f, 0, 0};
  c.v = {0, 0.08f, 0};
  c.nu = c.nv = 9;
  c.areal_density = 10.0f;  // heavy against one layer (rho0 2r = 10 kg/m^2): no warning
  c.pin_preset = 4;         // all edges
  c.label = "cloths[0]";
  return c;
}

SceneSpec dry_cloth() {
  SceneSpec s;
  s.cloths.push_back(sheet(0.5f));
  return s;
}

const std::vector<StageId> kTank = {StageId::NeighborSearch, StageId::Boundary, StageId::Fluid};

}  // namespace

TEST(PipelinePlanTest, ClosedTankBuildsFluidAndBoundaryOnly) {
  const Plan p = plan(tank());
  EXPECT_EQ(ids(p), kTank) << p.describe();
  EXPECT_FALSE(p.has(StageId::Lifecycle));
  EXPECT_FALSE(p.has(StageId::Coupling));
  EXPECT_FALSE(p.has(StageId::AkinciForces));
  EXPECT_EQ(p.describe(), "neighbor_search, boundary, fluid");
}

TEST(PipelinePlanTest, EmittersAndOpenDomainsBuildALifecycle) {
  SceneSpec s = tank();
  EmitterSpec e;
  e.position = {0.05f, 0.05f, 0.09f}, e.direction = {0, 0, -1};
  e.radius = 0.01f, e.speed = 1, e.end = 0.1f;
  e.label = "emitters[0]";
  s.emitters.push_back(e);
  EXPECT_EQ(ids(plan(s)).back(), StageId::Lifecycle);  // nozzles into a closed tank

  SceneSpec open = tank();
  open.boundaries.front().container = false;  // the box is an obstacle: no walls close the fluid
  open.blocks.front().min = {0.2f, 0, 0}, open.blocks.front().max = {0.3f, 0.1f, 0.05f};
  EXPECT_TRUE(plan(open).has(StageId::Lifecycle));

  SceneSpec bare = tank();
  bare.boundaries.clear();  // no boundary at all: open, and nothing to sample
  const Plan p = plan(bare);
  EXPECT_EQ(ids(p), (std::vector<StageId>{StageId::NeighborSearch, StageId::Fluid, StageId::Lifecycle}));
}

TEST(PipelinePlanTest, DryClothBuildsTheClothOnly) {
  SceneSpec s = dry_cloth();
  s.cloths.push_back(sheet(0.3f));
  const Plan p = plan(s);
  ASSERT_EQ(p.stages.size(), 2u) << p.describe();
  for (uint32_t i = 0; i < 2; ++i) {
    EXPECT_EQ(p.stages[i].id, StageId::Cloth);
    EXPECT_EQ(p.stages[i].cloth, i);
  }
  for (StageId id : {StageId::NeighborSearch, StageId::Boundary, StageId::Fluid, StageId::ClothPorous,
                     StageId::Coupling, StageId::Lifecycle})
    EXPECT_FALSE(p.has(id)) << stage_name(id);
  EXPECT_EQ(p.describe(), "cloth[0], cloth[1]");
}

// Contact between separate cloths: one stage after every cloth's, only when
// set, and refused with one cloth (a cloth's own layers: its self-collision).
TEST(PipelinePlanTest, ClothContactComesAfterEveryClothAndNeedsTwo) {
  SceneSpec s = dry_cloth();
  s.cloths.push_back(sheet(0.3f));
  s.cloth_contact = 0.012f;
  EXPECT_EQ(plan(s).describe(), "cloth[0], cloth[1], cloth_contact");
  SceneSpec one = dry_cloth();
  one.cloth_contact = 0.012f;
  try {
    plan(one);
    ADD_FAILURE() << "cloth_contact with one cloth was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_EQ(std::string(e.what()).rfind("cloth_contact: contact between separate cloths needs two cloths or more", 0),
              0u) << e.what();
  }
}

TEST(PipelinePlanTest, FluidAndClothBuildPorousParticlesAndCouplingInStepOrder) {
  SceneSpec s = tank();
  s.fluid.surface_tension = 0.1f;
  s.cloths.push_back(sheet(0.07f));
  const Plan p = plan(s);
  const std::vector<StageId> order = {StageId::NeighborSearch, StageId::Boundary,    StageId::Fluid,
                                      StageId::AkinciForces,   StageId::Cloth,       StageId::ClothPorous,
                                      StageId::Coupling};
  EXPECT_EQ(ids(p), order) << p.describe();
  EXPECT_TRUE(p.has(StageId::ClothPorous, 0));
  EXPECT_FALSE(p.has(StageId::ClothPorous, 1));
  EXPECT_EQ(p.describe(), "neighbor_search, boundary, fluid, akinci_forces, cloth[0], cloth_porous[0], coupling[0]");
  s.emitters.push_back(EmitterSpec{});
  EXPECT_EQ(ids(plan(s)).back(), StageId::Lifecycle);  // after everything else, as in the step
}

TEST(PipelinePlanTest, AkinciForcesOnlyWithACoefficient) {
  EXPECT_FALSE(plan(tank()).has(StageId::AkinciForces));
  for (float FluidSpec::*k : {&FluidSpec::surface_tension, &FluidSpec::adhesion, &FluidSpec::boundary_viscosity}) {
    SceneSpec s = tank();
    s.fluid.*k = 0.01f;
    const Plan p = plan(s);
    ASSERT_TRUE(p.has(StageId::AkinciForces)) << p.describe();
    EXPECT_EQ(ids(p)[3], StageId::AkinciForces);  // right after the fluid
  }
  SceneSpec s = tank();
  s.fluid.xsph = 0.5f, s.fluid.viscosity = 1e-6f;  // not Akinci's
  EXPECT_FALSE(plan(s).has(StageId::AkinciForces));
}

TEST(PipelinePlanTest, BoundaryOnlyWithSamples) {
  SceneSpec s = tank();
  BoundarySpec empty;  // a mesh without triangles samples nothing
  empty.shape = Shape::Mesh;
  s.boundaries = {empty};
  EXPECT_FALSE(plan(s).has(StageId::Boundary));
  SceneSpec dry = dry_cloth();
  dry.boundaries = tank().boundaries;  // a cloth collides with shapes; no fluid, no samples
  EXPECT_FALSE(plan(dry).has(StageId::Boundary));
}

TEST(PipelinePlanTest, ScenesThePipelineCannotBuildAreRefused) {
  SceneSpec none;
  try {
    plan(none);
    ADD_FAILURE() << "an empty scene was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_NE(std::string(e.what()).find("nothing to simulate"), std::string::npos) << e.what();
  }
  SceneSpec dry_wet = dry_cloth();  // wet contact on a cloth with no liquid to be wet with
  dry_wet.cloths[0].porous.wet_contact = true;
  try {
    plan(dry_wet);
    ADD_FAILURE() << "wet contact on a dry cloth was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_EQ(std::string(e.what()).rfind(dry_wet.cloths[0].label + ".porous.wet_contact: ", 0), 0u) << e.what();
  }
  SceneSpec two = tank();
  two.cloths = {sheet(0.07f), sheet(0.08f)};
  two.cloths[1].label = "cloths[1]";
  try {
    plan(two);
    ADD_FAILURE() << "fluid with two cloths was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_EQ(std::string(e.what()).rfind("cloths[1]: ", 0), 0u) << e.what();
  }
}

// The pipeline builds what the plan names, and only that.
class PipelinePlanBuildTest : public soak_test::SoakTest {};

// The built stages, one per planned one and in its order, each named as the
// plan names it; the ones with state between steps have a checkpoint section.
TEST_F(PipelinePlanBuildTest, EveryPlannedStageIsBuiltInOrderWithItsName) {
  SceneSpec wet = tank();
  wet.cloths.push_back(sheet(0.07f));
  wet.blocks.front().max[2] = 0.04f;
  wet.cloths[0].porous.on = true;
  wet.fluid.surface_tension = 0.05f;
  ReservoirSpec r;
  r.min = {-1, -1, -1}, r.max = {1, 1, 1};
  r.saturation = 0.5f;
  r.label = "cloths[0].porous.reservoirs[0]";
  wet.cloths[0].porous.reservoirs.push_back(r);
  SceneSpec two = dry_cloth();
  two.cloths.push_back(sheet(0.48f));
  two.cloth_contact = 0.012f;
  for (const SceneSpec& s : {tank(), dry_cloth(), wet, two}) {
    Pipeline p(ctx(), s);
    SCOPED_TRACE(p.plan().describe());
    ASSERT_EQ(p.stages().size(), p.plan().stages.size());
    std::vector<std::string> sections;
    for (size_t i = 0; i < p.stages().size(); ++i) {
      EXPECT_EQ(std::string(p.stages()[i]->name()), stage_name(p.plan().stages[i].id));
      if (p.stages()[i]->section_tag()) sections.push_back(p.stages()[i]->name());
    }
    std::vector<std::string> want;
    for (const PlannedStage& st : p.plan().stages)
      if (st.id == StageId::Fluid || st.id == StageId::Cloth || st.id == StageId::Lifecycle)
        want.push_back(stage_name(st.id));
    EXPECT_EQ(sections, want) << "the fluid, each cloth and the lifecycle carry state between steps";
  }
  Pipeline p(ctx(), wet);
  EXPECT_EQ(p.plan().describe(),
            "neighbor_search, boundary, fluid, akinci_forces, cloth[0], cloth_porous[0], coupling[0], absorption[0], "
            "diffusion[0], reservoir[0]");
}

TEST_F(PipelinePlanBuildTest, PipelineBuildsWhatThePlanNames) {
  {
    Pipeline p(ctx(), tank());
    EXPECT_EQ(ids(p.plan()), kTank);
    ASSERT_NE(p.fluid(), nullptr);
    EXPECT_FALSE(p.boundary_points().empty());
    EXPECT_EQ(p.cloth_count(), 0u);
    EXPECT_EQ(p.coupling(), nullptr);
    EXPECT_EQ(p.porous(), nullptr);
  }
  {
    Pipeline p(ctx(), dry_cloth());
    EXPECT_EQ(p.fluid(), nullptr);
    EXPECT_EQ(p.cloth_count(), 1u);
    EXPECT_EQ(p.porous(), nullptr);
    EXPECT_EQ(p.coupling(), nullptr);
  }
  {
    SceneSpec s = tank();
    s.cloths.push_back(sheet(0.07f));
    s.blocks.front().max[2] = 0.04f;
    Pipeline p(ctx(), s);
    ASSERT_NE(p.fluid(), nullptr);
    EXPECT_EQ(p.cloth_count(), 1u);
    EXPECT_NE(p.porous(), nullptr);
    EXPECT_NE(p.coupling(), nullptr);
  }
}

namespace {

TEST(PlanTest, OnlyAPorousClothBuildsTheDiffusionStage) {
  SceneSpec s = dry_cloth();
  EXPECT_FALSE(plan(s).has(StageId::Diffusion)) << "a dry cloth builds no porous stage";
  s.cloths.push_back(sheet(0.2f));
  s.cloths[1].label = "cloths[1]";
  s.cloths[1].porous.on = true;
  const Plan p = plan(s);
  EXPECT_TRUE(p.has(StageId::Diffusion, 1));
  EXPECT_FALSE(p.has(StageId::Diffusion, 0));
  EXPECT_EQ(p.describe(), "cloth[0], cloth[1], diffusion[1]");
  SceneSpec wet = tank();
  wet.cloths.push_back(sheet(0.08f));
  wet.cloths[0].porous.on = true;
  const std::vector<StageId> got = ids(plan(wet));
  // after the cloth and the coupling, before nothing else (a closed tank has no lifecycle)
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got.back(), StageId::Diffusion);
}

TEST(PlanTest, AReservoirComesLastAndNeedsAPorousCloth) {
  SceneSpec s = dry_cloth();
  ReservoirSpec r;
  r.max = {1, 1, 1};
  r.label = "cloths[0].porous.reservoirs[0]";
  s.cloths[0].porous.reservoirs.push_back(r);
  try {
    plan(s);
    ADD_FAILURE() << "a reservoir on a dry cloth was planned";
  } catch (const Error& e) {
    EXPECT_EQ(e.status(), SOAK_ERROR_SCENE);
    EXPECT_NE(std::string(e.what()).find("cloths[0].porous.reservoirs[0]"), std::string::npos) << e.what();
  }
  s.cloths[0].porous.on = true;
  EXPECT_EQ(plan(s).describe(), "cloth[0], diffusion[0], reservoir[0]");
}

}  // namespace

// The checkpoint fingerprint (pipeline/checkpoint.hpp) tells apart scenes that
// differ only in which later option holds a value (each is tagged), and
// leaves a scene that sets none of them as it was.
TEST(PlanTest, LaterOptionsChangeTheFingerprintEachByItsOwnTag) {
  const SceneSpec base = tank();
  SceneSpec x = base, y = base, defaults = base;
  x.fluid.divergence_rate = 0.5f, x.fluid.projected_jacobi = 0.7f;  // untagged, the same two floats as y's
  y.fluid.divergence_rate = 0.5f, y.fluid.warm_start_scale = 0.7f;
  EXPECT_NE(fingerprint(x), fingerprint(y));
  EXPECT_NE(fingerprint(base), fingerprint(x));
  defaults.fluid.projected_jacobi = 0.0f, defaults.fluid.warm_start_scale = 0.5f, defaults.cloth_contact = 0.0f;
  EXPECT_EQ(fingerprint(base), fingerprint(defaults));
  SceneSpec two = dry_cloth(), touching = dry_cloth();
  two.cloths.push_back(sheet(0.3f)), touching.cloths.push_back(sheet(0.3f));
  touching.cloth_contact = 0.012f;
  EXPECT_NE(fingerprint(two), fingerprint(touching));
}
