/*
 * soak — liquid soaking into cloth, simulated with OpenCL.  Public C API (C99).
 *
 * Contract (docs/c-api.md has the long form):
 *  - every fallible call returns a soak_status: 0 ok, > 0 warning, < 0 error;
 *    soak_context_last_error() then says what failed and where;
 *  - handles are opaque; every struct that crosses the ABI starts with
 *    uint32_t struct_size, set it with the matching *_init() inline helper;
 *  - enums are 32-bit with explicit values that are never reused;
 *  - inputs are copied before a call returns; arrays are in the caller's order;
 *  - the library keeps no global state, never exits, aborts or prints;
 *  - lifetimes: a context outlives its scenes and solvers (soak_context_destroy
 *    refuses while any lives, as sqlite3_close returns SQLITE_BUSY); a solver
 *    copies what it needs, so its scene may be destroyed first;
 *  - threads: a context, its scenes and its solvers are used by one thread at
 *    a time (no two calls on them may overlap); different contexts are
 *    independent; soak_status_name, soak_version_*, soak_stage_* and
 *    soak_devices_list may be called from any thread at any time;
 *  - getters take const handles: they change no simulation state (only the
 *    context's last error);
 *  - counts: what a solver holds (particles, boundary samples, nodes) and
 *    array capacities are uint32_t in descs, arrays and soak_step_info;
 *    soak_solver_stats reports counts, and run totals, as uint64_t.
 */
#ifndef SOAK_SOAK_H
#define SOAK_SOAK_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define SOAK_VERSION_MAJOR 0
#define SOAK_VERSION_MINOR 1
#define SOAK_VERSION_PATCH 0
#define SOAK_VERSION_NUMBER \
  (SOAK_VERSION_MAJOR * 10000 + SOAK_VERSION_MINOR * 100 + SOAK_VERSION_PATCH)

#if defined(_WIN32) && defined(SOAK_BUILDING_LIBRARY)
#define SOAK_API __declspec(dllexport)
#elif defined(_WIN32) && !defined(SOAK_STATIC)
#define SOAK_API __declspec(dllimport)
#elif defined(__GNUC__)
#define SOAK_API __attribute__((visibility("default")))
#else
#define SOAK_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* ---- status ------------------------------------------------------------ */

typedef int32_t soak_status;
enum {
  SOAK_OK = 0,
  /* warnings (> 0): the call did its work, but the result deserves a look */
  SOAK_NOT_CONVERGED = 1,
  SOAK_TRUNCATED = 2, /* an output array was too small; the count says how many exist (logged as a
                         warning, but at SOAK_LOG_DEBUG for a count query: capacity 0) */
  /* errors (< 0): the call had no effect unless documented otherwise */
  SOAK_ERROR_INVALID_ARGUMENT = -1,
  SOAK_ERROR_NO_DEVICE = -2,
  SOAK_ERROR_KERNEL_BUILD = -3,
  SOAK_ERROR_OPENCL = -4,
  SOAK_ERROR_OUT_OF_HOST_MEMORY = -5,
  SOAK_ERROR_OUT_OF_DEVICE_MEMORY = -6,
  SOAK_ERROR_IO = -7,
  SOAK_ERROR_SCENE = -8,
  SOAK_ERROR_NUMERICAL = -9,
  SOAK_ERROR_VERSION_MISMATCH = -10,
  SOAK_ERROR_INTERNAL = -11,
  SOAK_ERROR_CONTEXT_FAILED = -12, /* the context failed to initialise; see last error */
  SOAK_ERROR_BUSY = -13            /* the context still has scenes or solvers (soak_context_destroy) */
};

/* Stable upper-case name of a status ("SOAK_ERROR_NO_DEVICE"); "SOAK_UNKNOWN_STATUS" otherwise. */
SOAK_API const char* soak_status_name(soak_status status);

/* ---- version ----------------------------------------------------------- */

/* SOAK_VERSION_NUMBER of the library that is loaded (not of the header). */
SOAK_API uint32_t soak_version_number(void);
SOAK_API const char* soak_version_string(void);

/* ---- devices ----------------------------------------------------------- */

typedef uint32_t soak_device_type;
enum {
  SOAK_DEVICE_TYPE_OTHER = 0,
  SOAK_DEVICE_TYPE_CPU = 1,
  SOAK_DEVICE_TYPE_GPU = 2,
  SOAK_DEVICE_TYPE_ACCELERATOR = 3
};

typedef struct soak_device_info {
  uint32_t struct_size;
  uint32_t index;          /* global index over all platforms, as "--device N" takes */
  uint32_t platform_index;
  soak_device_type type;
  uint32_t compute_units;
  uint32_t max_work_group_size;
  uint32_t clock_mhz;
  uint32_t reserved0;
  uint64_t global_memory_bytes;
  uint64_t max_allocation_bytes;
  uint64_t local_memory_bytes;
  char name[128];
  char vendor[128];
  char platform[128];
  char opencl_version[64];   /* CL_DEVICE_VERSION */
  char opencl_c_version[64]; /* CL_DEVICE_OPENCL_C_VERSION */
  char driver_version[64];
} soak_device_info;

static inline void soak_device_info_init(soak_device_info* info) {
  memset(info, 0, sizeof(*info));
  info->struct_size = (uint32_t)sizeof(*info);
}

/* Lists every OpenCL device of every platform.  Writes at most `capacity`
 * entries to `infos` (which may be NULL when capacity is 0) and the number of
 * devices to *count.  Returns SOAK_TRUNCATED when capacity < *count.  With no
 * OpenCL platform it returns SOAK_OK and *count = 0.  On error, a message is
 * written to `error` (if not NULL, at most error_size bytes, NUL-terminated). */
SOAK_API soak_status soak_devices_list(soak_device_info* infos, uint32_t capacity,
                                       uint32_t* count, char* error, size_t error_size);

/* ---- context ----------------------------------------------------------- */

typedef struct soak_context soak_context;

typedef uint32_t soak_log_level;
enum {
  SOAK_LOG_ERROR = 1,
  SOAK_LOG_WARNING = 2,
  SOAK_LOG_INFO = 3,
  SOAK_LOG_DEBUG = 4
};

