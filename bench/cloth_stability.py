#!/usr/bin/python3
"""Cloth stability map (issue 4): stiffness x substep for the explicit
integrator (semi-implicit Euler) and XPBD, from the test that asserts it.

  bench/cloth_stability.py [--test build/tests/test_cloth] [--csv docs/cloth_stability.csv] [--png docs/cloth_stability.png]

Runs ClothTest.StabilityMapExplicitFailsWhereTheBoundSaysXpbdStaysBounded with
SOAK_CLOTH_STABILITY_CSV set, then plots which runs failed against the
analytic bound dt = 2/omega_max = sqrt(m/k) of the 11-node chain.
"""
import argparse
import csv
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--test", default=os.path.join(HERE, "..", "build", "tests", "test_cloth"))
    p.add_argument("--csv", default=os.path.join(HERE, "..", "docs", "cloth_stability.csv"))
    p.add_argument("--png", default=os.path.join(HERE, "..", "docs", "cloth_stability.png"))
    a = p.parse_args()
    env = dict(os.environ, SOAK_CLOTH_STABILITY_CSV=os.path.abspath(a.csv))
    r = subprocess.run([a.test, "--gtest_filter=*StabilityMap*"], env=env, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(r.stdout + r.stderr)
    rows = list(csv.DictReader(open(a.csv)))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import math
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for axis, name in zip(ax, ["explicit", "xpbd"]):
        for row in rows:
            if row["integrator"] != name:
                continue
            k, dt, failed = float(row["k"]), float(row["dt"]), row["failed"] == "1"
            axis.scatter(k, dt, marker="x" if failed else "o", c="red" if failed else "green", s=60)
            if not failed:
                axis.annotate(f"{100 * float(row['max_strain']):.1f}%", (k, dt), fontsize=7, xytext=(4, 2),
                              textcoords="offset points")
        ks = [10 ** (2 + 0.1 * i) for i in range(31)]
        axis.plot(ks, [math.sqrt(0.01 / k) for k in ks], "k--", label="2/omega_max = sqrt(m/k)")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("spring stiffness k (N/m)")
        axis.set_title({"explicit": "semi-implicit Euler", "xpbd": "XPBD, 10 Jacobi iterations"}[name])
        axis.grid(True, which="both", alpha=0.3)
    ax[0].set_ylabel("substep dt (s)")
    ax[0].legend(fontsize=8)
    fig.suptitle("11-node chain, 0.01 kg nodes: o stable (max strain), x reported unstable")
    fig.tight_layout()
    fig.savefig(a.png, dpi=110)
    print("wrote", a.csv, a.png)


if __name__ == "__main__":
    main()
