#!/usr/bin/env python3
"""Side-by-side benchmark: the Martin & Moyce dam break in soak and in SPlisHSPlasH.

SPlisHSPlasH (PyPI `pysplishsplash`, Bender's DFSPH reference implementation)
runs the same particles as soak: per size, an untimed one-step soak run (it
also fills soak's program cache) gives the t = 0 fluid particles (first output
frame) and the boundary samples (boundary.h5), and the script hands exactly
those to SPlisHSPlasH (FluidModels / RigidBodies particleFile; the template is
bench/peer/dam_break_peer_template.json), with the same particle radius,
support radius 4r, cubic spline,
DFSPH tolerances, CFL rule, largest step, gravity, XSPH coefficient and end
time.  It times both on this machine in one run, interleaved (for each size:
soak, peer, soak, peer, ...) to cancel drift, and measures both codes' density
error THE SAME WAY from the saved particle states (see "Density error" below).
A benchmark, not a test: it is not part of CI.

Usage
-----
    python3 bench/peer_splishsplash.py                      # 20k fluid particles, 0.3 s, 2 repeats
    python3 bench/peer_splishsplash.py --sizes 20k,75k --csv /tmp/peer.csv
    python3 bench/peer_splishsplash.py --sizes 4k --end 0.05 --repeats 1   # quick check (~1 min)
    python3 bench/peer_splishsplash.py --sizes r=0.002      # a particle radius instead of a count

The first call creates a virtual environment (--venv, default
~/.cache/soak-peer-venv; the repository's bench/ is not git-ignored) with
`pip install pysplishsplash numpy h5py scipy`, then re-runs itself inside it.
It needs a built soak CLI (--soak, default build/cli/soak; build it with
`cmake --build build --target soak_cli`).  Outputs of every run stay under
--work (default /tmp/soak-peer-bench): soak's frames, the generated
SPlisHSPlasH scene and its log.

Sizes: "20k" or "20000" picks the particle radius whose 2r lattice in the
scene's fluid block is closest to that many particles (20k -> r = 1.16 mm,
19,992; 75k -> r = 0.75 mm, 75,088); "r=0.00116" gives the radius.

Output: a table (and --csv PATH) with, per code and size, the fluid particle
count, steps, simulated time, wall s (the whole run: setup + steps + output),
loop s (the time-step loop only), wall per simulated second and ms per step
(both from the loop), average density / divergence solver iterations, the
density error (same measure for both codes, average and max), the front
position x_max / a at the end, the 1-min load average when the run
started (the machine is shared), and the ratios soak / peer.  The CSV has one
row per run, one "median" row per code and size (median over repeats), and one
"ratio" row per size.  Exit status 1 if either code fails (non-zero exit, a
non-finite state, a particle outside the container, or soak's status not
SOAK_OK), 2 for bad arguments.

What is matched (soak key  <->  SPlisHSPlasH key)
-------------------------------------------------
* particles: soak's t = 0 fluid particles and boundary samples are loaded into
  SPlisHSPlasH as they are (Partio ASCII .geo files), so geometry, spacing,
  the 2.2r quiet-start gap and the wall placement (1.2r outside the box) are
  identical; mass rho0 (2r)^3 in both (checked; SPlisHSPlasH 2.19 gives the
  same; if a version differs the script sets soak's mass with setMass).
* fluid.particle_radius <-> particleRadius; support h = 4r in both.
* kernel: cubic spline <-> kernel = gradKernel = 0 "Cubic spline" (set through
  the API: SPlisHSPlasH's DFSPH switches to its tabulated "Precomputed cubic
  spline", which --kernel precomputed keeps: the same function, and here
  the same iteration counts and density error; its speed effect was not
  consistent on the busy machine (20k: 142 vs 257 ms/step, 75k: 562 vs 500).
  It is SPlisHSPlasH's own default for DFSPH.
* DFSPH: fluid.solver.density_tolerance 1e-4 <-> maxError 0.01 (%);
  divergence_tolerance 1e-3 <-> maxErrorV 0.1 (%); min_iterations 2 <->
  minIterations 2; max_iterations 100 <-> maxIterations = maxIterationsV = 100;
  divergence solve on.
* time.cfl 0.4 <-> cflMethod 1, cflFactor = cfl / 0.4 (SPlisHSPlasH:
  dt = cflFactor 0.4 2r / max|v + a dt|; soak: dt (v_max + |g| dt) = cfl 2r);
  time.dt <-> timeStepSize = cflMaxTimeStepSize; cflMinTimeStepSize 1e-7.
* boundaries: Akinci 2012 <-> boundaryHandlingMethod 0, psi = rho0 / sum W.
* viscosity: XSPH only, v_i += c sum_j (m_j/rho_j)(v_j - v_i) W_ij in both
  (same formula, after the divergence solve, before the pressure solve):
  fluid.viscosity.xsph <-> XSPH fluid coefficient (set through the API:
  the Materials key is not read), boundary XSPH 0, viscosityMethod 0 (none).
  Not SPlisHSPlasH's "Standard" viscosity: its 0.01 m^2/s default is 10^4 x
  water and blows up at CFL steps; XSPH 0.1 is soak's default.
* gravity, rest density, end time and output frame times (first step at or
  past k / fps) are the same.

Known differences that remain
-----------------------------
* Device: soak runs OpenCL kernels on pocl (CPU, all cores); SPlisHSPlasH is
  OpenMP C++ (all cores; --threads sets OMP_NUM_THREADS).  Both single
  precision (SPlisHSPlasH's position buffer reads back as float32).  Both
  slow down when another process takes a core (one SPlisHSPlasH run during a
  compile took 15x longer per step than the same run later), so on a busy
  machine compare runs with a similar "load" column.
* Neighbour search: soak radix-sorts the particles into a cell grid and
  builds compact neighbour lists each step; SPlisHSPlasH uses CompactNSearch
  with z-sort (and, if built with them, AVX kernels and precomputed
  V_j grad W_ij).
* The divergence solve: soak does at least min_iterations (2) there too,
  SPlisHSPlasH at least 1.
* Solver start: soak warm-starts both solves from the last step's
  pressures; SPlisHSPlasH's density solve warm-starts only if it was built
  with USE_WARMSTART (else it starts from p = alpha max(rho_adv - rho0, 0)),
  which Python does not show.  This is the likely reason for the different
  iteration counts at about equal measured density error (density
  iterations per step, soak vs SPlisHSPlasH: 20k 10.9 vs 32.0, 75k over
  0.1 s 23.8 vs 75.9), while an iteration costs SPlisHSPlasH less.
* CFL: soak bounds dt by last step's max speed + |g| dt, SPlisHSPlasH by
  the current max |v + a dt| (a: gravity and XSPH), so their steps differ a
  little; the table's dt avg shows by how much.
* Timing: soak's wall_s counts from run start (OpenCL context, program cache
  load, boundary sampling) and includes writing the frames; its loop time is
  the sum of its stage timers.  SPlisHSPlasH's loop time is measured in the
  per-step callback from the end of step 1 to the end (the frame copies
  excluded), so its step 1 is left out and the rates use steps 2..n.

Density error (the same measure for both)
-----------------------------------------
For every output frame after t = 0, from the saved positions:
rho_i = sum_j m_j W(|x_i - x_j|, 4r) + sum_k psi_k W(|x_i - x_k|, 4r) over
fluid j (self included) and boundary samples k, psi_k = rho0 / sum_l W_kl over
the samples (Akinci 2012), cubic spline.  Reported: the average over fluid
particles of max(rho_i / rho0 - 1, 0) (what a DFSPH solver bounds, but here
measured after the positions moved), averaged over the frames, and the largest
rho_i / rho0 - 1 of any frame.  soak's own solver error (its predicted density)
is reported separately as soak_solver_err; SPlisHSPlasH does not expose its.
"""