/* Called on the thread that made the call; `message` lives until it returns. */
typedef void (*soak_log_fn)(void* user, soak_log_level level, const char* message);

typedef uint32_t soak_context_flags;
enum {
  SOAK_CONTEXT_NO_BINARY_CACHE = 1u << 0 /* never read or write cached program binaries */
};

typedef struct soak_context_desc {
  uint32_t struct_size;
  uint32_t header_version; /* SOAK_VERSION_NUMBER of the caller's header; set by _init() */
  /* NULL or "": the SOAK_DEVICE environment variable, else the first GPU, else a CPU.
   * Otherwise: a global index ("0"), a type ("gpu", "cpu", "accelerator",
   * optionally ":N" for the N-th of that type), or a case-insensitive substring
   * of the device, vendor or platform name ("pthread", "NVIDIA"). */
  const char* device;
  soak_log_fn log_callback; /* may be NULL */
  void* log_user;
  soak_log_level log_level; /* messages up to this level reach the callback */
  soak_context_flags flags;
  /* Program-binary cache directory. NULL: SOAK_CACHE_DIR, else
   * $XDG_CACHE_HOME/soak, else $HOME/.cache/soak. */
  const char* cache_dir;
} soak_context_desc;

static inline void soak_context_desc_init(soak_context_desc* desc) {
  memset(desc, 0, sizeof(*desc));
  desc->struct_size = (uint32_t)sizeof(*desc);
  desc->header_version = SOAK_VERSION_NUMBER;
  desc->log_level = SOAK_LOG_WARNING;
}

/* Creates a context on one device.  As in sqlite3_open, *out receives a handle
 * even when creation fails (except when out is NULL or host memory runs out):
 * read soak_context_last_error() from it, then destroy it.  Every other call on
 * a failed context returns SOAK_ERROR_CONTEXT_FAILED. */
SOAK_API soak_status soak_context_create(const soak_context_desc* desc, soak_context** out);
/* Destroys the context: SOAK_OK (NULL is a no-op).  SOAK_ERROR_BUSY, and the
 * context stays valid, while a scene or solver made with it lives: destroy
 * them first. */
SOAK_API soak_status soak_context_destroy(soak_context* ctx);

/* Message of the last error or warning on this context ("" if none): what
 * failed, in which call, and the detail (OpenCL error name, build log, bad
 * argument).  Valid until the next call on the context. */
SOAK_API const char* soak_context_last_error(const soak_context* ctx);
SOAK_API soak_status soak_context_last_status(const soak_context* ctx);

/* The device the context runs on. */
SOAK_API soak_status soak_context_device(soak_context* ctx, soak_device_info* info);

typedef struct soak_context_stats {
  uint32_t struct_size;
  uint32_t programs_built;       /* built from source */
  uint32_t programs_from_cache;  /* loaded from the binary cache */
  uint32_t cache_rejected;       /* cache entries found stale or corrupt and rebuilt */
  uint64_t device_bytes;         /* device memory held by the context now */
  uint64_t device_bytes_peak;
} soak_context_stats;

static inline void soak_context_stats_init(soak_context_stats* s) {
  memset(s, 0, sizeof(*s));
  s->struct_size = (uint32_t)sizeof(*s);
}

SOAK_API soak_status soak_context_get_stats(soak_context* ctx, soak_context_stats* stats);

/* ---- neighbour-search benchmark ---------------------------------------- */

typedef struct soak_neighbor_bench_desc {
  uint32_t struct_size;
  uint32_t count;           /* particles, at most 1e8 */
  const float* positions;   /* count * 3 floats (x, y, z), caller's order */
  float support_radius;     /* h: neighbours are pairs closer than h */
  float mass;               /* particle mass used by the density-like pass */
  float domain_min[3];      /* particles outside are clamped into border cells */
  float domain_max[3];
  uint32_t repetitions;     /* timed repetitions (median reported), at most 1000; 0 means 5 */
  float* density_out;       /* optional, count floats: the pass's result, caller's order */
} soak_neighbor_bench_desc;

static inline void soak_neighbor_bench_desc_init(soak_neighbor_bench_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->mass = 1.0f;
}

typedef struct soak_neighbor_bench_result {
  uint32_t struct_size;
  uint32_t repetitions;
  uint32_t cells;           /* occupied cells */
  uint32_t key_bits;        /* bits of the Z-order cell key that are sorted */
  uint64_t neighbor_pairs;  /* ordered pairs (i, j) with |xi - xj| < h, i itself included */
  double rebuild_s;         /* keys + sort + reorder + cell table, median */
  double pass_s;            /* density-like pass over the cell table, median */
  double list_build_s;      /* compact neighbour lists (count + scan + fill), median */
  double list_pass_s;       /* the same pass over the lists, median */
  uint64_t device_bytes;    /* device memory of the run: positions, outputs, search, lists */
} soak_neighbor_bench_result;

static inline void soak_neighbor_bench_result_init(soak_neighbor_bench_result* r) {
  memset(r, 0, sizeof(*r));
  r->struct_size = (uint32_t)sizeof(*r);
}

/* Times the neighbour search of the context's device on the given particles
 * (the first run, which builds programs, is not timed). */
SOAK_API soak_status soak_bench_neighbors(soak_context* ctx, const soak_neighbor_bench_desc* desc,
                                          soak_neighbor_bench_result* result);

/* ---- scenes ------------------------------------------------------------ */

/* A scene is a description: it holds copies of what was added and owns no
 * device memory.  A solver is built from it.  Units are SI throughout. */
typedef struct soak_scene soak_scene;

