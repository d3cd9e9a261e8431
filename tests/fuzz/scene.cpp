// libFuzzer target: a scene file through the parser (lib/io/scene_file.cpp)
// and soak_solver_create.  max_particles is overridden to 20 000 so that
// every input stays small; the kernels come from the binary cache.
#include "io/scene_file.hpp"

#include <soak/soak.h>

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace {
namespace fs = std::filesystem;
soak_context* ctx = nullptr;
std::string file;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  soak_context_desc d;
  soak_context_desc_init(&d);
  d.log_level = SOAK_LOG_ERROR;
  if (soak_context_create(&d, &ctx) != SOAK_OK) {
    std::fprintf(stderr, "fuzz_scene: %s\n", soak_context_last_error(ctx));
    return 1;
  }
  // the parser reads files: one per process, in a folder of its own that
  // holds the meshes the seed scenes name, so mesh sampling is reached too
  const fs::path dir = fs::temp_directory_path() / ("soak_fuzz_scene_" + std::to_string(getpid()));
  std::error_code ec;
  fs::create_directories(dir, ec);
  for (const char* from : {SOAK_FUZZ_MESHES})
    for (const auto& e : fs::directory_iterator(from, ec))
      if (e.path().extension() != ".json") fs::copy_file(e.path(), dir / e.path().filename(), ec);
  file = (dir / "scene.json").string();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::FILE* f = std::fopen(file.c_str(), "wb");
  if (!f) return 0;
  std::fwrite(data, 1, size, f);
  std::fclose(f);
  try {
    soak::io::LoadedScene scene = soak::io::load_scene(ctx, file, {"max_particles=20000"});
    soak_solver_destroy(soak::io::create_solver(ctx, scene));
  } catch (const soak::io::SceneError&) {
    // a refused scene is a good outcome; crashes, leaks of memory and hangs are not
  }
  return 0;
}
