// `soak run SCENE`: a scene file through the public C API, written as
// HDF5 + XDMF with checkpoints (soak_io).
#pragma once

#include <string>
#include <vector>

namespace soak_cli {

struct RunOptions {
  std::string scene, out, device, resume;
  std::vector<std::string> sets;
  double end = -1;      // < 0: the scene's run.end
  int frames = -1;      // >= 0: end = frames / fps
  int checkpoint_every = -1;  // < 0: the scene's run.checkpoint_every
  bool json = false, quiet = false;
};

int run_scene(const RunOptions& o);

}  // namespace soak_cli
