// The internal context: one device, its queue, logging, memory accounting and
// the programs built for it (each once, from the embedded sources, through the
// on-disk binary cache).
#pragma once

#include "core/cl.hpp"
#include "core/device.hpp"

#include <soak/soak.h>

#include <cstdint>
#include <map>
#include <string>

namespace soak {

struct ContextOptions {  // owns its strings: the caller's are copied
  std::string device;  // selection string, see soak_context_desc ("" = SOAK_DEVICE, then default)
  soak_log_fn log_callback = nullptr;
  void* log_user = nullptr;
  soak_log_level log_level = SOAK_LOG_WARNING;
  bool binary_cache = true;
  bool cache_dir_given = false;  // false: SOAK_CACHE_DIR, XDG_CACHE_HOME/soak, HOME/.cache/soak
  std::string cache_dir;
};

class Context {
 public:
  explicit Context(const ContextOptions& options);
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const soak_device_info& info() const { return device_.info; }
  const cl::Context& cl_context() const { return context_; }
  const cl::Device& cl_device() const { return device_.device; }
  cl::CommandQueue& queue() { return queue_; }
  bool is_cpu() const { return device_.info.type == SOAK_DEVICE_TYPE_CPU; }

  void log(soak_log_level level, const std::string& message) const;

  // The program built from cl/<name>.cl, built on first use.
  const cl::Program& program(const std::string& name);
  // Builds arbitrary source (no cache); throws SOAK_ERROR_KERNEL_BUILD with the log.
  cl::Program build_source(const std::string& label, const std::string& source,
                           const std::string& options) const;
  const std::string& cache_dir() const { return cache_dir_; }

  // Device-memory accounting: every Buffer reserves before it allocates.
  void reserve_device_bytes(uint64_t bytes, const char* what);
  void release_device_bytes(uint64_t bytes) { device_bytes_ -= bytes; }
  uint64_t device_bytes() const { return device_bytes_; }
  uint64_t device_bytes_peak() const { return device_bytes_peak_; }

  uint32_t programs_built() const { return programs_built_; }
  uint32_t programs_from_cache() const { return programs_from_cache_; }
  uint32_t cache_rejected() const { return cache_rejected_; }

  void finish() { queue_.finish(); }

 private:
  cl::Program load_or_build(const std::string& name, const std::string& source,
                            const std::string& options);
  std::string cache_key(const std::string& source, const std::string& options) const;

  ContextOptions options_;
  std::vector<DeviceEntry> devices_;
  DeviceEntry device_;
  cl::Context context_;
  cl::CommandQueue queue_;
  std::string cache_dir_;  // empty: no binary cache
  std::map<std::string, cl::Program> programs_;
  uint64_t device_bytes_ = 0, device_bytes_peak_ = 0;
  uint32_t programs_built_ = 0, programs_from_cache_ = 0, cache_rejected_ = 0;
  uint64_t temp_files_ = 0;  // makes cache temp names unique within the context
};

// Human-readable byte count: "1.50 GiB".
std::string format_bytes(uint64_t bytes);

}  // namespace soak
