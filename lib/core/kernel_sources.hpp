// The .cl sources of cl/, embedded at build time with their #include lines
// resolved (lib/core/embed_kernels.cmake writes the table).
#pragma once

#include <cstddef>

namespace soak {

struct KernelSource {
  const char* name;  // file stem: "neighbor_search" for cl/neighbor_search.cl
  const char* text;
  size_t size;
};

extern const KernelSource kEmbeddedKernels[];
extern const size_t kEmbeddedKernelCount;

}  // namespace soak
