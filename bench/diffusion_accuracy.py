#!/usr/bin/python3
"""Diffusion speed against accuracy (issue 10): runs build/bench/soak_bench_diffusion
(a Gaussian pulse on a 61 x 61 sheet at 5 mm with k_d = 0.01 m^2/s, 500x
woven cotton, dt = 2 ms, n substeps per step) and draws the sigma^2 and peak errors against the
continuum, and the time per step, against the substep count.

  bench/diffusion_accuracy.py [--bench build/bench/soak_bench_diffusion]
                              [--csv docs/diffusion_accuracy.csv] [--png docs/diffusion_accuracy.png]

Points with the substep beyond the stable bound (substep_over_bound > 1) break the
maximum principle (max_over_start > 1): the library never takes them, it takes the
smallest count within the bound.
"""
import argparse
import csv
import io
import os
import subprocess

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bench", default=os.path.join(HERE, "..", "build", "bench", "soak_bench_diffusion"))
    p.add_argument("--csv", default=os.path.join(HERE, "..", "docs", "diffusion_accuracy.csv"))
    p.add_argument("--png", default=os.path.join(HERE, "..", "docs", "diffusion_accuracy.png"))
    a = p.parse_args()
    out = subprocess.run([a.bench], capture_output=True, text=True, check=True).stdout
    with open(a.csv, "w") as f:
        f.write(out)
    rows = list(csv.DictReader(io.StringIO(out)))
    for r in rows:
        print(f"{r['substeps']:>3} substeps ({float(r['substep_over_bound']):.2f} of the bound): "
              f"sigma^2 {100 * float(r['sigma2_error']):+.3f} %, peak {100 * float(r['peak_error']):+.3f} %, "
              f"max/start {float(r['max_over_start']):.4f}, {float(r['ms_per_step']):.2f} ms/step, "
              f"ledger change {r['ledger_change']}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = [int(r["substeps"]) for r in rows]
    stable = [float(r["substep_over_bound"]) <= 1.0 for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for key, label in (("sigma2_error", "sigma^2"), ("peak_error", "peak")):
        ax[0].plot(n, [100 * abs(float(r[key])) for r in rows], "o-", label=label)
    for k, s in zip(n, stable):
        if not s:
            ax[0].axvline(k, color="red", alpha=0.15, lw=8)
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("substeps per 2 ms step")
    ax[0].set_ylabel("|error| against the continuum, %")
    ax[0].set_title("Gaussian pulse, k_d 0.01 m^2/s, 5 mm nodes (red: beyond the bound)", fontsize=9)
    ax[0].legend()
    ax[1].plot(n, [float(r["ms_per_step"]) for r in rows], "o-")
    ax[1].set_xscale("log")
    ax[1].set_xlabel("substeps per 2 ms step")
    ax[1].set_ylabel("ms per step (3,721 nodes)")
    ax[1].set_title("cost")
    fig.tight_layout()
    fig.savefig(a.png, dpi=100)
    print(f"wrote {a.csv} and {a.png}")


if __name__ == "__main__":
    main()
