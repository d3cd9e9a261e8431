#include "stages/lifecycle.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace soak {

Lifecycle::Lifecycle(Context& ctx, Dfsph& fluid, const std::vector<EmitterSpec>& emitters, float r, float m0,
                     const float lo[3], const float hi[3])
    : ctx_(ctx),
      fluid_(fluid),
      r_(r),
      m0_(m0),
      lo_{{lo[0], lo[1], lo[2], 0.0f}},
      hi_{{hi[0], hi[1], hi[2], 0.0f}},
      emit_(ctx, "lifecycle", "lifecycle_emit"),
      flag_(ctx, "lifecycle", "lifecycle_flag"),
      gone_(ctx, "lifecycle", "lifecycle_gone"),
      scan_(ctx) {
  // an emitted particle's mass in whole quanta of the ledger (2^24 at the fluid's rest mass)
  const double k = std::round(double(m0) / fluid.quantum());
  if (!(k >= 1 && k <= 4294967295.0)) fail(SOAK_ERROR_INVALID_ARGUMENT, "emitters: the particle mass is out of range");
  quanta_each_ = cl_uint(k);
  m0_ = float(k * fluid.quantum());
  for (const EmitterSpec& e : emitters) {
    Nozzle z;
    z.spec = e;
    std::vector<Point> d = disc(e, r);
    std::vector<cl_float4> h;
    for (const Point& p : d) h.push_back(cl_float4{{p[0], p[1], p[2], 0.0f}});
    z.count = uint32_t(h.size());
    z.disc = Buffer<cl_float4>(ctx, h.size(), "lifecycle.disc");
    z.disc.write(h);
    z.travelled = 2.0 * r;  // the first disc leaves at once
    nozzles_.push_back(std::move(z));
  }
}

std::vector<Point> Lifecycle::disc(const EmitterSpec& e, float r) {
  // an orthonormal basis (a, b) of the nozzle's plane
  const double d[3] = {e.direction[0], e.direction[1], e.direction[2]};
  double t[3] = {1, 0, 0};
  if (std::fabs(d[0]) > 0.9) t[0] = 0, t[1] = 1;
  double a[3] = {d[1] * t[2] - d[2] * t[1], d[2] * t[0] - d[0] * t[2], d[0] * t[1] - d[1] * t[0]};
  const double na = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  for (double& c : a) c /= na;
  const double b[3] = {d[1] * a[2] - d[2] * a[1], d[2] * a[0] - d[0] * a[2], d[0] * a[1] - d[1] * a[0]};
  // lattice sites of spacing 2r whose particle lies within the nozzle
  const double dx = 2.0 * r, reach = std::max(0.0, double(e.radius) - r);
  // the int lattice index below stays far from overflow (solvers check disc_count first)
  if (!(reach / dx < 1e5))
    fail(SOAK_ERROR_INVALID_ARGUMENT, e.label + ": the nozzle radius " + std::to_string(e.radius) +
                                          " m is more than 1e5 particle diameters (2 fluid.particle_radius)");
  const int k = int(std::floor(reach / dx)) + 1;
  std::vector<Point> out;
  for (int j = -k; j <= k; ++j)
    for (int i = -k; i <= k; ++i) {
      const double u = i * dx, v = j * dx;
      if (u * u + v * v > reach * reach * (1 + 1e-9) && (i || j)) continue;
      out.push_back({float(u * a[0] + v * b[0]), float(u * a[1] + v * b[1]), float(u * a[2] + v * b[2])});
    }
  return out;
}

double Lifecycle::disc_count(const EmitterSpec& e, float r) {
  const double k = std::max(0.0, double(e.radius) - r) / (2.0 * r) + 1;  // lattice sites within the disc, and its rim
  return 3.14159265358979323846 * k * k;
}

double Lifecycle::discs(const EmitterSpec& e, float r, double dt_max) {
  // the jet can run one step past its window: (end - start + dt) speed / 2r discs, plus the first
  return std::floor((double(e.end) - e.start + dt_max) * e.speed / (2.0 * r)) + 2;
}

uint64_t Lifecycle::max_emitted(const std::vector<EmitterSpec>& emitters, float r, double dt_max) {
  double total = 0;
  for (const EmitterSpec& e : emitters) total += discs(e, r, dt_max) * double(disc(e, r).size());
  if (!(total < 4.0e9))
    fail(SOAK_ERROR_SCENE, "the emitters would add more than 4e9 particles over their lifetime (" +
                               std::to_string(total) + "); shorten them or give fluid.capacity");
  return uint64_t(total);
}

