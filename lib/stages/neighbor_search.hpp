// Neighbour search stage: sorting-based, several point sets on one grid,
// queried against each other (fluid-fluid, fluid-boundary, ...).
//
// Per update of a set: cell key per particle (Z-order, clamped into the grid)
// -> stable radix sort -> reorder of positions -> occupied cells compacted ->
// for every linked pair (query, target), per query cell the index ranges of
// its 27 neighbour cells in the target.  Memory is O(particles): only occupied
// cells are stored, however large the declared domain.
#pragma once

#include "core/stage.hpp"
#include "core/buffer.hpp"
#include "core/kernel.hpp"
#include "core/scan.hpp"
#include "core/sort.hpp"

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace soak {

struct Grid {
  float origin[3];
  float domain_max[3];
  float cell;         // cell edge = support radius h
  uint32_t dims[3];   // cells per axis
  uint32_t bits[3];   // key bits per axis
  uint32_t key_bits;  // bits[0] + bits[1] + bits[2] <= 32
  uint32_t masks[3];  // key bit positions of each axis
  // spread[(axis * 4 + byte) * 256 + v]: key bits of value v in that byte of the axis coordinate
  std::vector<uint32_t> spread;
};

// Host twin of soak_cell_key (cl/common.h), for tests and tools.
uint32_t cell_key(const Grid& g, const uint32_t c[3]);

// Validates the domain and h (finite, h > 0, min < max, at most 2^32 cells)
// and throws SOAK_ERROR_INVALID_ARGUMENT with the reason.
Grid make_grid(const float domain_min[3], const float domain_max[3], float h);

// One point set's sorted state.  Buffers are sized to the set's capacity.
struct PointSet {
  std::string name;
  size_t count = 0;
  uint64_t generation = 0;  // update() count; 0 = never updated
  Buffer<cl_uint> keys, perm;  // sorted cell keys; perm[i] = user index of sorted i
  Buffer<cl_float4> sorted_pos;
  Buffer<cl_uint> heads, scanned, particle_cell;
  Buffer<cl_uint> cell_key;        // occupied cells, ascending key
  Buffer<cl_uint2> cell_range;     // [first, one past last) sorted index
  size_t cells = 0;                // occupied cells
  Buffer<cl_uint> hash;            // 2^hash_bits slots: cell index or 0xFFFFFFFF
  cl_uint hash_bits = 0;
  Buffer<cl_uint> flags;            // user order: 0 inside, 1 outside, 2 non-finite
};

struct NeighborLists {
  Buffer<cl_uint> offsets;  // query count + 1, sorted query order
  Buffer<cl_uint> indices;  // sorted target indices
  size_t total = 0;
  uint64_t q_generation = 0, t_generation = 0;  // the set states they were built from
};

struct DomainReport {
  uint32_t outside = 0;     // finite but outside the declared domain (clamped)
  uint32_t non_finite = 0;  // NaN or inf coordinates (no neighbours)
};

class NeighborSearch : public Stage {
 public:
  const char* name() const override { return "neighbor_search"; }
  NeighborSearch(Context& ctx, const Grid& grid);

  const Grid& grid() const { return grid_; }
  size_t add_set(const std::string& name);
  PointSet& set(size_t s) { return sets_.at(s); }
  // Query set q's particles will look up neighbours in target set t.
  void link(size_t q, size_t t);

  // Sorts set s from positions (user order, xyz used) and rebuilds the
  // tables of every link that involves s.
  void update(size_t s, const Buffer<cl_float4>& positions, size_t count);

  // Ranges table of (q, t), rebuilt here if a set changed since; both sets
  // must have been updated once.
  const Buffer<cl_uint2>& table(size_t q, size_t t);

  // Compact lists of (q, t): count, scan, fill.  Reads back one number (the
  // 64-bit total) to size the list; more than 2^32 pairs or more than the
  // device allows is SOAK_ERROR_OUT_OF_DEVICE_MEMORY.
  // With `mask` (offsets of another list of q, sorted q order): only the
  // query particles whose range there is non-empty get neighbours.
  NeighborLists& build_lists(size_t q, size_t t, const Buffer<cl_uint>* mask = nullptr);
  // The lists of (q, t) as last built; SOAK_ERROR_INTERNAL if a set changed since.
  const NeighborLists& lists(size_t q, size_t t) const;

  // out (sorted q order) = sum_j m_j W(|xi - xj|, h), over the cell table or
  // the lists (which must be built from the sets' current state).
  void density(size_t q, size_t t, const Buffer<cl_float>& target_mass_sorted, Buffer<cl_float>& out);
  // As density(), only for the query particles whose range in `mask`
  // (offsets, sorted q order: a neighbour list's) is non-empty; 0 elsewhere.
  void density_masked(size_t q, size_t t, const Buffer<cl_float>& target_mass_sorted, const Buffer<cl_uint>& mask,
                      Buffer<cl_float>& out);
  void density_lists(size_t q, size_t t, const Buffer<cl_float>& target_mass_sorted, Buffer<cl_float>& out);

  // Gathers a user-order array into sorted order of set s, and back.
  void to_sorted(size_t s, const Buffer<cl_float>& user, Buffer<cl_float>& sorted);
  void to_sorted(size_t s, const Buffer<cl_float4>& user, Buffer<cl_float4>& sorted);
  void to_sorted(size_t s, const Buffer<cl_uint>& user, Buffer<cl_uint>& sorted);
  void to_user(size_t s, const Buffer<cl_float>& sorted, Buffer<cl_float>& user);

  // How many particles of set s lie outside the domain or are non-finite
  // (one small readback).
  DomainReport report(size_t s);
  size_t num_cells(size_t s) const { return sets_.at(s).cells; }
  uint64_t device_bytes() const;

 private:
  struct Link {
    size_t q, t;
    Buffer<cl_uint2> table;
    uint64_t q_generation = 0, t_generation = 0;  // the set states the table was built from
    std::unique_ptr<NeighborLists> lists;
  };
  void rebuild_table(Link& l);
  template <class T>
  void gather(Kernel& k, size_t s, const Buffer<T>& user, Buffer<T>& sorted);
  Link& current(size_t q, size_t t);  // the link, its table rebuilt if stale
  Link& link_of(size_t q, size_t t);

  Context& ctx_;
  Grid grid_;
  Scan scan_;
  RadixSort sort_;
  Kernel keys_, hash_insert_, gather4_, gather1_, gatheru_, scatter1_, heads_, cells_, table_, density_, count_, fill_,
      density_list_, count_flags_, count_masked_, fill_masked_;
  std::vector<PointSet> sets_;
  std::vector<Link> links_;
  Buffer<cl_uint2> flag_partial_;
  Buffer<cl_uint> spread_;
};

}  // namespace soak