import argparse
import csv
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
DEFAULT_VENV = os.path.join(os.path.expanduser("~"), ".cache", "soak-peer-venv")
GL_PRELOAD = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"  # import pysplishsplash segfaults without it (Debian 12)
PIP_PACKAGES = ["pysplishsplash", "numpy", "h5py", "scipy"]
TEMPLATE = os.path.join(HERE, "peer", "dam_break_peer_template.json")


class BenchError(Exception):
    pass


# --------------------------------------------------------------------------- bootstrap

def venv_python(venv):
    return os.path.join(venv, "bin", "python")


def ensure_venv(venv):
    py = venv_python(venv)
    check = [py, "-c", "import numpy, h5py, scipy, importlib.util as u; "
             "raise SystemExit(0 if u.find_spec('pysplishsplash') else 1)"]
    if os.path.exists(py) and subprocess.run(check, capture_output=True).returncode == 0:
        return py
    print(f"[setup] creating {venv} with {' '.join(PIP_PACKAGES)}", file=sys.stderr)
    if not os.path.exists(py):
        subprocess.run([sys.executable, "-m", "venv", venv], check=True)
    subprocess.run([py, "-m", "pip", "install", "-q"] + PIP_PACKAGES, check=True)
    if subprocess.run(check, capture_output=True).returncode != 0:
        raise BenchError(f"{venv}: the packages did not install")
    return py


def in_venv(venv):
    return os.path.realpath(sys.prefix) == os.path.realpath(venv)


# --------------------------------------------------------------------------- sizes

def lattice_count(r, lo, hi):
    n = 1
    for a in range(3):
        n *= max(1, int(math.floor((hi[a] - lo[a]) / (2 * r) * (1 + 1e-6))))
    return n


def radius_for(target, lo, hi):
    vol = 1.0
    for a in range(3):
        vol *= hi[a] - lo[a]
    r0 = (vol / target) ** (1 / 3) / 2
    best = None
    for k in range(-300, 301):
        r = float(f"{r0 * (1 + 0.0005 * k):.3g}")
        n = lattice_count(r, lo, hi)
        key = (abs(n - target), -r)
        if best is None or key < best[0]:
            best = (key, r, n)
    return best[1], best[2]


def parse_sizes(text, lo, hi):
    out = []
    for tok in text.split(","):
        tok = tok.strip().lower()
        if not tok:
            continue
        if tok.startswith("r="):
            r = float(tok[2:])
            out.append((f"r={r:g}", r, lattice_count(r, lo, hi)))
            continue
        mult = 1
        if tok.endswith("k"):
            mult, tok = 1000, tok[:-1]
        elif tok.endswith("m"):
            mult, tok = 1000000, tok[:-1]
        n = int(float(tok) * mult)
        if n < 8:
            raise BenchError(f"--sizes: {n} particles is too few")
        r, got = radius_for(n, lo, hi)
        label = f"{n // 1000}k" if n >= 1000 and n % 1000 == 0 else str(n)
        out.append((label, r, got))
    if not out:
        raise BenchError("--sizes: no size given")
    return out


