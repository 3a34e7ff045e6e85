"""The six-axis arm's fault matrix: every fault family on every joint, diagnosed from the data.

One run per family and joint, the fault from t = 0.9 s (in the middle of the pick-and-place
moves) at a fixed magnitude, on a plant drawn inside the declared bounds (its own draw per
run), plus healthy runs on plants drawn inside the bounds.  Each run is diagnosed by
:meth:`robots.six_axis.SixAxisArm.diagnose` (the :class:`bondgraph.diagnosis.Diagnoser`);
the table counts detections, verdicts, whether the truth is among the consistent
candidates, wrong isolations, and whether each guaranteed interval holds the truth::

    python benchmarks/bench_six_axis_matrix.py [--workers 2]
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import time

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
_ARM = None


def _arm():
    global _ARM
    if _ARM is None:
        from robots.six_axis import SixAxisArm

        _ARM = SixAxisArm()
    return _ARM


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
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


if __name__ == "__main__":
    main()
