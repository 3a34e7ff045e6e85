"""The SCARA's fault matrix: every fault family, joint, magnitude, onset and preset, diagnosed
from the data alone.

For both presets and each of the four joints:

1. the minimum detectable magnitude (MDM) of each fault family, measured by bisection on
   runs with the onset while the joint moves (the smallest magnitude, on a grid of ratio
   sqrt(2), at which some ARR fires after the onset);
2. runs at 1x, 2x and 5x that magnitude, with the onset while the joint moves and while it
   rests (the fault then shows when it moves again), each diagnosed by
   :class:`bondgraph.diagnosis.Diagnoser` without the true onset;
3. healthy runs with the true motor parameters at random corners of their box (clipped to
   positive values where the box reaches 0, as the campaigns do).

The table of every run goes to ``--out`` (JSON); ``--figures`` also writes the figures and
the Markdown tables for ``docs/diagnosis.md``.  Runs go to ``--workers`` processes.

Run: ``python benchmarks/bench_diagnosis.py --workers 2 --figures``.

``--check-reference``: instead, the matrix's runs at the families' starting magnitudes
(no bisection: the magnitude each bisection starts from, times 1, 2 and 5), at both onsets,
and the healthy corners, each diagnosed by the default diagnoser and by its reference path
(``Diagnoser.as_reference()``, the code the fast path's shortcuts replaced): the runs
whose diagnoses differ (:meth:`bondgraph.diagnosis.Diagnosis.differences`, intervals and
estimates to 1e-9 relative) and the CPU time of each path.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bondgraph import ActuatorFault, ParameterChange, SensorBias  # noqa: E402
from bondgraph.uncertainty import Uncertain  # noqa: E402
from robots.campaign import positive_limits  # noqa: E402
from robots.system import ScaraSystem  # noqa: E402

#: Fault families: (name, kind, the guess the bisection starts from, its sign).
FAMILIES = [
    ("current bias", "i", 0.1),
    ("speed bias", "omega", 0.05),
    ("encoder bias", "q", 1e-3),
    ("Ra increase", "Ra", 0.5),
    ("La increase", "La", 0.5),
    ("K decrease", "K", -0.2),
    ("Jm increase", "Jm", 0.5),
    ("fm increase", "fm", 0.5),
    ("drive offset", "U", -1.0),
    ("drive gain", "Ugain", -0.2),
]
MULTIPLES = (1, 2, 5)
_SYSTEMS: dict[str, ScaraSystem] = {}


def _system(preset: str) -> ScaraSystem:
    if preset not in _SYSTEMS:
        s = ScaraSystem(preset)
        s.simulator  # noqa: B018 - compile once per process
        s.diagnoser  # noqa: B018
        _SYSTEMS[preset] = s
    return _SYSTEMS[preset]


def make_fault(family: str, joint: int, magnitude: float, at: float):
    """The fault of ``family`` on ``joint``; parameter and gain magnitudes are relative."""
    if family == "i":
        return SensorBias(f"i{joint}", magnitude, at=at)
    if family == "omega":
        return SensorBias(f"omega{joint}", magnitude, at=at)
    if family == "q":
        return SensorBias(f"q{joint}", magnitude, at=at)
    if family == "U":
        return ActuatorFault(f"U{joint}", offset=magnitude, at=at)
    if family == "Ugain":
        return ActuatorFault(f"U{joint}", gain=1.0 + magnitude, at=at)
    return ParameterChange(f"{family}{joint}", factor=1.0 + magnitude, at=at)


def truth_name(family: str, joint: int) -> str:
    """The hypothesis name of the true fault."""
    return f"U{joint}:gain" if family == "Ugain" else f"{family}{joint}"


def onsets(system: ScaraSystem, joint: int) -> dict[str, float]:
    """An onset in the middle of the joint's first long motion, and one in the middle of a
    rest that a motion follows (the fault shows once the joint moves again)."""
    traj = system.trajectory
    ts = np.arange(0.0, traj.duration, 0.005)
    qd = np.abs(traj.joints(ts).qdot[:, joint - 1])
    moving = qd > 0.01 * qd.max()
    segs, start = [], 0
    for k in range(1, len(ts) + 1):
        if k == len(ts) or moving[k] != moving[start]:
            segs.append((bool(moving[start]), ts[start], ts[k - 1]))
            start = k
    move = max((s for s in segs if s[0] and s[1] > 0.5), key=lambda s: s[2] - s[1])
    rests = [s for s in segs if not s[0] and s[1] > 0.5 and s[2] < traj.duration - 0.5]
    rest = max(rests, key=lambda s: s[2] - s[1])
    middle = lambda seg: round((seg[1] + seg[2]) / 2, 3)  # noqa: E731
    return {"moving": middle(move), "resting": middle(rest)}


@dataclass(frozen=True)
class Job:
    preset: str
    family: str
    joint: int
    magnitude: float
    onset: float
    situation: str
    multiple: float
    seed: int
    params: tuple = ()


def _simulate(system: ScaraSystem, job: Job):
    """The job's fault (a list of at most one) and its simulated run."""
    faults = [] if job.family == "healthy" else [
        make_fault(job.family, job.joint, job.magnitude, job.onset)
    ]
    return faults, system.run(faults, seed=job.seed, params=dict(job.params) or None)