# --------------------------------------------------------------------------- soak side

def soak_sets(a, r):
    return ["fluid.particle_radius=%r" % r, "time.cfl=%r" % a.cfl, "time.dt=%r" % a.dt_max,
            "run.fps=%r" % a.fps, "fluid.viscosity.xsph=%r" % a.xsph,
            "fluid.solver.density_tolerance=%r" % (a.density_tol_pct / 100),
            "fluid.solver.divergence_tolerance=%r" % (a.divergence_tol_pct / 100),
            "fluid.solver.min_iterations=2", "fluid.solver.max_iterations=100"]


def run_soak(a, r, out, end):
    if os.path.isdir(out):
        shutil.rmtree(out)
    cmd = [a.soak, "run", a.scene, "--json", "--quiet", "--out", out, "--end", repr(end)]
    for s in soak_sets(a, r):
        cmd += ["--set", s]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    process_s = time.perf_counter() - t0
    try:
        res = json.loads(p.stdout[p.stdout.index("{"):])
    except ValueError:
        res = None
    if p.returncode != 0 or not res or res.get("status") != "SOAK_OK" or not res.get("stable", False):
        msg = (res or {}).get("error") or p.stderr.strip()[-2000:] or p.stdout.strip()[-2000:]
        raise BenchError(f"soak failed (exit {p.returncode}): {msg}\n  command: {' '.join(cmd)}")
    res["_process_s"] = process_s
    res["_command"] = cmd
    return res


def soak_frames(out):
    import h5py
    import numpy as np
    d = os.path.join(out, "frames")
    frames = []
    for name in sorted(os.listdir(d)):
        if name.endswith(".h5"):
            with h5py.File(os.path.join(d, name), "r") as f:
                frames.append((float(f.attrs["time"]), np.asarray(f["position"], dtype=np.float64),
                               np.asarray(f["mass"], dtype=np.float64), np.asarray(f["velocity"], dtype=np.float64)))
    frames.sort(key=lambda x: x[0])
    with h5py.File(os.path.join(out, "boundary.h5"), "r") as f:
        boundary = np.asarray(f["position"], dtype=np.float64)
    return frames, boundary


# --------------------------------------------------------------------------- peer side (orchestrator)

def write_geo(path, pts):
    """Partio's ASCII Houdini GEO: position + one int attribute (the reader needs a PointAttrib section)."""
    import numpy as np
    n = len(pts)
    with open(path, "w") as o:
        o.write("PGEOMETRY V5\nNPoints %d NPrims 0\nNPointGroups 0 NPrimGroups 0\n"
                "NPointAttrib 1 NVertexAttrib 0 NPrimAttrib 0 NAttrib 0\nPointAttrib\nid 1 int 0\n" % n)
        rows = np.column_stack([np.asarray(pts, dtype=np.float64), np.arange(n)])
        np.savetxt(o, rows, fmt="%.9g %.9g %.9g 1 (%d)")
        o.write("beginExtra\nendExtra\n")


def write_box_obj(path, lo, hi):
    v = [(x, y, z) for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])]
    faces = [(1, 3, 2), (2, 3, 4), (5, 6, 7), (6, 8, 7), (1, 2, 5), (2, 6, 5),
             (3, 7, 4), (4, 7, 8), (1, 5, 3), (3, 5, 7), (2, 4, 6), (4, 8, 6)]
    with open(path, "w") as o:
        for p in v:
            o.write("v %.9g %.9g %.9g\n" % p)
        for f in faces:
            o.write("f %d %d %d\n" % f)


def strip_doc(x):
    if isinstance(x, dict):
        return {k: strip_doc(v) for k, v in x.items() if not k.startswith("_")}
    if isinstance(x, list):
        return [strip_doc(v) for v in x]
    return x


def make_peer_scene(a, scene, r, soak_out, peer_dir):
    frames, boundary = soak_frames(soak_out)
    t0, x0, m0, v0 = frames[0]
    if t0 != 0.0:
        raise BenchError(f"{soak_out}: the first frame is at t = {t0}, not the initial state")
    os.makedirs(peer_dir, exist_ok=True)
    write_geo(os.path.join(peer_dir, "fluid.geo"), x0)
    write_geo(os.path.join(peer_dir, "boundary.geo"), boundary)
    write_box_obj(os.path.join(peer_dir, "container.obj"), boundary.min(0), boundary.max(0))
    with open(TEMPLATE) as f:
        s = strip_doc(json.load(f))
    c = s["Configuration"]
    c["particleRadius"] = r
    c["gravitation"] = list(scene.get("gravity", [0, 0, -9.81]))
    c["timeStepSize"] = a.dt_max
    c["cflMaxTimeStepSize"] = a.dt_max
    if a.cfl > 0:
        c["cflMethod"], c["cflFactor"] = 1, a.cfl / 0.4
    else:
        c["cflMethod"] = 0
    c["kernel"] = c["gradKernel"] = 0 if a.kernel == "cubic" else 4
    c["DFSPH"]["maxError"] = a.density_tol_pct
    c["DFSPH"]["maxErrorV"] = a.divergence_tol_pct
    mat = s["Materials"][0]
    mat["density0"] = scene["fluid"].get("rest_density", 1000)
    mat["xsph"] = a.xsph
    path = os.path.join(peer_dir, "scene.json")
    with open(path, "w") as f:
        json.dump(s, f, indent=1)
    return {"scene": path, "mass": float(m0[0]), "boundary": boundary, "x0": x0,
            "box_lo": boundary.min(0).tolist(), "box_hi": boundary.max(0).tolist()}


