// libFuzzer target: soak_solver_load_checkpoint on a solver of a small tank
// with a nozzle and a coupled cloth, then one step when the blob was taken.
// SOAK_FUZZ_SEED_DIR=dir writes the solver's own checkpoint there (the seed).
#include "io/scene_file.hpp"

#include <soak/soak.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <vector>

namespace {
soak_context* ctx = nullptr;
soak_solver* solver = nullptr;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  soak_context_desc d;
  soak_context_desc_init(&d);
  d.log_level = SOAK_LOG_ERROR;
  try {
    if (soak_context_create(&d, &ctx) != SOAK_OK) throw std::runtime_error(soak_context_last_error(ctx));
    soak::io::LoadedScene scene = soak::io::load_scene(ctx, SOAK_FUZZ_SCENE);
    solver = soak::io::create_solver(ctx, scene);
    for (int i = 0; i < 3; ++i)
      if (soak_solver_step(solver, nullptr) < 0) throw std::runtime_error(soak_context_last_error(ctx));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_checkpoint: %s\n", e.what());
    std::exit(1);
  }
  if (const char* dir = std::getenv("SOAK_FUZZ_SEED_DIR")) {
    size_t n = 0;
    soak_solver_checkpoint_size(solver, &n);
    std::vector<uint8_t> blob(n);
    soak_solver_save_checkpoint(solver, blob.data(), n);
    if (std::FILE* f = std::fopen((std::string(dir) + "/solver.ckpt").c_str(), "wb")) {
      std::fwrite(blob.data(), 1, n, f);
      std::fclose(f);
    }
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (soak_solver_load_checkpoint(solver, data, size) == SOAK_OK) soak_solver_step(solver, nullptr);
  return 0;
}
