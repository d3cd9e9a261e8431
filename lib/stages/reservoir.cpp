#include "stages/reservoir.hpp"

#include "core/error.hpp"

#include <algorithm>

namespace soak {

Reservoir::Reservoir(Context& ctx, Cloth& cloth, const std::vector<uint32_t>& nodes, const std::vector<cl_uint>& target)
    : cloth_(cloth),
      n_(nodes.size()),
      nodes_(ctx, std::max<size_t>(n_, 1), "reservoir.nodes"),
      target_(ctx, std::max<size_t>(n_, 1), "reservoir.target"),
      delta_(ctx, std::max<size_t>(n_, 1), "reservoir.delta"),
      hold_(ctx, "reservoir", "reservoir_hold") {
  if (n_ == 0) fail(SOAK_ERROR_INVALID_ARGUMENT, "reservoir: it holds no node");
  if (target.size() != n_) fail(SOAK_ERROR_INTERNAL, "reservoir: one target per node");
  std::vector<uint32_t> sorted = nodes;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
    fail(SOAK_ERROR_INTERNAL, "reservoir: a node is held twice");  // each work-item owns one node
  if (sorted.back() >= cloth.nodes()) fail(SOAK_ERROR_INTERNAL, "reservoir: no such node");
  nodes_.write(nodes);
  target_.write(target);
}

Reservoir::Flow Reservoir::step() {
  hold_.args(nodes_, target_, cl_uint(n_), cloth_.liquid_quanta(), delta_).run(n_);
  cloth_.liquid_changed();
  Flow f;
  for (cl_long d : delta_.to_vector(n_)) (d > 0 ? f.in : f.out) += uint64_t(d > 0 ? d : -d);
  return f;
}

}  // namespace soak
