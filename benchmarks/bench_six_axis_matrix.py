"""The six-axis arm's fault matrix, diagnosed from the data alone.

Two parts (``--fixed`` runs the first only, the default the second):

* **fixed**: one run per fault family and joint 1-6, the fault from t = 0.9 s at a fixed
  magnitude, each run on its own plant drawn inside the declared bounds, plus 6 healthy
  runs on drawn plants;
* **matrix** (issue 10's fault matrix on the UR5's joints 2 and 5), for the arm without
  and with joint torque sensors on joints 2 and 5 (:func:`robots.six_axis.with_torque_sensors`):

  1. each family's minimum detectable magnitude (MDM) per joint, by bisection on runs with
     the onset while the joint moves (doubling or halving from a guess up to the family's
     physical limit, then two bisection steps on a log scale: the smallest detected
     magnitude, within a factor 2^(1/4) = 1.19);
  2. runs at 1x, 2x and 5x that magnitude (clipped to the physical limit), with the onset
     while the joint moves (0.9 s) and while it rests (0.72 s, in the dwell; it moves again
     at 0.8 s), each on its own plant drawn inside the bounds, each diagnosed by
     :meth:`robots.six_axis.SixAxisArm.diagnose` without the true onset;
  3. healthy runs at random corners of the parameter box (every motor parameter and the
     payload at a bound, :meth:`~robots.six_axis.SixAxisArm.corner_params`).

  A family undetected at its physical limit gets the measurement of why: its effect on
  the residuals (the faulty run minus the healthy run of the same plant and noise) against
  the band, max over time and ARRs of ``|r_faulty - r_healthy| / a``.

The truth of a parameter change is the faulty plant's value minus the nominal one the
ARRs use.  The rows go to ``--out`` (JSON); ``--figures`` draws
``docs/figures/six_axis_matrix.png``; ``--report JSON`` only reports a saved run::

    nice -n 19 python benchmarks/bench_six_axis_matrix.py --workers 2 --figures
    python benchmarks/bench_six_axis_matrix.py --fixed --workers 2
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import multiprocessing
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

FAMILIES = {  # name -> SPEC template ({k}: the joint)
    "K x0.7": "factor:K{k}:0.7@0.9",
    "Ra x1.5": "factor:Ra{k}:1.5@0.9",
    "La x2": "factor:La{k}:2@0.9",
    "Jm x3": "factor:Jm{k}:3@0.9",
    "fm x20": "factor:fm{k}:20@0.9",
    "i bias 0.3 A": "bias:i{k}:0.3@0.9",
    "omega bias 0.5 rad/s": "bias:omega{k}:0.5@0.9",
    "q bias 2 mrad": "bias:q{k}:0.002@0.9",
    "U offset -3 V": "actuator:U{k}:-3@0.9",
    "U gain 0.8": "actuator-gain:U{k}:0.8@0.9",
}
HEALTHY = 6
_ARMS: dict = {}


def _arm(config: str = "plain"):
    """The UR5 (``"plain"``) or the UR5 with torque sensors on joints 2 and 5 (``"torque"``),
    built once per process."""
    if config not in _ARMS:
        from robots.six_axis import UR5_DRIVES, SixAxisArm, with_torque_sensors

        drives = UR5_DRIVES if config == "plain" else with_torque_sensors(UR5_DRIVES)
        _ARMS[config] = SixAxisArm(drives=drives)
    return _ARMS[config]


def _one(job):
    """Diagnose one run: ``(family, joint, seed)``; a dict of what the table counts."""
    from robots.six_axis import parse_fault

    family, k, seed = job
    arm = _arm()
    params = arm.draw_params(100 + seed)
    if family is None:
        d = arm.diagnose(arm.run([], seed=seed, params=params))
        return {"family": "healthy", "joint": 0, "alarm": bool(d.alarms)}
    fault = parse_fault(FAMILIES[family].format(k=k))
    start = time.process_time()
    d = arm.diagnose(arm.run([fault], seed=seed, params=params))
    name = getattr(fault, "parameter", None) or getattr(fault, "sensor", None)
    if name is None:
        name = fault.input + (":gain" if fault.gain != 1.0 else "")
    if hasattr(fault, "parameter"):
        truth = fault.applied_to(params[name]) - arm.nominal_params()[name]
    else:
        truth = fault.magnitude
    best = d.diagnosis.best if d.diagnosis is not None else None
    bound = None
    if best is not None and best.fault == name and best.bound is not None:
        bound = best.bound[0] <= truth <= best.bound[1]
    return {
        "family": family, "joint": k, "detected": bool(d.alarms),
        "early": d.first_alarm is not None and d.first_alarm < fault.at,
        "status": d.status, "consistent": name in d.candidates,
        "wrong": d.status == "isolated" and d.isolated != name, "bound": bound,
        "cpu": time.process_time() - start,
    }


def fixed(args) -> None:
    """The fixed-magnitude table over joints 1-6."""
    jobs = [(f, k, 10 * i + k) for i, f in enumerate(FAMILIES) for k in range(1, 7)]
    jobs += [(None, 0, 1000 + s) for s in range(HEALTHY)]
    t0 = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(_one, jobs, chunksize=1)
    wall = time.perf_counter() - t0
    print("| fault (every joint 1-6) | detected | isolated | ambiguous | unexplained | "
          "truth consistent | wrong isolations | intervals holding the truth |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    total = collections.Counter()
    for f in FAMILIES:
        rs = [r for r in rows if r["family"] == f]
        det = [r for r in rs if r["detected"]]
        c = collections.Counter(r["status"] for r in det)
        b = [r["bound"] for r in det if r["bound"] is not None]
        line = (len(det), c["isolated"], c["ambiguous"], c["unexplained"],
                sum(r["consistent"] for r in det), sum(r["wrong"] for r in det),
                sum(b), len(b))
        total.update(dict(zip("dIAUcwbn", line, strict=True)))
        missed = [str(r["joint"]) for r in rs if not r["detected"]]
        miss = f" (missed: joint {', '.join(missed)})" if missed else ""
        print(f"| {f} | {line[0]}/{len(rs)}{miss} | {line[1]} | {line[2]} | {line[3]} | "
              f"{line[4]}/{line[0]} | {line[5]} | {line[6]}/{line[7]} |")
    print(f"| **all** | {total['d']}/{len(FAMILIES) * 6} | {total['I']} | {total['A']} | "
          f"{total['U']} | {total['c']}/{total['d']} | {total['w']} | {total['b']}/{total['n']} |")
    healthy = [r for r in rows if r["family"] == "healthy"]
    early = sum(r.get("early", False) for r in rows)
    print(f"\nHealthy plants drawn in the bounds: {sum(r['alarm'] for r in healthy)}/"
          f"{len(healthy)} with an alarm; alarms before an onset: {early}.  "
          f"{len(rows)} runs in {wall:.0f} s on {args.workers} workers.")


# -- the matrix on joints 2 and 5 -------------------------------------------------------

#: (label, family, the guess the MDM search starts from, the physical limit).  Parameter
#: and gain magnitudes are relative (K and the gain decrease), biases and the offset in
#: the signal's unit (A, rad/s, rad, N m, V).
MATRIX_FAMILIES = [
    ("current bias (A)", "i", 0.05, 10.0),
    ("speed bias (rad/s)", "omega", 0.2, 50.0),
    ("encoder bias (rad)", "q", 2e-4, 0.1),
    ("torque-sensor bias (N m)", "tau", 0.5, 30.0),
    ("Ra increase", "Ra", 0.2, 4.0),
    ("La increase", "La", 1.0, 19.0),
    ("K decrease", "K", -0.05, -0.9),
    ("Jm increase", "Jm", 1.0, 19.0),
    ("fm increase", "fm", 2.0, 99.0),
    ("drive offset (V)", "U", -0.5, -24.0),
    ("drive gain decrease", "Ugain", -0.05, -0.9),
]
MULTIPLES = (1, 2, 5)
ONSETS = {"moving": 0.9, "resting": 0.72}
MATRIX_JOINTS = (2, 5)
CONFIGS = {"plain": "without torque sensors", "torque": "torque sensors on joints 2 and 5"}
CORNERS = 8
_LIMITS = {fam: cap for _, fam, _, cap in MATRIX_FAMILIES}


def make_fault(family: str, joint: int, magnitude: float, at: float):
    """The fault of ``family`` on ``joint`` (the torque sensor's bias too)."""
    from bench_diagnosis import make_fault as scara_family  # the same families

    from bondgraph import SensorBias

    if family == "tau":
        return SensorBias(f"tau{joint}", magnitude, at=at)
    return scara_family(family, joint, magnitude, at)


def _run(config, family, joint, magnitude, at, seed, params):
    arm = _arm(config)
    return arm.run([make_fault(family, joint, magnitude, at)], seed=seed, params=params)


def _detected(config, family, joint, magnitude) -> bool:
    """Detection only (some ARR fires after the onset), the onset while the joint moves."""
    arm = _arm(config)
    at = ONSETS["moving"]
    ev = arm.evaluate(_run(config, family, joint, magnitude, at, 11, arm.draw_params(3)))
    return any(ev.fired(start=at).values())


def minimum_detectable(job):
    """``(config, family, joint, guess)``: the MDM, the runs it took, and, when undetected
    at the limit, the effect against the band there (max |r_faulty - r_healthy| / a)."""
    config, family, joint, guess = job
    cap = _LIMITS[family]
    within = lambda m: abs(m) <= abs(cap) * (1 + 1e-12)  # noqa: E731
    tried = {}

    def det(m):
        m = float(m)
        if m not in tried:
            tried[m] = _detected(config, family, joint, m)
        return tried[m]

    m = guess
    hit = det(m)
    lo = hi = None
    for _ in range(8):
        trial = m / 2 if hit else m * 2
        if not within(trial):
            trial = cap
        now = det(trial)
        if hit and not now:
            lo, hi = trial, m
            break
        if not hit and now:
            lo, hi = m, trial
            break
        if trial == cap:
            break
        m, hit = trial, now
    out = {"config": config, "family": family, "joint": joint, "mdm": None,
           "runs": len(tried), "effect_at_limit": None}
    if hi is None:
        if hit:  # detected down to guess / 2^8: call the smallest tried the MDM
            out["mdm"] = min(tried, key=abs)
            return out
        arm = _arm(config)
        params, at = arm.draw_params(3), ONSETS["moving"]
        ev_f = arm.evaluate(_run(config, family, joint, cap, at, 11, params))
        ev_h = arm.evaluate(arm.run([], seed=11, params=params))
        worst, where = 0.0, None
        for n in ev_f.names:
            a = np.maximum(ev_f.thresholds[n], 1e-300)
            ratio = float(np.max(np.abs(ev_f.residuals[n] - ev_h.residuals[n]) / a))
            if ratio > worst:
                worst, where = ratio, n
        out["effect_at_limit"] = {"ratio": worst, "arr": where,
                                  "max_ratio_faulty": ev_f.max_ratio(where)}
        return out
    for _ in range(2):
        mid = math.copysign(math.sqrt(lo * hi), guess)
        lo, hi = (lo, mid) if det(mid) else (mid, hi)
    out["mdm"] = hi
    out["runs"] = len(tried)
    return out


def _truth(arm, fault, params):
    name = getattr(fault, "parameter", None) or getattr(fault, "sensor", None)
    if name is None:
        name = fault.input + (":gain" if fault.gain != 1.0 else "")
    if hasattr(fault, "parameter"):
        return name, fault.applied_to(params[name]) - arm.nominal_params()[name]
    return name, fault.magnitude


def matrix_run(job) -> dict:
    """One matrix run, diagnosed from its data; the truth only scores it."""
    config, family, joint, magnitude, situation, multiple, seed = job
    arm = _arm(config)
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"preset": config, "family": family, "joint": joint, "magnitude": magnitude,
           "situation": situation, "multiple": multiple, "seed": seed}
    if family == "healthy":
        run = arm.run([], seed=seed, params=arm.corner_params(seed))
        d = arm.diagnose(run)
        row.update(truth=None, detected=None, false_alarm=bool(d.alarms), status=d.status,
                   consistent=d.candidates, best=None, bound=None)
    else:
        at = ONSETS[situation]
        params = arm.draw_params(100 + seed)
        fault = make_fault(family, joint, magnitude, at)
        run = arm.run([fault], seed=seed, params=params)
        d = arm.diagnose(run)
        name, truth = _truth(arm, fault, params)
        ev = d.evaluation
        best = d.diagnosis.best if d.diagnosis is not None else None
        row.update(
            onset=at, truth=name, true_magnitude=truth,
            false_alarm=any(ev.fired(end=at).values()),
            detected=any(ev.fired(start=at).values()),
            status=d.status, consistent=d.candidates,
            first_alarm=d.diagnosis.first_alarm_time if d.diagnosis else None,
            onset_estimate=d.diagnosis.onset_estimate if d.diagnosis else None,
            best=best.fault if best else None,
            best_estimate=best.estimate if best else None,
            bound=list(best.bound) if best is not None and best.bound is not None else None,
        )
    row.update(wall=time.perf_counter() - t0, cpu=time.process_time() - c0)
    return row


