#!/usr/bin/env python3
"""Neighbour-search benchmark sweep: runs `soak bench neighbors --json` for
each N and prints a Markdown table (docs/benchmarks.md) plus the raw JSON lines.

    python3 bench/neighbors.py [--soak build/cli/soak] [--n 10000 100000 1000000] [--device D]
"""
import argparse
import json
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--soak", default="build/cli/soak")
    ap.add_argument("--n", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--device", default=None)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--json-out", default=None, help="also write the JSON lines here")
    a = ap.parse_args()
    rows = []
    for n in a.n:
        cmd = [a.soak, "bench", "neighbors", "--n", str(n), "--reps", str(a.reps), "--json"]
        if a.device:
            cmd += ["--device", a.device]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        rows.append(json.loads(out))
        print(out.strip(), file=sys.stderr)
    if a.json_out:
        with open(a.json_out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    ms = lambda s: f"{1e3 * s:.2f}"
    print(f"Device: {rows[0]['device']} ({rows[0]['platform']}); CPU baseline: {rows[0]['cpu_threads']} OpenMP threads\n")
    print("| N | rebuild ms | pass ms | lists ms | list pass ms | CPU rebuild ms | CPU pass ms | rebuild ratio | pass ratio | B/particle | neighbours |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']:,} | {ms(r['rebuild_s'])} | {ms(r['pass_s'])} | {ms(r['list_build_s'])} | "
              f"{ms(r['list_pass_s'])} | {ms(r['cpu_rebuild_s'])} | {ms(r['cpu_pass_s'])} | "
              f"{r['cpu_rebuild_s'] / r['rebuild_s']:.2f}x | {r['cpu_pass_s'] / r['pass_s']:.2f}x | "
              f"{r['device_bytes'] / max(r['n'], 1):.0f} | {r['neighbors_per_particle']:.1f} |")


if __name__ == "__main__":
    main()