double Lifecycle::speed_at(double t) const {
  double v = 0;
  for (const Nozzle& z : nozzles_)
    if (t >= z.spec.start && t < z.spec.end) v = std::max<double>(v, z.spec.speed);
  return v;
}

uint32_t Lifecycle::emit(double t, double dt) {
  uint32_t added = 0;
  for (Nozzle& z : nozzles_) {
    const EmitterSpec& e = z.spec;
    if (!(t + dt > e.start && t < e.end)) continue;
    if (z.started) z.travelled += double(e.speed) * dt;
    z.started = true;
    const double dx = 2.0 * r_;
    while (z.travelled >= dx * (1 - 1e-9)) {
      const size_t n = fluid_.count();
      if (n + z.count > fluid_.capacity())
        fail(SOAK_ERROR_INVALID_ARGUMENT, e.label + ": the fluid's capacity of " + std::to_string(fluid_.capacity()) +
                                              " particles is full (fluid.capacity, or without it the blocks plus "
                                              "what the nozzles emit over their windows); raise fluid.capacity");
      const double ahead = z.travelled - dx;  // how far the disc has moved since it left
      const cl_float4 origin{{float(e.position[0] + ahead * e.direction[0]),
                              float(e.position[1] + ahead * e.direction[1]),
                              float(e.position[2] + ahead * e.direction[2]), 0.0f}};
      const cl_float4 vel{{e.speed * e.direction[0], e.speed * e.direction[1], e.speed * e.direction[2], 0.0f}};
      Dfsph::State s = fluid_.state();
      emit_.args(s.x, s.v, s.m, s.rho, s.id, s.quanta, quanta_each_, cl_uint(n), z.disc, cl_uint(z.count), origin, vel, m0_,
                 m0_ / (8.0f * r_ * r_ * r_), cl_uint(fluid_.next_id()))
          .run(z.count);
      s.attributes.append(n, z.count, {&s.x, &s.v, &s.m, &s.rho, &s.id, &s.quanta});
      quanta_added_ += uint64_t(z.count) * quanta_each_;
      fluid_.set_next_id(fluid_.next_id() + z.count);
      fluid_.set_count(n + z.count);
      added += z.count;
      z.travelled -= dx;
    }
  }
  return added;
}

uint32_t Lifecycle::remove_outside(double& mass_removed) {
  const size_t n = fluid_.count(), cap = fluid_.capacity();
  if (n == 0) return 0;
  if (keep_.size() < cap) {
    keep_ = Buffer<cl_uint>(ctx_, cap, "lifecycle.keep");
    dst_ = Buffer<cl_uint>(ctx_, cap, "lifecycle.dst");
    gone_flag_ = Buffer<cl_uint>(ctx_, cap, "lifecycle.gone");
    gdst_ = Buffer<cl_uint>(ctx_, cap, "lifecycle.gone_dst");
    gone_mass_ = Buffer<cl_float>(ctx_, cap, "lifecycle.gone_mass");
    gone_quanta_ = Buffer<cl_uint>(ctx_, cap, "lifecycle.gone_quanta");
  }
  Dfsph::State s = fluid_.state();
  flag_.args(s.x, cl_uint(n), lo_, hi_, keep_, gone_flag_).run(n);
  const uint64_t kept = scan_.sum64(keep_, n);
  if (kept == n) return 0;
  scan_.exclusive(keep_, dst_, n);
  scan_.exclusive(gone_flag_, gdst_, n);
  gone_.args(keep_, gdst_, cl_uint(n), s.m, s.quanta, gone_mass_, gone_quanta_).run(n);
  // the removed masses, compacted (few), summed in double in a fixed order:
  // the budget closes to double round-off
  for (float gm : gone_mass_.to_vector(n - kept)) mass_removed += gm;
  for (cl_uint gq : gone_quanta_.to_vector(n - kept)) quanta_removed_ += gq;  // exact, for the ledger
  s.attributes.compact(keep_, dst_, n);
  fluid_.set_count(size_t(kept));
  return uint32_t(n - kept);
}

void Lifecycle::save_section(std::vector<uint8_t>& out) const {
  for (const Nozzle& z : nozzles_) {
    bytes::put(out, z.travelled);
    bytes::put(out, uint8_t(z.started));
  }
}

void Lifecycle::load_section(const uint8_t*& p, const uint8_t* end) {
  for (Nozzle& z : nozzles_) {
    uint8_t started = 0;
    bytes::take(p, end, z.travelled);
    bytes::take(p, end, started);
    bytes::check_value(bytes::finite(z.travelled) && z.travelled >= 0 && started <= 1, "emitter state");
    z.started = started != 0;
  }
}

}  // namespace soak
