#include "run.hpp"

#include "io/scene_file.hpp"
#include "io/xdmf_writer.hpp"

#include <soak/soak.h>

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <array>
#include <memory>
#include <string>
#include <vector>

namespace soak_cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Exit codes: 0 ok, 1 bad input (scene, options, I/O), 2 the run failed (numerical).
constexpr int kExitInput = 1, kExitFailed = 2;

struct Ctx {
  soak_context* ctx = nullptr;
  ~Ctx() { soak_context_destroy(ctx); }
};
struct Solver {
  soak_solver* s = nullptr;
  ~Solver() { soak_solver_destroy(s); }
};

// The library's warnings (a light cloth weakly coupled, a full fluid that keeps drops on the
// cloth, ...): each said once on stderr as it comes and listed in --json's "warnings".  A step's
// own warning (SOAK_NOT_CONVERGED, "soak_solver_step: step N: ...") is said the first time only:
// the summary counts those steps (not_converged_steps).
struct Warnings {
  std::vector<std::string> said;
  bool bar = false, step_said = false;  // bar: a progress bar is on the line: start a new one
  static constexpr size_t kMost = 100;
  static void log(void* user, soak_log_level level, const char* message) noexcept {
    if (level != SOAK_LOG_WARNING || !message) return;  // errors come back as statuses
    auto* w = static_cast<Warnings*>(user);
    try {
      const bool step = std::strncmp(message, "soak_solver_step: ", 18) == 0;
      if ((step && w->step_said) || w->said.size() > kMost ||
          std::find(w->said.begin(), w->said.end(), message) != w->said.end())
        return;
      const char* nl = w->bar ? "\n" : "";
      if (w->said.size() == kMost) {
        w->said.emplace_back("further warnings not shown");
        std::fprintf(stderr, "%ssoak run: warning: further warnings not shown\n", nl);
        return;
      }
      w->said.emplace_back(message);
      w->step_said = w->step_said || step;
      std::fprintf(stderr, "%ssoak run: warning: %s%s\n", nl, message,
                   step ? " (further steps like it are counted in the summary's not_converged_steps)" : "");
    } catch (...) {  // out of host memory: the warning is lost, the run goes on
    }
  }
};

struct Frame {
  double time;
  size_t count;
};

// FNV-1a 64 over the checkpoint file: the metadata has no checksum of its own
// (the solver's blob has its CRC-64 inside).
uint64_t fnv1a(const char* p, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ uint8_t(p[i])) * 1099511628211ull;
  return h;
}

// Checkpoint file: "SOAKRUN2", u64 metadata length, metadata JSON, solver
// blob, u64 FNV-1a of everything before it; written to a temporary file and
// renamed, so it is always whole.
void write_checkpoint(const std::string& dir, const json& meta, const std::vector<uint8_t>& blob) {
  const std::string path = (fs::path(dir) / "checkpoint.bin").string(), tmp = path + ".tmp";
  const std::string m = meta.dump(-1, ' ', false, json::error_handler_t::replace);
  const uint64_t len = m.size();
  std::string all = "SOAKRUN2";
  all.append(reinterpret_cast<const char*>(&len), sizeof len);
  all += m;
  all.append(reinterpret_cast<const char*>(blob.data()), blob.size());
  const uint64_t sum = fnv1a(all.data(), all.size());
  all.append(reinterpret_cast<const char*>(&sum), sizeof sum);
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    f.write(all.data(), std::streamsize(all.size()));
    f.close();
    if (!f) {
      std::error_code ec;
      fs::remove(tmp, ec);
      throw std::runtime_error("cannot write " + tmp + " (disk full?)");
    }
  }
  fs::rename(tmp, path);
}

