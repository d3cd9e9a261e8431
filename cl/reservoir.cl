/* Reservoirs (lib/stages/reservoir.hpp): held nodes of a porous cloth set to their target
 * content after each step, what that moved returned for the ledger. */
#include "common.h"

/* held node indices (distinct), their targets in quanta, node quanta (mesh order) ->
 * node_q = target on the held nodes, delta[k] = target - before (signed quanta, user order
 * of the reservoir's nodes). */
__kernel void reservoir_hold(__global const uint* nodes, __global const uint* target, uint n,
                             __global uint* node_q, __global long* delta) {
  uint k = get_global_id(0);
  if (k >= n) return;
  uint i = nodes[k];
  uint before = node_q[i];
  node_q[i] = target[k];
  delta[k] = (long)target[k] - (long)before;
}
