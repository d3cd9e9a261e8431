#include "stages/neighbor_search.hpp"

#include "core/error.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace soak {
namespace {

constexpr uint32_t kMaxCellsPerAxis = 1u << 17;

unsigned bits_for(uint32_t dims) {
  unsigned b = 0;
  while ((uint64_t(1) << b) < dims) ++b;
  return b;
}

cl_float4 f4(const float v[3]) { return cl_float4{{v[0], v[1], v[2], 0.0f}}; }

// Keeps c * 27 and every index below 2^32.
constexpr size_t kMaxParticles = 0xFFFFFFFFull / 27;

template <class T>
void check_size(const Buffer<T>& b, size_t n, const char* what) {
  if (b.size() < n)
    fail(SOAK_ERROR_INTERNAL, std::string("neighbour search: ") + what + " '" + b.name() + "' holds " +
                                  std::to_string(b.size()) + " elements, needs " + std::to_string(n));
}

}  // namespace

Grid make_grid(const float lo[3], const float hi[3], float h) {
  std::ostringstream why;
  if (!std::isfinite(h) || !(h > 0.0f)) {
    why << "support radius h must be finite and > 0 (got " << h << ")";
    fail(SOAK_ERROR_INVALID_ARGUMENT, why.str());
  }
  Grid g{};
  g.cell = h;
  g.key_bits = 0;
  const char* axis = "xyz";
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(lo[a]) || !std::isfinite(hi[a]) || !(lo[a] < hi[a])) {
      why << "domain " << axis[a] << " range [" << lo[a] << ", " << hi[a] << "] must be finite with min < max";
      fail(SOAK_ERROR_INVALID_ARGUMENT, why.str());
    }
    double cells = std::ceil((double(hi[a]) - double(lo[a])) / double(h));
    if (cells < 1) cells = 1;
    // Cells are computed in float32: a coordinate g cells from the origin is
    // off by ~g * 2^-24 cells, so pairs within that fraction of h of distance
    // h may be missed.  2^17 cells an axis keeps it below 0.8 % of h, where
    // the cubic spline is ~1e-6 of its peak.
    if (cells > double(kMaxCellsPerAxis)) {
      why << "domain " << axis[a] << " extent " << (double(hi[a]) - double(lo[a])) << " is " << cells
          << " cells of h = " << h << "; at most " << kMaxCellsPerAxis
          << " an axis (float32 cell coordinates): shrink the domain or enlarge h";
      fail(SOAK_ERROR_INVALID_ARGUMENT, why.str());
    }
    g.origin[a] = lo[a];
    g.domain_max[a] = hi[a];
    g.dims[a] = static_cast<uint32_t>(cells);
    g.bits[a] = bits_for(g.dims[a]);
    g.key_bits += g.bits[a];
  }
  if (g.key_bits > 32) {
    why << "domain of " << g.dims[0] << " x " << g.dims[1] << " x " << g.dims[2] << " cells (h = " << h
        << ") needs a " << g.key_bits << "-bit cell key; at most 32 bits (about 4e9 cells): "
        << "shrink the domain or enlarge h";
    fail(SOAK_ERROR_INVALID_ARGUMENT, why.str());
  }
  // Interleave order: level l of x, y, z while each axis has bits (cl/common.h).
  g.spread.assign(3 * 4 * 256, 0u);
  uint32_t pos_of[3][32];
  uint32_t pos = 0, maxb = std::max(g.bits[0], std::max(g.bits[1], g.bits[2]));
  for (uint32_t l = 0; l < maxb; ++l)
    for (int a = 0; a < 3; ++a)
      if (l < g.bits[a]) pos_of[a][l] = pos++;
  for (int a = 0; a < 3; ++a) {
    g.masks[a] = 0;
    for (uint32_t l = 0; l < g.bits[a]; ++l) g.masks[a] |= 1u << pos_of[a][l];
    for (uint32_t byte = 0; byte < 4; ++byte)
      for (uint32_t v = 0; v < 256; ++v) {
        uint32_t k = 0;
        for (uint32_t b = 0; b < 8; ++b) {
          uint32_t l = 8 * byte + b;
          if (l < g.bits[a] && ((v >> b) & 1u)) k |= 1u << pos_of[a][l];
        }
        g.spread[(a * 4 + byte) * 256 + v] = k;
      }
  }
  return g;
}