typedef struct soak_scene_desc {
  uint32_t struct_size;
  float gravity[3];      /* m/s^2; _init(): (0, 0, -9.81) */
  /* Search domain.  A fluid particle whose position leaves it is removed and
   * its mass booked as "left the domain" (outflow).  min == max on every axis
   * (the _init() default): the bounding box of the scene's fluid, boundaries
   * and nozzle positions, and each cloth with its size on every side (room
   * to sag), grown by 4 support radii. */
  float domain_min[3];
  float domain_max[3];
  float time_step;       /* s: the fixed step, or with cfl > 0 the largest one; _init(): 1e-3 */
  float cfl;             /* > 0: dt (v_max + |g| dt) <= cfl * 2r each step; 0: fixed step */
  /* With cfl > 0, a step that goes beyond what one of its checks covers (the
   * no-leak reach of a coupled cloth, a tunnelling bound, a blow-up, a capped
   * density solve) is redone from its start with half the dt, down to this
   * floor; only then does it fail.  0 (_init()): time_step / 1024.  A fixed
   * step (cfl 0) is never redone: it fails, naming the dt that would hold. */
  float min_time_step;
  /* Added after the first layout (0.1).  The most fluid particles (the
   * capacity), boundary samples, porous particles and cloth nodes a solver
   * may hold, counted before anything is sampled: soak_solver_create refuses
   * a larger scene with SOAK_ERROR_SCENE, naming the element that crosses
   * it.  0: 10 000 000.  A scene whose estimated device memory exceeds the
   * device's is refused too (SOAK_ERROR_OUT_OF_DEVICE_MEMORY). */
  uint32_t max_particles;
} soak_scene_desc;

static inline void soak_scene_desc_init(soak_scene_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->gravity[2] = -9.81f;
  d->time_step = 1e-3f;
}

typedef uint32_t soak_fluid_flags;
enum {
  SOAK_FLUID_NO_DIVERGENCE_SOLVE = 1u << 0, /* skip the divergence-free solve (plain constant-density SPH) */
  SOAK_FLUID_NO_WARM_START = 1u << 1        /* start both solves from zero pressure */
};

/* The DFSPH fluid (Bender & Koschier 2017) with Akinci 2012 boundaries. */
typedef struct soak_fluid_desc {
  uint32_t struct_size;
  soak_fluid_flags flags;
  float particle_radius;       /* r, m: lattice spacing 2r, support radius h = 4r; _init(): 0.005 */
  float rest_density;          /* kg/m^3; _init(): 1000 */
  float density_tolerance;     /* average density error / rho0; _init(): 1e-4 (0.01 %) */
  float divergence_tolerance;  /* average dt Drho/Dt / rho0; _init(): 1e-3 (0.1 %) */
  uint32_t min_iterations;     /* of the density solve (the divergence solve needs 1); _init(): 2 */
  uint32_t max_iterations;     /* _init(): 100 */
  float xsph;                  /* XSPH smoothing (Schechter & Bridson 2012) per millisecond: each step blends
                                  min(1, xsph dt / 1 ms) of the neighbours' velocity in, so its effect per
                                  second does not depend on dt; _init(): 0.1 */
  float surface_tension;       /* Akinci 2013 cohesion gamma; 0: off */
  float adhesion;              /* Akinci 2013 fluid-boundary adhesion beta; 0: off */
  float boundary_viscosity;    /* Akinci 2012 boundary friction nu (m^2/s); 0: free slip */
  float boundary_spacing;      /* boundary sample spacing, m; 0: r */
  uint32_t capacity;           /* particles the device holds at most; 0: initial + all emitters can add */
  float max_speed;             /* m/s; a faster particle is a numerical failure; 0: 10 sqrt(2 |g| L) */
  uint32_t max_unconverged_steps; /* consecutive capped density solves that fail the run; _init(): 10 */
  float viscosity;             /* kinematic viscosity nu, m^2/s (Morris et al. 1997 Laplacian; water: 1e-6); 0: off */
  float divergence_rate;       /* > 0: the divergence solve stops at an average Drho/Dt / rho0 of this, 1/s (its
                                  tolerance per step this x dt), instead of divergence_tolerance per step, so
                                  results converge as dt -> 0; 0: off (_init()) */
  float projected_jacobi;      /* (0, 1]: the density solve as a projected Jacobi iteration relaxed by this
                                  (SPlisHSPlasH's TimeStepDFSPH: 0.5): a particle's pressure may also fall, to 0,
                                  so one pushed too hard by the warm start is taken back (a settled tank no longer
                                  buzzes against its walls; docs/architecture.md "DFSPH"); 0: DFSPH's, where each
                                  iteration only adds pressure (_init()) */
  float warm_start_scale;      /* [0, 1]: the density solve starts from this x last step's pressure, where
                                  compressed; _init(): 0.5 (SPlisHSPlasH's) */
} soak_fluid_desc;

static inline void soak_fluid_desc_init(soak_fluid_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->particle_radius = 0.005f;
  d->rest_density = 1000.0f;
  d->density_tolerance = 1e-4f;
  d->divergence_tolerance = 1e-3f;
  d->min_iterations = 2;
  d->max_iterations = 100;
  d->xsph = 0.1f;
  d->max_unconverged_steps = 10;
  d->warm_start_scale = 0.5f;
}

/* A box of fluid, sampled on a lattice of spacing 2r (mass rho0 (2r)^3 each);
 * particles closer than 2.2r to a boundary sample or inside an obstacle are
 * left out, so the fluid starts at rest density (the quiet start). */
typedef struct soak_fluid_block_desc {
  uint32_t struct_size;
  uint32_t reserved0;
  float min[3];
  float max[3];
  float velocity[3];     /* initial velocity, m/s */
  const char* label;     /* optional, copied: names the block in messages ("fluid.blocks[0]") */
} soak_fluid_block_desc;

static inline void soak_fluid_block_desc_init(soak_fluid_block_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
}

typedef uint32_t soak_shape;
enum {
  SOAK_SHAPE_BOX = 1,
  SOAK_SHAPE_SPHERE = 2,
  SOAK_SHAPE_PLANE = 3, /* the parallelogram origin + a u + b v, a, b in [0, 1] */
  SOAK_SHAPE_MESH = 4   /* triangles; vertices and indices are copied */
};

typedef uint32_t soak_boundary_flags;
enum {
  /* Box only: the fluid lives inside (a container).  Its walls are sampled
   * 1.2r outside [min, max], so a block as large as the box fills exactly its
   * volume (settled, the surface sits about r below the block's top: the
   * first layers settle nearer the walls, the surface packs), and a particle
   * that leaves the box has tunnelled through a wall (an error). */
  SOAK_BOUNDARY_CONTAINER = 1u << 0
};