def run_job(job: Job) -> dict:
    """One run, diagnosed from its data; the truth is used only to score it."""
    system = _system(job.preset)
    t0 = time.perf_counter()
    faults, run = _simulate(system, job)
    t1 = time.perf_counter()
    d = system.diagnoser(run)
    t2 = time.perf_counter()
    ev = d.evaluation
    row = asdict(job)
    row.pop("params")
    row.update(
        status=d.status,
        first_alarm=d.first_alarm_time,
        onset_estimate=d.onset_estimate,
        consistent=[c.fault for c in d.consistent],
        best=d.best.fault if d.best else None,
        best_estimate=d.best.estimate if d.best else None,
        bound=list(d.best.bound) if d.best and d.best.bound else None,
        t_simulate=t1 - t0,
        t_diagnose=t2 - t1,
    )
    if faults:
        f = faults[0]
        row["false_alarm"] = any(ev.fired(end=f.at).values())
        row["detected"] = any(ev.fired(start=f.at).values())
        name = truth_name(job.family, job.joint)
        relative = job.family not in ("i", "omega", "q", "U", "Ugain")
        true_mag = job.magnitude * _nominals(system)[name] if relative else job.magnitude
        row.update(truth=name, true_magnitude=true_mag)
    else:
        row["false_alarm"] = d.status != "healthy"
        row["detected"] = None
        row["truth"] = None
    return row


def _cells(args, preset: str | None = None):
    """``(preset, joint, onsets, family, guess)`` of the matrix, in its order (one
    preset, or every preset of ``args``)."""
    for p in [preset] if preset else args.presets:
        system = _system(p)
        for joint in args.joints:
            ons = onsets(system, joint)
            for _label, fam, guess in FAMILIES:
                if fam in args.families:
                    yield p, joint, ons, fam, guess


def matrix_jobs(args, magnitude, rng) -> list[Job]:
    """The matrix' runs: per preset, each joint, family (``magnitude(preset, family, joint,
    guess)``, None to leave it out) times :data:`MULTIPLES` at both onsets, then
    ``args.corners`` healthy runs at random corners of the motor parameters' box (clipped
    to positive values where it reaches 0)."""
    jobs = []
    for preset in args.presets:
        system = _system(preset)
        for _, joint, ons, fam, guess in _cells(args, preset):
            base = magnitude(preset, fam, joint, guess)
            if base is None:
                continue
            for mult in MULTIPLES:
                mag = base * mult
                if fam in ("K", "Ugain") and mag <= -0.95:
                    mag = -0.9
                for situation, at in ons.items():
                    jobs.append(Job(preset, fam, joint, mag, at, situation, mult,
                                    seed=len(jobs)))
        limits = positive_limits(system.graph)
        unc = {str(k): v for k, v in system.graph.parameters().items()
               if isinstance(v, Uncertain)}
        for c in range(args.corners):
            params = []
            for name, v in sorted(unc.items()):
                lo, hi = limits.get(name, (v.lower, v.upper))  # absolute bounds
                params.append((name, float(hi if rng.random() < 0.5 else lo)))
            jobs.append(Job(preset, "healthy", 0, 0.0, 0.0, "corner", 0.0,
                            seed=10_000 + c, params=tuple(params)))
    return jobs


_REFERENCES: dict = {}