uint32_t cell_key(const Grid& g, const uint32_t c[3]) {
  uint32_t k = 0;
  for (int a = 0; a < 3; ++a)
    for (uint32_t byte = 0; byte < 4; ++byte) k |= g.spread[(a * 4 + byte) * 256 + ((c[a] >> (8 * byte)) & 255u)];
  return k;
}

NeighborSearch::NeighborSearch(Context& ctx, const Grid& grid)
    : ctx_(ctx),
      grid_(grid),
      scan_(ctx),
      sort_(ctx, scan_),
      keys_(ctx, "neighbor_search", "ns_keys"),
      hash_insert_(ctx, "neighbor_search", "ns_hash_insert"),
      gather4_(ctx, "neighbor_search", "ns_gather_float4"),
      gather1_(ctx, "neighbor_search", "ns_gather_float"),
      gatheru_(ctx, "neighbor_search", "ns_gather_uint"),
      scatter1_(ctx, "neighbor_search", "ns_scatter_float"),
      heads_(ctx, "neighbor_search", "ns_heads"),
      cells_(ctx, "neighbor_search", "ns_cells"),
      table_(ctx, "neighbor_search", "ns_table"),
      density_(ctx, "neighbor_search", "ns_density"),
      count_(ctx, "neighbor_search", "ns_count"),
      fill_(ctx, "neighbor_search", "ns_fill"),
      density_list_(ctx, "neighbor_search", "ns_density_list"),
      count_flags_(ctx, "neighbor_search", "ns_count_flags"),
      count_masked_(ctx, "neighbor_search", "ns_count_masked"),
      fill_masked_(ctx, "neighbor_search", "ns_fill_masked"),
      spread_(ctx, grid.spread.size(), "ns.spread") {
  spread_.write(grid_.spread);
}

size_t NeighborSearch::add_set(const std::string& name) {
  PointSet s;
  s.name = name;
  sets_.push_back(std::move(s));
  return sets_.size() - 1;
}

void NeighborSearch::link(size_t q, size_t t) {
  if (q >= sets_.size() || t >= sets_.size()) fail(SOAK_ERROR_INTERNAL, "neighbour search: link of unknown set");
  for (const Link& l : links_)
    if (l.q == q && l.t == t) return;
  links_.push_back(Link{q, t, Buffer<cl_uint2>(), 0, 0, nullptr});
}

NeighborSearch::Link& NeighborSearch::link_of(size_t q, size_t t) {
  for (Link& l : links_)
    if (l.q == q && l.t == t) return l;
  fail(SOAK_ERROR_INTERNAL, "neighbour search: sets " + std::to_string(q) + " and " + std::to_string(t) +
                                " are not linked");
}

NeighborSearch::Link& NeighborSearch::current(size_t q, size_t t) {
  Link& l = link_of(q, t);
  for (size_t s : {q, t})
    if (sets_[s].generation == 0)
      fail(SOAK_ERROR_INTERNAL, "neighbour search: set '" + sets_[s].name + "' queried before its first update");
  if (l.q_generation != sets_[q].generation || l.t_generation != sets_[t].generation) rebuild_table(l);
  return l;
}

const Buffer<cl_uint2>& NeighborSearch::table(size_t q, size_t t) { return current(q, t).table; }

