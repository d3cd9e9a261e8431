// soak command-line tool, written against the public C API only.
#include "cpu_neighbors.hpp"
#include "run.hpp"

#include <soak/soak.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

const char* type_name(soak_device_type t) {
  switch (t) {
    case SOAK_DEVICE_TYPE_CPU: return "CPU";
    case SOAK_DEVICE_TYPE_GPU: return "GPU";
    case SOAK_DEVICE_TYPE_ACCELERATOR: return "accelerator";
    default: return "other";
  }
}

int fail(soak_status s, const std::string& msg) {
  std::fprintf(stderr, "soak: %s: %s\n", soak_status_name(s), msg.c_str());
  return 1;
}

int cmd_devices(bool json) {
  char err[1024];
  uint32_t count = 0;
  soak_status s = soak_devices_list(nullptr, 0, &count, err, sizeof err);
  if (s < 0) return fail(s, err);
  std::vector<soak_device_info> infos(count);
  for (auto& i : infos) soak_device_info_init(&i);
  s = soak_devices_list(infos.data(), count, &count, err, sizeof err);
  if (s < 0) return fail(s, err);
  if (json) {
    nlohmann::json arr = nlohmann::json::array();
    for (const auto& d : infos)
      arr.push_back({{"index", d.index}, {"platform_index", d.platform_index}, {"type", type_name(d.type)},
                     {"name", d.name}, {"vendor", d.vendor}, {"platform", d.platform},
                     {"compute_units", d.compute_units}, {"global_memory_bytes", d.global_memory_bytes},
                     {"max_allocation_bytes", d.max_allocation_bytes}, {"local_memory_bytes", d.local_memory_bytes},
                     {"max_work_group_size", d.max_work_group_size}, {"clock_mhz", d.clock_mhz},
                     {"opencl_version", d.opencl_version}, {"opencl_c_version", d.opencl_c_version},
                     {"driver_version", d.driver_version}});
    std::printf("%s\n", arr.dump(2).c_str());
    return 0;
  }
  if (count == 0) {
    std::printf("no OpenCL device found (install an ICD, e.g. pocl-opencl-icd)\n");
    return 1;
  }
  std::printf("%-3s %-5s %-48s %-30s %4s %10s  %-18s %s\n", "#", "type", "name", "platform", "CUs", "memory",
              "OpenCL", "driver");
  for (const auto& d : infos) {
    char mem[32];
    std::snprintf(mem, sizeof mem, "%.1f GiB", double(d.global_memory_bytes) / (1024.0 * 1024.0 * 1024.0));
    std::printf("%-3u %-5s %-48.48s %-30.30s %4u %10s  %-18.18s %s\n", d.index, type_name(d.type), d.name,
                d.platform, d.compute_units, mem, d.opencl_version, d.driver_version);
  }
  return 0;
}

// A block of particles on a jittered lattice of spacing 2r with h = 4r (about
// 30 neighbours each, as in SPH), in the lower half of a taller domain.
struct Block {
  std::vector<float> xyz;
  float lo[3], hi[3], h;
};

Block make_block(uint32_t n, float r) {
  Block b;
  const float dx = 2.0f * r;
  b.h = 4.0f * r;
  uint32_t side = std::max<uint32_t>(1, uint32_t(std::ceil(std::cbrt(double(n)))));
  std::mt19937 rng(12345);
  std::uniform_real_distribution<float> jitter(-0.1f * dx, 0.1f * dx);
  b.xyz.reserve(size_t(n) * 3);
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t x = i % side, y = (i / side) % side, z = i / (side * side);
    b.xyz.push_back((float(x) + 0.5f) * dx + jitter(rng));
    b.xyz.push_back((float(y) + 0.5f) * dx + jitter(rng));
    b.xyz.push_back((float(z) + 0.5f) * dx + jitter(rng));
  }
  float ext = float(side) * dx;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = 0.0f;
    b.hi[a] = ext;
  }
  b.hi[2] = 2.0f * ext;  // empty upper half, as above a dam break
  return b;
}

