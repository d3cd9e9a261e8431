#include "core/context.hpp"

#include "core/error.hpp"
#include "core/kernel_sources.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>
#include <unistd.h>

namespace soak {
namespace fs = std::filesystem;

namespace {

// FNV-1a, 64 bit: cache file names and payload checksums (not security).
uint64_t fnv1a(const void* data, size_t n, uint64_t h = 1469598103934665603ull) {
  const unsigned char* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

std::string hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

constexpr char kMagic[8] = {'S', 'O', 'A', 'K', 'B', 'I', 'N', '1'};

std::string default_cache_dir() {
  if (const char* e = std::getenv("SOAK_CACHE_DIR"); e && *e) return e;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/soak";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/soak";
  return "";
}

// First lines of a build log, enough to see the first errors.
std::string head_lines(const std::string& text, int lines) {
  size_t pos = 0;
  for (int i = 0; i < lines && pos != std::string::npos; ++i) {
    pos = text.find('\n', pos);
    if (pos != std::string::npos) ++pos;
  }
  if (pos == std::string::npos || pos >= text.size()) return text;
  return text.substr(0, pos) + "[... build log truncated]\n";
}

#ifdef SOAK_KERNEL_DIR
std::string read_text(const std::string& path, const std::string& name) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(SOAK_ERROR_INTERNAL, "no kernel source named '" + name + "' in " SOAK_KERNEL_DIR);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
#endif

std::string source_of(const std::string& name) {
#ifdef SOAK_KERNEL_DIR
  // Developer build: read cl/ from disk and inline `#include "x"` as
  // lib/core/embed_kernels.cmake does, so the text (and the cache key) is
  // exactly what an embedded build would use.
  const std::string dir = SOAK_KERNEL_DIR;
  std::string text = read_text(dir + "/" + name + ".cl", name + ".cl");
  for (int depth = 0;; ++depth) {
    size_t at = text.find("#include \"");
    if (at == std::string::npos) break;
    size_t end = text.find('"', at + 10);
    if (end == std::string::npos || depth > 16) fail(SOAK_ERROR_INTERNAL, "bad #include in " + name + ".cl");
    std::string header = text.substr(at + 10, end - at - 10);
    text.replace(at, end + 1 - at, read_text(dir + "/" + header, header));
  }
  return text;
#else
  for (size_t i = 0; i < kEmbeddedKernelCount; ++i)
    if (name == kEmbeddedKernels[i].name)
      return std::string(kEmbeddedKernels[i].text, kEmbeddedKernels[i].size);
  fail(SOAK_ERROR_INTERNAL, "no embedded kernel source named '" + name + "'");
#endif
}

}  // namespace

std::string format_bytes(uint64_t bytes) {
  const char* unit[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(bytes);
  int u = 0;
  while (v >= 1024.0 && u < 4) {
    v /= 1024.0;
    ++u;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.2f %s", v, unit[u]);
  return buf;
}

Context::Context(const ContextOptions& options) : options_(options) {
  devices_ = enumerate_devices();
  device_ = select_device(devices_, options_.device.c_str());
  context_ = cl::Context(device_.device);
  queue_ = cl::CommandQueue(context_, device_.device);
  if (options_.binary_cache) {
    cache_dir_ = options_.cache_dir_given ? options_.cache_dir : default_cache_dir();
    if (!cache_dir_.empty()) {
      std::error_code ec;
      fs::create_directories(cache_dir_, ec);
      if (ec) {
        log(SOAK_LOG_WARNING, "program cache disabled: cannot create '" + cache_dir_ + "': " + ec.message());
        cache_dir_.clear();
      }
    }
  }
  log(SOAK_LOG_INFO, std::string("device: ") + device_.info.name + " (" + device_.info.platform + ", " +
                         device_.info.driver_version + ")");
}

void Context::log(soak_log_level level, const std::string& message) const {
  if (options_.log_callback && level <= options_.log_level)
    options_.log_callback(options_.log_user, level, message.c_str());
}

void Context::reserve_device_bytes(uint64_t bytes, const char* what) {
  const soak_device_info& d = device_.info;
  if (bytes > d.max_allocation_bytes)
    fail(SOAK_ERROR_OUT_OF_DEVICE_MEMORY,
         std::string("buffer '") + what + "' needs " + format_bytes(bytes) + ", more than the " +
             format_bytes(d.max_allocation_bytes) + " the device allows in one allocation (" + d.name + ")");
  if (device_bytes_ + bytes > d.global_memory_bytes)
    fail(SOAK_ERROR_OUT_OF_DEVICE_MEMORY,
         std::string("buffer '") + what + "' needs " + format_bytes(bytes) + " while " +
             format_bytes(device_bytes_) + " of the device's " + format_bytes(d.global_memory_bytes) +
             " are in use (" + d.name + ")");
  device_bytes_ += bytes;
  if (device_bytes_ > device_bytes_peak_) device_bytes_peak_ = device_bytes_;
}

std::string Context::cache_key(const std::string& source, const std::string& options) const {
  const soak_device_info& d = device_.info;
  std::string key = "soak-" + std::to_string(SOAK_VERSION_NUMBER) + "|" + d.platform + "|" + d.name + "|" +
                    d.vendor + "|" + d.opencl_version + "|" + d.driver_version + "|" + options + "|";
  return key + hex64(fnv1a(source.data(), source.size()));
}

cl::Program Context::build_source(const std::string& label, const std::string& source,
                                  const std::string& options) const {
  cl::Program prog(context_, source);
  try {
    prog.build(std::vector<cl::Device>{device_.device}, options.c_str());
  } catch (const cl::Error& e) {
    std::string blog;
    try {
      blog = prog.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device_.device);
    } catch (const cl::Error&) {
    }
    fail(SOAK_ERROR_KERNEL_BUILD, "building '" + label + "' for " + device_.info.name + " failed (" +
                                      cl_error_name(e.err()) + "); build log:\n" + head_lines(blog, 20));
  }
  return prog;
}

cl::Program Context::load_or_build(const std::string& name, const std::string& source,
                                   const std::string& options) {
  std::string key = cache_key(source, options);
  std::string file;
  if (!cache_dir_.empty()) {
    file = cache_dir_ + "/" + name + "-" + hex64(fnv1a(key.data(), key.size())) + ".bin";
    std::error_code size_ec;
    const uint64_t file_size = fs::file_size(file, size_ec);
    std::ifstream in(file, std::ios::binary);
    if (in && !size_ec) {
      // Entry: magic | key length | key | payload length | payload FNV-1a | payload.
      std::string why;
      std::vector<unsigned char> payload;
      char magic[8];
      uint64_t klen = 0, plen = 0, sum = 0;
      if (!in.read(magic, 8) || std::memcmp(magic, kMagic, 8) != 0) {
        why = "bad magic";
      } else if (!in.read(reinterpret_cast<char*>(&klen), 8) || klen != key.size() || 32 + klen > file_size) {
        why = "stale key";
      } else {
        std::string k(klen, '\0');
        if (!in.read(&k[0], static_cast<std::streamsize>(klen)) || k != key) {
          why = "stale key";
        } else if (!in.read(reinterpret_cast<char*>(&plen), 8) || !in.read(reinterpret_cast<char*>(&sum), 8) ||
                   plen == 0 || plen != file_size - (32 + klen)) {
          why = "size does not match the file";  // checked before anything is allocated
        } else {
          payload.resize(plen);
          if (!in.read(reinterpret_cast<char*>(payload.data()), static_cast<std::streamsize>(plen)))
            why = "truncated payload";
          else if (fnv1a(payload.data(), payload.size()) != sum)
            why = "checksum mismatch";
        }
      }
      if (why.empty()) {
        try {
          cl::Program::Binaries bins{payload};
          std::vector<cl::Device> devs{device_.device};
          cl::Program prog(context_, devs, bins);
          prog.build(devs, options.c_str());
          ++programs_from_cache_;
          log(SOAK_LOG_DEBUG, "program '" + name + "' loaded from cache " + file);
          return prog;
        } catch (const cl::Error& e) {
          why = std::string("the driver rejected the binary (") + cl_error_name(e.err()) + ")";
        }
      }
      ++cache_rejected_;
      log(SOAK_LOG_WARNING, "program cache entry " + file + " not used (" + why + "); rebuilding");
    }
  }
  cl::Program prog = build_source(name + ".cl", source, options);
  ++programs_built_;
  if (!file.empty()) {
    try {
      auto bins = prog.getInfo<CL_PROGRAM_BINARIES>();
      if (bins.size() == 1 && !bins[0].empty()) {
        const std::vector<unsigned char>& b = bins[0];
        uint64_t klen = key.size(), plen = b.size(), sum = fnv1a(b.data(), b.size());
        // unique per process, context and write, so concurrent writers never share a file
        std::string tmp = file + ".tmp." + std::to_string(static_cast<long>(getpid())) + "." +
                          hex64(reinterpret_cast<uintptr_t>(this)) + "." + std::to_string(++temp_files_);
        bool written = false;
        {
          std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
          out.write(kMagic, 8);
          out.write(reinterpret_cast<const char*>(&klen), 8);
          out.write(key.data(), static_cast<std::streamsize>(klen));
          out.write(reinterpret_cast<const char*>(&plen), 8);
          out.write(reinterpret_cast<const char*>(&sum), 8);
          out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(plen));
          out.close();
          written = static_cast<bool>(out);
        }
        std::error_code ec;
        if (written) fs::rename(tmp, file, ec);  // atomic: readers see the old entry or the new one
        if (!written || ec) {
          fs::remove(tmp, ec);
          log(SOAK_LOG_WARNING, "cannot write program cache entry " + file);
        }
      }
    } catch (const std::exception& e) {
      log(SOAK_LOG_WARNING, "cannot write program cache entry " + file + ": " + e.what());
    }
  }
  return prog;
}

const cl::Program& Context::program(const std::string& name) {
  auto it = programs_.find(name);
  if (it != programs_.end()) return it->second;
  const std::string options = "-cl-std=CL1.2";
  cl::Program p = load_or_build(name, source_of(name), options);
  return programs_.emplace(name, std::move(p)).first->second;
}

}  // namespace soak