void NeighborSearch::update(size_t si, const Buffer<cl_float4>& positions, size_t n) {
  PointSet& s = sets_.at(si);
  if (positions.size() < n) fail(SOAK_ERROR_INTERNAL, "neighbour search: positions smaller than count");
  if (n > kMaxParticles)
    fail(SOAK_ERROR_INVALID_ARGUMENT, "neighbour search: " + std::to_string(n) + " particles in set '" + s.name +
                                          "', at most " + std::to_string(kMaxParticles));
  s.count = n;
  ++s.generation;
  auto grow = [&](auto& buf, size_t count, const char* name) {
    if (buf.size() < count) buf = std::decay_t<decltype(buf)>(ctx_, count + count / 4, name);
  };
  grow(s.keys, n, "ns.keys");
  grow(s.perm, n, "ns.perm");
  grow(s.sorted_pos, n, "ns.sorted_pos");
  grow(s.heads, n, "ns.heads");
  grow(s.scanned, n, "ns.scanned");
  grow(s.particle_cell, n, "ns.particle_cell");
  grow(s.cell_key, n, "ns.cell_key");
  grow(s.cell_range, n, "ns.cell_range");
  grow(s.flags, n, "ns.flags");
  const cl_uint nn = static_cast<cl_uint>(n);
  const cl_float4 origin = f4(grid_.origin), dmax = f4(grid_.domain_max);
  const cl_int4 dims{{cl_int(grid_.dims[0]), cl_int(grid_.dims[1]), cl_int(grid_.dims[2]), 0}};
  const cl_float inv_cell = 1.0f / grid_.cell;
  s.cells = 0;
  if (n > 0) {
    const cl_uint coord_bytes = (std::max(grid_.bits[0], std::max(grid_.bits[1], grid_.bits[2])) + 7) / 8;
    keys_.args(positions, nn, origin, inv_cell, dims, spread_, coord_bytes, dmax, s.keys, s.perm, s.flags).run(n);
    sort_.sort(s.keys, s.perm, n, grid_.key_bits);
    gather4_.args(s.perm, positions, nn, s.sorted_pos).run(n);
    heads_.args(s.keys, nn, s.heads).run(n);
    scan_.exclusive(s.heads, s.scanned, n);
    cells_.args(s.keys, s.heads, s.scanned, nn, s.particle_cell, s.cell_key, s.cell_range).run(n);
    // The one readback of a rebuild: the occupied-cell count sizes the tables.
    s.cells = scan_.total().read_one(0);
    // Cell hash at load <= 1/2 (Ihmsen et al. 2011 use a hash of the same size order).
    s.hash_bits = 1;
    while ((size_t(1) << s.hash_bits) < 2 * s.cells) ++s.hash_bits;
    const size_t slots = size_t(1) << s.hash_bits;
    if (s.hash.size() < slots) s.hash = Buffer<cl_uint>(ctx_, slots, "ns.cell_hash");
    s.hash.fill(0xFFFFFFFFu, slots);
    hash_insert_.args(s.cell_key, static_cast<cl_uint>(s.cells), s.hash_bits, s.hash).run(s.cells);
  }
  // Tables follow at once (a rebuild is keys to tables); a link whose other
  // set was never updated is built when first used.
  for (Link& l : links_)
    if ((l.q == si || l.t == si) && sets_[l.q].generation && sets_[l.t].generation) rebuild_table(l);
}

void NeighborSearch::rebuild_table(Link& l) {
  PointSet& q = sets_[l.q];
  PointSet& t = sets_[l.t];
  l.q_generation = q.generation;
  l.t_generation = t.generation;
  if (q.cells == 0) return;
  if (l.table.size() < q.cells * 27) l.table = Buffer<cl_uint2>(ctx_, (q.cells + q.cells / 4) * 27, "ns.table");
  const cl_int4 dims{{cl_int(grid_.dims[0]), cl_int(grid_.dims[1]), cl_int(grid_.dims[2]), 0}};
  const cl_uint4 masks{{grid_.masks[0], grid_.masks[1], grid_.masks[2], 0u}};
  // An empty target has no cell arrays yet: nt = 0 keeps the kernel from reading them.
  const Buffer<cl_uint>& tkey = t.count ? t.cell_key : q.cell_key;
  const Buffer<cl_uint2>& trange = t.count ? t.cell_range : q.cell_range;
  const Buffer<cl_uint>& thash = t.count ? t.hash : q.hash;
  table_.args(q.cell_key, q.cell_range, q.sorted_pos, static_cast<cl_uint>(q.cells), tkey, trange, thash,
              t.hash_bits, static_cast<cl_uint>(t.cells), f4(grid_.origin), 1.0f / grid_.cell, dims, masks, l.table)
      .run(q.cells);
}