/* A static boundary, sampled into Akinci boundary particles on its surface.
 * Box, sphere and closed meshes are solid obstacles otherwise: a fluid
 * particle found inside a box or sphere has tunnelled (an error). */
typedef struct soak_boundary_desc {
  uint32_t struct_size;
  soak_shape shape;
  soak_boundary_flags flags;
  uint32_t reserved0;
  float min[3], max[3];          /* box */
  float center[3];               /* sphere */
  float radius;                  /* sphere */
  float origin[3], u[3], v[3];   /* plane */
  uint32_t vertex_count;         /* mesh: vertex_count * 3 floats */
  uint32_t triangle_count;       /* mesh: triangle_count * 3 indices */
  const float* vertices;
  const uint32_t* indices;
  const char* label;             /* optional, copied */
} soak_boundary_desc;

static inline void soak_boundary_desc_init(soak_boundary_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
}

/* A round nozzle: from start_time to end_time it emits, every time the jet
 * has advanced 2r, a disc of particles (lattice spacing 2r, radius `radius`)
 * at `position`, moving at `speed` along `direction`. */
typedef struct soak_emitter_desc {
  uint32_t struct_size;
  uint32_t reserved0;
  float position[3];
  float direction[3];   /* normalised by the library */
  float radius;         /* m, at least r */
  float speed;          /* m/s, > 0 */
  float start_time;     /* s */
  float end_time;       /* s, > start_time */
  const char* label;    /* optional, copied */
} soak_emitter_desc;

static inline void soak_emitter_desc_init(soak_emitter_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
}

/* Each call checks its input and copies it; SOAK_ERROR_INVALID_ARGUMENT names
 * the field (and the label).  Blocks and emitters need the fluid set first. */
SOAK_API soak_status soak_scene_create(soak_context* ctx, const soak_scene_desc* desc, soak_scene** out);
SOAK_API void soak_scene_destroy(soak_scene* scene); /* NULL is a no-op */
SOAK_API soak_status soak_scene_set_fluid(soak_scene* scene, const soak_fluid_desc* desc);
SOAK_API soak_status soak_scene_add_fluid_block(soak_scene* scene, const soak_fluid_block_desc* desc);
SOAK_API soak_status soak_scene_add_boundary(soak_scene* scene, const soak_boundary_desc* desc);
SOAK_API soak_status soak_scene_add_emitter(soak_scene* scene, const soak_emitter_desc* desc);

/* ---- solver ------------------------------------------------------------ */

typedef struct soak_solver soak_solver;

/* Stages, for per-stage timings (soak_stage_name gives stable names). */
typedef uint32_t soak_stage;
enum {
  SOAK_STAGE_NEIGHBORS = 0,   /* sort, cell tables, neighbour lists */
  SOAK_STAGE_DENSITY = 1,     /* density and alpha */
  SOAK_STAGE_DIVERGENCE = 2,  /* divergence-free solve */
  SOAK_STAGE_FORCES = 3,      /* non-pressure forces: viscosity, surface tension, adhesion, gravity */
  SOAK_STAGE_PRESSURE = 4,    /* constant-density solve */
  SOAK_STAGE_INTEGRATE = 5,   /* health checks, advection */
  SOAK_STAGE_LIFECYCLE = 6,   /* emission and removal */
  SOAK_STAGE_CLOTH = 7,       /* cloth substeps and collisions */
  SOAK_STAGE_COUPLING = 8,    /* fluid-cloth forces through the porous particles, the no-leak check */
  SOAK_STAGE_POROUS = 9       /* liquid into and inside porous cloths: absorption, diffusion */
};
/* Room for later stages in soak_solver_stats, so adding one keeps the ABI. */
#define SOAK_STAGE_SLOTS 16
/* The stages this library times (stages 0 to count - 1), at most
 * SOAK_STAGE_SLOTS; a later library may have more than this header names. */
SOAK_API uint32_t soak_stage_count(void);
SOAK_API const char* soak_stage_name(soak_stage stage); /* "neighbors", ...; NULL if unknown */

/* Builds the stages the scene needs (a fluid-only scene builds no cloth or
 * porous programs), samples boundaries and fluid, and uploads them. */
SOAK_API soak_status soak_solver_create(soak_context* ctx, const soak_scene* scene, soak_solver** out);
SOAK_API void soak_solver_destroy(soak_solver* solver); /* NULL is a no-op */

typedef struct soak_step_info {
  uint32_t struct_size;
  uint32_t density_iterations;
  uint32_t divergence_iterations;
  uint32_t particles;          /* active after the step */
  uint64_t step;               /* 1-based */
  double time;                 /* simulated time after the step, s */
  double dt;
  double density_error;        /* average, / rho0, at the solve's exit */
  double divergence_error;
  double max_speed;            /* m/s */
  double cfl_number;           /* max speed * dt / 2r */
} soak_step_info;

static inline void soak_step_info_init(soak_step_info* s) {
  memset(s, 0, sizeof(*s));
  s->struct_size = (uint32_t)sizeof(*s);
}

/* One time step.  SOAK_NOT_CONVERGED (a warning) when a solve hit its
 * iteration cap; SOAK_ERROR_NUMERICAL, naming the step and the setting, when
 * the step failed (non-finite or runaway state, particles tunnelling through
 * a boundary, the density solve capped max_unconverged_steps times in a row):
 * the solver then refuses to step again.  The fluid's positions are then the
 * last good ones when a fluid check failed (its velocities are the failed
 * step's); a failed cloth step leaves the cloth, and a fluid coupled to it,
 * mid-step.  Save a checkpoint to roll back.  `info` may be NULL. */
SOAK_API soak_status soak_solver_step(soak_solver* solver, soak_step_info* info);

