#!/usr/bin/python3
"""Fluid-cloth coupling stability (issues 4 and 11): where the force
exchange holds, as the cloth's areal density against one layer of fluid
particles (rest density x 2r), at several particle radii, for the weak
(explicit) exchange or the strong coupling (the cloth in the pressure solve).

  bench/coupling_stability.py [--soak build/cli/soak] [--coupling weak|strong|auto]
                              [--csv docs/coupling_stability.csv]
                              [--png docs/coupling_stability.png] [--end 0.6]
                              [--spring-damping C] [--integrator xpbd|implicit]
                              [--substeps N] [--iterations N] [--plot-only]

Runs bench/scenes/coupling_hammock.json (water resting on a pinned cloth)
with `soak run --set --json` (the cloth's integrator, substeps and iterations
set explicitly: XPBD, 10 x 20 unless given, as the maps in docs/ were made,
whatever the scene ships) and records the run's status, the largest cloth
node speed over every step (`cloth_max_speed`) and the largest fluid speed.  Water settling 5 cm moves at about 1 m/s: a cloth node
far faster than that is being shaken by the exchange.
"""
import argparse
import csv
import json
import os
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
RADII = [0.003, 0.004, 0.006]
RATIOS = [0.015625, 0.0625, 0.125, 0.25, 0.5, 1.0]


def run(soak, r, ratio, end, out, coupling, spring_damping, integrator="xpbd", substeps=10, iterations=20):
    areal = ratio * 1000.0 * 2 * r
    cmd = [soak, "run", os.path.join(HERE, "scenes", "coupling_hammock.json"), "--out", out, "--quiet", "--json",
           "--end", str(end), "--set", f"fluid.particle_radius={r}", "--set", f"cloths[0].areal_density={areal}",
           "--set", f"cloths[0].coupling={coupling}", "--set", f"cloths[0].damping.spring={spring_damping}",
           "--set", f"cloths[0].integrator={integrator}", "--set", f"cloths[0].substeps={substeps}",
           "--set", f"cloths[0].xpbd_iterations={iterations}"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    d = json.loads(p.stdout) if p.stdout.strip() else {"status": "no output", "max_speed": float("nan")}
    node_speed = d.get("cloth_max_speed", float("nan"))  # over every step of the run
    return {"coupling": coupling, "spring_damping": spring_damping, "integrator": integrator, "r": r, "ratio": ratio, "areal_density": areal, "status": d["status"],
            "sim_time": d.get("sim_time", 0),
            "fluid_max_speed": d.get("max_speed", float("nan")), "cloth_max_speed": node_speed,
            "wall_s": d.get("wall_s", 0), "steps": d.get("steps", 0),
            "density_iterations_avg": d.get("iterations", {}).get("density_avg", float("nan")),
            "error": d.get("error", "")}


def measure(a):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in RADII:
            for ratio in RATIOS:
                row = run(a.soak, r, ratio, a.end, os.path.join(tmp, f"r{r}_{ratio}"), a.coupling,
                          a.spring_damping, a.integrator, a.substeps, a.iterations)
                print(f"r = {r * 1000:.0f} mm, areal density {row['areal_density']:.2f} kg/m^2 ({ratio} of a layer): "
                      f"{row['status']} at t = {row['sim_time']:.3f} s, cloth max {row['cloth_max_speed']:.2f} m/s, "
                      f"fluid max {row['fluid_max_speed']:.2f} m/s, {row['wall_s']:.0f} s", flush=True)
                rows.append(row)
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    return rows


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--soak", default=os.path.join(HERE, "..", "build", "cli", "soak"))
    p.add_argument("--csv", default=os.path.join(HERE, "..", "docs", "coupling_stability.csv"))
    p.add_argument("--png", default=os.path.join(HERE, "..", "docs", "coupling_stability.png"))
    p.add_argument("--end", type=float, default=0.6)
    p.add_argument("--coupling", default="weak", choices=["weak", "strong", "auto"])
    p.add_argument("--spring-damping", type=float, default=0.0, help="the cloth's spring dashpots, N s/m")
    p.add_argument("--integrator", default="xpbd", choices=["xpbd", "implicit"])
    p.add_argument("--substeps", type=int, default=10)
    p.add_argument("--iterations", type=int, default=20, help="XPBD's or the implicit CG's, per substep")
    p.add_argument("--plot-only", action="store_true", help="redraw --png from --csv without running")
    a = p.parse_args()
    if a.plot_only:
        with open(a.csv, newline="") as f:
            rows = [{k: (v if k in ("coupling", "integrator", "status", "error") else float(v or "nan")) for k, v in x.items()}
                    for x in csv.DictReader(f)]
    else:
        rows = measure(a)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in RADII:
        sub = [x for x in rows if x["r"] == r]
        ax.plot([x["ratio"] for x in sub], [x["cloth_max_speed"] for x in sub], "o-", label=f"r = {r * 1000:.0f} mm")
        for x in sub:
            if x["status"] != "SOAK_OK":
                ax.scatter([x["ratio"]], [x["cloth_max_speed"]], marker="x", c="red", s=80, zorder=3)
    if a.coupling == "weak":
        ax.axvline(0.5, color="k", ls="--", lw=1, label="warning below 0.5")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("cloth areal density / (rest density x 2r)")
    ax.set_ylabel("largest cloth node speed (m/s)")
    damped = f", dashpots {a.spring_damping:g} N s/m" if a.spring_damping else ""
    integ = "" if a.integrator == "xpbd" else f", {a.integrator} cloth"
    ax.set_title(f"Water in a hammock, {a.coupling} coupling{damped}{integ}: x = failed (reported)", fontsize=9)
    top = max([x["cloth_max_speed"] for x in rows if x["cloth_max_speed"] == x["cloth_max_speed"]] + [1.0])
    ax.set_ylim(0.3, max(30.0, 1.5 * top))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.png, dpi=110)
    print("wrote", a.csv, a.png)


if __name__ == "__main__":
    main()