def check_job(job: Job) -> dict:
    """One run diagnosed on the default path and on the reference path, CPU-timed."""
    system = _system(job.preset)
    if job.preset not in _REFERENCES:
        _REFERENCES[job.preset] = system.diagnoser.as_reference()
    _, run = _simulate(system, job)
    c0 = time.process_time()
    fast = system.diagnoser(run)
    c1 = time.process_time()
    ref = _REFERENCES[job.preset](run)
    c2 = time.process_time()
    row = asdict(job)
    row.pop("params")
    row.update(status=fast.status, consistent=[c.fault for c in fast.consistent],
               differences=fast.differences(ref), cpu_fast=c1 - c0, cpu_reference=c2 - c1)
    return row


def check_reference(args) -> int:
    """``--check-reference``: the fast and the reference diagnoses of the matrix' runs."""
    jobs = matrix_jobs(args, lambda _p, _f, _j, guess: guess, np.random.default_rng(2026))
    load = os.getloadavg()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(check_job, jobs, chunksize=2))
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["differences"]]
    fast, ref = sum(r["cpu_fast"] for r in rows), sum(r["cpu_reference"] for r in rows)
    doc = {"rows": rows, "wall_s": wall, "load_before": load, "load_after": os.getloadavg(),
           "workers": args.workers}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1))
    print(f"{len(rows)} runs ({Counter(r['status'] for r in rows)}), {len(bad)} differing "
          f"from the reference; diagnosis CPU {fast:.1f} s fast, {ref:.1f} s reference "
          f"(ratio {ref / fast:.2f}); wall {wall:.0f} s on {args.workers} workers, load "
          f"{'/'.join(f'{x:.1f}' for x in load)} before")
    for r in bad:
        print(f"  {r['preset']} {r['family']}{r['joint']} x{r['multiple']} {r['situation']}: "
              f"{r['differences'][:4]}")
    return 1 if bad else 0


def _nominals(system: ScaraSystem) -> dict[str, float]:
    out = {}
    for a in system.arrs:
        out.update({str(k): float(v) for k, v in a.values.items()})
    return out


def _detected(job: Job) -> bool:
    """Whether some ARR fires after the onset (detection only: no diagnosis needed)."""
    system = _system(job.preset)
    f = make_fault(job.family, job.joint, job.magnitude, job.onset)
    ev = system.evaluate(system.run([f], seed=job.seed))
    return any(ev.fired(start=f.at).values())


def minimum_detectable(
    preset: str, family: str, joint: int, guess: float, onset: float
) -> float | None:
    """Bisection on a sqrt(2) grid from ``guess`` (sign kept): the smallest detected."""
    def job(m):
        return Job(preset, family, joint, m, onset, "moving", 0.0, seed=11)

    m = guess
    hit = _detected(job(m))
    step = math.sqrt(2.0)
    for _ in range(12):
        trial = m / step if hit else m * step
        if abs(trial) > 50 * abs(guess) or (family in ("K", "Ugain") and abs(trial) >= 0.95):
            break
        now = _detected(job(trial))
        if hit and not now:
            return m
        if not hit and now:
            return trial
        m, hit = trial, now
    return m if hit else None


def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--presets", nargs="+", default=["paper", "catalog"])
    p.add_argument("--corners", type=int, default=20, help="healthy corner runs per preset")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "diagnosis_matrix.json"))
    p.add_argument("--families", nargs="+", default=[f for _, f, _ in FAMILIES])
    p.add_argument("--joints", nargs="+", type=int, default=[1, 2, 3, 4])
    p.add_argument("--figures", action="store_true")
    p.add_argument("--report", metavar="JSON", help="only report (and draw) a saved run")
    p.add_argument("--check-reference", action="store_true",
                   help="compare the fast diagnosis with its reference path (see above)")
    args = p.parse_args(argv)
    if args.check_reference:
        if args.out == p.get_default("out"):
            args.out = str(ROOT / "benchmarks" / "out" / "diagnosis_check.json")
        return check_reference(args)
    if args.report:
        doc = json.loads(Path(args.report).read_text())
        print(report(doc))
        if args.figures:
            figures(doc, ROOT / "docs" / "figures")
        return 0
    t_start = time.perf_counter()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2026)
    with ProcessPoolExecutor(args.workers) as pool:
        # 1. minimum detectable magnitudes
        mdm_jobs = {
            (preset, fam, joint): pool.submit(
                minimum_detectable, preset, fam, joint, guess, ons["moving"]
            )
            for preset, joint, ons, fam, guess in _cells(args)
        }
        mdm = {k: f.result() for k, f in mdm_jobs.items()}
        t_mdm = time.perf_counter() - t_start
        # 2. the matrix, 3. healthy runs at corners of the motor parameters' box
        jobs = matrix_jobs(args, lambda preset, fam, joint, _guess: mdm[(preset, fam, joint)],
                           rng)
        rows = list(pool.map(run_job, jobs, chunksize=4))
    elapsed = time.perf_counter() - t_start
    doc = {
        "mdm": {f"{p}/{f}/{j}": v for (p, f, j), v in mdm.items()},
        "rows": rows,
        "elapsed_s": elapsed,
        "mdm_s": t_mdm,
        "workers": args.workers,
        "cpu_count": os.cpu_count(),
    }
    out.write_text(json.dumps(doc, indent=1))
    print(report(doc))
    if args.figures:
        figures(doc, ROOT / "docs" / "figures")
    return 0