typedef struct soak_solver_stats {
  uint32_t struct_size;
  uint32_t reserved0;
  uint64_t steps;
  double time;                      /* simulated, s */
  uint64_t particles_initial, particles_active, particles_emitted, particles_removed;
  uint64_t capacity;
  uint64_t boundary_particles;
  double mass_initial, mass_active, mass_from_nozzles, mass_left_domain; /* kg, summed in double */
  double density_error_avg, density_error_max;  /* over the run's steps, at each solve's exit */
  double density_iterations_avg, divergence_iterations_avg;
  uint32_t density_iterations_max, divergence_iterations_max;
  uint64_t unconverged_steps;       /* steps whose density solve hit its cap */
  double max_speed;                 /* over the run */
  double stage_seconds[SOAK_STAGE_SLOTS]; /* by soak_stage; slots from soak_stage_count() on are 0 */
  uint64_t device_bytes;
  double cloth_max_speed;           /* m/s, any cloth node over the run */
  uint64_t no_leak_corrections;     /* fluid particles put back on their side of a coupled cloth, over the run */
  uint64_t retried_steps;           /* steps redone with a smaller dt (soak_scene_desc.min_time_step) */
  uint64_t step_redos;              /* redos over those steps (each halves the dt) */
  double dt_min;                    /* s: the smallest step taken */
  /* The liquid ledger (docs/porous.md): every owner holds whole quanta of
   * ledger_quantum kg, and fluid + in_cloth + left_domain = initial +
   * from_nozzles holds exactly; the library checks it after every step. */
  double ledger_quantum;            /* kg */
  uint64_t ledger_fluid, ledger_in_cloth, ledger_left_domain, ledger_from_nozzles, ledger_initial; /* quanta */
  double mass_in_cloth;             /* kg: the liquid the cloths hold */
  uint32_t ledger_exact;            /* 1: the books closed at the last step */
  uint32_t porous_nodes;            /* nodes of the cloths with a soak_porous_desc */
  double saturation_avg, saturation_max; /* over those nodes, now (0 without any) */
  uint64_t absorbed_particles;      /* fluid particles a porous cloth absorbed whole, over the run */
  double mass_absorbed;             /* kg: liquid moved from the fluid into the cloths, over the run */
  /* Reservoirs (soak_scene_add_cloth_reservoir): what they gave the cloths and
   * took from them; the ledger then reads fluid + in_cloth + left_domain +
   * reservoir_out = initial + from_nozzles + reservoir_in. */
  uint64_t ledger_reservoir_in, ledger_reservoir_out; /* quanta */
  double mass_from_reservoirs;      /* kg, net: in less out, over the run */
  uint32_t strong_coupling;         /* 1: the coupled cloth is in the fluid's pressure solve (soak_cloth_coupling) */
  uint32_t reserved1;
  uint64_t coupling_trial_steps;    /* strong coupling: trial cloth steps inside the pressure solves, over the run */
  /* Emission (soak_emission_desc): over the run, the fluid particles it made
   * and the liquid it released into the fluid (merged and made); the drops
   * hanging on the cloth now (part of mass_in_cloth and ledger_in_cloth). */
  uint64_t particles_from_cloth;
  double mass_released;             /* kg */
  double mass_in_drops;             /* kg */
} soak_solver_stats;

static inline void soak_solver_stats_init(soak_solver_stats* s) {
  memset(s, 0, sizeof(*s));
  s->struct_size = (uint32_t)sizeof(*s);
}

SOAK_API soak_status soak_solver_get_stats(const soak_solver* solver, soak_solver_stats* stats);

/* Fluid particles in ascending id order (ids are stable: initial particles
 * 0..n-1 in the order they were sampled, emitted ones after).  Any pointer may
 * be NULL; non-NULL ones hold `capacity` entries (x3 for vectors).
 * SOAK_TRUNCATED when capacity < *count. */
typedef struct soak_particles {
  uint32_t struct_size;
  uint32_t capacity;
  uint32_t count;        /* out */
  uint32_t reserved0;
  float* positions;
  float* velocities;
  float* densities;
  float* masses;
  uint32_t* ids;
  /* appended (a smaller struct_size leaves it out): each particle's radius,
   * r (m_i / m0)^(1/3) with m0 = rest_density (2r)^3 the rest mass: what a
   * renderer sizes a particle by (absorption shrinks particles, emission
   * makes them between min_mass_fraction and max_mass_fraction of m0) */
  float* radii;
} soak_particles;

static inline void soak_particles_init(soak_particles* p) {
  memset(p, 0, sizeof(*p));
  p->struct_size = (uint32_t)sizeof(*p);
}

SOAK_API soak_status soak_solver_get_particles(const soak_solver* solver, soak_particles* particles);
/* Boundary particles (static), positions only, in sampling order. */
SOAK_API soak_status soak_solver_get_boundary(const soak_solver* solver, float* positions, uint32_t capacity,
                                              uint32_t* count);

/* Checkpoints: an opaque blob of the whole solver state (internal order kept,
 * so a restored solver continues bitwise as the uninterrupted one on the same
 * device).  Loading checks the checkpoint format's version and that the blob
 * was made from the same scene (a fingerprint of it);
 * pass exactly the size soak_solver_checkpoint_size gave.  A failed load
 * leaves the solver as it was. */
SOAK_API soak_status soak_solver_checkpoint_size(const soak_solver* solver, size_t* size);
SOAK_API soak_status soak_solver_save_checkpoint(const soak_solver* solver, void* data, size_t size);
SOAK_API soak_status soak_solver_load_checkpoint(soak_solver* solver, const void* data, size_t size);

/* ---- cloth ------------------------------------------------------------- */

typedef uint32_t soak_cloth_integrator;
enum {
  SOAK_CLOTH_EXPLICIT = 0, /* semi-implicit Euler substeps: stable below 2/omega_max only (reported beyond) */
  SOAK_CLOTH_XPBD = 1,     /* XPBD, Jacobi iterations: stable at any substep, softer when under-iterated */
  SOAK_CLOTH_IMPLICIT = 2  /* backward Euler, one Newton step per substep solved by preconditioned conjugate
                              gradients (xpbd_iterations of them): stable at any substep, springs and dashpots
                              solved across the whole sheet (fabric weight in water) */
};