NeighborLists& NeighborSearch::build_lists(size_t qi, size_t ti, const Buffer<cl_uint>* mask) {
  Link& l = current(qi, ti);
  if (!l.lists) l.lists = std::make_unique<NeighborLists>();
  NeighborLists& nl = *l.lists;
  PointSet& q = sets_[qi];
  PointSet& t = sets_[ti];
  nl.q_generation = q.generation;
  nl.t_generation = t.generation;
  const size_t n = q.count;
  if (nl.offsets.size() < n + 1) nl.offsets = Buffer<cl_uint>(ctx_, n + 1 + n / 4, "ns.list_offsets");
  if (nl.indices.size() == 0) nl.indices = Buffer<cl_uint>(ctx_, 1, "ns.list_indices");
  if (n == 0 || t.count == 0) {
    nl.offsets.fill(0u, n + 1);
    nl.total = 0;
    return nl;
  }
  const cl_uint nn = static_cast<cl_uint>(n);
  const cl_float h2 = grid_.cell * grid_.cell;
  // counts -> offsets[0..n), total in 64 bits before anything is sized by it
  if (mask && mask->size() < n + 1) fail(SOAK_ERROR_INTERNAL, "neighbour search: list mask shorter than the set + 1");
  if (mask)
    count_masked_.args(q.sorted_pos, q.particle_cell, nn, l.table, t.sorted_pos, h2, *mask, nl.offsets).run(n);
  else
    count_.args(q.sorted_pos, q.particle_cell, nn, l.table, t.sorted_pos, h2, nl.offsets).run(n);
  const uint64_t total = scan_.sum64(nl.offsets, n);
  if (total > 0xFFFFFFFFull)
    fail(SOAK_ERROR_OUT_OF_DEVICE_MEMORY,
         "neighbour lists of '" + q.name + "' in '" + t.name + "' would hold " + std::to_string(total) +
             " pairs (" + format_bytes(4 * total) + "), more than 2^32; the particles are far denser than h implies");
  nl.total = size_t(total);
  if (nl.indices.size() < std::max<size_t>(nl.total, 1))
    nl.indices = Buffer<cl_uint>(ctx_, nl.total + nl.total / 4 + 1, "ns.list_indices");
  scan_.exclusive(nl.offsets, nl.offsets, n);
  nl.offsets.fill(static_cast<cl_uint>(total), 1, n);
  if (mask)
    fill_masked_.args(q.sorted_pos, q.particle_cell, nn, l.table, t.sorted_pos, h2, *mask, nl.offsets, nl.indices)
        .run(n);
  else
    fill_.args(q.sorted_pos, q.particle_cell, nn, l.table, t.sorted_pos, h2, nl.offsets, nl.indices).run(n);
  return nl;
}

void NeighborSearch::density(size_t qi, size_t ti, const Buffer<cl_float>& mass, Buffer<cl_float>& out) {
  const Link& l = current(qi, ti);
  PointSet& q = sets_[qi];
  PointSet& t = sets_[ti];
  check_size(mass, t.count, "target masses");
  check_size(out, q.count, "density output");
  if (q.count == 0) return;
  if (t.count == 0) {
    out.fill(0.0f, q.count);
    return;
  }
  density_.args(q.sorted_pos, q.particle_cell, static_cast<cl_uint>(q.count), l.table, t.sorted_pos, mass,
                grid_.cell, q.keys, cl_uint(0), out)
      .run(q.count);
}

void NeighborSearch::density_masked(size_t qi, size_t ti, const Buffer<cl_float>& mass, const Buffer<cl_uint>& mask,
                                    Buffer<cl_float>& out) {
  const Link& l = current(qi, ti);
  PointSet& q = sets_[qi];
  PointSet& t = sets_[ti];
  check_size(mass, t.count, "target masses");
  check_size(out, q.count, "density output");
  if (mask.size() < q.count + 1) fail(SOAK_ERROR_INTERNAL, "neighbour search: density mask shorter than the set + 1");
  if (q.count == 0) return;
  if (t.count == 0) {
    out.fill(0.0f, q.count);
    return;
  }
  density_.args(q.sorted_pos, q.particle_cell, static_cast<cl_uint>(q.count), l.table, t.sorted_pos, mass,
                grid_.cell, mask, cl_uint(1), out)
      .run(q.count);
}