template <class F>
double seconds(F&& f) {
  auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

int cmd_bench_neighbors(uint32_t n, const std::string& device, uint32_t reps, bool json) {
  soak_context_desc desc;
  soak_context_desc_init(&desc);
  desc.device = device.empty() ? nullptr : device.c_str();
  soak_context* ctx = nullptr;
  soak_status s = soak_context_create(&desc, &ctx);
  if (s < 0) {
    int rc = fail(s, soak_context_last_error(ctx));
    soak_context_destroy(ctx);
    return rc;
  }
  soak_device_info dev;
  soak_device_info_init(&dev);
  soak_context_device(ctx, &dev);

  const float r = 0.005f;
  Block b = make_block(n, r);
  std::vector<float> density(n);
  soak_neighbor_bench_desc bd;
  soak_neighbor_bench_desc_init(&bd);
  bd.count = n;
  bd.positions = b.xyz.data();
  bd.support_radius = b.h;
  bd.mass = 1000.0f * (2 * r) * (2 * r) * (2 * r);
  for (int a = 0; a < 3; ++a) {
    bd.domain_min[a] = b.lo[a];
    bd.domain_max[a] = b.hi[a];
  }
  bd.repetitions = reps;
  bd.density_out = density.data();
  soak_neighbor_bench_result res;
  soak_neighbor_bench_result_init(&res);
  s = soak_bench_neighbors(ctx, &bd, &res);
  if (s < 0) {
    int rc = fail(s, soak_context_last_error(ctx));
    soak_context_destroy(ctx);
    return rc;
  }
  soak_context_destroy(ctx);

  // The CPU baseline on the same particles, in the same run.
  soak_cli::CpuNeighborSearch cpu(b.lo, b.hi, b.h);
  std::vector<float> cpu_density;
  cpu.rebuild(b.xyz);
  cpu.pass(bd.mass, cpu_density);  // warm-up
  std::vector<double> cr, cp;
  for (uint32_t i = 0; i < res.repetitions; ++i) {
    cr.push_back(seconds([&] { cpu.rebuild(b.xyz); }));
    cp.push_back(seconds([&] { cpu.pass(bd.mass, cpu_density); }));
  }
  double max_rel = 0.0;
  for (uint32_t i = 0; i < n; ++i)
    max_rel = std::max(max_rel, std::fabs(double(density[i]) - cpu_density[i]) / std::max(1e-30, double(cpu_density[i])));
  int threads = 1;
#ifdef _OPENMP
  threads = omp_get_max_threads();
#endif
  double cpu_rebuild = median(cr), cpu_pass = median(cp);
  if (json) {
    nlohmann::json j = {{"n", n},
                        {"device", dev.name},
                        {"device_type", type_name(dev.type)},
                        {"platform", dev.platform},
                        {"repetitions", res.repetitions},
                        {"rebuild_s", res.rebuild_s},
                        {"pass_s", res.pass_s},
                        {"list_build_s", res.list_build_s},
                        {"list_pass_s", res.list_pass_s},
                        {"cpu_rebuild_s", cpu_rebuild},
                        {"cpu_pass_s", cpu_pass},
                        {"cpu_threads", threads},
                        {"cells", res.cells},
                        {"key_bits", res.key_bits},
                        {"neighbors_per_particle", n ? double(res.neighbor_pairs) / n : 0.0},
                        {"device_bytes", res.device_bytes},
                        {"max_rel_diff_vs_cpu", max_rel}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("neighbour search, %u particles (h = 4r, spacing 2r, %.1f neighbours each), %u cells, %u-bit keys\n",
                n, n ? double(res.neighbor_pairs) / n : 0.0, res.cells, res.key_bits);
    std::printf("  device %-40.40s rebuild %9.3f ms   pass %9.3f ms   lists %9.3f ms + pass %9.3f ms\n", dev.name,
                1e3 * res.rebuild_s, 1e3 * res.pass_s, 1e3 * res.list_build_s, 1e3 * res.list_pass_s);
    std::printf("  CPU (%2d OpenMP threads)                        rebuild %9.3f ms   pass %9.3f ms\n", threads,
                1e3 * cpu_rebuild, 1e3 * cpu_pass);
    std::printf("  ratio CPU/device: rebuild %.2fx, pass %.2fx; max relative difference %.2e; device memory %.1f B/particle\n",
                cpu_rebuild / res.rebuild_s, cpu_pass / res.pass_s, max_rel, n ? double(res.device_bytes) / n : 0.0);
  }
  return max_rel < 1e-4 ? 0 : fail(SOAK_ERROR_NUMERICAL, "device and CPU densities disagree");
}

// Option checks with the messages of this tool (CLI11's print the bounds in
// full and call a word that is no number "not in range"); they see the text
// before it is converted.
CLI::Validator number_at_least(double lo, const char* what) {
  return CLI::Validator(
      [lo, what](std::string& t) -> std::string {
        char* end = nullptr;
        const double x = std::strtod(t.c_str(), &end);
        if (t.empty() || *end || !std::isfinite(x) || x < lo)
          return std::string("expected ") + what + ", found '" + t + "'";
        return "";
      },
      what);
}
CLI::Validator whole_number(long long lo, long long hi) {
  const std::string what = "a whole number from " + std::to_string(lo) + " to " + std::to_string(hi);
  return CLI::Validator(
      [lo, hi, what](std::string& t) -> std::string {
        char* end = nullptr;
        errno = 0;
        const long long x = std::strtoll(t.c_str(), &end, 10);
        if (t.empty() || *end || errno || x < lo || x > hi) return "expected " + what + ", found '" + t + "'";
        return "";
      },
      what);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"soak: liquid soaking into cloth, simulated with OpenCL"};
  app.set_version_flag("--version", std::string(soak_version_string()));
  app.require_subcommand(1);

  bool json = false;
  auto* devices = app.add_subcommand("devices", "List every OpenCL device");
  devices->add_flag("--json", json, "Print JSON");

  auto* bench = app.add_subcommand("bench", "Benchmarks");
  bench->require_subcommand(1);
  auto* neighbors = bench->add_subcommand("neighbors", "Neighbour search: rebuild and density-like pass, device vs CPU");
  uint32_t n = 100000, reps = 5;
  std::string device;
  neighbors->add_option("--n", n, "Particles")->check(whole_number(0, 50000000));
  neighbors->add_option("--device", device, "Device: index, gpu, cpu or a name substring (default: SOAK_DEVICE)");
  neighbors->add_option("--reps", reps, "Timed repetitions (median)")->check(whole_number(1, 1000));
  neighbors->add_flag("--json", json, "Print one JSON object");

  soak_cli::RunOptions ro;
  auto* run = app.add_subcommand("run", "Run a scene file, writing HDF5 + XDMF (open the .xdmf in ParaView)");
  run->add_option("scene", ro.scene, "Scene file (JSON, docs/scene-format.md)")->required();
  run->add_option("--out", ro.out, "Output directory (default: out/<scene name>)");
  run->add_option("--device", ro.device, "Device: index, gpu, cpu or a name substring (default: SOAK_DEVICE)");
  run->add_option("--set", ro.sets, "Override a scene value: key.path=value (repeatable)");
  auto* end_opt = run->add_option("--end", ro.end, "Simulated end time, s (default: the scene's run.end)")
                      ->check(number_at_least(0, "a finite number of seconds >= 0"));
  run->add_option("--frames", ro.frames, "Output frames to simulate (end = frames / fps)")
      ->check(whole_number(0, 1000000000))
      ->excludes(end_opt);
  run->add_option("--checkpoint-every", ro.checkpoint_every, "Write a checkpoint every K frames (0: none)")
      ->check(whole_number(0, 1000000000));
  run->add_option("--resume", ro.resume, "Continue the run whose output (and checkpoint) is in this directory");
  run->add_flag("--json", ro.json, "Print one JSON object with the run's numbers at the end");
  run->add_flag("--quiet", ro.quiet, "No progress output");

  // Every command-line error exits with 1 (docs/testing.md), not CLI11's own codes.
  const std::string first = argc > 1 ? argv[1] : "";
  if (!first.empty() && first[0] != '-' && first != "run" && first != "devices" && first != "bench") {
    std::fprintf(stderr, "soak: unknown command '%s' (commands: run, devices, bench; see soak --help)\n", argv[1]);
    return 1;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version
    // soak run reports as it does for a bad scene: "soak run: STATUS: ...",
    // and with --json one JSON object on stdout
    const bool is_run = first == "run";
    const std::string msg = std::string(e.what()) + " (see soak " + (is_run ? "run " : "") + "--help)";
    std::fprintf(stderr, "soak%s: %s\n", is_run ? " run: SOAK_ERROR_INVALID_ARGUMENT" : "", msg.c_str());
    if (is_run && std::find(argv + 1, argv + argc, std::string("--json")) != argv + argc)
      std::printf("%s\n", nlohmann::json{{"scene", ro.scene}, {"status", "SOAK_ERROR_INVALID_ARGUMENT"}, {"error", msg},
                                          {"stable", false}}
                              .dump(2, ' ', false, nlohmann::json::error_handler_t::replace)
                              .c_str());
    return 1;
  }
  try {
    if (run->parsed()) return soak_cli::run_scene(ro);
    if (devices->parsed()) return cmd_devices(json);
    if (neighbors->parsed()) return cmd_bench_neighbors(n, device, reps, json);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "soak: %s\n", e.what());
    return 1;
  }
  return 2;
}