bool read_checkpoint(const std::string& dir, json& meta, std::vector<uint8_t>& blob, std::string& err) {
  const std::string path = (fs::path(dir) / "checkpoint.bin").string();
  std::ifstream f(path, std::ios::binary);
  if (!f) return err = "cannot open " + path, false;
  std::vector<char> all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  uint64_t len = 0, sum = 0;
  if (all.size() < 24 || std::memcmp(all.data(), "SOAKRUN", 7) != 0)
    return err = path + " is not a soak checkpoint", false;
  if (all[7] != '2') return err = path + " is from another soak version (format " + all[7] + ", this one reads 2)", false;
  std::memcpy(&len, all.data() + 8, 8);
  std::memcpy(&sum, all.data() + all.size() - 8, 8);
  if (len > all.size() - 24) return err = path + " is truncated", false;
  if (sum != fnv1a(all.data(), all.size() - 8)) return err = path + " is damaged or truncated (checksum mismatch)", false;
  try {
    meta = json::parse(all.begin() + 16, all.begin() + 16 + std::ptrdiff_t(len));
    for (const json& fr : meta.at("frames")) (void)fr.at(0).get<double>(), (void)fr.at(1).get<size_t>();
  } catch (const std::exception& e) {
    return err = path + ": bad metadata: " + e.what(), false;
  }
  blob.assign(all.begin() + 16 + std::ptrdiff_t(len), all.end() - 8);
  return true;
}

// Strings as valid UTF-8 for JSON: a byte that is not (from a scene file, an
// override, a path) becomes the text \xNN.
std::string escape_bytes(const std::string& s) {
  std::string out;
  for (size_t i = 0; i < s.size();) {
    const uint8_t c = uint8_t(s[i]);
    const size_t n = c < 0x80 ? 1 : (c >> 5) == 6 && c >= 0xC2 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 && c <= 0xF4 ? 4 : 0;
    bool ok = n && i + n <= s.size();
    for (size_t k = 1; ok && k < n; ++k) ok = (uint8_t(s[i + k]) & 0xC0) == 0x80;
    if (ok) {
      out.append(s, i, n), i += n;
    } else {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02X", c);
      out += b, ++i;
    }
  }
  return out;
}
void escape_strings(json& j) {
  if (j.is_string()) j = escape_bytes(j.get<std::string>());
  else if (j.is_structured())
    for (json& v : j) escape_strings(v);
}
// What --json prints; never throws on odd bytes (replace: the last resort for
// sequences escape_bytes lets through, such as encoded surrogates).
std::string dump(json j) {
  escape_strings(j);
  return j.dump(2, ' ', false, json::error_handler_t::replace);
}

// The index's file name: the scene's name with only [A-Za-z0-9._-] kept.
std::string file_stem(const std::string& name) {
  std::string out;
  for (char c : name) out += std::isalnum(uint8_t(c)) || c == '.' || c == '_' || c == '-' ? c : '_';
  return out.empty() || out[0] == '.' ? "scene" + out : out;
}

std::string fmt_time(double s) {
  char b[32];
  if (s < 100) std::snprintf(b, sizeof b, "%.0f s", s);
  else if (s < 6000) std::snprintf(b, sizeof b, "%.0f min", s / 60);
  else std::snprintf(b, sizeof b, "%.1f h", s / 3600);
  return b;
}

}  // namespace