def run_peer(a, setup, end, out_dir, tag):
    spec = {"scene": setup["scene"], "end": end, "fps": a.fps, "kernel": a.kernel, "xsph": a.xsph,
            "mass": setup["mass"], "density_tol_pct": a.density_tol_pct,
            "divergence_tol_pct": a.divergence_tol_pct, "box_lo": setup["box_lo"], "box_hi": setup["box_hi"],
            "outdir": os.path.join(out_dir, "peer_out_" + tag), "result": os.path.join(out_dir, f"peer_{tag}.npz")}
    spec_path = os.path.join(out_dir, f"peer_{tag}_spec.json")
    with open(spec_path, "w") as f:
        json.dump(spec, f, indent=1)
    if os.path.exists(spec["result"]):
        os.remove(spec["result"])
    env = dict(os.environ)
    if os.path.exists(GL_PRELOAD):
        env["LD_PRELOAD"] = (GL_PRELOAD + " " + env.get("LD_PRELOAD", "")).strip()
    if a.threads:
        env["OMP_NUM_THREADS"] = str(a.threads)
    log = os.path.join(out_dir, f"peer_{tag}.log")
    t0 = time.perf_counter()
    with open(log, "w") as lf:
        p = subprocess.run([sys.executable, os.path.abspath(__file__), "--peer-worker", spec_path],
                           stdout=lf, stderr=subprocess.STDOUT, env=env)
    process_s = time.perf_counter() - t0
    if p.returncode != 0 or not os.path.exists(spec["result"]):
        with open(log, errors="replace") as lf:
            tail = lf.read()[-3000:]
        raise BenchError(f"SPlisHSPlasH failed (exit {p.returncode}); log {log}:\n{tail}")
    import numpy as np
    z = np.load(spec["result"], allow_pickle=False)
    res = json.loads(str(z["summary"]))
    res["_process_s"] = process_s
    res["_log"] = log
    nf = int(z["nframes"])
    res["_frames"] = [(float(z["time_%d" % k]), z["pos_%d" % k].astype(np.float64),
                       z["mass_%d" % k].astype(np.float64), z["vel_%d" % k].astype(np.float64)) for k in range(nf)]
    if res.get("status") != "ok":
        raise BenchError(f"SPlisHSPlasH run not usable: {res.get('status')} (log {log})")
    return res


# --------------------------------------------------------------------------- peer side (worker, inside the venv)

