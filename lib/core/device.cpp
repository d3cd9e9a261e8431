#include "core/device.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace soak {
namespace {

template <size_t N>
void copy_str(char (&dst)[N], const std::string& src) {
  std::snprintf(dst, N, "%s", src.c_str());  // truncates, always terminated
}

std::string trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\0' || std::isspace(static_cast<unsigned char>(s.back()))))
    s.pop_back();
  return s;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

soak_device_type type_of(cl_device_type t) {
  if (t & CL_DEVICE_TYPE_GPU) return SOAK_DEVICE_TYPE_GPU;
  if (t & CL_DEVICE_TYPE_CPU) return SOAK_DEVICE_TYPE_CPU;
  if (t & CL_DEVICE_TYPE_ACCELERATOR) return SOAK_DEVICE_TYPE_ACCELERATOR;
  return SOAK_DEVICE_TYPE_OTHER;
}

bool all_digits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

}  // namespace

const char* device_type_name(soak_device_type type) {
  switch (type) {
    case SOAK_DEVICE_TYPE_CPU:
      return "CPU";
    case SOAK_DEVICE_TYPE_GPU:
      return "GPU";
    case SOAK_DEVICE_TYPE_ACCELERATOR:
      return "accelerator";
    default:
      return "other";
  }
}

std::vector<DeviceEntry> enumerate_devices() {
  std::vector<DeviceEntry> out;
  cl_uint nplat = 0;
  cl_int err = clGetPlatformIDs(0, nullptr, &nplat);
  if (err == -1001 /* CL_PLATFORM_NOT_FOUND_KHR: ICD loader with no vendor */ || nplat == 0)
    return out;
  if (err != CL_SUCCESS)
    fail(status_from_cl(err), std::string("clGetPlatformIDs failed: ") + cl_error_name(err));
  std::vector<cl::Platform> platforms;
  cl::Platform::get(&platforms);
  for (size_t p = 0; p < platforms.size(); ++p) {
    std::vector<cl::Device> devices;
    try {
      platforms[p].getDevices(CL_DEVICE_TYPE_ALL, &devices);
    } catch (const cl::Error& e) {
      if (e.err() == CL_DEVICE_NOT_FOUND) continue;  // a platform without devices
      throw;
    }
    for (const cl::Device& d : devices) {
      DeviceEntry e;
      e.platform = platforms[p];
      e.device = d;
      soak_device_info_init(&e.info);
      e.info.index = static_cast<uint32_t>(out.size());
      e.info.platform_index = static_cast<uint32_t>(p);
      e.info.type = type_of(d.getInfo<CL_DEVICE_TYPE>());
      e.info.compute_units = d.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
      e.info.max_work_group_size = static_cast<uint32_t>(d.getInfo<CL_DEVICE_MAX_WORK_GROUP_SIZE>());
      e.info.clock_mhz = d.getInfo<CL_DEVICE_MAX_CLOCK_FREQUENCY>();
      e.info.global_memory_bytes = d.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
      e.info.max_allocation_bytes = d.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
      e.info.local_memory_bytes = d.getInfo<CL_DEVICE_LOCAL_MEM_SIZE>();
      copy_str(e.info.name, trimmed(d.getInfo<CL_DEVICE_NAME>()));
      copy_str(e.info.vendor, trimmed(d.getInfo<CL_DEVICE_VENDOR>()));
      copy_str(e.info.platform, trimmed(platforms[p].getInfo<CL_PLATFORM_NAME>()));
      copy_str(e.info.opencl_version, trimmed(d.getInfo<CL_DEVICE_VERSION>()));
      copy_str(e.info.opencl_c_version, trimmed(d.getInfo<CL_DEVICE_OPENCL_C_VERSION>()));
      copy_str(e.info.driver_version, trimmed(d.getInfo<CL_DRIVER_VERSION>()));
      out.push_back(e);
    }
  }
  return out;
}

std::string describe_devices(const std::vector<DeviceEntry>& devices) {
  if (devices.empty()) return "  (no OpenCL device: is an ICD such as pocl-opencl-icd installed?)\n";
  std::string s;
  for (const DeviceEntry& d : devices) {
    s += "  [" + std::to_string(d.info.index) + "] " + d.info.name + " (" +
         device_type_name(d.info.type) + ", " + d.info.platform + ", " + d.info.opencl_version + ")\n";
  }
  return s;
}

const DeviceEntry& select_device(const std::vector<DeviceEntry>& devices, const char* selector) {
  std::string sel = selector ? selector : "";
  std::string origin = "device";
  if (sel.empty()) {
    const char* env = std::getenv("SOAK_DEVICE");
    if (env && *env) {
      sel = env;
      origin = "SOAK_DEVICE";
    }
  }
  if (devices.empty())
    fail(SOAK_ERROR_NO_DEVICE, "no OpenCL device found:\n" + describe_devices(devices));
  auto none = [&](const std::string& why) -> const DeviceEntry& {
    fail(SOAK_ERROR_NO_DEVICE,
         origin + " '" + sel + "' " + why + "; available devices:\n" + describe_devices(devices));
  };
  if (sel.empty()) {
    for (const DeviceEntry& d : devices)
      if (d.info.type == SOAK_DEVICE_TYPE_GPU) return d;
    for (const DeviceEntry& d : devices)
      if (d.info.type == SOAK_DEVICE_TYPE_CPU) return d;
    return devices.front();
  }
  if (all_digits(sel)) {
    unsigned long idx = std::strtoul(sel.c_str(), nullptr, 10);
    if (sel.size() > 6 || idx >= devices.size()) return none("is not a device index");
    return devices[idx];
  }
  std::string l = lower(sel);
  // "gpu", "cpu", "accelerator", optionally ":N"
  std::string type = l, nth = "0";
  size_t colon = l.find(':');
  if (colon != std::string::npos) {
    type = l.substr(0, colon);
    nth = l.substr(colon + 1);
  }
  soak_device_type want = SOAK_DEVICE_TYPE_OTHER;
  bool is_type = true;
  if (type == "gpu")
    want = SOAK_DEVICE_TYPE_GPU;
  else if (type == "cpu")
    want = SOAK_DEVICE_TYPE_CPU;
  else if (type == "accelerator")
    want = SOAK_DEVICE_TYPE_ACCELERATOR;
  else
    is_type = false;
  if (is_type) {
    if (!all_digits(nth) || nth.size() > 6) return none("has a bad ':N' suffix");
    unsigned long k = std::strtoul(nth.c_str(), nullptr, 10);
    for (const DeviceEntry& d : devices)
      if (d.info.type == want && k-- == 0) return d;
    return none("matches no device of that type");
  }
  for (const DeviceEntry& d : devices) {
    if (lower(d.info.name).find(l) != std::string::npos ||
        lower(d.info.vendor).find(l) != std::string::npos ||
        lower(d.info.platform).find(l) != std::string::npos)
      return d;
  }
  return none("matches no device name, vendor or platform");
}

}  // namespace soak