def _verdict(r) -> str:
    """The confusion table's column of a faulty run."""
    if not r["detected"]:
        return "missed"
    if r["status"] == "isolated":
        return "isolated right" if r["best"] == r["truth"] else "isolated wrong"
    if r["status"] == "ambiguous":
        return "ambiguous, truth in" if r["truth"] in r["consistent"] else "ambiguous, truth out"
    return r["status"]


VERDICTS = ("isolated right", "ambiguous, truth in", "ambiguous, truth out", "unexplained",
            "isolated wrong", "missed")


def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def matrix_report(doc) -> str:
    """Markdown: the MDMs, the confusion table per configuration, delays and errors."""
    from bench_diagnosis import summary

    rows, lines = doc["rows"], []
    labels = {f: lbl for lbl, f, _, _ in MATRIX_FAMILIES}
    mdm = {(m["config"], m["family"], m["joint"]): m for m in doc["mdm"]}
    lines.append("| family | " + " | ".join(
        f"joint {j}, {CONFIGS[c].split(' on')[0]}" for c in CONFIGS for j in MATRIX_JOINTS)
        + " |")
    lines.append("| --- |" + " ---: |" * (len(CONFIGS) * len(MATRIX_JOINTS)))
    for lbl, fam, _, cap in MATRIX_FAMILIES:
        cells = []
        for c in CONFIGS:
            for j in MATRIX_JOINTS:
                m = mdm.get((c, fam, j))
                if m is None:
                    cells.append("n/a")
                elif m["mdm"] is None:
                    e = m["effect_at_limit"]
                    cells.append(f"none up to {_fmt(cap)} (effect {e['ratio']:.2f} of the band, "
                                 f"{e['arr']})")
                else:
                    cells.append(_fmt(m["mdm"]))
        lines.append(f"| {lbl} | " + " | ".join(cells) + " |")
    for c, title in CONFIGS.items():
        rs = [r for r in rows if r["preset"] == c and r["truth"] is not None]
        lines += ["", f"**{title}** ({len(rs)} faulty runs)", "",
                  "| true fault | runs | " + " | ".join(VERDICTS)
                  + " | median delay (s) | median / max onset error (s) "
                  "| median / max estimate error |",
                  "| --- |" + " ---: |" * (len(VERDICTS) + 4)]
        for _lbl, fam, _, _ in MATRIX_FAMILIES:
            for j in MATRIX_JOINTS:
                fr = [r for r in rs if r["family"] == fam and r["joint"] == j]
                if not fr:
                    continue
                cnt = collections.Counter(_verdict(r) for r in fr)
                det = [r for r in fr if r["detected"]]
                delay = [r["first_alarm"] - r["onset"] for r in det if r["first_alarm"]]
                oerr = [abs(r["onset_estimate"] - r["onset"]) for r in det
                        if r["onset_estimate"] is not None]
                eerr = [abs(r["best_estimate"] - r["true_magnitude"]) / abs(r["true_magnitude"])
                        for r in det if r["best"] == r["truth"] and r["true_magnitude"]]
                med = lambda v: _fmt(float(np.median(v)) if v else None)  # noqa: E731
                mx = lambda v: _fmt(max(v) if v else None)  # noqa: E731
                lines.append(
                    f"| {labels[fam].split(' (')[0]} {j} | {len(fr)} | "
                    + " | ".join(str(cnt[v]) for v in VERDICTS)
                    + f" | {med(delay)} | {med(oerr)} / {mx(oerr)} | {med(eerr)} / {mx(eerr)} |"
                )
        s = summary([r for r in rows if r["preset"] == c])
        wrong = [r for r in rs if _verdict(r) == "isolated wrong"]
        lines += ["", f"{title}: detected {s['detected']}/{s['faulty_runs']}; truth among the "
                  f"consistent candidates {s['truth_consistent']}/{s['detected']} "
                  f"({100 * s['truth_consistent'] / max(1, s['detected']):.1f} %); wrong single "
                  f"faults isolated {len(wrong)} "
                  f"{[(r['truth'], r['situation'], r['multiple'], r['best']) for r in wrong]}; "
                  f"guaranteed intervals holding the truth {s['guaranteed_hold']}/"
                  f"{s['guaranteed']}; healthy corner runs with an alarm "
                  f"{s['healthy_false_alarms']}/{s['healthy_runs']}; faulty runs alarming "
                  f"before the onset {s['faulty_false_alarms']}; verdicts {dict(s['status'])}; "
                  f"truth not consistent: {s['missed']}"]
    cpu = [r["cpu"] for r in rows]
    lines += ["", f"{len(rows)} diagnosed runs and {sum(m['runs'] for m in doc['mdm'])} MDM "
              f"runs in {doc['elapsed_s']:.0f} s wall on {doc['workers']} workers (MDM search "
              f"{doc['mdm_s']:.0f} s; load average {doc['load']:.2f} at the start); CPU per "
              f"diagnosed run median {np.median(cpu):.2f} s, max {max(cpu):.2f} s"]
    return "\n".join(lines)


