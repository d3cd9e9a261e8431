#include "pipeline/checkpoint.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"

#include <cstring>
#include <string>

namespace soak {
namespace {

struct Fnv {
  uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, size_t n) {
    const uint8_t* b = static_cast<const uint8_t*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  template <class T>
  void pod(const T& v) {
    bytes(&v, sizeof(T));
  }
  void str(const std::string& s) {
    pod(s.size());
    bytes(s.data(), s.size());
  }
};

constexpr char kMagic[8] = {'S', 'O', 'A', 'K', 'C', 'K', 'P', 'T'};
// 2: stage slots, coupling totals, the cloth's last speed; 3: total size, sections
// with their own version and CRC-64, a CRC-64 over the whole blob; 4: the
// stages' sections in plan order (core/stage.hpp), the ledger's reservoirs
constexpr uint32_t kCheckpointVersion = 4;
constexpr size_t kHeader = 8 + 4 + 8 + 8;  // magic, version, total size, scene fingerprint

}  // namespace

uint64_t fingerprint(const SceneSpec& s) {
  Fnv f;
  f.pod(s.gravity);
  f.pod(s.domain_min);
  f.pod(s.domain_max);
  f.pod(s.dt);
  f.pod(s.cfl);
  f.pod(s.has_fluid);
  const FluidSpec& x = s.fluid;
  f.pod(x.divergence_solve);
  f.pod(x.warm_start);
  for (float v : {x.radius, x.rest_density, x.density_tolerance, x.divergence_tolerance, x.xsph, x.viscosity, x.surface_tension,
                  x.adhesion, x.boundary_viscosity, x.boundary_spacing, x.max_speed})
    f.pod(v);
  for (uint32_t v : {x.min_iterations, x.max_iterations, x.capacity, x.max_unconverged_steps}) f.pod(v);
  if (x.divergence_rate != 0) f.pod(x.divergence_rate);  // only when set: older checkpoints keep their fingerprint
  // later options only when set, each after a tag of its own (untagged floats back to back would
  // hash two scenes that differ in which option holds a value alike)
  if (x.projected_jacobi != 0) f.pod(bytes::tag("PJAC")), f.pod(x.projected_jacobi);
  if (x.warm_start_scale != 0.5f) f.pod(bytes::tag("WSTS")), f.pod(x.warm_start_scale);
  for (const BlockSpec& b : s.blocks) f.pod(b.min), f.pod(b.max), f.pod(b.velocity);
  for (const BoundarySpec& b : s.boundaries) {
    f.pod(b.shape), f.pod(b.container), f.pod(b.min), f.pod(b.max), f.pod(b.center), f.pod(b.radius);
    f.pod(b.origin), f.pod(b.u), f.pod(b.v);
    f.bytes(b.vertices.data(), b.vertices.size() * sizeof(Vec3f));
    f.bytes(b.triangles.data(), b.triangles.size() * sizeof(b.triangles[0]));
  }
  for (const EmitterSpec& e : s.emitters)
    f.pod(e.position), f.pod(e.direction), f.pod(e.radius), f.pod(e.speed), f.pod(e.start), f.pod(e.end);
  for (const ClothSpec& c : s.cloths) {
    f.pod(c.integrator), f.pod(c.grid), f.pod(c.origin), f.pod(c.u), f.pod(c.v), f.pod(c.nu), f.pod(c.nv);
    f.bytes(c.vertices.data(), c.vertices.size() * sizeof(Vec3f));
    f.bytes(c.triangles.data(), c.triangles.size() * sizeof(c.triangles[0]));
    for (float v : {c.areal_density, c.k_stretch, c.k_shear, c.k_bend, c.spring_damping, c.air_damping, c.thickness,
                    c.friction, c.self_distance})
      f.pod(v);
    f.pod(c.substeps), f.pod(c.xpbd_iterations), f.pod(c.pin_preset), f.pod(c.pin_box), f.pod(c.pin_box_min),
        f.pod(c.pin_box_max), f.pod(c.coupling);
    f.bytes(c.pins.data(), c.pins.size() * sizeof(uint32_t));
    for (const PinMotionSpec& m : c.pin_motion) f.pod(m.start), f.pod(m.end), f.pod(m.velocity);  // none: as before
    f.pod(c.porous.on);
    const PorousSpec& q = c.porous;
    for (float v : {q.thickness, q.pore_fraction, q.k_d, q.drift_speed, q.initial_saturation, q.k_a, q.s_max, q.k_p,
                    q.min_mass})
      f.pod(v);
    f.pod(q.absorb_side), f.pod(q.capacity_mode);
    for (const ReservoirSpec& r : q.reservoirs) f.pod(r.min), f.pod(r.max), f.pod(r.saturation);
    // only when on: a scene without emission keeps the fingerprint it had before emission existed
    if (q.emission) f.pod(q.emission), f.pod(q.cone_angle), f.pod(q.max_mass), f.pod(q.fresh_steps);
    if (q.permeability > 0) f.pod(q.permeability), f.pod(q.viscosity);
    if (q.wet_contact)
      f.pod(q.wet_contact), f.pod(q.friction_wet), f.pod(q.wet_half), f.pod(q.adhesion), f.pod(q.adhesion_reach);
  }
  if (s.cloth_contact > 0) f.pod(bytes::tag("CCON")), f.pod(s.cloth_contact);  // only when on, tagged
  return f.h;
}

namespace checkpoint {
using namespace bytes;

std::vector<uint8_t> begin(uint64_t fingerprint) {
  std::vector<uint8_t> out(kMagic, kMagic + 8);
  put(out, kCheckpointVersion);
  put(out, uint64_t(0));  // total size, filled in by finish
  put(out, fingerprint);
  return out;
}

void finish(std::vector<uint8_t>& out) {
  const uint64_t total = out.size() + sizeof(uint64_t);
  std::memcpy(out.data() + 12, &total, sizeof total);
  put(out, crc64(out.data(), out.size()));
}

const uint8_t* open(const uint8_t* data, size_t size, uint64_t fingerprint, const uint8_t*& p) {
  p = data;
  const uint8_t* end = data + size;
  if (size < 8 || std::memcmp(p, kMagic, 8) != 0) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: not a soak checkpoint");
  p += 8;
  uint32_t version = 0;
  uint64_t total = 0, fp = 0, crc = 0;
  take(p, end, version);
  if (version != kCheckpointVersion)
    fail(SOAK_ERROR_VERSION_MISMATCH, "checkpoint: format " + std::to_string(version) + ", this library reads " +
                                          std::to_string(kCheckpointVersion));
  take(p, end, total);
  if (size < total || total < kHeader + sizeof crc) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
  if (size > total) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: trailing bytes");
  end = data + size - sizeof crc;  // the whole blob's checksum follows the sections
  std::memcpy(&crc, end, sizeof crc);
  if (crc != crc64(data, size - sizeof crc)) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: damaged (checksum mismatch)");
  take(p, end, fp);
  if (fp != fingerprint) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: made from a different scene");
  return end;
}

}  // namespace checkpoint
}  // namespace soak
