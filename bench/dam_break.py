#!/usr/bin/python3
"""Dam-break benchmarks for soak (Martin & Moyce 1952, n^2 = 2, bench/scenes/dam_break_mm.json;
--experiment ko: Koshizuka & Oka 1996, bench/scenes/dam_break_ko.json).

  bench/dam_break.py sizes  [--sizes 20000,75000,150000] [--end 0.1]
      wall time per step and per simulated second, by stage, with solver
      iterations and density error, at about the given fluid particle counts.
  bench/dam_break.py sweep  [--tolerances 1e-2,1e-3,1e-4] [--radii 0.0025,0.0018,0.00125]
      speed against accuracy: wall time per simulated second against (a) the
      average density error and (b) the front error against the experiment
      over T = t sqrt(2g/a) in [0.5, 3]; writes CSV and a PNG chart.

Every run is `soak run` with --json; the front Z = (max x + r) / a is read from
the HDF5 frames (h5py).  Needs python3-h5py and python3-matplotlib (Debian).
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
G = 9.81
# The experiments (method.md section 4.6): scene, column width a (m), depth (m), (T, Z) with T = t sqrt(2g/a), Z = x/a
EXPERIMENTS = {
    # Martin & Moyce 1952, n^2 = 2, Tables 2 and 6
    "mm": ("dam_break_mm.json", 0.05715, 0.04,
           [(0.41, 1.11), (0.84, 1.22), (1.19, 1.44), (1.43, 1.67), (1.63, 1.89), (1.83, 2.11), (1.98, 2.33),
            (2.20, 2.56), (2.32, 2.78), (2.51, 3.00), (2.65, 3.22), (2.83, 3.44), (2.98, 3.67), (3.11, 3.89),
            (3.33, 4.11)]),
    # Koshizuka & Oka 1996 (L = 0.146 m, H = 2L)
    "ko": ("dam_break_ko.json", 0.146, 0.04,
           [(0.0, 1.000), (0.381, 1.111), (0.769, 1.252), (1.153, 1.505), (1.537, 1.892), (1.935, 2.241),
            (2.323, 2.615), (2.719, 3.003), (3.096, 3.624)]),
}
SCENE, A, DEPTH, MM = None, None, None, None
STAGES = ["neighbors", "density", "divergence", "forces", "pressure", "integrate", "lifecycle"]


def run(soak, out, sets, end, fps=200, device=None):
    cmd = [soak, "run", SCENE, "--json", "--quiet", "--out", out, "--end", str(end), "--set", f"run.fps={fps}"]
    for s in sets:
        cmd += ["--set", s]
    if device:
        cmd += ["--device", device]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if not p.stdout.strip():
        sys.exit(f"soak run failed: {' '.join(cmd)}\n{p.stderr}")
    res = json.loads(p.stdout)
    if p.returncode != 0:
        res["stable"] = False
    return res


def res_index(out):
    """The run's index: <scene name>.xdmf (the only .xdmf soak writes there)."""
    names = [n for n in os.listdir(out) if n.endswith(".xdmf")]
    if len(names) != 1:
        sys.exit(f"expected one .xdmf index in {out}, found {names}")
    return os.path.join(out, names[0])


def front(out, r):
    """(T, Z) per frame from the HDF5 frames."""
    with open(res_index(out)) as f:
        text = f.read()
    files = sorted(set(t.split(":")[0] for t in text.split(">") if t.startswith("frames/")))
    ts, zs = [], []
    for name in files:
        with h5py.File(os.path.join(out, name), "r") as h:
            x = h["position"][:, 0]
            ts.append(h.attrs["time"] * math.sqrt(2 * G / A))
            zs.append((x.max() + r) / A)
    return np.array(ts), np.array(zs)


def front_error(T, Z, delay=0.0):
    """Mean and max |Z_sim - Z_exp| / Z_exp over the experiment's T in [0.5, 3]."""
    errs = []
    for te, ze in MM:
        if 0.5 <= te <= 3.0 and te - delay <= T[-1]:
            errs.append(abs(np.interp(te - delay, T, Z) - ze) / ze)
    return (float(np.mean(errs)), float(np.max(errs))) if errs else (math.nan, math.nan)


def fitted(T, Z):
    best = min((front_error(T, Z, d)[0], d) for d in np.arange(0.0, 0.5001, 0.01))
    return best[1], front_error(T, Z, best[1])


def radius_for(n):
    # the column a x depth x 2a on a 2r lattice holds about (a/2r)(depth/2r)(2a/2r) particles
    return (A * DEPTH * 2 * A / n) ** (1 / 3) / 2