def peer_worker(spec_path):
    import numpy as np
    import pysplishsplash as sph
    with open(spec_path) as f:
        spec = json.load(f)
    end, fps = spec["end"], spec["fps"]
    t_init0 = time.perf_counter()
    base = sph.Exec.SimulatorBase()
    base.init(sceneFile=os.path.abspath(spec["scene"]), useGui=False, useCache=False,
              outputDir=spec["outdir"], initialPause=False, stopAt=end)
    base.initSimulation()
    sim = sph.Simulation.getCurrent()
    fm = sim.getFluidModel(0)
    ts = sim.getTimeStep()
    tm = sph.TimeManager.getCurrent()
    kernel = 0 if spec["kernel"] == "cubic" else 4
    sim.setValueInt(sph.Simulation.KERNEL_METHOD, kernel)
    sim.setValueInt(sph.Simulation.GRAD_KERNEL_METHOD, kernel)
    fm.getXSPH().setValueFloat(sph.XSPH.FLUID_COEFFICIENT, spec["xsph"])
    fm.getXSPH().setValueFloat(sph.XSPH.BOUNDARY_COEFFICIENT, 0.0)
    fm.setValueInt(sph.FluidModel.VISCOSITY_METHOD, 0)
    ts.setValueFloat(sph.TimeStepDFSPH.MAX_ERROR, spec["density_tol_pct"])
    ts.setValueFloat(sph.TimeStepDFSPH.MAX_ERROR_V, spec["divergence_tol_pct"])
    n = fm.numActiveParticles()
    mass_set = False
    if abs(fm.getMass(0) - spec["mass"]) > 1e-5 * spec["mass"]:
        for i in range(n):
            fm.setMass(i, spec["mass"])
        mass_set = True
    max_it = ts.getValueUInt(sph.TimeStepDFSPH.MAX_ITERATIONS)
    init_s = time.perf_counter() - t_init0

    st = {"steps": 0, "it": [], "itv": [], "dt": [], "capture_s": 0.0, "t1": None, "T1": None,
          "next": 1, "frames": [], "settings": None, "t_end": None}

    def grab():
        k = fm.numActiveParticles()
        x = np.array(np.asarray(fm.getFieldBuffer("position"))[:k], dtype=np.float32)
        v = np.array(np.asarray(fm.getFieldBuffer("velocity"))[:k], dtype=np.float32)
        m = np.array([fm.getMass(0)], dtype=np.float32).repeat(k) if k else np.zeros(0, np.float32)
        return x, v, m

    def cb():
        c0 = time.perf_counter()
        st["steps"] += 1
        st["it"].append(ts.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS))
        st["itv"].append(ts.getValueInt(sph.TimeStepDFSPH.SOLVER_ITERATIONS_V))
        st["dt"].append(tm.getTimeStepSize())
        t = tm.getTime()
        if st["steps"] == 1:
            st["T1"] = t
            st["settings"] = {
                "kernel": sim.getValueInt(sph.Simulation.KERNEL_METHOD),
                "gradKernel": sim.getValueInt(sph.Simulation.GRAD_KERNEL_METHOD),
                "boundaryHandlingMethod": sim.getValueInt(sph.Simulation.BOUNDARY_HANDLING_METHOD),
                "cflMethod": sim.getValueInt(sph.Simulation.CFL_METHOD),
                "cflFactor": sim.getValueFloat(sph.Simulation.CFL_FACTOR),
                "cflMaxTimeStepSize": sim.getValueFloat(sph.Simulation.CFL_MAX_TIMESTEPSIZE),
                "particleRadius": sim.getParticleRadius(), "supportRadius": sim.getSupportRadius(),
                "xsph": fm.getXSPH().getValueFloat(sph.XSPH.FLUID_COEFFICIENT),
                "xsphBoundary": fm.getXSPH().getValueFloat(sph.XSPH.BOUNDARY_COEFFICIENT),
                "viscosityMethod": fm.getValueInt(sph.FluidModel.VISCOSITY_METHOD),
                "maxError": ts.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR),
                "maxErrorV": ts.getValueFloat(sph.TimeStepDFSPH.MAX_ERROR_V),
                "minIterations": ts.getValueUInt(sph.TimeStepDFSPH.MIN_ITERATIONS),
                "maxIterations": max_it,
                "maxIterationsV": ts.getValueUInt(sph.TimeStepDFSPH.MAX_ITERATIONS_V),
                "mass": fm.getMass(0), "mass_set_to_soak": mass_set,
                "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", ""),
            }
        done = t >= end - 1e-7
        if t >= st["next"] / fps - 1e-7 or done:
            x, v, m = grab()
            st["frames"].append((t, x, v, m))
            while st["next"] / fps - 1e-7 <= t:
                st["next"] += 1
        if done:
            base.setValueFloat(base.STOP_AT, 1e-9)  # stop at the first step at or past end, as soak does
        # the loop runs from the end of step 1's callback to the end of the last one, less the callbacks
        c1 = time.perf_counter()
        if st["steps"] == 1:
            st["t1"] = c1
        else:
            st["capture_s"] += c1 - c0
        if done:
            st["t_end"] = c1

    base.setTimeStepCB(cb)
    x0, v0, m0 = grab()
    st["frames"].append((0.0, x0, v0, m0))
    t_run0 = time.perf_counter()
    base.runSimulation()
    t_run1 = time.perf_counter()
    t_end = st["t_end"] or t_run1
    T_end = tm.getTime()
    steps = st["steps"]
    loop_s = (t_end - st["t1"] - st["capture_s"]) if steps > 1 else float("nan")
    status = "ok"
    lo, hi = np.array(spec["box_lo"]), np.array(spec["box_hi"])
    for (t, x, v, m) in st["frames"]:
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            status = f"non-finite state at t = {t:.4f}"
            break
        if len(x) and ((x < lo).any() or (x > hi).any()):
            status = f"particles outside the container at t = {t:.4f}"
            break
    if steps == 0 or T_end < end - 1e-6:
        status = f"stopped at t = {T_end} before end {end}"
    summary = {
        "status": status, "steps": steps, "sim_time": T_end, "fluid": n,
        "wall_s": init_s + (t_end - t_run0) - st["capture_s"], "init_s": init_s,
        "loop_s": loop_s, "loop_steps": steps - 1, "loop_sim_time": T_end - st["T1"] if steps else 0.0,
        "it_density_avg": float(np.mean(st["it"])) if steps else 0.0,
        "it_density_max": int(max(st["it"])) if steps else 0,
        "it_divergence_avg": float(np.mean(st["itv"])) if steps else 0.0,
        "capped_steps": int(sum(1 for i in st["it"] if i >= max_it)),
        "dt_avg": float(np.mean(st["dt"])) if steps else 0.0, "dt_min": float(min(st["dt"])) if steps else 0.0,
        "settings": st["settings"],
    }
    arrays = {"summary": np.array(json.dumps(summary)), "nframes": np.array(len(st["frames"]))}
    for k, (t, x, v, m) in enumerate(st["frames"]):
        arrays["time_%d" % k] = np.array(t)
        arrays["pos_%d" % k] = x
        arrays["vel_%d" % k] = v
        arrays["mass_%d" % k] = m
    tmp = spec["result"] + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, spec["result"])
    sys.stdout.flush()
    base.cleanup()
    return 0


# --------------------------------------------------------------------------- density measure

def cubic_w(d, h):
    import numpy as np
    q = d / h
    k = 8.0 / (math.pi * h ** 3)
    with np.errstate(invalid="ignore", over="ignore"):
        w = np.where(q <= 0.5, k * (6.0 * q ** 3 - 6.0 * q ** 2 + 1.0),
                     np.where(q <= 1.0, 2.0 * k * (1.0 - q) ** 3, 0.0))
    return np.where(np.isfinite(d), w, 0.0)


