// Enumerating OpenCL devices and choosing one from a selection string.
#pragma once

#include "core/cl.hpp"

#include <soak/soak.h>

#include <string>
#include <vector>

namespace soak {

struct DeviceEntry {
  cl::Platform platform;
  cl::Device device;
  soak_device_info info;  // struct_size set, every field filled
};

// Every device of every platform, in (platform, device) order.  No platform
// gives an empty list, not an error.
std::vector<DeviceEntry> enumerate_devices();

// Chooses a device by the rules of soak_context_desc::device.  `selector` is the
// caller's string; NULL or "" falls back to SOAK_DEVICE, then the default.
// Throws SOAK_ERROR_NO_DEVICE with a message that lists the devices.
const DeviceEntry& select_device(const std::vector<DeviceEntry>& devices, const char* selector);

// "[0] pthread-skylake (CPU, Portable Computing Language, OpenCL 3.0)" one per line.
std::string describe_devices(const std::vector<DeviceEntry>& devices);

const char* device_type_name(soak_device_type type);

}  // namespace soak
