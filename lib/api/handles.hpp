// The scene and solver handles behind the C ABI.  Errors of calls on them are
// recorded on the context they were made with (which must outlive them).
#pragma once

#include "pipeline/scene.hpp"

#include <soak/soak.h>

#include <memory>

namespace soak {
class Pipeline;
}

// Each handle counts itself on its context (soak_context_destroy refuses
// while any lives); the count is the context's, so it is made live only once
// the handle is complete.
struct soak_scene {
  soak_context* ctx = nullptr;
  soak::SceneSpec spec;
  ~soak_scene();
};

struct soak_solver {
  soak_context* ctx = nullptr;
  std::unique_ptr<soak::Pipeline> impl;
  ~soak_solver();
};