def kernel_sum(tree, pts, h, weights=None, k=64):
    """sum_j w_j W(|x - x_j|, h) for each x in pts over the points of tree (self included if present)."""
    import numpy as np
    out = np.zeros(len(pts))
    if len(pts) == 0 or tree.n == 0:
        return out
    for s in range(0, len(pts), 20000):
        q = pts[s:s + 20000]
        kk = min(k, tree.n)
        while True:
            d, i = tree.query(q, k=kk, distance_upper_bound=h)
            if d.ndim == 1:
                d, i = d[:, None], i[:, None]
            if kk >= tree.n or not np.isfinite(d[:, -1]).any():
                break
            kk = min(2 * kk, tree.n)
        w = cubic_w(d, h)
        if weights is not None:
            wi = np.where(i < tree.n, i, 0)
            w = w * weights[wi]
        out[s:s + len(q)] = w.sum(1)
    return out


class DensityMeter:
    def __init__(self, boundary, r, rho0):
        from scipy.spatial import cKDTree
        import numpy as np
        self.h = 4.0 * r
        self.rho0 = rho0
        self.xb = boundary
        self.tb = cKDTree(boundary) if len(boundary) else None
        self.psi = np.full(len(boundary), np.nan)

    def _psi_for(self, idx):
        import numpy as np
        need = idx[np.isnan(self.psi[idx])]
        if len(need):
            s = kernel_sum(self.tb, self.xb[need], self.h, k=128)
            self.psi[need] = self.rho0 / s

    def frame(self, x, m):
        """(average of max(rho/rho0 - 1, 0), max of rho/rho0 - 1) over the fluid particles x."""
        from scipy.spatial import cKDTree
        import numpy as np
        rho = kernel_sum(cKDTree(x), x, self.h, weights=m, k=64)
        if self.tb is not None:
            lo, hi = x.min(0) - self.h, x.max(0) + self.h
            idx = np.nonzero(((self.xb >= lo) & (self.xb <= hi)).all(1))[0]
            if len(idx):
                self._psi_for(idx)
                from scipy.spatial import cKDTree as T
                sub = T(self.xb[idx])
                rho += kernel_sum(sub, x, self.h, weights=self.psi[idx], k=128)
        e = rho / self.rho0 - 1.0
        return float(np.maximum(e, 0).mean()), float(e.max())

    def run(self, frames):
        avgs, maxs = [], []
        for (t, x, m, v) in frames:
            if t <= 0.0:
                continue
            a, b = self.frame(x, m)
            avgs.append(a)
            maxs.append(b)
        if not avgs:
            return float("nan"), float("nan")
        return sum(avgs) / len(avgs), max(maxs)


# --------------------------------------------------------------------------- report

COLUMNS = [("code", "code", "%s"), ("size", "size", "%s"), ("repeat", "rep", "%s"), ("radius", "r mm", "%.3f"),
           ("fluid", "fluid", "%d"), ("boundary", "bound.", "%d"), ("steps", "steps", "%d"),
           ("sim_time", "sim s", "%.3f"), ("wall_s", "wall s", "%.2f"), ("loop_s", "loop s", "%.2f"),
           ("wall_per_sim_s", "wall/sim s", "%.2f"), ("ms_per_step", "ms/step", "%.1f"),
           ("it_density_avg", "it rho", "%.2f"), ("it_divergence_avg", "it div", "%.2f"),
           ("density_err_avg", "rho err avg", "%.2e"), ("density_err_max", "rho err max", "%.2e"),
           ("front_x_over_a", "front x/a", "%.2f"), ("soak_solver_err", "soak solv.err", "%.1e"),
           ("dt_avg", "dt avg", "%.2e"), ("load1", "load", "%.1f")]


def fmt(v, f):
    if v is None or v == "":
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "-"
    try:
        return f % v
    except TypeError:
        return str(v)


def print_table(rows):
    head = [c[1] for c in COLUMNS]
    body = []
    for r in rows:
        body.append([fmt(r.get(c[0]), c[2] if not (r.get("code", "").startswith("ratio") and c[2] != "%s")
                         else "%.3f") for c in COLUMNS])
    if not body:
        print("(no run finished)")
        return
    width = [max([len(head[i])] + [len(b[i]) for b in body]) for i in range(len(head))]
    line = "  ".join(h.rjust(width[i]) for i, h in enumerate(head))
    print(line)
    print("-" * len(line))
    for b in body:
        print("  ".join(x.rjust(width[i]) for i, x in enumerate(b)))


def front(frames, a_col, x_wall):
    t, x, m, v = frames[-1]
    return float((x[:, 0].max() - x_wall) / a_col)


def summarize(rows, sizes):
    out = []
    keys = ["fluid", "boundary", "steps", "sim_time", "wall_s", "loop_s", "wall_per_sim_s", "ms_per_step",
            "it_density_avg", "it_divergence_avg", "density_err_avg", "density_err_max", "front_x_over_a",
            "soak_solver_err", "dt_avg", "load1"]
    for (label, r, _) in sizes:
        med = {}
        for code in ("soak", "peer"):
            rs = [x for x in rows if x["size"] == label and x["code"] == code]
            if not rs:
                continue
            m = {"code": code, "size": label, "repeat": "median", "radius": r * 1000}
            for k in keys:
                vals = [x[k] for x in rs if isinstance(x.get(k), (int, float)) and not
                        (isinstance(x.get(k), float) and math.isnan(x[k]))]
                m[k] = statistics.median(vals) if vals else float("nan")
            med[code] = m
            out.append(m)
        if "soak" in med and "peer" in med:
            ratio = {"code": "ratio soak/peer", "size": label, "repeat": "", "radius": r * 1000}
            for k in ("fluid", "steps", "wall_s", "loop_s", "wall_per_sim_s", "ms_per_step", "it_density_avg",
                      "it_divergence_avg", "density_err_avg", "density_err_max", "front_x_over_a", "dt_avg"):
                s, p = med["soak"].get(k), med["peer"].get(k)
                ratio[k] = s / p if isinstance(s, (int, float)) and isinstance(p, (int, float)) and p else float("nan")
            out.append(ratio)
    return out


