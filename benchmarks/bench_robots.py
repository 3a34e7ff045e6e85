"""Any serial robot: the six-axis arm's ARRs, the numeric rigid-body term, the main job.

Run ``python benchmarks/bench_robots.py [--write-docs]`` (about a minute).  Measured:

* the UR5's bond graph from its URDF and its 18 ARRs (``robots.from_urdf``, ``arrs()``),
  sympy's cache cleared first, best of 3 (target: < 2 s);
* the numeric term alone, per sample and per joint, against Pinocchio's own RNEA loop
  over the same samples (the floor of a per-sample Python loop over Pinocchio): the
  momentum form's raw terms and payload regressors (``RigidBody.momentum_terms``), with
  the sensor bounds, and the former form on filtered signals (``RigidBody.torques``,
  ``evaluate``) (target: >= 1e6 joint samples/s), CPU and wall time;
* one evaluation of the 18 ARRs on a run, the simulation of the task, the whole
  ``robot-fdi ur5`` job in a subprocess.

With ``--write-docs`` the section ``## Any serial robot: the six-axis arm`` of
``docs/benchmarks.md`` is replaced.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import sympy as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from doc_section import write_section  # noqa: E402  (the shared section writer)

from robots import from_urdf  # noqa: E402
from robots.six_axis import UR5_DRIVES, SixAxisArm, ur5_urdf  # noqa: E402

SECTION = "## Any serial robot: the six-axis arm"


def _best(fn, repeat: int = 3) -> float:
    return _times(fn, repeat)["wall_min"]


def _times(fn, repeat: int = 5) -> dict[str, float]:
    """Wall and CPU (``time.process_time``) seconds of ``fn``: min and median of repeats."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return {"wall_min": min(wall), "wall_med": float(np.median(wall)),
            "cpu_min": min(cpu), "cpu_med": float(np.median(cpu))}


def arrs_seconds() -> float:
    def once():
        sp.core.cache.clear_cache()
        from_urdf(ur5_urdf(), motors=UR5_DRIVES).arrs()

    return _best(once)


#: the UR5's sensor box in the rigid body's inputs: half an encoder step, 0.2 rad/s of
#: motor speed behind the 100:1 gear
UR5_ZETA = (math.pi / 2**18, 0.2 / 100.0)


def numeric_term(n: int = 5000) -> dict[str, dict[str, float]]:
    """Samples per second (CPU and wall, min and median of 5) of each way of computing the
    rigid body on n samples, the RNEA loop first (the baseline of the ratios)."""
    rb = from_urdf(ur5_urdf(), motors=UR5_DRIVES).rigid_body
    rng = np.random.default_rng(0)
    q, v, a = (rng.uniform(-1, 1, (n, rb.nv)) for _ in range(3))
    model, data = rb.model, rb.model.createData()

    def pinocchio_loop():
        for s in range(n):
            pin.rnea(model, data, q[s], v[s], a[s])

    vals = np.hstack([q, v, a])
    zetas = np.full_like(vals, 1e-3)
    zq, zv = np.full_like(q, UR5_ZETA[0]), np.full_like(v, UR5_ZETA[1])
    m = 1000  # the bounds are slower: fewer samples
    cases = {
        "Pinocchio's RNEA loop": (n, pinocchio_loop),
        "momentum form: p, c, g and the payload's regressors": (
            n, lambda: rb.momentum_terms(q, v)),
        "momentum form with the sensor bounds (UR5 box)": (
            m, lambda: rb.momentum_terms(q[:m], v[:m], zq[:m], zv[:m])),
        "filtered law: port forces (RigidBody.torques)": (n, lambda: rb.torques(q, v, a)),
        "filtered law, mixed velocities (+ K(q, v)(qd - v))": (
            m, lambda: rb.torques(q[:m], v[:m], a[:m], v[:m] + 1e-3)),
        "filtered law: forces and bounds (regressor, first-order sensor terms)": (
            m, lambda: rb.evaluate(vals[:m], zetas[:m], mixed=False)),
    }
    out = {}
    for name, (count, fn) in cases.items():
        t = _times(fn)
        out[name] = {k: count / x for k, x in t.items()}
    return out


