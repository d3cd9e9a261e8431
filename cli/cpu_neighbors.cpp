#include "cpu_neighbors.hpp"

#include <algorithm>
#include <cmath>
#include <parallel/algorithm>
#include <utility>

namespace soak_cli {
namespace {

uint32_t key_of(const int c[3], const uint32_t bits[3]) {
  uint32_t key = 0, pos = 0, maxb = std::max(bits[0], std::max(bits[1], bits[2]));
  for (uint32_t l = 0; l < maxb; ++l)
    for (int a = 0; a < 3; ++a)
      if (l < bits[a]) key |= ((uint32_t(c[a]) >> l) & 1u) << pos++;
  return key;
}

void coords_of(uint32_t key, const uint32_t bits[3], int c[3]) {
  uint32_t v[3] = {0, 0, 0}, pos = 0, maxb = std::max(bits[0], std::max(bits[1], bits[2]));
  for (uint32_t l = 0; l < maxb; ++l)
    for (int a = 0; a < 3; ++a)
      if (l < bits[a]) v[a] |= ((key >> pos++) & 1u) << l;
  for (int a = 0; a < 3; ++a) c[a] = int(v[a]);
}

float cubic(float r, float h) {  // as soak_cubic_w in cl/common.h
  float q = r / h, sigma = 8.0f / (float(M_PI) * h * h * h);
  if (q <= 0.5f) return sigma * (6.0f * q * q * (q - 1.0f) + 1.0f);
  if (q <= 1.0f) {
    float t = 1.0f - q;
    return sigma * 2.0f * t * t * t;
  }
  return 0.0f;
}

}  // namespace

CpuNeighborSearch::CpuNeighborSearch(const float lo[3], const float hi[3], float hh) : h(hh) {
  for (int a = 0; a < 3; ++a) {
    origin[a] = lo[a];
    dims[a] = std::max<uint32_t>(1, uint32_t(std::ceil((double(hi[a]) - lo[a]) / h)));
    bits[a] = 0;
    while ((1ull << bits[a]) < dims[a]) ++bits[a];
  }
}

void CpuNeighborSearch::rebuild(const std::vector<float>& xyz) {
  const int64_t n = int64_t(xyz.size() / 3);
  std::vector<std::pair<uint32_t, uint32_t>> kv(static_cast<size_t>(n));
  const float inv = 1.0f / h;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    int c[3];
    for (int a = 0; a < 3; ++a) {
      float g = std::floor((xyz[3 * i + a] - origin[a]) * inv);
      int ci = std::isfinite(g) ? int(std::max(-1.0f, std::min(g, float(dims[a])))) : 0;
      c[a] = std::clamp(ci, 0, int(dims[a]) - 1);
    }
    kv[size_t(i)] = {key_of(c, bits), uint32_t(i)};
  }
  __gnu_parallel::sort(kv.begin(), kv.end());  // (key, index): equal keys stay in index order
  order.resize(size_t(n));
  sorted.resize(size_t(3 * n));
  particle_cell.resize(size_t(n));
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    order[size_t(i)] = kv[size_t(i)].second;
    for (int a = 0; a < 3; ++a) sorted[size_t(3 * i + a)] = xyz[3 * size_t(kv[size_t(i)].second) + a];
  }
  cell_key.clear();
  cell_begin.clear();
  for (int64_t i = 0; i < n; ++i) {
    if (i == 0 || kv[size_t(i)].first != kv[size_t(i - 1)].first) {
      cell_key.push_back(kv[size_t(i)].first);
      cell_begin.push_back(uint32_t(i));
    }
    particle_cell[size_t(i)] = uint32_t(cell_key.size() - 1);
  }
  cell_begin.push_back(uint32_t(n));
  const int64_t nc = int64_t(cell_key.size());
  table.assign(size_t(nc) * 54, 0);
#pragma omp parallel for schedule(static)
  for (int64_t c = 0; c < nc; ++c) {
    int cc[3];
    coords_of(cell_key[size_t(c)], bits, cc);
    int k = 0;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx, ++k) {
          int nb[3] = {cc[0] + dx, cc[1] + dy, cc[2] + dz};
          bool in = true;
          for (int a = 0; a < 3; ++a) in = in && nb[a] >= 0 && nb[a] < int(dims[a]);
          if (!in) continue;
          uint32_t key = key_of(nb, bits);
          auto it = std::lower_bound(cell_key.begin(), cell_key.end(), key);
          if (it != cell_key.end() && *it == key) {
            size_t j = size_t(it - cell_key.begin());
            table[size_t(c) * 54 + 2 * k] = cell_begin[j];
            table[size_t(c) * 54 + 2 * k + 1] = cell_begin[j + 1];
          }
        }
  }
}

void CpuNeighborSearch::pass(float mass, std::vector<float>& out) const {
  const int64_t n = int64_t(order.size());
  out.resize(size_t(n));
  const float h2 = h * h;
#pragma omp parallel for schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const float* xi = &sorted[size_t(3 * i)];
    const uint32_t* row = &table[size_t(particle_cell[size_t(i)]) * 54];
    float sum = 0.0f;
    for (int k = 0; k < 27; ++k)
      for (uint32_t j = row[2 * k]; j < row[2 * k + 1]; ++j) {
        float dx = xi[0] - sorted[3 * j], dy = xi[1] - sorted[3 * j + 1], dz = xi[2] - sorted[3 * j + 2];
        float r2 = dx * dx + dy * dy + dz * dz;
        if (r2 < h2) sum += mass * cubic(std::sqrt(r2), h);
      }
    out[order[size_t(i)]] = sum;
  }
}

}  // namespace soak_cli
