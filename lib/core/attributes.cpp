#include "core/attributes.hpp"

#include "core/bytes.hpp"
#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace soak {

Attributes::Attributes(Context& ctx) : ctx_(ctx) {}

size_t Attributes::element_size(AttributeType t) {
  switch (t) {
    case AttributeType::Float: return sizeof(cl_float);
    case AttributeType::Float4: return sizeof(cl_float4);
    case AttributeType::Uint: return sizeof(cl_uint);
  }
  return 0;
}

Attributes::Entry& Attributes::add(const AttributeSpec& s, AttributeType t) {
  if (capacity_) fail(SOAK_ERROR_INTERNAL, std::string("attribute '") + s.name + "' added after allocation");
  for (const auto& e : entries_)
    if (std::strcmp(e->spec.name, s.name) == 0)
      fail(SOAK_ERROR_INTERNAL, std::string("attribute '") + s.name + "' registered twice");
  if (s.type != t) fail(SOAK_ERROR_INTERNAL, std::string("attribute '") + s.name + "': type mismatch");
  entries_.push_back(std::make_unique<Entry>());
  entries_.back()->spec = s;
  return *entries_.back();
}

Buffer<cl_float>& Attributes::add_float(const AttributeSpec& s) { return add(s, AttributeType::Float).f; }
Buffer<cl_float4>& Attributes::add_float4(const AttributeSpec& s) { return add(s, AttributeType::Float4).f4; }
Buffer<cl_uint>& Attributes::add_uint(const AttributeSpec& s) { return add(s, AttributeType::Uint).u; }

void Attributes::allocate(size_t capacity) {
  const size_t cap = std::max<size_t>(capacity, 1);
  for (auto& e : entries_) {
    switch (e->spec.type) {
      case AttributeType::Float: e->f = Buffer<cl_float>(ctx_, cap, e->spec.name); break;
      case AttributeType::Float4: e->f4 = Buffer<cl_float4>(ctx_, cap, e->spec.name); break;
      case AttributeType::Uint: e->u = Buffer<cl_uint>(ctx_, cap, e->spec.name); break;
    }
  }
  scratch_f_ = Buffer<cl_float>(ctx_, cap, "attributes.scratch_float");
  scratch_f4_ = Buffer<cl_float4>(ctx_, cap, "attributes.scratch_float4");
  scratch_u_ = Buffer<cl_uint>(ctx_, cap, "attributes.scratch_uint");
  capacity_ = cap;
}

void Attributes::grow(size_t capacity, size_t n) {
  if (capacity <= capacity_) return;
  if (n > capacity_) fail(SOAK_ERROR_INTERNAL, "attributes: count beyond capacity");
  auto regrow = [&](auto& b, const char* name) {
    std::decay_t<decltype(b)> bigger(ctx_, capacity, name);
    bigger.copy_from(b, n);
    b.swap(bigger);
  };
  for (auto& e : entries_) {
    switch (e->spec.type) {
      case AttributeType::Float: regrow(e->f, e->spec.name); break;
      case AttributeType::Float4: regrow(e->f4, e->spec.name); break;
      case AttributeType::Uint: regrow(e->u, e->spec.name); break;
    }
  }
  scratch_f_ = Buffer<cl_float>(ctx_, capacity, "attributes.scratch_float");
  scratch_f4_ = Buffer<cl_float4>(ctx_, capacity, "attributes.scratch_float4");
  scratch_u_ = Buffer<cl_uint>(ctx_, capacity, "attributes.scratch_uint");
  capacity_ = capacity;
}

void Attributes::compact(const Buffer<cl_uint>& keep, const Buffer<cl_uint>& dst, size_t n) {
  if (n == 0) return;
  if (!compact_built_) {  // built at the first compaction: a closed scene never needs the program
    compact_f_ = Kernel(ctx_, "attributes", "attributes_compact_float");
    compact_f4_ = Kernel(ctx_, "attributes", "attributes_compact_float4");
    compact_u_ = Kernel(ctx_, "attributes", "attributes_compact_uint");
    compact_built_ = true;
  }
  for (auto& e : entries_) {
    switch (e->spec.type) {
      case AttributeType::Float:
        compact_f_.args(keep, dst, cl_uint(n), e->f, scratch_f_).run(n);
        e->f.swap(scratch_f_);
        break;
      case AttributeType::Float4:
        compact_f4_.args(keep, dst, cl_uint(n), e->f4, scratch_f4_).run(n);
        e->f4.swap(scratch_f4_);
        break;
      case AttributeType::Uint:
        compact_u_.args(keep, dst, cl_uint(n), e->u, scratch_u_).run(n);
        e->u.swap(scratch_u_);
        break;
    }
  }
}

void Attributes::append(size_t n, size_t k, const std::vector<const void*>& written) {
  if (k == 0) return;
  if (n + k > capacity_) fail(SOAK_ERROR_INTERNAL, "attributes: append beyond capacity");
  for (auto& e : entries_) {
    const void* b = e->spec.type == AttributeType::Float    ? static_cast<const void*>(&e->f)
                    : e->spec.type == AttributeType::Float4 ? static_cast<const void*>(&e->f4)
                                                            : static_cast<const void*>(&e->u);
    if (std::find(written.begin(), written.end(), b) != written.end()) continue;
    const float v = e->spec.fresh;
    switch (e->spec.type) {
      case AttributeType::Float: e->f.fill(v, k, n); break;
      case AttributeType::Float4: e->f4.fill(cl_float4{{v, v, v, 0.0f}}, k, n); break;
      case AttributeType::Uint: e->u.fill(cl_uint(v), k, n); break;
    }
  }
}