def _same_target(name: str | None, truth: str) -> bool:
    return name is not None and name.split(":")[0] == truth.split(":")[0]


def summary(rows):
    """The figures of the targets, over the faulty runs that were detected."""
    faulty = [r for r in rows if r["truth"] is not None]
    det = [r for r in faulty if r["detected"]]
    healthy = [r for r in rows if r["truth"] is None]
    among = [r for r in det if r["truth"] in r["consistent"]]
    among_target = [r for r in det if any(_same_target(c, r["truth"]) for c in r["consistent"])]
    wrong = [
        r for r in det if r["status"] == "isolated" and not _same_target(r["best"], r["truth"])
    ]
    bounded = [r for r in det if r["bound"] is not None and r["status"] == "isolated"]
    covered = [r for r in bounded if _same_target(r["best"], r["truth"])
               and r["bound"][0] <= r["true_magnitude"] <= r["bound"][1]]
    return {
        "faulty_runs": len(faulty),
        "detected": len(det),
        "truth_consistent": len(among),
        "truth_target_consistent": len(among_target),
        "wrong_isolated": len(wrong),
        "wrong_isolated_runs": [(r["preset"], r["truth"], r["situation"], r["multiple"], r["best"])
                                for r in wrong],
        "guaranteed": len(bounded),
        "guaranteed_hold": len(covered),
        "healthy_runs": len(healthy),
        "healthy_false_alarms": sum(r["false_alarm"] for r in healthy),
        "faulty_false_alarms": sum(bool(r["false_alarm"]) for r in faulty),
        "status": Counter(r["status"] for r in det),
        "missed": [(r["preset"], r["truth"], r["situation"], r["multiple"]) for r in det
                   if r["truth"] not in r["consistent"]],
    }


def report(doc) -> str:
    rows = doc["rows"]
    s = summary(rows)
    lines = [
        f"elapsed {doc['elapsed_s']:.0f} s on {doc['workers']} workers "
        f"(MDM search {doc['mdm_s']:.0f} s)",
        f"faulty runs {s['faulty_runs']}, detected {s['detected']}",
        f"truth among the consistent candidates: {s['truth_consistent']}/{s['detected']} "
        f"({100 * s['truth_consistent'] / max(1, s['detected']):.1f} %); the right component "
        f"(offset/gain of one drive alike): {s['truth_target_consistent']}/{s['detected']}",
        f"a wrong single fault reported as isolated: {s['wrong_isolated']} "
        f"{s['wrong_isolated_runs']}",
        f"guaranteed bounds: {s['guaranteed_hold']}/{s['guaranteed']} hold the truth",
        f"healthy corner runs: {s['healthy_false_alarms']} false alarms in {s['healthy_runs']}; "
        f"faulty runs alarming before their onset: {s['faulty_false_alarms']}",
        f"verdicts on detected runs: {dict(s['status'])}",
        f"truth not consistent: {s['missed']}",
    ]
    return "\n".join(lines)