int run_scene(const RunOptions& o) {
  const auto wall0 = std::chrono::steady_clock::now();
  auto wall = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count(); };
  Warnings warnings;  // outlives the context
  auto error_out = [&](int code, soak_status s, const std::string& msg) {
    std::fprintf(stderr, "soak run: %s: %s\n", soak_status_name(s), msg.c_str());
    if (o.json)
      std::printf("%s\n", dump({{"scene", o.scene}, {"status", soak_status_name(s)}, {"error", msg}, {"stable", false},
                                {"warnings", warnings.said}})
                              .c_str());
    return code;
  };

  Ctx c;
  soak_context_desc cd;
  soak_context_desc_init(&cd);
  cd.device = o.device.empty() ? nullptr : o.device.c_str();
  cd.log_callback = Warnings::log;
  cd.log_user = &warnings;
  cd.log_level = SOAK_LOG_WARNING;
  soak_status s = soak_context_create(&cd, &c.ctx);
  if (s < 0) return error_out(kExitInput, s, c.ctx ? soak_context_last_error(c.ctx) : "out of host memory");
  soak_device_info dev;
  soak_device_info_init(&dev);
  soak_context_device(c.ctx, &dev);

  soak::io::LoadedScene scene;
  try {
    scene = soak::io::load_scene(c.ctx, o.scene, o.sets);
  } catch (const soak::io::SceneError& e) {
    return error_out(kExitInput, e.status, e.what());
  }
  double frame_dt = scene.run.frame_interval, end = scene.run.end_time;
  if (o.end >= 0) end = o.end;
  if (o.frames >= 0) end = o.frames * frame_dt;
  const int ckpt_every = o.checkpoint_every >= 0 ? o.checkpoint_every : int(scene.run.checkpoint_every);
  // frame files: the initial state, then one per 1/fps (and one at a late end)
  const size_t total_frames = size_t(std::max(0.0, std::ceil(end / frame_dt - 1e-9))) + 1;
  const std::string out = !o.resume.empty() ? o.resume : !o.out.empty() ? o.out : ("out/" + scene.name);

  Solver sv;
  try {
    sv.s = soak::io::create_solver(c.ctx, scene);  // errors name the file and the key
  } catch (const soak::io::SceneError& e) {
    return error_out(kExitInput, e.status, e.what());
  }

  std::unique_ptr<soak::io::XdmfWriter> writer;
  std::vector<Frame> frames;
  soak_particles pd;
  soak_particles_init(&pd);
  std::vector<soak::io::Vec3> x, v;
  std::vector<float> rho, m, radius;
  std::vector<uint32_t> id;
  uint64_t not_converged = 0;
  std::string status_name = "SOAK_OK", error_msg;
  int code = 0;

  auto stats = [&] {
    soak_solver_stats st;
    soak_solver_stats_init(&st);
    soak_solver_get_stats(sv.s, &st);
    return st;
  };
  uint32_t n_cloth = 0;
  soak_solver_cloth_count(sv.s, &n_cloth);
  struct ClothBuf {
    std::vector<soak::io::Vec3> x, v;
    std::vector<float> m, liquid, saturation;
    std::vector<std::array<uint32_t, 3>> tris;
  };
  std::vector<ClothBuf> cloth(n_cloth);
  auto read_cloth = [&](uint32_t k, bool topology) {
    soak_cloth_state cs;
    soak_cloth_state_init(&cs);
    soak_solver_get_cloth(sv.s, k, &cs);  // counts
    ClothBuf& b = cloth[k];
    b.x.resize(cs.node_count), b.v.resize(cs.node_count), b.m.resize(cs.node_count);
    b.liquid.resize(cs.node_count), b.saturation.resize(cs.node_count);
    cs.capacity = cs.node_count;
    cs.positions = b.x[0].data(), cs.velocities = b.v[0].data(), cs.masses = b.m.data();
    cs.liquid_masses = b.liquid.data(), cs.saturations = b.saturation.data();
    if (topology) {
      b.tris.resize(cs.triangle_count);
      cs.triangle_capacity = cs.triangle_count;
      cs.triangles = b.tris[0].data();
    }
    if (soak_solver_get_cloth(sv.s, k, &cs) < 0) throw std::runtime_error(soak_context_last_error(c.ctx));
  };
  auto write_frame = [&]() {
    soak_solver_stats st = stats();
    const size_t n = st.particles_active;
    x.resize(n), v.resize(n), rho.resize(n), m.resize(n), id.resize(n), radius.resize(n);
    pd.capacity = uint32_t(n);
    pd.positions = x.empty() ? nullptr : x[0].data();
    pd.velocities = v.empty() ? nullptr : v[0].data();
    pd.densities = rho.data();
    pd.masses = m.data();
    pd.ids = id.data();
    pd.radii = radius.data();
    soak_status r = soak_solver_get_particles(sv.s, &pd);
    if (r < 0) throw std::runtime_error(soak_context_last_error(c.ctx));
    soak::io::ParticleFrame f;
    f.time = st.time;
    f.position = &x, f.velocity = &v, f.density = &rho, f.mass = &m, f.id = &id, f.radius = &radius;
    for (uint32_t k = 0; k < n_cloth; ++k) {
      read_cloth(k, false);
      f.meshes.push_back(
          {"cloth" + std::to_string(k), &cloth[k].x, &cloth[k].v, &cloth[k].m, &cloth[k].liquid, &cloth[k].saturation});
    }
    f.attributes = {{"step", double(st.steps)},
                    {"mass_initial", st.mass_initial},
                    {"mass_active", st.mass_active},
                    {"mass_from_nozzles", st.mass_from_nozzles},
                    {"mass_left_domain", st.mass_left_domain}};
    writer->write_frame(f);
    frames.push_back({st.time, n});
  };

  // A resume reads and checks everything before it writes anything: a refused
  // checkpoint leaves the earlier output as it was.
  std::vector<std::pair<double, size_t>> kept;
  if (!o.resume.empty()) {
    json meta;
    std::vector<uint8_t> blob;
    std::string err;
    if (!read_checkpoint(o.resume, meta, blob, err)) return error_out(kExitInput, SOAK_ERROR_IO, err);
    s = soak_solver_load_checkpoint(sv.s, blob.data(), blob.size());
    if (s < 0) return error_out(kExitInput, s, soak_context_last_error(c.ctx));
    for (const json& f : meta.at("frames")) {
      frames.push_back({f.at(0).get<double>(), f.at(1).get<size_t>()});
      kept.emplace_back(frames.back().time, frames.back().count);
    }
    not_converged = meta.value("not_converged", uint64_t(0));
  }
  try {
    writer = std::make_unique<soak::io::XdmfWriter>(out, file_stem(scene.name));
    uint32_t nb = 0;
    soak_solver_get_boundary(sv.s, nullptr, 0, &nb);
    std::vector<soak::io::Vec3> b(nb);
    soak_solver_get_boundary(sv.s, nb ? b[0].data() : nullptr, nb, &nb);
    if (nb) writer->write_static("boundary", b);
    if (!scene.shapes.indices.empty()) {
      std::vector<soak::io::Vec3> sx(scene.shapes.vertex_count());
      std::memcpy(sx.data(), scene.shapes.vertices.data(), sx.size() * sizeof sx[0]);
      std::vector<std::array<uint32_t, 3>> st(scene.shapes.triangle_count());
      std::memcpy(st.data(), scene.shapes.indices.data(), st.size() * sizeof st[0]);
      writer->write_static_mesh("shapes", sx, st);
    }
    for (uint32_t k = 0; k < n_cloth; ++k) {
      read_cloth(k, true);
      writer->add_mesh_series("cloth" + std::to_string(k), cloth[k].tris, cloth[k].x.size());
    }
    writer->resume(kept);  // a fresh run: removes an earlier run's frames in this folder
    if (o.resume.empty()) {
      std::error_code ec;
      fs::remove(fs::path(out) / "checkpoint.bin", ec);  // an earlier run's, no longer matching the frames
      write_frame();  // frame 1: the initial state
    }
  } catch (const std::exception& e) {
    return error_out(kExitInput, SOAK_ERROR_IO, e.what());
  }

  const bool tty = isatty(fileno(stderr)) && !o.quiet;
  warnings.bar = tty;
  double last_report = -1;
  size_t last_frame_printed = frames.size();
  uint64_t steps_at_start = stats().steps;
  double t = stats().time;
  const double eps = 1e-9 * std::max(1.0, end);
  while (t < end - eps) {
    soak_step_info info;
    soak_step_info_init(&info);
    s = soak_solver_step(sv.s, &info);
    if (s < 0) {
      status_name = soak_status_name(s);
      error_msg = soak_context_last_error(c.ctx);
      std::fprintf(stderr, "%ssoak run: %s: %s\n", tty ? "\n" : "", status_name.c_str(), error_msg.c_str());
      std::fprintf(stderr, "soak run: the last good frame is frame %zu (%s) at t = %.4f s in %s\n", frames.size(),
                   soak::io::XdmfWriter::frame_file(frames.size()).c_str(), frames.back().time,
                   writer->index_path().c_str());
      code = s == SOAK_ERROR_NUMERICAL ? kExitFailed : kExitInput;
      break;
    }
    if (s == SOAK_NOT_CONVERGED) ++not_converged;
    t = info.time;
    const double next_frame = double(frames.size()) * frame_dt;
    if (t >= next_frame - eps || t >= end - eps) {
      try {
        write_frame();
        const int fi = int(frames.size()) - 1;
        if (ckpt_every > 0 && fi % ckpt_every == 0) {
          size_t size = 0;
          if (soak_solver_checkpoint_size(sv.s, &size) < 0) throw std::runtime_error(soak_context_last_error(c.ctx));
          std::vector<uint8_t> blob(size);
          if (soak_solver_save_checkpoint(sv.s, blob.data(), blob.size()) < 0)
            throw std::runtime_error(soak_context_last_error(c.ctx));
          json fl = json::array();
          for (const Frame& f : frames) fl.push_back({f.time, f.count});
          write_checkpoint(out, {{"frame", fi}, {"time", t}, {"frames", fl}, {"not_converged", not_converged},
                                 {"scene", scene.path}}, blob);
        }
      } catch (const std::exception& e) {
        return error_out(kExitInput, SOAK_ERROR_IO, e.what());
      }
    }
    // progress: a bar on a terminal (4 updates a second), a line per frame otherwise
    const double w = wall();
    const bool due = tty ? w - last_report > 0.25 : frames.size() > last_frame_printed;
    const size_t of = std::max(total_frames, frames.size());  // a step longer than 1/fps shifts the frames
    if (!o.quiet && due) {
      const double done = std::min(1.0, t / end);
      const double sps = double(info.step - steps_at_start) / std::max(w, 1e-9);
      const double eta = done > 0 ? w * (1 - done) / done : 0;
      if (tty) {
        char bar[31];
        int k = int(done * 30);
        for (int i = 0; i < 30; ++i) bar[i] = i < k ? '#' : '.';
        bar[30] = 0;
        std::fprintf(stderr, "\r[%s] frame %zu/%zu  t = %.3f s  %.1f steps/s  ETA %s   ", bar, frames.size(), of, t,
                     sps, fmt_time(eta).c_str());
        last_report = w;
      } else {
        std::fprintf(stderr, "frame %zu/%zu t = %.4f s, step %llu, %.1f steps/s, ETA %s\n", frames.size(), of, t,
                     (unsigned long long)info.step, sps, fmt_time(eta).c_str());
        last_frame_printed = frames.size();
      }
    }
  }
  if (tty) std::fprintf(stderr, "\n");

  soak_solver_stats st = stats();
  const double expected = st.mass_initial + st.mass_from_nozzles - st.mass_left_domain;
  // the fluid's budget in kg, with what the cloths absorbed from it and released back
  const double drift =
      expected > 0 ? (st.mass_active + st.mass_absorbed - st.mass_released - expected) / expected : 0.0;
  const bool stable = code == 0;
  json stage = json::object();
  for (uint32_t i = 0; i < soak_stage_count(); ++i) stage[soak_stage_name(i)] = st.stage_seconds[i];
  json pins = json::array();  // per cloth: the force its pins exert, N (settled: the weight it carries)
  for (uint32_t k = 0; k < n_cloth; ++k) {
    soak_cloth_state cs;
    soak_cloth_state_init(&cs);
    soak_solver_get_cloth(sv.s, k, &cs);  // counts
    cs.capacity = cs.node_count;          // no arrays: the pin force alone
    if (soak_solver_get_cloth(sv.s, k, &cs) < 0 || std::isnan(cs.pin_force[2]))
      pins.push_back(nullptr);  // none to give (XPBD has not stepped); the summary is written whatever happened
    else
      pins.push_back({cs.pin_force[0], cs.pin_force[1], cs.pin_force[2]});
  }
  json r = {
      {"scene", scene.name},
      {"scene_file", scene.path},
      {"device", dev.name},
      {"output", writer->index_path()},
      {"steps", st.steps},
      {"frames", frames.size()},
      {"sim_time", st.time},
      {"wall_s", wall()},
      {"stage_s", stage},
      {"cloths", n_cloth},
      {"particles", {{"initial", st.particles_initial}, {"final", st.particles_active}, {"emitted", st.particles_emitted},
                     {"removed", st.particles_removed}, {"boundary", st.boundary_particles}}},
      {"mass", {{"initial", st.mass_initial}, {"final", st.mass_active}, {"from_nozzles", st.mass_from_nozzles},
                {"left_domain", st.mass_left_domain}, {"relative_drift", drift},
                // the ledger, in kg from whole quanta: fluid + in_cloth + left_domain = initial + nozzles +
                // reservoirs (net) exactly
                {"fluid", double(st.ledger_fluid) * st.ledger_quantum},
                {"in_cloth", double(st.ledger_in_cloth) * st.ledger_quantum},
                {"nozzles", double(st.ledger_from_nozzles) * st.ledger_quantum},
                {"reservoirs", st.mass_from_reservoirs},
                {"total", double(st.ledger_fluid + st.ledger_in_cloth) * st.ledger_quantum},
                {"quantum", st.ledger_quantum},
                {"ledger_exact", st.ledger_exact != 0}}},
      {"porous", {{"nodes", st.porous_nodes}, {"saturation_avg", st.saturation_avg},
                  {"saturation_max", st.saturation_max}, {"in_cloth", st.mass_in_cloth},
                  {"absorbed", st.mass_absorbed}, {"absorbed_particles", st.absorbed_particles},
                  {"released", st.mass_released}, {"particles_from_cloth", st.particles_from_cloth},
                  {"in_drops", st.mass_in_drops}}},
      {"density_error", {{"avg", st.density_error_avg}, {"max", st.density_error_max}}},
      {"iterations", {{"density_avg", st.density_iterations_avg}, {"density_max", st.density_iterations_max},
                      {"divergence_avg", st.divergence_iterations_avg},
                      {"divergence_max", st.divergence_iterations_max}}},
      {"not_converged_steps", not_converged},
      {"max_speed", st.max_speed},
      {"cloth_max_speed", st.cloth_max_speed},
      {"cloth_pin_force", pins},
      {"no_leak_corrections", st.no_leak_corrections},
      {"coupling", {{"strong", st.strong_coupling != 0}, {"trial_steps", st.coupling_trial_steps},
                    {"trial_steps_per_step", st.steps ? double(st.coupling_trial_steps) / double(st.steps) : 0.0}}},
      {"retried_steps", st.retried_steps},
      {"step_redos", st.step_redos},
      {"dt_min", st.dt_min},
      {"device_bytes", st.device_bytes},
      {"stable", stable},
      {"status", status_name},
      {"warnings", warnings.said}};
  if (!error_msg.empty()) r["error"] = error_msg;
  if (o.json) {
    std::printf("%s\n", dump(r).c_str());
  } else if (!o.quiet) {
    std::printf("%s: %llu steps, %zu frames, %.3f s simulated in %.1f s on %s -> %s\n", scene.name.c_str(),
                (unsigned long long)st.steps, frames.size(), st.time, wall(), dev.name, writer->index_path().c_str());
    std::printf("  particles %llu -> %llu (emitted %llu, removed %llu); mass drift %.2e; density error avg %.3g%%, max %.3g%%\n",
                (unsigned long long)st.particles_initial, (unsigned long long)st.particles_active,
                (unsigned long long)st.particles_emitted, (unsigned long long)st.particles_removed, drift,
                100 * st.density_error_avg, 100 * st.density_error_max);
  }
  return code;
}

}  // namespace soak_cli
