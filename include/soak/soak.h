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
 *  - a context is used by one thread at a time.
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
  SOAK_TRUNCATED = 2, /* an output array was too small; the count says how many exist */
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
  SOAK_ERROR_CONTEXT_FAILED = -12 /* the context failed to initialise; see last error */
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
SOAK_API void soak_context_destroy(soak_context* ctx); /* NULL is a no-op */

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

#ifdef __cplusplus
}
#endif

#endif /* SOAK_SOAK_H */