def tables(doc) -> str:
    """Markdown: the MDM table, the confusion matrix per family, delays and errors."""
    rows = doc["rows"]
    fam_label = {f: lbl for lbl, f, _ in FAMILIES}
    out = ["| family | " + " | ".join(
        f"{p} j{j}" for p in ("paper", "catalog") for j in (1, 2, 3, 4)) + " |",
        "|---|" + "---:|" * 8]
    for lbl, fam, _ in FAMILIES:
        cells = [_fmt(doc["mdm"].get(f"{p}/{fam}/{j}")) for p in ("paper", "catalog")
                 for j in (1, 2, 3, 4)]
        out.append(f"| {lbl} | " + " | ".join(cells) + " |")
    out.append("")
    out.append("| true fault family | runs | detected | isolated right | ambiguous, truth in "
               "| unexplained | isolated wrong | truth consistent | median delay (s) "
               "| median onset error (s) | median estimate error |")
    out.append("|---|" + "---:|" * 10)
    by = defaultdict(list)
    for r in rows:
        if r["truth"] is not None:
            by[r["family"]].append(r)
    for _lbl, fam, _ in FAMILIES:
        rs = by.get(fam, [])
        det = [r for r in rs if r["detected"]]
        iso = [r for r in det if r["status"] == "isolated"]
        iso_ok = [r for r in iso if _same_target(r["best"], r["truth"])]
        amb = [r for r in det if r["status"] == "ambiguous" and r["truth"] in r["consistent"]]
        unex = [r for r in det if r["status"] == "unexplained"]
        wrong = [r for r in iso if not _same_target(r["best"], r["truth"])]
        among = [r for r in det if r["truth"] in r["consistent"]]
        delays = [r["first_alarm"] - r["onset"] for r in det if r["first_alarm"] is not None]
        oerr = [r["onset_estimate"] - r["onset"] for r in det if r["onset_estimate"] is not None]
        eerr = [abs(r["best_estimate"] - r["true_magnitude"]) / abs(r["true_magnitude"])
                for r in det if r["best"] == r["truth"] and r["true_magnitude"]]
        med = lambda v: _fmt(float(np.median(v)) if v else None)  # noqa: E731
        out.append(
            f"| {fam_label[fam]} | {len(rs)} | {len(det)} | {len(iso_ok)} | {len(amb)} | "
            f"{len(unex)} | {len(wrong)} | {len(among)}/{len(det)} | {med(delays)} | "
            f"{med(oerr)} | {med(eerr)} |"
        )
    return "\n".join(out)


def figures(doc, where: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in doc["rows"] if r["truth"] is not None and r["detected"]]
    fams = [f for _, f, _ in FAMILIES]
    labels = [lbl for lbl, _, _ in FAMILIES]
    verdicts = ["isolated right", "ambiguous (truth in)", "ambiguous (truth out)",
                "unexplained", "isolated wrong"]
    m = np.zeros((len(fams), len(verdicts)))
    for r in rows:
        i = fams.index(r["family"])
        if r["status"] == "isolated":
            j = 0 if _same_target(r["best"], r["truth"]) else 4
        elif r["status"] == "ambiguous":
            j = 1 if r["truth"] in r["consistent"] else 2
        else:
            j = 3
        m[i, j] += 1
    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    ax.imshow(m / np.maximum(1, m.sum(axis=1, keepdims=True)), cmap="Blues", vmin=0, vmax=1,
              aspect="auto")
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=9)
    ax.set_xticks(range(len(verdicts)), verdicts, rotation=20, ha="right")
    ax.set_yticks(range(len(fams)), labels)
    ax.set_title("SCARA fault matrix: verdict on the detected runs (both presets, 4 joints,\n"
                 "1x/2x/5x the minimum detectable magnitude, onsets moving and resting)")
    fig.tight_layout()
    where.mkdir(parents=True, exist_ok=True)
    fig.savefig(where / "diagnosis_matrix.png", dpi=110)
    plt.close(fig)
    # detection delay and onset error against the multiple of the MDM
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for situation, marker in (("moving", "o"), ("resting", "s")):
        rs = [r for r in rows if r["situation"] == situation]
        x = [r["multiple"] * (1 + 0.05 * fams.index(r["family"])) for r in rs]
        axes[0].scatter(x, [r["first_alarm"] - r["onset"] for r in rs], marker=marker, s=12,
                        label=f"onset while {situation}")
        axes[1].scatter(x, [r["onset_estimate"] - r["onset"] for r in rs], marker=marker, s=12,
                        label=f"onset while {situation}")
    axes[0].set_yscale("symlog", linthresh=0.01)
    axes[1].set_yscale("symlog", linthresh=0.01)
    axes[0].set_ylabel("detection delay (s)")
    axes[1].set_ylabel("onset estimate - true onset (s)")
    for ax in axes:
        ax.set_xlabel("magnitude / minimum detectable magnitude")
        ax.set_xscale("log")
        ax.legend()
    fig.tight_layout()
    fig.savefig(where / "diagnosis_delays.png", dpi=110)
    plt.close(fig)
    print(tables(doc))


if __name__ == "__main__":
    raise SystemExit(main())