const NeighborLists& NeighborSearch::lists(size_t qi, size_t ti) const {
  const Link& l = const_cast<NeighborSearch*>(this)->link_of(qi, ti);
  const PointSet& q = sets_[qi];
  const PointSet& t = sets_[ti];
  if (!l.lists || l.lists->q_generation != q.generation || l.lists->t_generation != t.generation)
    fail(SOAK_ERROR_INTERNAL, "neighbour search: lists of '" + q.name + "' in '" + t.name +
                                  "' are older than the sets; call build_lists after update");
  return *l.lists;
}

void NeighborSearch::density_lists(size_t qi, size_t ti, const Buffer<cl_float>& mass, Buffer<cl_float>& out) {
  const NeighborLists& nl = lists(qi, ti);
  PointSet& q = sets_[qi];
  PointSet& t = sets_[ti];
  check_size(mass, t.count, "target masses");
  check_size(out, q.count, "density output");
  if (q.count == 0) return;
  density_list_.args(q.sorted_pos, static_cast<cl_uint>(q.count), nl.offsets, nl.indices,
                     t.count ? t.sorted_pos : q.sorted_pos, mass, grid_.cell, out)
      .run(q.count);
}

template <class T>
void NeighborSearch::gather(Kernel& k, size_t si, const Buffer<T>& user, Buffer<T>& sorted) {
  PointSet& s = sets_.at(si);
  check_size(user, s.count, "user-order input");
  check_size(sorted, s.count, "sorted output");
  k.args(s.perm, user, static_cast<cl_uint>(s.count), sorted).run(s.count);
}

void NeighborSearch::to_sorted(size_t s, const Buffer<cl_float>& user, Buffer<cl_float>& sorted) {
  gather(gather1_, s, user, sorted);
}
void NeighborSearch::to_sorted(size_t s, const Buffer<cl_float4>& user, Buffer<cl_float4>& sorted) {
  gather(gather4_, s, user, sorted);
}
void NeighborSearch::to_sorted(size_t s, const Buffer<cl_uint>& user, Buffer<cl_uint>& sorted) {
  gather(gatheru_, s, user, sorted);
}

void NeighborSearch::to_user(size_t si, const Buffer<cl_float>& sorted, Buffer<cl_float>& user) {
  PointSet& s = sets_.at(si);
  check_size(sorted, s.count, "sorted input");
  check_size(user, s.count, "user-order output");
  scatter1_.args(s.perm, sorted, static_cast<cl_uint>(s.count), user).run(s.count);
}

DomainReport NeighborSearch::report(size_t si) {
  PointSet& s = sets_.at(si);
  DomainReport r;
  if (s.count == 0) return r;
  const cl_uint W = static_cast<cl_uint>(scan_.chunks_for(s.count));
  const cl_uint chunk = static_cast<cl_uint>((s.count + W - 1) / W);
  if (flag_partial_.size() < W) flag_partial_ = Buffer<cl_uint2>(ctx_, W, "ns.flag_partial");
  count_flags_.args(s.flags, static_cast<cl_uint>(s.count), chunk, W, flag_partial_).run(W);
  for (const cl_uint2& p : flag_partial_.to_vector(W)) {
    r.outside += p.s[0];
    r.non_finite += p.s[1];
  }
  return r;
}

uint64_t NeighborSearch::device_bytes() const {
  uint64_t b = 0;
  for (const PointSet& s : sets_)
    b += s.keys.size() * 4 + s.perm.size() * 4 + s.sorted_pos.size() * 16 + s.heads.size() * 4 +
         s.scanned.size() * 4 + s.particle_cell.size() * 4 + s.cell_key.size() * 4 + s.cell_range.size() * 8 + s.hash.size() * 4 +
         s.flags.size() * 4;
  for (const Link& l : links_) {
    b += l.table.size() * 8;
    if (l.lists) b += l.lists->offsets.size() * 4 + l.lists->indices.size() * 4;
  }
  return b;
}

}  // namespace soak