typedef uint32_t soak_cloth_coupling;
enum {
  SOAK_CLOTH_COUPLING_WEAK = 0,   /* explicit exchange: stable for a cloth of at least half a fluid layer per area */
  SOAK_CLOTH_COUPLING_STRONG = 1, /* the cloth in the fluid's pressure solve (docs/architecture.md, coupling):
                                     stable for light fabric, at the cost of a trial cloth step per iteration */
  SOAK_CLOTH_COUPLING_AUTO = 2    /* strong below half a fluid layer per area (rest density x r), weak above */
};

typedef uint32_t soak_cloth_pins;
enum {
  SOAK_CLOTH_PIN_NONE = 0,
  SOAK_CLOTH_PIN_CORNERS = 1,     /* grids: the 4 corners */
  SOAK_CLOTH_PIN_TOP_CORNERS = 2, /* grids: both ends of the last row (v = 1) */
  SOAK_CLOTH_PIN_TOP_EDGE = 3,    /* grids: the last row */
  SOAK_CLOTH_PIN_ALL_EDGES = 4    /* grids: every border node */
};

/* A mass-spring cloth: a generated grid (mesh_vertices NULL) of grid_nu x
 * grid_nv nodes spanning origin + a u + b v, or a triangle mesh (copied).
 * Pins combine: a preset, a list of node indices, and every node inside
 * [pin_box_min, pin_box_max] when that box is non-empty.  Collisions: with
 * every boundary of the scene: boxes (containers from the inside), spheres,
 * planes and meshes. */
typedef struct soak_cloth_desc {
  uint32_t struct_size;
  soak_cloth_integrator integrator;
  float origin[3], u[3], v[3];        /* grid */
  uint32_t grid_nu, grid_nv;          /* grid nodes per side, >= 2 */
  uint32_t vertex_count, triangle_count;
  const float* mesh_vertices;         /* vertex_count * 3, or NULL for the grid */
  const uint32_t* mesh_indices;       /* triangle_count * 3 */
  float areal_density;                /* kg/m^2; _init(): 0.2 */
  float k_stretch, k_shear, k_bend;   /* N/m; _init(): 1000, 100, 10 */
  float spring_damping;               /* N s/m: a dashpot along each spring, both integrators (a node m on a
                                         spring k is critically damped at 2 sqrt(k m)) */
  float air_damping;                  /* 1/s */
  uint32_t substeps;                  /* per fluid step; _init(): 10 */
  uint32_t xpbd_iterations;           /* per substep: XPBD's Jacobi or IMPLICIT's CG iterations; _init(): 20 */
  float thickness;                    /* m kept from shapes; _init(): 0.005 */
  float friction;                     /* Coulomb coefficient; _init(): 0.3 */
  float self_distance;                /* m: nodes that were > 2x apart at rest keep this apart (self-collision); 0: off */
  soak_cloth_pins pin_preset;
  uint32_t pin_count;
  const uint32_t* pin_indices;        /* pin_count node indices (copied) */
  float pin_box_min[3], pin_box_max[3];
  const char* label;                  /* optional, copied */
  soak_cloth_coupling coupling;       /* with a fluid: how the forces are exchanged; _init(): AUTO */
  uint32_t reserved0;
} soak_cloth_desc;

static inline void soak_cloth_desc_init(soak_cloth_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->areal_density = 0.2f;
  d->k_stretch = 1000.0f;
  d->k_shear = 100.0f;
  d->k_bend = 10.0f;
  d->substeps = 10;
  d->xpbd_iterations = 20;
  d->thickness = 0.005f;
  d->friction = 0.3f;
  d->coupling = SOAK_CLOTH_COUPLING_AUTO;
}

SOAK_API soak_status soak_scene_add_cloth(soak_scene* scene, const soak_cloth_desc* desc);

/* Moving pins (docs/scene-format.md "pin_motion"): over [start, end) s, every
 * pinned node of cloth `cloth` moves at `velocity`, m/s (a kinematic pin: it
 * drags the cloth, and the fluid sees it moving).  Windows add where they
 * overlap; outside them the pins stay.  A step that straddles a window's edge
 * moves the pins by the part of it inside, so the pins' displacement is
 * velocity x (end - start) whatever the steps.  The cloth needs pinned nodes
 * (SOAK_ERROR_SCENE at solver creation otherwise). */
typedef struct soak_pin_motion_desc {
  uint32_t struct_size;
  float start, end;   /* s, finite, start >= 0, end > start */
  float velocity[3];  /* m/s, finite */
} soak_pin_motion_desc;

static inline void soak_pin_motion_desc_init(soak_pin_motion_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
}

SOAK_API soak_status soak_scene_add_cloth_pin_motion(soak_scene* scene, uint32_t cloth,
                                                     const soak_pin_motion_desc* desc);

/* Liquid inside a cloth (docs/porous.md): how much it holds, how liquid
 * spreads in it and how it soaks in from the fluid.  Attached to cloth
 * `cloth` (in the order added); a cloth without one is dry and builds no
 * porous stage.  Capacity (kg at saturation 1) = rest density (the fluid's,
 * else 1000) x pore_fraction x thickness x each node's rest area.  Liquid
 * moves between nodes by diffusion with diffusivity k_d and drifts down the
 * cloth at drift_speed, in whole quanta of the liquid ledger (a closed
 * vertical strip settles to s ~ exp(-z U / k_d): the height liquid wicks up
 * is about k_d / U).  A cloth coupled to fluid absorbs it (seed paper eq. 7):
 * a fluid particle next to the cloth gives the fraction absorption_rate per
 * second of its mass while the cloth there is below its target saturation
 * s_max + (s_max - 1) cos(theta), theta between the particle and the pore-flow
 * direction (eqs. 5-6: away from the fluid, with gravity), and is absorbed
 * whole below min_mass_fraction of a full particle. */
typedef uint32_t soak_absorb_side;
enum {
  SOAK_ABSORB_SIDE_LITERAL = 0, /* the paper's: theta against the flow; the side the fluid comes from fills to 1 */
  SOAK_ABSORB_SIDE_INFLOW = 1   /* theta against the reversed flow: the inflow side fills to 2 s_max - 1 */
};