def job() -> dict[str, float]:
    arm = SixAxisArm()
    _ = arm.arrs
    t0 = time.perf_counter()
    run = arm.run(seed=0)
    sim = time.perf_counter() - t0
    first = _best(lambda: arm.evaluate(run), repeat=1)  # compiles the set
    ev = _times(lambda: arm.evaluate(run), repeat=3)
    _best(lambda: arm.evaluate(run, commute=False), repeat=1)
    law = _times(lambda: arm.evaluate(run, commute=False), repeat=3)
    t0 = time.perf_counter()
    exe = Path(sys.executable).with_name("robot-fdi")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "robots.robot_cli"]
    subprocess.run([*cmd, "ur5", "--fault", "K2*0.7", "--json"], capture_output=True)
    whole = time.perf_counter() - t0
    return {"sim": sim, "duration": arm.duration, "samples": run.t.size, "eval": ev,
            "law": law, "first": first, "job": whole}


def report() -> str:
    load = os.getloadavg()[0]
    t_arrs = arrs_seconds()
    rates = numeric_term()
    j = job()
    base = rates["Pinocchio's RNEA loop"]
    lines = [SECTION, ""]
    lines.append(
        "Measured by `python benchmarks/bench_robots.py --write-docs` on "
        f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"Pinocchio {pin.__version__}, sympy {sp.__version__}; a shared 2-core machine, "
        f"load average {load:.1f} when the run started.  Rates from CPU time "
        "(`time.process_time`) and wall time, min and median of 5 repeats; ratios from the "
        "CPU minima against Pinocchio's own RNEA loop in the same process."
    )
    lines += [
        "",
        f"The UR5 (URDF of `example-robot-data`, 6 joints) to its bond graph and 18 ARRs: "
        f"{t_arrs:.2f} s wall, best of 3 (target < 2 s: {'met' if t_arrs < 2 else 'not met'}). "
        " The rigid body is a placeholder per joint in the ARRs, so the derivation does not "
        "grow with the arm's dynamics.",
        "",
        "The numeric term (Pinocchio inside a Python loop over the samples, or its batched "
        "RNEA):",
        "",
        "| computation | joint samples/s, CPU min (median) | wall min (median) "
        "| ratio to the RNEA loop |",
        "| --- | ---: | ---: | ---: |",
    ]
    for k, r in rates.items():
        lines.append(
            f"| {k} | {6 * r['cpu_min'] / 1e6:.2f} M ({6 * r['cpu_med'] / 1e6:.2f} M) "
            f"| {6 * r['wall_min'] / 1e6:.2f} M ({6 * r['wall_med'] / 1e6:.2f} M) "
            f"| {r['cpu_min'] / base['cpu_min']:.3f} |"
        )
    mom = rates["momentum form: p, c, g and the payload's regressors"]
    sens = rates["momentum form with the sensor bounds (UR5 box)"]
    per_joint = 6 * mom["cpu_min"]
    ev, law = j["eval"], j["law"]
    lines += [
        "",
        f"The momentum form (the default of method `\"filter\"`): {per_joint / 1e6:.2f} "
        f"million joint samples per second of CPU (target >= 1: "
        f"{'met' if per_joint >= 1e6 else 'not met'}), {base['cpu_min'] / mom['cpu_min']:.1f} "
        "times the RNEA loop's time.  It batches p = M(q) v and g(q) (and the payload "
        "direction's models') through Pinocchio's `rneaInParallel` (one thread) and loops "
        "over the samples for the Coriolis matrix, two calls a sample (the model's and the "
        "payload direction's), which no batched Pinocchio function gives: that loop is the "
        "cost.  With the sensor bounds (RNEA and gravity derivatives, CRBA and a forward "
        "difference of `C^T v` in each angle, 6 more Coriolis calls) "
        f"{base['cpu_min'] / sens['cpu_min']:.0f} times the RNEA loop's time: a 1 kHz record "
        "of the six joints is still evaluated faster than real time.",
        "",
        f"The task ({j['duration']:g} s, {j['samples']} samples at 1 kHz): simulated in "
        f"{j['sim']:.2f} s (RK4, 4 steps a sample, `pinocchio.aba`); the 18 ARRs evaluated "
        f"with the filter in {j['first']:.2f} s the first time (compiling the set), "
        f"{ev['wall_min']:.2f} s wall ({ev['cpu_min']:.2f} s CPU) after, against "
        f"{law['wall_min']:.2f} s wall ({law['cpu_min']:.2f} s CPU) for the former form, the "
        "law on the filtered signals (`commute=False`; ratio "
        f"{ev['cpu_min'] / law['cpu_min']:.2f} in CPU); the whole "
        f"`robot-fdi ur5 --fault K2*0.7` job (import, ARRs, simulation, diagnosis) in "
        f"{j['job']:.1f} s.",
    ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args()
    section = report()
    print(section)
    if args.write_docs:
        write_section(ROOT / "docs" / "benchmarks.md", SECTION, section)