# --------------------------------------------------------------------------- main

def main(argv):
    ap = argparse.ArgumentParser(description="soak vs SPlisHSPlasH dam break (see the module docstring)",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="20k", help="comma list: fluid particle counts (20k, 75k, 4000) or r=RADIUS")
    ap.add_argument("--end", type=float, default=0.3, help="simulated end time, s (default 0.3)")
    ap.add_argument("--fps", type=float, default=20, help="output frames per s for the density measure (default 20)")
    ap.add_argument("--repeats", type=int, default=2, help="runs per code and size, interleaved (default 2)")
    ap.add_argument("--cfl", type=float, default=None, help="soak time.cfl (default: the scene's, 0.4)")
    ap.add_argument("--dt-max", type=float, default=None, help="largest step, s (default: the scene's time.dt)")
    ap.add_argument("--xsph", type=float, default=None, help="XSPH coefficient in both (default: the scene's, 0.1)")
    ap.add_argument("--density-tol-pct", type=float, default=0.01, help="density tolerance in %% (default 0.01)")
    ap.add_argument("--divergence-tol-pct", type=float, default=0.1, help="divergence tolerance in %% (default 0.1)")
    ap.add_argument("--kernel", choices=["cubic", "precomputed"], default="cubic",
                    help="SPlisHSPlasH kernel: cubic spline (default) or its tabulated version")
    ap.add_argument("--threads", type=int, default=0, help="OMP_NUM_THREADS for SPlisHSPlasH (default: unset)")
    ap.add_argument("--csv", default=None, help="write the rows to this CSV file")
    ap.add_argument("--json", default=None, help="write all rows and settings to this JSON file")
    ap.add_argument("--work", default="/tmp/soak-peer-bench", help="working folder (default /tmp/soak-peer-bench)")
    ap.add_argument("--venv", default=DEFAULT_VENV, help=f"virtual environment (default {DEFAULT_VENV})")
    ap.add_argument("--soak", default=os.path.join(REPO, "build", "cli", "soak"), help="soak CLI binary")
    ap.add_argument("--scene", default=os.path.join(REPO, "bench", "scenes", "dam_break_mm.json"),
                    help="soak base scene (one fluid block, one container box)")
    ap.add_argument("--peer-worker", metavar="SPEC", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)

    if a.peer_worker:
        return peer_worker(a.peer_worker)

    try:
        if not in_venv(a.venv):
            py = ensure_venv(a.venv)
            os.execv(py, [py, os.path.abspath(__file__)] + argv)
        return bench(a)
    except BenchError as e:
        print(f"peer_splishsplash: {e}", file=sys.stderr)
        return 1