/* How a node's capacity is computed (docs/porous.md). */
typedef uint32_t soak_porous_capacity;
enum {
  SOAK_POROUS_CAPACITY_PHYSICAL = 0, /* rest density x pore_fraction x thickness x rest area: real fabric numbers */
  SOAK_POROUS_CAPACITY_PAPER = 1     /* the paper's eq. 1: rest density x pore_fraction (its 1 - Phi) x the porous
                                        particles' Akinci volumes (an effective thickness ~0.71 h; needs a fluid) */
};

typedef struct soak_porous_desc {
  uint32_t struct_size;
  uint32_t reserved0;
  float thickness;            /* m, > 0: the fabric's (cotton shirt 0.3-1 mm) */
  float pore_fraction;        /* (0, 1]: its pore volume fraction */
  float diffusivity;          /* k_d, m^2/s, >= 0 (woven cotton ~1.8e-5; the paper's 0.1 is ~5000x faster) */
  float drift_speed;          /* U, m/s, >= 0: gravity's drift of liquid down a saturated vertical cloth */
  float initial_saturation;   /* >= 0: every node's liquid at the start, as a fraction of its capacity */
  float reserved1;
  float absorption_rate;      /* k_a, 1/s, >= 0 (0: no absorption); the paper's 0.01 per step is 10 at dt = 1 ms */
  float s_max;                /* [1, 2]: the target side-on (paper 1.18); 1: the cloth only fills, never beyond */
  float pressure_coefficient; /* k_p, m^2/s^2, >= 0: the virtual pressure's weight against gravity (paper 16.8) */
  float min_mass_fraction;    /* (0, 1): a particle left below this fraction of a full one is absorbed whole */
  soak_absorb_side absorb_side;
  soak_porous_capacity capacity_mode;
} soak_porous_desc;

static inline void soak_porous_desc_init(soak_porous_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->thickness = 0.5e-3f;
  d->pore_fraction = 0.6f;
  d->diffusivity = 1.8e-5f;
  d->drift_speed = 1.8e-4f; /* with k_d 1.8e-5: liquid wicks up about 0.1 m */
  d->absorption_rate = 10.0f;
  d->s_max = 1.18f;
  d->pressure_coefficient = 16.8f;
  d->min_mass_fraction = 0.25f;
  d->absorb_side = SOAK_ABSORB_SIDE_LITERAL;
  d->capacity_mode = SOAK_POROUS_CAPACITY_PHYSICAL;
}

SOAK_API soak_status soak_scene_set_cloth_porous(soak_scene* scene, uint32_t cloth, const soak_porous_desc* desc);

/* A reservoir holds the nodes of a porous cloth whose rest positions lie in
 * [box_min, box_max] (inclusive) at `saturation`, after every step: the end of
 * a strip dipped in a bath that never runs dry (a Dirichlet condition on the
 * liquid).  What it gives or takes is booked in the ledger (ledger_reservoir_in
 * and _out).  A node in two boxes is held by the first.  At solver creation the
 * box must hold a node and saturation must not exceed the cloth's s_max
 * (SOAK_ERROR_SCENE otherwise); the cloth needs a soak_porous_desc. */
typedef struct soak_reservoir_desc {
  uint32_t struct_size;
  uint32_t reserved0;
  float box_min[3], box_max[3]; /* m */
  float saturation;             /* [0, 2]: held content as a fraction of each node's capacity */
  float reserved1;
} soak_reservoir_desc;

static inline void soak_reservoir_desc_init(soak_reservoir_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->saturation = 1.0f;
}

SOAK_API soak_status soak_scene_add_cloth_reservoir(soak_scene* scene, uint32_t cloth, const soak_reservoir_desc* desc);

/* Emission (docs/porous.md "Emission"; the seed paper's eqs. 9-10): a porous
 * coupled cloth gives the liquid it holds beyond saturation 1 back to the
 * fluid, along the pore-flow direction within a cone of cone_angle.  It is
 * merged first into the fluid particles in the cone (up to max_mass_fraction
 * of a full particle each); what is left hangs on the cloth as a drop, is
 * forwarded along the cloth where a part of it lies in the cone (a slope), and
 * falls as a new particle of min_mass_fraction (the porous desc's) to
 * max_mass_fraction once it is heavy enough, unless a wall lies in the cone.
 * A new particle is "fresh" for fresh_steps steps: not absorbed, and no
 * faster than its birth speed plus what gravity adds; it is not absorbed
 * either until it has left the cloth's reach (h).  The cloth needs a
 * soak_porous_desc and must be the cloth coupled to the fluid (cloth 0 of a
 * scene with fluid): SOAK_ERROR_SCENE at solver creation otherwise.  Off
 * unless this is called; with s_max = 1 nothing ever exceeds saturation 1, so
 * nothing is emitted (a bucket). */
typedef struct soak_emission_desc {
  uint32_t struct_size;
  uint32_t fresh_steps;       /* [1, 4096] (10): the speed-limit window of a new particle, in steps; it is not
                                 absorbed for as long, and after that until it has left the cloth's reach (at most
                                 16 x fresh_steps more steps) */
  float cone_angle;           /* degrees, (0, 90) (the paper's 80) */
  float max_mass_fraction;    /* [min_mass_fraction, 1] (1): merges fill a fluid particle to it; a new one is at most it */
} soak_emission_desc;

static inline void soak_emission_desc_init(soak_emission_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->fresh_steps = 10;
  d->cone_angle = 80.0f;
  d->max_mass_fraction = 1.0f;
}

SOAK_API soak_status soak_scene_set_cloth_emission(soak_scene* scene, uint32_t cloth, const soak_emission_desc* desc);

/* Darcy's rate (docs/porous.md "Darcy's rate"): instead of eq. 7's absorption rate,
 * a porous coupled cloth passes fluid through at Darcy's flux
 * u = (permeability / viscosity) (dP / thickness - f rho0 g . n), dP the
 * load the fluid puts on the cloth per area (its force on the cloth's porous
 * particles, across the cloth's normal n), f the fluid's share (against
 * rigid walls) of the side gravity draws from, and thickness the
 * soak_porous_desc's.  The fluid on the loaded side gives rho0 |u| A dt through
 * each area A of cloth; with emission the cloth gives it out on the other
 * side.  The soak_porous_desc's absorption_rate, s_max and absorb_side then
 * play no part in the rate.  The cloth needs a soak_porous_desc and must be the cloth
 * coupled to the fluid (SOAK_ERROR_SCENE at solver creation otherwise). */
