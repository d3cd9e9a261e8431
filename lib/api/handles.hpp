// The scene and solver handles behind the C ABI.  Errors of calls on them are
// recorded on the context they were made with (which must outlive them).
#pragma once

#include "pipeline/scene.hpp"

#include <soak/soak.h>

#include <memory>

namespace soak {
class Pipeline;
}

struct soak_scene {
  soak_context* ctx = nullptr;
  soak::SceneSpec spec;
};

struct soak_solver {
  soak_context* ctx = nullptr;
  std::unique_ptr<soak::Pipeline> impl;
  ~soak_solver();
};