void Attributes::mark(size_t n) {
  if (start_capacity_ != capacity_) {
    for (auto& e : entries_) {
      if (!e->spec.saved) continue;
      switch (e->spec.type) {
        case AttributeType::Float: e->start_f = Buffer<cl_float>(ctx_, capacity_, "attributes.step_start"); break;
        case AttributeType::Float4: e->start_f4 = Buffer<cl_float4>(ctx_, capacity_, "attributes.step_start"); break;
        case AttributeType::Uint: e->start_u = Buffer<cl_uint>(ctx_, capacity_, "attributes.step_start"); break;
      }
    }
    start_capacity_ = capacity_;
  }
  if (n == 0) return;
  for (auto& e : entries_) {
    if (!e->spec.saved) continue;
    switch (e->spec.type) {
      case AttributeType::Float: e->start_f.copy_from(e->f, n); break;
      case AttributeType::Float4: e->start_f4.copy_from(e->f4, n); break;
      case AttributeType::Uint: e->start_u.copy_from(e->u, n); break;
    }
  }
}

void Attributes::restore(size_t n) {
  if (n == 0) return;
  if (start_capacity_ != capacity_) fail(SOAK_ERROR_INTERNAL, "attributes: no step start to restore");
  for (auto& e : entries_) {
    if (!e->spec.saved) continue;
    switch (e->spec.type) {
      case AttributeType::Float: e->f.copy_from(e->start_f, n); break;
      case AttributeType::Float4: e->f4.copy_from(e->start_f4, n); break;
      case AttributeType::Uint: e->u.copy_from(e->start_u, n); break;
    }
  }
}

void Attributes::save(std::vector<uint8_t>& out, size_t n) const {
  for (const auto& e : entries_) {
    if (!e->spec.saved) continue;
    switch (e->spec.type) {
      case AttributeType::Float: bytes::put_buffer(out, e->f, n); break;
      case AttributeType::Float4: bytes::put_buffer(out, e->f4, n); break;
      case AttributeType::Uint: bytes::put_buffer(out, e->u, n); break;
    }
  }
}

namespace {
bool satisfies(float v, AttributeCheck c) {
  switch (c) {
    case AttributeCheck::None: return true;
    case AttributeCheck::Finite: return std::isfinite(v);
    case AttributeCheck::Positive: return std::isfinite(v) && v > 0.0f;
    case AttributeCheck::NonNegative: return std::isfinite(v) && v >= 0.0f;
  }
  return false;
}
}  // namespace

Attributes::Staged Attributes::stage(const uint8_t*& p, const uint8_t* end, size_t n) const {
  Staged s;
  s.n = n;
  s.bytes.resize(entries_.size());
  for (size_t a = 0; a < entries_.size(); ++a) {
    const AttributeSpec& spec = entries_[a]->spec;
    if (!spec.saved) continue;
    const size_t size = element_size(spec.type);
    if (size_t(end - p) / size < n) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: truncated");
    s.bytes[a].resize(n * size);
    bytes::take_raw(p, end, s.bytes[a].data(), n * size);
    if (spec.check == AttributeCheck::None) continue;
    if (spec.type == AttributeType::Uint) {  // Positive: > 0; the others hold for every uint
      if (spec.check != AttributeCheck::Positive) continue;
      for (size_t i = 0; i < n; ++i) {
        cl_uint v;
        std::memcpy(&v, s.bytes[a].data() + i * sizeof v, sizeof v);
        if (v == 0) bytes::check_value(false, (std::string(spec.name) + " of particle " + std::to_string(i)).c_str());
      }
      continue;
    }
    const float* f = reinterpret_cast<const float*>(s.bytes[a].data());
    const size_t lanes = spec.type == AttributeType::Float4 ? 4 : 1;
    for (size_t i = 0; i < n; ++i)
      for (size_t c = 0; c < std::min<size_t>(lanes, 3); ++c) {
        float v;
        std::memcpy(&v, f + i * lanes + c, sizeof v);
        if (!satisfies(v, spec.check))
          bytes::check_value(false, (std::string(spec.name) + " of particle " + std::to_string(i)).c_str());
      }
  }
  return s;
}

std::vector<cl_uint> Attributes::Staged::uints(const Attributes& a, const char* name) const {
  for (size_t i = 0; i < a.entries_.size(); ++i)
    if (std::strcmp(a.entries_[i]->spec.name, name) == 0 && a.entries_[i]->spec.type == AttributeType::Uint) {
      std::vector<cl_uint> out(n);
      if (n) std::memcpy(out.data(), bytes[i].data(), n * sizeof(cl_uint));
      return out;
    }
  fail(SOAK_ERROR_INTERNAL, std::string("attributes: no uint attribute '") + name + "'");
}

void Attributes::commit(const Staged& s) {
  if (s.n > capacity_) fail(SOAK_ERROR_INVALID_ARGUMENT, "checkpoint: more particles than the solver holds");
  for (size_t a = 0; a < entries_.size(); ++a) {
    Entry& e = *entries_[a];
    if (!e.spec.saved || s.n == 0) continue;
    switch (e.spec.type) {
      case AttributeType::Float: e.f.write(reinterpret_cast<const cl_float*>(s.bytes[a].data()), s.n); break;
      case AttributeType::Float4: e.f4.write(reinterpret_cast<const cl_float4*>(s.bytes[a].data()), s.n); break;
      case AttributeType::Uint: e.u.write(reinterpret_cast<const cl_uint*>(s.bytes[a].data()), s.n); break;
    }
  }
}

}  // namespace soak
