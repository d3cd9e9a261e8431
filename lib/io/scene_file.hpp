// Scene files: JSON (docs/scene-format.md) turned into calls of the public C
// API (soak_scene_create, soak_scene_set_fluid, soak_scene_add_*) on a given
// context.  Only <soak/soak.h> is used: the parser knows no library internals.
#pragma once

#include "io/mesh.hpp"

#include <soak/soak.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace soak::io {

// A scene file that cannot be loaded.  what() is "<file>: <key.path>: <what
// was expected / found>" ("<file>: line L, column C: ..." when the text is not
// JSON); `status` is SOAK_ERROR_SCENE for the file's content, SOAK_ERROR_IO for
// a file that cannot be read, else the status the C API returned.
struct SceneError : std::runtime_error {
  soak_status status;
  std::string file, key;  // key: the key path ("fluid.blocks[0].max"), "" for the whole file
  SceneError(soak_status status_, std::string file_, std::string key_, const std::string& what)
      : std::runtime_error(what), status(status_), file(std::move(file_)), key(std::move(key_)) {}
};

// The scene's "run" block (command-line flags override it).
struct RunSettings {
  double end_time = 1.0;             // s
  double frame_interval = 1.0 / 60;  // s between output frames ("fps" in the file)
  uint32_t checkpoint_every = 0;     // frames; 0 = none
};

struct LoadedScene {
  soak_scene* scene = nullptr;  // owned: destroyed with this object
  std::string name;             // "name" key, else the file's stem
  std::string path;             // the file as given
  RunSettings run;
  std::string text;             // the effective JSON (after overrides), for provenance in output
  Mesh shapes;                  // every boundary's surface as triangles, for output (io/shapes.hpp)

  LoadedScene() = default;
  LoadedScene(const LoadedScene&) = delete;
  LoadedScene& operator=(const LoadedScene&) = delete;
  LoadedScene(LoadedScene&& o) noexcept;
  LoadedScene& operator=(LoadedScene&& o) noexcept;
  ~LoadedScene();
};

// Parses `path`, applies `overrides` ("key.path=value": the value is parsed as
// JSON, else taken as a string; paths like fluid.blocks[0].max), checks the
// result and builds the scene on `ctx`.  Throws SceneError.
LoadedScene load_scene(soak_context* ctx, const std::string& path, const std::vector<std::string>& overrides = {});

// soak_solver_create on the loaded scene.  Throws a SceneError naming the
// file, and the key path of the element the library's message starts with
// (the parser labels every element with its key path).
soak_solver* create_solver(soak_context* ctx, const LoadedScene& scene);

}  // namespace soak::io
