// C entry points: context, devices, status names, version.
#include "api/guard.hpp"
#include "core/device.hpp"

#include <cstdio>

using namespace soak;
using namespace soak::api;

namespace {

// Allocation-free, so it is safe inside catch handlers.
void write_error(char* buf, size_t size, const char* a, const char* b = "") {
  if (!buf || size == 0) return;
  std::snprintf(buf, size, "%s%s", a, b);
}

std::string version_text(uint32_t v) {
  return std::to_string(v / 10000) + "." + std::to_string(v / 100 % 100) + "." + std::to_string(v % 100);
}

}  // namespace

extern "C" {

const char* soak_status_name(soak_status s) {
  switch (s) {
    case SOAK_OK: return "SOAK_OK";
    case SOAK_NOT_CONVERGED: return "SOAK_NOT_CONVERGED";
    case SOAK_TRUNCATED: return "SOAK_TRUNCATED";
    case SOAK_ERROR_INVALID_ARGUMENT: return "SOAK_ERROR_INVALID_ARGUMENT";
    case SOAK_ERROR_NO_DEVICE: return "SOAK_ERROR_NO_DEVICE";
    case SOAK_ERROR_KERNEL_BUILD: return "SOAK_ERROR_KERNEL_BUILD";
    case SOAK_ERROR_OPENCL: return "SOAK_ERROR_OPENCL";
    case SOAK_ERROR_OUT_OF_HOST_MEMORY: return "SOAK_ERROR_OUT_OF_HOST_MEMORY";
    case SOAK_ERROR_OUT_OF_DEVICE_MEMORY: return "SOAK_ERROR_OUT_OF_DEVICE_MEMORY";
    case SOAK_ERROR_IO: return "SOAK_ERROR_IO";
    case SOAK_ERROR_SCENE: return "SOAK_ERROR_SCENE";
    case SOAK_ERROR_NUMERICAL: return "SOAK_ERROR_NUMERICAL";
    case SOAK_ERROR_VERSION_MISMATCH: return "SOAK_ERROR_VERSION_MISMATCH";
    case SOAK_ERROR_INTERNAL: return "SOAK_ERROR_INTERNAL";
    case SOAK_ERROR_CONTEXT_FAILED: return "SOAK_ERROR_CONTEXT_FAILED";
    case SOAK_ERROR_BUSY: return "SOAK_ERROR_BUSY";
    default: return "SOAK_UNKNOWN_STATUS";
  }
}

uint32_t soak_version_number(void) { return SOAK_VERSION_NUMBER; }

const char* soak_version_string(void) {
#define SOAK_STR2(x) #x
#define SOAK_STR(x) SOAK_STR2(x)
  return SOAK_STR(SOAK_VERSION_MAJOR) "." SOAK_STR(SOAK_VERSION_MINOR) "." SOAK_STR(SOAK_VERSION_PATCH);
}

soak_status soak_devices_list(soak_device_info* infos, uint32_t capacity, uint32_t* count, char* error,
                              size_t error_size) {
  write_error(error, error_size, "");
  if (!count) {
    write_error(error, error_size, "soak_devices_list: count is NULL");
    return SOAK_ERROR_INVALID_ARGUMENT;
  }
  if (capacity > 0 && !infos) {
    write_error(error, error_size, "soak_devices_list: infos is NULL with capacity > 0");
    return SOAK_ERROR_INVALID_ARGUMENT;
  }
  try {
    std::vector<DeviceEntry> devs = enumerate_devices();
    *count = static_cast<uint32_t>(devs.size());
    for (uint32_t i = 0; i < capacity && i < devs.size(); ++i)
      copy_out(&infos[i], devs[i].info, "infos[i]");
    return capacity < devs.size() ? SOAK_TRUNCATED : SOAK_OK;
  } catch (const Error& e) {
    write_error(error, error_size, "soak_devices_list: ", e.what());
    return e.status();
  } catch (const cl::Error& e) {
    write_error(error, error_size, "soak_devices_list: OpenCL error ", cl_error_name(e.err()));
    return status_from_cl(e.err());
  } catch (const std::bad_alloc&) {
    return SOAK_ERROR_OUT_OF_HOST_MEMORY;
  } catch (...) {
    write_error(error, error_size, "soak_devices_list: internal error");
    return SOAK_ERROR_INTERNAL;
  }
}

soak_status soak_context_create(const soak_context_desc* desc, soak_context** out) {
  if (!out) return SOAK_ERROR_INVALID_ARGUMENT;
  *out = nullptr;
  soak_context* ctx = new (std::nothrow) soak_context;
  if (!ctx) return SOAK_ERROR_OUT_OF_HOST_MEMORY;
  *out = ctx;
  const char* fn = "soak_context_create";
  auto init_fail = [&](soak_status st, const char* msg) noexcept {
    try {
      ctx->init_error = msg;
    } catch (...) {
    }
    return ctx->record(fn, st, msg);
  };
  try {
    if (!desc) return init_fail(SOAK_ERROR_INVALID_ARGUMENT, "desc is NULL");
    // Nothing in desc is trusted (the log callback included) until its version
    // (at offset 4 in every layout) and size say it has this library's layout.
    const uint32_t hv = desc->header_version, lv = SOAK_VERSION_NUMBER;
    // Same major; 0.x: same minor (pre-1.0 minors may change the ABI); from
    // 1.0: a header no newer than the library.
    const bool compatible = hv / 10000 == lv / 10000 &&
                            (lv / 10000 == 0 ? hv / 100 % 100 == lv / 100 % 100 : hv / 100 % 100 <= lv / 100 % 100);
    if (!compatible)
      return init_fail(SOAK_ERROR_VERSION_MISMATCH,
                       ("the caller's soak.h is version " + version_text(hv) + " but the library is " +
                        soak_version_string() + "; rebuild against the installed header")
                           .c_str());
    // ...then the size of this version's layout.
    if (desc->struct_size != sizeof(soak_context_desc))  // the first published layout
      return init_fail(SOAK_ERROR_INVALID_ARGUMENT,
                       ("desc->struct_size is " + std::to_string(desc->struct_size) + ", expected " +
                        std::to_string(sizeof(soak_context_desc)) + " (use soak_context_desc_init())")
                           .c_str());
    soak_context_desc d = copy_in(desc, soak_context_desc_init, "desc");
    ctx->log_callback = d.log_callback;
    ctx->log_user = d.log_user;
    ctx->log_level = d.log_level;
    ContextOptions o;
    o.device = d.device ? d.device : "";
    o.log_callback = d.log_callback;
    o.log_user = d.log_user;
    o.log_level = d.log_level;
    o.binary_cache = !(d.flags & SOAK_CONTEXT_NO_BINARY_CACHE);
    o.cache_dir_given = d.cache_dir != nullptr;
    o.cache_dir = d.cache_dir ? d.cache_dir : "";
    ctx->impl = std::make_unique<Context>(o);
    return SOAK_OK;
  } catch (const Error& e) {
    return init_fail(e.status(), e.what());
  } catch (const cl::Error& e) {
    try {
      return init_fail(status_from_cl(e.err()), (std::string(e.what()) + " failed: " + cl_error_name(e.err())).c_str());
    } catch (...) {
      return init_fail(status_from_cl(e.err()), cl_error_name(e.err()));
    }
  } catch (const std::bad_alloc&) {
    return init_fail(SOAK_ERROR_OUT_OF_HOST_MEMORY, "out of host memory");
  } catch (const std::exception& e) {
    return init_fail(SOAK_ERROR_INTERNAL, e.what());
  } catch (...) {
    return init_fail(SOAK_ERROR_INTERNAL, "unknown exception");
  }
}

soak_status soak_context_destroy(soak_context* ctx) {
  if (!ctx) return SOAK_OK;
  if (ctx->live_scenes || ctx->live_solvers)
    return ctx->record("soak_context_destroy", SOAK_ERROR_BUSY,
                       std::to_string(ctx->live_scenes) + " scenes and " + std::to_string(ctx->live_solvers) +
                           " solvers of this context still live: destroy them first (the context stays valid)");
  try {
    ctx->impl.reset();
  } catch (...) {  // a destructor that throws must not cross the ABI
  }
  delete ctx;
  return SOAK_OK;
}

const char* soak_context_last_error(const soak_context* ctx) {
  if (!ctx) return "soak_context_last_error: ctx is NULL";
  return ctx->error_text();
}

soak_status soak_context_last_status(const soak_context* ctx) {
  return ctx ? ctx->last_status : SOAK_ERROR_INVALID_ARGUMENT;
}

soak_status soak_context_device(soak_context* ctx, soak_device_info* info) {
  return guard(ctx, "soak_context_device", [&] {
    copy_out(info, ctx->impl->info(), "info");
    return SOAK_OK;
  });
}

soak_status soak_context_get_stats(soak_context* ctx, soak_context_stats* stats) {
  return guard(ctx, "soak_context_get_stats", [&] {
    soak_context_stats s;
    soak_context_stats_init(&s);
    s.programs_built = ctx->impl->programs_built();
    s.programs_from_cache = ctx->impl->programs_from_cache();
    s.cache_rejected = ctx->impl->cache_rejected();
    s.device_bytes = ctx->impl->device_bytes();
    s.device_bytes_peak = ctx->impl->device_bytes_peak();
    copy_out(stats, s, "stats");
    return SOAK_OK;
  });
}

}  // extern "C"
