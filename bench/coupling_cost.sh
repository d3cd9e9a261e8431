#!/bin/bash
# Per-step wall time of the coupled scenes at their shipped weight, two soak
# binaries in turn (e.g. one built before a change and one after):
#   bench/coupling_cost.sh OLD/cli/soak build/cli/soak [END]
# Prints, per scene and repeat: steps, wall s, ms per step, cloth stage s.
set -euo pipefail
old=$1 new=$2 end=${3:-0.3}
out=$(mktemp -d)
for sc in cloth_hammock cloth_side_jet coupling_hammock cloth_wet_hammock; do
  for bin in "$old" "$new"; do  # warm the kernel cache
    "$bin" run "bench/scenes/$sc.json" --end 0.01 --out "$out/warm" > /dev/null 2>&1
  done
  for rep in 1 2; do
    for bin in "$old" "$new"; do
      "$bin" run "bench/scenes/$sc.json" --end "$end" --json --out "$out/run" 2> /dev/null | python3 -c "
import json, sys
d = json.load(sys.stdin)
print('$sc', '$bin', 'rep $rep: steps', d['steps'], 'wall %.2f s, %.2f ms a step, cloth %.2f s, stable %s' %
      (d['wall_s'], 1e3 * d['wall_s'] / d['steps'], d['stage_s'].get('cloth', 0), d['stable']))"
    done
  done
done
rm -rf "$out"
