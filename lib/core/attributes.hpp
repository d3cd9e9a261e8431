// The per-particle arrays of one particle set, listed once.  Every pass that
// touches all of a particle iterates this list: the re-sort, the compaction
// (a particle leaves), the append (a particle arrives), the checkpoint, the
// step's start kept for redos, and growth of the capacity.  Adding an
// attribute is one add() line; nothing else names it unless a kernel reads it.
#pragma once

#include "core/buffer.hpp"
#include "core/cl.hpp"
#include "core/kernel.hpp"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace soak {

enum class AttributeType : uint32_t { Float = 0, Float4 = 1, Uint = 2 };

// What a loaded value must satisfy (checked before any is used).
enum class AttributeCheck : uint32_t { None = 0, Finite = 1, Positive = 2, NonNegative = 3 };

struct AttributeSpec {
  const char* name;           // a literal: it names the buffer in memory messages
  AttributeType type;
  bool sorted = true;         // follows the neighbour search's order (gathered every step)
  bool saved = true;          // in the checkpoint and in a step's start
  AttributeCheck check = AttributeCheck::Finite;  // floats: finite at least; Uint: none
  float fresh = 0.0f;         // a new particle's value, where its emitter does not write one
};

class Attributes {
 public:
  explicit Attributes(Context& ctx);

  // Registration (any time before allocate()); the buffer reference stays
  // valid for the registry's lifetime (allocate and swaps change contents only).
  Buffer<cl_float>& add_float(const AttributeSpec& s);
  Buffer<cl_float4>& add_float4(const AttributeSpec& s);
  Buffer<cl_uint>& add_uint(const AttributeSpec& s);

  size_t count() const { return entries_.size(); }
  const AttributeSpec& spec(size_t i) const { return entries_.at(i)->spec; }
  size_t capacity() const { return capacity_; }

  // Every attribute and its scratch at `capacity` elements (contents lost).
  void allocate(size_t capacity);
  // A larger capacity for every attribute together, keeping [0, n).
  void grow(size_t capacity, size_t n);

  // Re-sort: every sorted attribute b becomes gather(b) through the caller's
  // permutation; gather(src, dst) is called once per attribute with a typed
  // scratch buffer as dst.
  template <class G>
  void resort(G&& gather) {
    for (auto& e : entries_) {
      if (!e->spec.sorted) continue;
      switch (e->spec.type) {
        case AttributeType::Float: gather(e->f, scratch_f_), e->f.swap(scratch_f_); break;
        case AttributeType::Float4: gather(e->f4, scratch_f4_), e->f4.swap(scratch_f4_); break;
        case AttributeType::Uint: gather(e->u, scratch_u_), e->u.swap(scratch_u_); break;
      }
    }
  }

  // Compaction: particle i < n with keep_i = 1 moves to slot dst_i (dst the
  // exclusive scan of keep), order kept, in every attribute.
  void compact(const Buffer<cl_uint>& keep, const Buffer<cl_uint>& dst, size_t n);
  // Append: particles [n, n + k) get each attribute's fresh value, except
  // the attributes in `written` (their emitter's kernel writes them).
  void append(size_t n, size_t k, const std::vector<const void*>& written);

  // The step's start (saved attributes), kept on the device for a redo.
  void mark(size_t n);
  void restore(size_t n);

  // Checkpoint: the saved attributes' first n values, in registration order.
  void save(std::vector<uint8_t>& out, size_t n) const;
  // Reads and checks every saved attribute (AttributeSpec::check) before any
  // buffer changes; commit() then writes them.  Staged::uints(name) lets the
  // caller check ids.
  struct Staged {
    size_t n = 0;
    std::vector<std::vector<uint8_t>> bytes;  // per attribute (empty: not saved)
    std::vector<cl_uint> uints(const Attributes& a, const char* name) const;
  };
  Staged stage(const uint8_t*& p, const uint8_t* end, size_t n) const;
  void commit(const Staged& s);

 private:
  struct Entry {
    AttributeSpec spec;
    Buffer<cl_float> f, start_f;
    Buffer<cl_float4> f4, start_f4;
    Buffer<cl_uint> u, start_u;
  };
  static size_t element_size(AttributeType t);
  Entry& add(const AttributeSpec& s, AttributeType t);
  Context& ctx_;
  std::vector<std::unique_ptr<Entry>> entries_;
  size_t capacity_ = 0, start_capacity_ = 0;
  Buffer<cl_float> scratch_f_;
  Buffer<cl_float4> scratch_f4_;
  Buffer<cl_uint> scratch_u_;
  Kernel compact_f_, compact_f4_, compact_u_;
  bool compact_built_ = false;
};

}  // namespace soak