typedef struct soak_darcy_desc {
  uint32_t struct_size;
  uint32_t reserved0;
  float permeability; /* K, m^2, > 0 (woven fabric through-plane ~1e-12 to 1e-10) */
  float viscosity;    /* mu, Pa s, > 0 (water 1e-3) */
} soak_darcy_desc;

static inline void soak_darcy_desc_init(soak_darcy_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->permeability = 1.0e-11f;
  d->viscosity = 1.0e-3f;
}

SOAK_API soak_status soak_scene_set_cloth_darcy(soak_scene* scene, uint32_t cloth, const soak_darcy_desc* desc);

/* Wet contact (docs/porous.md "Wet contact"): a porous cloth's contact with
 * the scene's static shapes depends on its nodes' saturation s (0..1).  Its
 * Coulomb friction goes from soak_cloth_desc.friction (dry) to friction_wet
 * at s = 1 along Chen et al. 2012's logistic about saturation_half; a wet
 * node within adhesion_reach beyond the thickness of a box, sphere,
 * container, plane or mesh (the nearest triangle, once) is pulled toward it
 * by adhesion_pressure x s x its rest area (capillary adhesion), and with the cloth's
 * self_distance set, a wet node within adhesion_reach beyond self_distance of
 * another layer of the same cloth toward it by adhesion_pressure x the smaller
 * saturation x its area (two wet layers stick).
 * Off unless this is called; the cloth needs a soak_porous_desc
 * (SOAK_ERROR_SCENE at solver creation otherwise). */
typedef struct soak_wet_contact_desc {
  uint32_t struct_size;
  float friction_wet;       /* Coulomb coefficient at s = 1, >= 0; < 0 (-1): the dry one */
  float saturation_half;    /* (0, 1) (0.5): where friction is halfway */
  float adhesion_pressure;  /* Pa at s = 1, >= 0 (0: none); a film's capillary pressure 2 gamma / gap is ~100-300 Pa */
  float adhesion_reach;     /* m beyond the thickness, >= 0 (0: the thickness) */
} soak_wet_contact_desc;

static inline void soak_wet_contact_desc_init(soak_wet_contact_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
  d->friction_wet = -1.0f;
  d->saturation_half = 0.5f;
}

SOAK_API soak_status soak_scene_set_cloth_wet_contact(soak_scene* scene, uint32_t cloth,
                                                      const soak_wet_contact_desc* desc);

/* Contact between the scene's separate cloths (docs/scene-format.md
 * "cloth_contact"): after every step, nodes of different cloths closer than
 * `distance` are pushed apart (mass-weighted) and lose their approaching
 * velocity, with Coulomb friction sqrt(mu_a mu_b) of the cloths' dry
 * coefficients; wet cloths with adhesion (soak_scene_set_cloth_wet_contact)
 * pull each other within the smaller adhesion_reach beyond it, by the
 * smaller adhesion_pressure x the smaller saturation, as the layers of one
 * cloth do.  Off unless this is called: separate cloths pass through each
 * other.  It needs two cloths or more and no fluid (a scene with fluid
 * couples one cloth): SOAK_ERROR_SCENE at soak_solver_create otherwise.
 * The distance must cover each cloth's largest triangle's circumradius
 * (0.71 of a grid's spacing; a node would slip between the nodes of the
 * other cloth), else SOAK_ERROR_INVALID_ARGUMENT at soak_solver_create
 * naming cloth_contact; one of more than ~18 node spacings is
 * SOAK_ERROR_SCENE there.  A step whose two fastest cloths' speeds x dt
 * exceed the distance, with the two near each other, is redone with a
 * smaller dt (time.cfl > 0), or fails saying which dt would have held. */
typedef struct soak_cloth_contact_desc {
  uint32_t struct_size;
  float distance; /* m, > 0 and finite (the init's 0 is refused: choose one) */
} soak_cloth_contact_desc;

static inline void soak_cloth_contact_desc_init(soak_cloth_contact_desc* d) {
  memset(d, 0, sizeof(*d));
  d->struct_size = (uint32_t)sizeof(*d);
}

SOAK_API soak_status soak_scene_set_cloth_contact(soak_scene* scene, const soak_cloth_contact_desc* desc);

/* Cloth `index` (in the order added): its triangles (written once) and its
 * nodes now.  Any pointer may be NULL; SOAK_TRUNCATED when capacity is short. */
typedef struct soak_cloth_state {
  uint32_t struct_size;
  uint32_t capacity;            /* nodes the arrays hold */
  uint32_t node_count;          /* out */
  uint32_t triangle_capacity;   /* triangles the index array holds */
  uint32_t triangle_count;      /* out */
  uint32_t reserved0;
  float* positions;             /* capacity * 3 */
  float* velocities;            /* capacity * 3 */
  float* masses;                /* capacity: solid + held liquid + the drops hanging on it (emission), kg */
  uint32_t* triangles;          /* triangle_capacity * 3 */
  float* liquid_masses;         /* capacity: the liquid each node holds, kg, drops not included (0 for a dry cloth) */
  float* saturations;           /* capacity: liquid / capacity (soak_porous_desc; 0 for a dry cloth) */
  /* out: the force the pins exert on the cloth, N (minus everything else on
   * the pinned nodes; settled, the weight it carries); XPBD: from the last
   * step's multipliers, NaN before the first step and after a checkpoint
   * load.  Added after the first layout (0.1): written only when
   * struct_size covers it. */
  double pin_force[3];
} soak_cloth_state;

static inline void soak_cloth_state_init(soak_cloth_state* s) {
  memset(s, 0, sizeof(*s));
  s->struct_size = (uint32_t)sizeof(*s);
}

SOAK_API soak_status soak_solver_cloth_count(const soak_solver* solver, uint32_t* count);
SOAK_API soak_status soak_solver_get_cloth(const soak_solver* solver, uint32_t index, soak_cloth_state* state);

#ifdef __cplusplus
}
#endif

#endif /* SOAK_SOAK_H */