def cmd_sizes(args):
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        r = radius_for(n)
        out = os.path.join(args.work, f"size_{n}")
        res = run(args.soak, out, [f"fluid.particle_radius={r:.6g}"], args.end, fps=50, device=args.device)
        steps = max(res["steps"], 1)
        row = {"target": n, "particles": res["particles"]["initial"], "boundary": res["particles"]["boundary"],
               "radius_m": r, "steps": steps, "sim_s": res["sim_time"], "wall_s": res["wall_s"],
               "ms_per_step": 1e3 * res["wall_s"] / steps, "wall_per_sim_s": res["wall_s"] / res["sim_time"],
               "density_iters": res["iterations"]["density_avg"],
               "divergence_iters": res["iterations"]["divergence_avg"],
               "density_error_avg": res["density_error"]["avg"], "stable": res["stable"],
               "device": res["device"], "device_MB": res["device_bytes"] / 2**20}
        for s in STAGES:
            row[f"{s}_ms"] = 1e3 * res["stage_s"][s] / steps
        rows.append(row)
        print(json.dumps(row), flush=True)
    write_csv(args.csv or os.path.join(args.work, "sizes.csv"), rows)
    print(f"{'particles':>9} {'ms/step':>8} {'s/sim-s':>8} {'it':>5} {'err %':>7} " +
          " ".join(f"{s[:6]:>7}" for s in STAGES))
    for r in rows:
        print(f"{r['particles']:>9} {r['ms_per_step']:>8.1f} {r['wall_per_sim_s']:>8.1f} {r['density_iters']:>5.1f} "
              f"{100 * r['density_error_avg']:>7.4f} " + " ".join(f"{r[s + '_ms']:>7.1f}" for s in STAGES))


def cmd_sweep(args):
    rows = []
    end = 3.3 / math.sqrt(2 * G / A)  # T = 3.3
    for r in [float(x) for x in args.radii.split(",")]:
        for tol in [float(x) for x in args.tolerances.split(",")]:
            out = os.path.join(args.work, f"sweep_r{r}_tol{tol}")
            res = run(args.soak, out, [f"fluid.particle_radius={r}", f"fluid.solver.density_tolerance={tol}"], end,
                      device=args.device)
            T, Z = front(out, r)
            mean0, max0 = front_error(T, Z)
            delay, (mean1, max1) = fitted(T, Z)
            row = {"radius_m": r, "tolerance": tol, "particles": res["particles"]["initial"], "steps": res["steps"],
                   "wall_s": res["wall_s"], "wall_per_sim_s": res["wall_s"] / res["sim_time"],
                   "density_error_avg": res["density_error"]["avg"], "density_iters": res["iterations"]["density_avg"],
                   "front_err_mean": mean0, "front_err_max": max0, "delay_T": delay,
                   "front_err_mean_delayed": mean1, "front_err_max_delayed": max1, "stable": res["stable"]}
            rows.append(row)
            print(json.dumps(row), flush=True)
    csv_path = args.csv or os.path.join(args.work, "sweep.csv")
    write_csv(csv_path, rows)
    chart(rows, args.png or os.path.splitext(csv_path)[0] + ".png")


def write_csv(path, rows):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    print("wrote", path)


def chart(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for r in sorted(set(x["radius_m"] for x in rows)):
        sel = [x for x in rows if x["radius_m"] == r]
        lab = f"r = {1e3 * r:g} mm ({sel[0]['particles']} particles)"
        ax[0].plot([x["density_error_avg"] * 100 for x in sel], [x["wall_per_sim_s"] for x in sel], "o-", label=lab)
        ax[1].plot([x["front_err_mean"] * 100 for x in sel], [x["wall_per_sim_s"] for x in sel], "o-", label=lab)
        for x in sel:
            ax[0].annotate(f"tol {100 * x['tolerance']:g}%", (x["density_error_avg"] * 100, x["wall_per_sim_s"]),
                           fontsize=7)
    ax[0].set_xscale("log")
    ax[0].set_xlabel("average density error (%)")
    ax[1].set_xlabel("front error vs the experiment, mean over T in [0.5, 3] (%)")
    for a in ax:
        a.set_ylabel("wall time per simulated second (s)")
        a.set_yscale("log")
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle(f"soak dam break ({os.path.basename(SCENE)}): speed against accuracy")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("wrote", path)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["sizes", "sweep"])
    p.add_argument("--soak", default=os.path.join(HERE, "..", "build", "cli", "soak"))
    p.add_argument("--device")
    p.add_argument("--work", default="/tmp/soak-bench")
    p.add_argument("--csv")
    p.add_argument("--png")
    p.add_argument("--sizes", default="20000,75000,150000")
    p.add_argument("--end", type=float, default=0.1, help="simulated seconds per size run")
    p.add_argument("--tolerances", default="1e-2,1e-3,1e-4")
    p.add_argument("--radii", default="0.0025,0.0018,0.00125")
    p.add_argument("--experiment", choices=sorted(EXPERIMENTS), default="mm",
                   help="mm: Martin & Moyce 1952 (default); ko: Koshizuka & Oka 1996")
    args = p.parse_args()
    global SCENE, A, DEPTH, MM
    scene, A, DEPTH, MM = EXPERIMENTS[args.experiment]
    SCENE = os.path.join(HERE, "scenes", scene)
    cmd_sizes(args) if args.mode == "sizes" else cmd_sweep(args)


if __name__ == "__main__":
    main()