def bench(a):
    import numpy as np  # noqa: F401  (inside the venv from here on)
    if not os.path.exists(a.soak):
        raise BenchError(f"{a.soak}: no soak CLI (cmake --build build --target soak_cli)")
    with open(a.scene) as f:
        scene = json.load(f)
    blocks = scene["fluid"].get("blocks", [])
    boxes = [b for b in scene.get("boundaries", []) if b.get("type") == "box" and b.get("container")]
    if len(blocks) != 1 or len(boxes) != 1:
        raise BenchError(f"{a.scene}: expected one fluid block and one container box")
    lo, hi = blocks[0]["min"], blocks[0]["max"]
    a.cfl = scene.get("time", {}).get("cfl", 0.0) if a.cfl is None else a.cfl
    a.dt_max = scene.get("time", {}).get("dt", 1e-3) if a.dt_max is None else a.dt_max
    a.xsph = scene["fluid"].get("viscosity", {}).get("xsph", 0.1) if a.xsph is None else a.xsph
    rho0 = scene["fluid"].get("rest_density", 1000.0)
    if a.repeats < 1 or a.end <= 0 or a.fps <= 0:
        print("peer_splishsplash: --repeats, --end and --fps must be positive", file=sys.stderr)
        return 2
    try:
        sizes = parse_sizes(a.sizes, lo, hi)
    except (BenchError, ValueError) as e:
        print(f"peer_splishsplash: {e}", file=sys.stderr)
        return 2
    a_col = hi[0] - lo[0]  # the column width a (Martin & Moyce)
    os.makedirs(a.work, exist_ok=True)
    print(f"# soak {a.soak}\n# scene {a.scene}; end {a.end} s, fps {a.fps}, cfl {a.cfl}, dt max {a.dt_max}, "
          f"xsph {a.xsph}, tolerances {a.density_tol_pct} % / {a.divergence_tol_pct} %, kernel {a.kernel}, "
          f"repeats {a.repeats}\n# sizes " + ", ".join(f"{l}: r = {r * 1000:.3f} mm, {n} lattice sites"
                                                        for l, r, n in sizes), flush=True)
    rows, failures, settings = [], [], {}
    for (label, r, _) in sizes:
        sdir = os.path.join(a.work, label)
        os.makedirs(sdir, exist_ok=True)
        # an untimed one-step soak run: the initial particles and boundary samples both codes start from
        # (so the peer runs even if a timed soak run fails), and it fills soak's program cache
        setup, meter = None, None
        print(f"[setup] {label}: soak's initial particles ...", end=" ", flush=True)
        try:
            out = os.path.join(sdir, "setup")
            run_soak(a, r, out, a.dt_max)
            setup = make_peer_scene(a, scene, r, out, os.path.join(sdir, "peer_scene"))
            meter = DensityMeter(setup["boundary"], r, rho0)
            print(f"{len(setup['x0'])} fluid, {len(setup['boundary'])} boundary particles", flush=True)
        except BenchError as e:
            print("FAILED", flush=True)
            print(f"peer_splishsplash: {label} setup: {e}", file=sys.stderr)
            failures.append(f"{label} setup")
            continue
        for rep in range(1, a.repeats + 1):
            for code in ("soak", "peer"):
                tag = f"{label} #{rep} {code}"
                print(f"[run] {tag} ...", end=" ", flush=True)
                load1 = os.getloadavg()[0]  # the machine is shared: say how busy it was
                try:
                    if code == "soak":
                        out = os.path.join(sdir, f"soak_{rep}")
                        res = run_soak(a, r, out, a.end)
                        frames, boundary = soak_frames(out)
                        if len(boundary) != len(setup["boundary"]) or len(frames[0][1]) != len(setup["x0"]):
                            raise BenchError(f"{out}: not the particles of the setup run")
                        loop = sum(res.get("stage_s", {}).values())
                        row = {"code": "soak", "size": label, "repeat": rep, "radius": r * 1000,
                               "fluid": res["particles"]["initial"], "boundary": res["particles"]["boundary"],
                               "steps": res["steps"], "sim_time": res["sim_time"], "wall_s": res["wall_s"],
                               "loop_s": loop, "wall_per_sim_s": loop / res["sim_time"],
                               "ms_per_step": 1000 * loop / res["steps"],
                               "it_density_avg": res["iterations"]["density_avg"],
                               "it_divergence_avg": res["iterations"]["divergence_avg"],
                               "soak_solver_err": res["density_error"]["avg"],
                               "dt_avg": res["sim_time"] / res["steps"],
                               "not_converged": res.get("not_converged_steps", 0)}
                        settings.setdefault(label, {})["soak_command"] = " ".join(res["_command"])
                    else:
                        res = run_peer(a, setup, a.end, sdir, f"{rep}")
                        frames = res["_frames"]
                        row = {"code": "peer", "size": label, "repeat": rep, "radius": r * 1000,
                               "fluid": res["fluid"], "boundary": len(setup["boundary"]),
                               "steps": res["steps"], "sim_time": res["sim_time"], "wall_s": res["wall_s"],
                               "loop_s": res["loop_s"],
                               "wall_per_sim_s": (res["loop_s"] / res["loop_sim_time"]
                                                  if res["loop_sim_time"] else float("nan")),
                               "ms_per_step": (1000 * res["loop_s"] / res["loop_steps"]
                                               if res["loop_steps"] else float("nan")),
                               "it_density_avg": res["it_density_avg"], "it_divergence_avg": res["it_divergence_avg"],
                               "soak_solver_err": float("nan"), "dt_avg": res["dt_avg"],
                               "not_converged": res["capped_steps"]}
                        settings.setdefault(label, {})["peer_settings"] = res["settings"]
                        settings[label]["peer_scene"] = setup["scene"]
                    row["load1"] = load1
                    x_wall = lo[0]
                    row["front_x_over_a"] = front(frames, a_col, x_wall)
                    row["density_err_avg"], row["density_err_max"] = meter.run(frames)
                    rows.append(row)
                    print(f"{row['steps']} steps, loop {row['loop_s']:.2f} s, {row['ms_per_step']:.1f} ms/step, "
                          f"it {row['it_density_avg']:.2f}, rho err {row['density_err_avg']:.2e}", flush=True)
                except BenchError as e:
                    print("FAILED", flush=True)
                    print(f"peer_splishsplash: {tag}: {e}", file=sys.stderr)
                    failures.append(tag)

    summary = summarize(rows, sizes)
    print()
    print_table(rows + summary)
    print("\nwall s: whole run (setup + steps + output); loop s: the step loop; wall/sim s and ms/step from the loop;"
          "\nrho err: the same measure for both (module docstring); soak solv.err: soak's own solver average.")
    for label, s in settings.items():
        if "peer_settings" in s:
            print(f"# {label}: SPlisHSPlasH in effect: " + json.dumps(s["peer_settings"], sort_keys=True))
    all_rows = rows + summary
    if a.csv:
        fields = [c[0] for c in COLUMNS] + ["not_converged"]
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            w.writeheader()
            for r in all_rows:
                w.writerow({k: r.get(k, "") for k in fields})
        print(f"# wrote {a.csv}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rows": all_rows, "settings": settings, "args": vars(a)}, f, indent=1, default=str)
    if failures:
        print("peer_splishsplash: failed: " + ", ".join(failures), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
