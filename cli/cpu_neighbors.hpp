// Plain C++ neighbour search for the benchmark's baseline: the same algorithm
// as the device stage (Z-order cell keys, sort by cell, compacted cells,
// 27-cell ranges, density-like pass), parallel with OpenMP over all cores.
#pragma once

#include <cstdint>
#include <vector>

namespace soak_cli {

struct CpuNeighborSearch {
  float origin[3], h;
  uint32_t dims[3], bits[3];

  CpuNeighborSearch(const float lo[3], const float hi[3], float h);
  // keys + sort + reorder + cell table
  void rebuild(const std::vector<float>& xyz);
  // density-like pass; out in the caller's order
  void pass(float mass, std::vector<float>& out) const;

  std::vector<uint32_t> order;      // sorted -> caller index
  std::vector<float> sorted;        // xyz, sorted
  std::vector<uint32_t> cell_key, cell_begin, particle_cell;
  std::vector<uint32_t> table;      // 27 (begin, end) pairs per cell
};

}  // namespace soak_cli