def matrix_figure(doc, where: Path) -> None:
    """The confusion tables of both configurations side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fams = [f for _, f, _, _ in MATRIX_FAMILIES]
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), sharey=True)
    for ax, (c, title) in zip(axes, CONFIGS.items(), strict=True):
        m = np.zeros((len(fams), len(VERDICTS)))
        for r in doc["rows"]:
            if r["preset"] == c and r["truth"] is not None:
                m[fams.index(r["family"]), VERDICTS.index(_verdict(r))] += 1
        ax.imshow(m / np.maximum(1, m.sum(axis=1, keepdims=True)), cmap="Blues", vmin=0,
                  vmax=1, aspect="auto")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                if m[i, j]:
                    ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", fontsize=9)
        ax.set_xticks(range(len(VERDICTS)), VERDICTS, rotation=25, ha="right")
        ax.set_title(f"UR5, {title}")
    axes[0].set_yticks(range(len(fams)), [lbl for lbl, _, _, _ in MATRIX_FAMILIES])
    fig.suptitle("Fault matrix on joints 2 and 5: verdicts (1x/2x/5x the minimum detectable "
                 "magnitude, onsets moving and resting)")
    fig.tight_layout()
    where.mkdir(parents=True, exist_ok=True)
    fig.savefig(where / "six_axis_matrix.png", dpi=100)
    plt.close(fig)


def matrix(args) -> None:
    """The MDMs, the runs at 1x/2x/5x, the healthy corners; the report."""
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    for c in CONFIGS:  # derive and compile once, before the workers fork
        arm = _arm(c)
        arm.diagnose(arm.run([], seed=0, t_end=0.2))
        arm.diagnoser  # noqa: B018
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(args.workers) as pool:
        mjobs = [(c, fam, j, guess) for c in CONFIGS for _, fam, guess, _ in MATRIX_FAMILIES
                 for j in MATRIX_JOINTS if fam != "tau" or c == "torque"]
        mdm = pool.map(minimum_detectable, mjobs, chunksize=1)
        t_mdm = time.perf_counter() - t0
        print(f"MDM search done in {t_mdm:.0f} s", flush=True)
        jobs = []
        for m in mdm:
            if m["mdm"] is None:
                continue
            cap = _LIMITS[m["family"]]
            for mult in MULTIPLES:
                mag = m["mdm"] * mult
                if abs(mag) > abs(cap):
                    mag = cap
                for situation in ONSETS:
                    jobs.append((m["config"], m["family"], m["joint"], mag, situation, mult,
                                 len(jobs)))
        for c in CONFIGS:
            jobs += [(c, "healthy", 0, 0.0, "corner", 0, 5000 + k) for k in range(CORNERS)]
        rows = pool.map(matrix_run, jobs, chunksize=1)
    doc = {"mdm": mdm, "rows": rows, "elapsed_s": time.perf_counter() - t0, "mdm_s": t_mdm,
           "workers": args.workers, "load": load}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1))
    print(matrix_report(doc))
    if args.figures:
        matrix_figure(doc, ROOT / "docs" / "figures")


EXAMPLES = ("K2*0.7@0.9", "fm5*20@0.9", "actuator:U2:-3@0.9", "actuator-gain:U5:0.8@0.9",
            "bias:q5:0.002@0.9", "bias:i5:0.3@0.9", "bias:omega2:0.5@0.9", "Ra3*1.5@0.9",
            "fm2*20@0.9", "bias:tau2:1@0.9", "bias:tau5:0.3@0.9")


def examples(config: str) -> None:
    """docs/robots.md section 3's table: each fault on the plant draw_params(8), seed 5."""
    from robots.six_axis import parse_fault

    arm = _arm(config)
    params = arm.draw_params(8)
    print(f"{CONFIGS[config]}: healthy (draw_params(7), seed 4): alarms "
          f"{arm.diagnose(arm.run([], seed=4, params=arm.draw_params(7))).alarms}")
    print("| fault SPEC | alarms | first alarm (s) | verdict | consistent | estimate "
          "| guaranteed interval | truth |")
    print("| --- | --- | ---: | --- | --- | ---: | --- | ---: |")
    for spec in EXAMPLES:
        fault = parse_fault(spec)
        try:
            run = arm.run([fault], seed=5, params=params)
        except Exception as exc:  # a sensor the configuration does not have
            print(f"| `{spec}` | {exc} |")
            continue
        d = arm.diagnose(run)
        _name, truth = _truth(arm, fault, params)
        best = d.diagnosis.best if d.diagnosis is not None else None
        est = f"{best.estimate:.4g}" if best is not None else ""
        bound = (f"[{best.bound[0]:.4g}, {best.bound[1]:.4g}]"
                 if best is not None and best.bound is not None else "")
        print(f"| `{spec}` | {', '.join(d.alarms) or 'none'} | {d.first_alarm} | {d.status} | "
              f"{', '.join(d.candidates)} | {est} | {bound} | {truth:.4g} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fixed", action="store_true", help="only the fixed-magnitude table")
    ap.add_argument("--figures", action="store_true", help="draw docs/figures/six_axis_matrix.png")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "six_axis_matrix.json"))
    ap.add_argument("--report", metavar="JSON", help="only report (and draw) a saved run")
    ap.add_argument("--examples", action="store_true",
                    help="only the single-fault examples of docs/robots.md, both arms")
    args = ap.parse_args()
    if args.examples:
        for c in CONFIGS:
            examples(c)
    elif args.report:
        doc = json.loads(Path(args.report).read_text())
        print(matrix_report(doc))
        if args.figures:
            matrix_figure(doc, ROOT / "docs" / "figures")
    elif args.fixed:
        fixed(args)
    else:
        matrix(args)


if __name__ == "__main__":
    main()
