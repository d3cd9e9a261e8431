// What a scene will hold, counted before anything is sampled or allocated,
// so a scene beyond its limits is refused at once, naming the element that
// crosses them and the keys that size it.
#pragma once

#include "pipeline/scene.hpp"

#include <cstdint>
#include <string>

namespace soak {

// Every particle, sample and node against max_particles (SOAK_ERROR_SCENE),
// their device memory against `device_bytes` (0: unchecked;
// SOAK_ERROR_OUT_OF_DEVICE_MEMORY), and each cloth's self-collision pairs.
void check_budget(const SceneSpec& s, uint64_t device_bytes);
// The fluid buffers' size: fluid.capacity, else the blocks' `initial`
// particles plus what the nozzles can emit over their lifetime.
uint64_t fluid_capacity(const SceneSpec& s, size_t initial);
// A count for messages: "%.0f" below 1e15, else "%.3g" (or `format`).
std::string count_text(double n, const char* format = nullptr);

}  // namespace soak
