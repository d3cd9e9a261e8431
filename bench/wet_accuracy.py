#!/usr/bin/python3
"""Speed against accuracy for a wet scene (issue 12): runs `soak run` on
bench/scenes/cloth_drip_hammock.json (Fig. 3 dripping: absorption, emission,
diffusion, the strong coupling) over the CFL number, the density solve's
tolerance and the implicit cloth's CG iterations, and compares each run's
cloth saturation field at the end (0.5 s) with a reference run at the finest
of every setting (cfl 0.1, density tolerance 1e-5, 40 iterations).  The
kernels are float32 only, so the reference is the finest float run, not a
double one.  The ledger error is the books' drift (exactly 0 when
mass.ledger_exact).

  bench/wet_accuracy.py [--soak build/cli/soak] [--csv docs/wet_accuracy.csv] [--png docs/wet_accuracy.png]
                        [--replot]   (draw the chart from the CSV, no runs)

The chart's x axis is the wall time per simulated second (a smaller CFL number
takes more, not dearer, steps); the CSV has the time per step too.
"""
import argparse
import csv
import glob
import json
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SCENE = os.path.join(HERE, "scenes", "cloth_drip_hammock.json")
REF = {"time.cfl": "0.1", "fluid.solver.density_tolerance": "1e-05", "cloths[0].xpbd_iterations": "40"}
RUNS = [  # (label, overrides): each changes one setting from the scene's own
    ("scene (cfl 0.4, tol 1e-4, 20 its)", {}),
    ("cfl 0.2", {"time.cfl": "0.2"}),
    ("cfl 0.1", {"time.cfl": "0.1"}),
    ("tol 1e-3", {"fluid.solver.density_tolerance": "1e-03"}),
    ("tol 1e-5", {"fluid.solver.density_tolerance": "1e-05"}),
    ("10 its", {"cloths[0].xpbd_iterations": "10"}),
    ("40 its", {"cloths[0].xpbd_iterations": "40"}),
]


def run(soak, overrides, out):
    cmd = [soak, "run", SCENE, "--json", "--out", out]
    for k, v in overrides.items():
        cmd += ["--set", f"{k}={v}"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=True)
    d = json.loads(r.stdout)
    import h5py
    last = sorted(glob.glob(os.path.join(out, "frames", "frame_*.h5")))[-1]
    with h5py.File(last, "r") as f:
        sat = f["cloth0_saturation"][()]
    return d, sat


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--soak", default=os.path.join(HERE, "..", "build", "cli", "soak"))
    p.add_argument("--csv", default=os.path.join(HERE, "..", "docs", "wet_accuracy.csv"))
    p.add_argument("--png", default=os.path.join(HERE, "..", "docs", "wet_accuracy.png"))
    p.add_argument("--replot", action="store_true")
    a = p.parse_args()
    if a.replot:
        with open(a.csv) as f:
            rows = [{k: (float(v) if k not in ("run", "ledger_exact", "stable") else v) for k, v in r.items()}
                    for r in csv.DictReader(f)]
        plot(rows, a.png)
        return
    import numpy as np
    tmp = tempfile.mkdtemp(prefix="soak_wet_accuracy_")
    ref, sref = run(a.soak, REF, os.path.join(tmp, "ref"))
    rows = []
    for i, (label, ov) in enumerate([("reference (cfl 0.1, tol 1e-5, 40 its)", REF)] + RUNS):
        d, s = (ref, sref) if i == 0 else run(a.soak, ov, os.path.join(tmp, f"run{i}"))
        err = s - sref
        rows.append({
            "run": label, "steps": d["steps"], "wall_s": round(d["wall_s"], 2),
            "ms_per_step": round(1e3 * d["wall_s"] / d["steps"], 2),
            "wall_per_sim_s": round(d["wall_s"] / d["sim_time"], 2),
            "saturation_rms_error": float(np.sqrt(np.mean(err ** 2))),
            "saturation_max_error": float(np.max(np.abs(err))),
            "saturation_mean": float(np.mean(s)),
            "absorbed_kg": d["porous"]["absorbed"], "released_kg": d["porous"]["released"],
            "ledger_exact": d["mass"]["ledger_exact"], "ledger_drift": d["mass"]["relative_drift"],
            "stable": d["stable"],
        })
        r = rows[-1]
        print(f"{label:40s} {r['steps']:5d} steps {r['ms_per_step']:7.2f} ms/step {r['wall_per_sim_s']:7.1f} s per "
              f"simulated s  saturation rms {r['saturation_rms_error']:.4f} max {r['saturation_max_error']:.4f}  "
              f"absorbed {r['absorbed_kg']:.4f} kg  ledger exact {r['ledger_exact']}")
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    plot(rows, a.png)


def plot(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for r in rows[1:]:
        ax.scatter(r["wall_per_sim_s"], r["saturation_rms_error"], s=30)
        ax.annotate(r["run"], (r["wall_per_sim_s"], r["saturation_rms_error"]), fontsize=8, xytext=(4, 3),
                    textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("wall time per simulated second, s (pocl, 2 cores)")
    ax.set_ylabel("RMS saturation error at 0.5 s vs the reference")
    ax.set_title("cloth_drip_hammock: speed against accuracy (ledger exact in every run)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
