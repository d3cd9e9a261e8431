// The C ABI boundary: the soak_context handle, struct_size handling, and the
// guard that turns every exception into a status + message.
#pragma once

#include "core/cl.hpp"
#include "core/context.hpp"
#include "core/error.hpp"

#include <soak/soak.h>

#include <cstddef>
#include <cstring>
#include <memory>
#include <new>
#include <string>

struct soak_context {
  std::unique_ptr<soak::Context> impl;  // null when initialisation failed
  std::string last_error;
  soak_status last_status = SOAK_OK;
  bool message_lost = false;  // host memory ran out while recording the message
  std::string init_error;     // why impl is null
  soak_log_fn log_callback = nullptr;
  void* log_user = nullptr;
  soak_log_level log_level = SOAK_LOG_WARNING;
  uint64_t live_scenes = 0, live_solvers = 0;  // soak_context_destroy refuses while any lives

  const char* error_text() const {
    return message_lost ? "out of host memory while recording the error message" : last_error.c_str();
  }

  // Never throws: it runs inside catch handlers of extern "C" functions.
  // `level`: what the log callback hears (an error status is always SOAK_LOG_ERROR; 0: a warning
  // status is SOAK_LOG_WARNING, or the level given: a count query's SOAK_TRUNCATED is debug).
  soak_status record(const char* fn, soak_status status, const char* message, soak_log_level level = 0) noexcept {
    last_status = status;
    try {
      last_error.assign(fn).append(": ").append(message);
      message_lost = false;
    } catch (...) {
      message_lost = true;
    }
    if (log_callback && status != SOAK_OK) {
      soak_log_level lvl = status < 0 ? soak_log_level(SOAK_LOG_ERROR) : level ? level : soak_log_level(SOAK_LOG_WARNING);
      if (lvl <= log_level) log_callback(log_user, lvl, error_text());
    }
    return status;
  }
  soak_status record(const char* fn, soak_status status, const std::string& message,
                     soak_log_level level = 0) noexcept {
    return record(fn, status, message.c_str(), level);
  }
  // SOAK_TRUNCATED: a short array is a warning; asking for the count alone (capacity 0, as
  // Vulkan's vkEnumerate* with no array) is the documented idiom, logged at debug.
  soak_status truncated(const char* fn, const std::string& message, bool count_query) noexcept {
    return record(fn, SOAK_TRUNCATED, message, count_query ? SOAK_LOG_DEBUG : SOAK_LOG_WARNING);
  }
};

namespace soak::api {

// The first published layout of each ABI struct ends with this field: a
// caller compiled against it passes at least this struct_size (frozen: never
// change a line here; add a struct's fields at its end).
template <class T>
struct Layout;
#define SOAK_FIRST_LAYOUT(T, last)                                            \
  template <>                                                                 \
  struct Layout<T> {                                                          \
    static constexpr size_t first = offsetof(T, last) + sizeof(T::last);      \
  }
SOAK_FIRST_LAYOUT(soak_device_info, driver_version);
SOAK_FIRST_LAYOUT(soak_context_desc, cache_dir);
SOAK_FIRST_LAYOUT(soak_context_stats, device_bytes_peak);
SOAK_FIRST_LAYOUT(soak_neighbor_bench_desc, density_out);
SOAK_FIRST_LAYOUT(soak_neighbor_bench_result, device_bytes);
SOAK_FIRST_LAYOUT(soak_scene_desc, cfl);  // max_particles came later
SOAK_FIRST_LAYOUT(soak_fluid_desc, max_unconverged_steps);
SOAK_FIRST_LAYOUT(soak_fluid_block_desc, label);
SOAK_FIRST_LAYOUT(soak_boundary_desc, label);
SOAK_FIRST_LAYOUT(soak_emitter_desc, label);
SOAK_FIRST_LAYOUT(soak_cloth_desc, label);
SOAK_FIRST_LAYOUT(soak_step_info, particles);
SOAK_FIRST_LAYOUT(soak_solver_stats, reserved0);
SOAK_FIRST_LAYOUT(soak_particles, ids);
SOAK_FIRST_LAYOUT(soak_cloth_state, triangles);
SOAK_FIRST_LAYOUT(soak_porous_desc, reserved1);
SOAK_FIRST_LAYOUT(soak_reservoir_desc, reserved1);
SOAK_FIRST_LAYOUT(soak_emission_desc, max_mass_fraction);
SOAK_FIRST_LAYOUT(soak_wet_contact_desc, adhesion_reach);
SOAK_FIRST_LAYOUT(soak_darcy_desc, viscosity);
SOAK_FIRST_LAYOUT(soak_pin_motion_desc, velocity);
SOAK_FIRST_LAYOUT(soak_cloth_contact_desc, distance);
#undef SOAK_FIRST_LAYOUT

// Copies a caller's input struct: struct_size from the first published layout
// up to this library's; fields past the caller's struct_size take the values
// `init` (the struct's _init()) gives them.
template <class T>
T copy_in(const T* src, void (*init)(T*), const char* what) {
  if (!src) fail(SOAK_ERROR_INVALID_ARGUMENT, std::string(what) + " is NULL");
  const uint32_t n = src->struct_size;
  if (n < Layout<T>::first || n > sizeof(T))
    fail(SOAK_ERROR_INVALID_ARGUMENT, std::string(what) + "->struct_size is " + std::to_string(n) + ", expected " +
                                          std::to_string(Layout<T>::first) + " to " + std::to_string(sizeof(T)) +
                                          " (use its _init() function)");
  T out;
  init(&out);
  std::memcpy(&out, src, n);
  return out;
}

// Writes an output struct up to the caller's struct_size (kept as theirs),
// which must cover the first published layout.
template <class T>
void copy_out(T* dst, const T& value, const char* what) {
  if (!dst) fail(SOAK_ERROR_INVALID_ARGUMENT, std::string(what) + " is NULL");
  const uint32_t n = dst->struct_size;
  if (n < Layout<T>::first)
    fail(SOAK_ERROR_INVALID_ARGUMENT, std::string(what) + "->struct_size is " + std::to_string(n) +
                                          ", too small (at least " + std::to_string(Layout<T>::first) +
                                          "; use its _init() function)");
  size_t bytes = n < sizeof(T) ? n : sizeof(T);
  std::memcpy(dst, &value, bytes);
  dst->struct_size = n;
}

// Runs f() for entry point `fn`; every exception becomes a status and message.
template <class F>
soak_status guard(soak_context* ctx, const char* fn, F&& f) noexcept {
  if (!ctx) return SOAK_ERROR_INVALID_ARGUMENT;
  ctx->last_status = SOAK_OK;
  ctx->last_error.clear();
  ctx->message_lost = false;
  try {
    if (!ctx->impl)
      return ctx->record(fn, SOAK_ERROR_CONTEXT_FAILED, "the context failed to initialise: " + ctx->init_error);
    try {
      return f();
    } catch (const Error& e) {
      return ctx->record(fn, e.status(), e.what());
    } catch (const cl::Error& e) {
      return ctx->record(fn, status_from_cl(e.err()), std::string(e.what()) + " failed: " + cl_error_name(e.err()));
    }
  } catch (const std::bad_alloc&) {
    return ctx->record(fn, SOAK_ERROR_OUT_OF_HOST_MEMORY, "out of host memory");
  } catch (const std::exception& e) {
    return ctx->record(fn, SOAK_ERROR_INTERNAL, e.what());
  } catch (...) {  // also a bad_alloc thrown while a message above was being built
    return ctx->record(fn, SOAK_ERROR_INTERNAL, "unknown exception");
  }
}

}  // namespace soak::api
