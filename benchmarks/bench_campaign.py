"""Campaign benchmarks: one SCARA run in the worker, and campaign throughput on 1 and 2 workers.

Three measurements, all in one invocation so that the ratios compare like with like on a
machine whose load varies (the load average is printed with them):

- the compile cost of the SCARA (``ScaraSystem`` simulator, ARRs, signature) paid once per
  process, and the time of one run split into simulate / evaluate / diagnose (isolation by
  signature and estimation fit), healthy and faulty, from the worker's own columns;
- the throughput (runs per second) of the same default-campaign specs on 1 worker (in this
  process) and on 2 worker processes (forked after the warm-up, so they inherit the compiled
  model), and their ratio; the ideal is the number of cores;
- optionally, the figures of a full campaign already run (``--table`` with its CSV and
  ``--report`` with its ``scara-fdi campaign --json`` output).

Usage::

    python benchmarks/bench_campaign.py                      # print the figures
    python benchmarks/bench_campaign.py --runs 24 --write-docs \\
        --table /tmp/camp/campaign.csv --report /tmp/camp/report.json \\
        --figures docs/figures/campaign
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from doc_section import write_section  # noqa: E402  (benchmarks/ is on the path)

from bondgraph.campaign import CampaignTable, run_campaign, save_figures  # noqa: E402
from robots.campaign import ScaraWorker, default_specs, scara_system  # noqa: E402

SECTION = "## Monte-Carlo campaigns"
DOC = _ROOT / "docs" / "benchmarks.md"
TARGET_RUNS, TARGET_SECONDS = 1000, 15 * 60


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


def measure(runs: int, seed: int = 1) -> dict:
    """Compile cost, per-run timings and the 1- and 2-worker throughput."""
    out = {"cpus": os.cpu_count(), "load_before": _load(), "runs": runs}
    t0 = time.perf_counter()
    scara_system("paper")
    out["compile"] = time.perf_counter() - t0
    specs = default_specs(runs, seed=seed, healthy=max(1, runs // 4))
    worker = ScaraWorker("paper")
    one = run_campaign(specs, worker, workers=1, progress=False)
    two = run_campaign(specs, worker, workers=2, progress=False)
    timings = [c for c in one.columns if c in ("elapsed", "cpu_time") or c.startswith("t_")]
    assert one.without(*timings).rows == two.without(*timings).rows, "1 and 2 workers differ"
    out["load_after"] = _load()
    out["wall_1"], out["wall_2"] = one.wall_time, two.wall_time
    # the share of the machine the runs got: their CPU time over wall time x workers
    out["share_1"] = sum(one.column("cpu_time")) / one.wall_time
    out["share_2"] = sum(two.column("cpu_time")) / (2 * two.wall_time)
    rows = one.rows
    for label, keep in (
        ("healthy", lambda r: r["family"] is None),
        ("faulty", lambda r: r["family"] is not None),
    ):
        sub = [r for r in rows if keep(r)]
        out[label] = {
            "runs": len(sub),
            **{
                k: _median([r.get(k) for r in sub])
                for k in ("t_simulate", "t_evaluate", "t_diagnose", "elapsed", "cpu_time")
            },
        }
    out["healthy_share"] = out["healthy"]["runs"] / runs
    return out


def projection(m: dict, healthy: int = 200, total: int = TARGET_RUNS) -> tuple[float, float]:
    """Projected wall time of the default 1000-run campaign on 2 workers (s).

    From the measured wall times and 2-worker ratio (under the load of the moment), and from
    the CPU times on two otherwise idle cores (perfect scaling).
    """

    def total_of(key):
        return healthy * m["healthy"][key] + (total - healthy) * m["faulty"][key]

    return total_of("elapsed") / (m["wall_1"] / m["wall_2"]), total_of("cpu_time") / 2


def _f(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def section(m: dict, table: CampaignTable | None, report: dict | None) -> list[str]:
    """The markdown of this section."""
    L = [
        SECTION,
        "",
        "Measured by `python benchmarks/bench_campaign.py` on this machine "
        f"({m['cpus']} cores, shared with other work: load average "
        f"{m['load_before']} before, {m['load_after']} after, over 1, 5, 15 min). "
        "One run is the 12 s drilling task of the `paper` preset at 1 kHz: simulation "
        "(LSODA), the 12 ARRs with the derivative-free filter, and for a detected fault "
        "isolation (signature, then the estimation fit of every candidate) and the estimate.",
        "",
        "### One SCARA run in the worker (median, s)",
        "",
        "| | runs | simulate | evaluate | diagnose | whole run (wall) | CPU |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label in ("healthy", "faulty"):
        h = m[label]
        L.append(
            f"| {label} | {h['runs']} | {h['t_simulate']:.2f} | {h['t_evaluate']:.2f} | "
            f"{h['t_diagnose']:.2f} | {h['elapsed']:.2f} | {h['cpu_time']:.2f} |"
        )
    L += [
        "",
        f"Compiling the SCARA once per process (simulator, ARRs, signature): "
        f"{m['compile']:.1f} s. Worker processes are forked after the parent compiled it, "
        "so they inherit the compiled model and do not pay it again.",
        "",
        f"### Throughput: the same {m['runs']} specs",
        "",
        "| workers | wall (s) | runs/s | ratio to 1 worker | CPU per worker / wall |",
        "|---:|---:|---:|---:|---:|",
        f"| 1 | {m['wall_1']:.1f} | {m['runs'] / m['wall_1']:.2f} | 1.00 | {m['share_1']:.2f} |",
        f"| 2 | {m['wall_2']:.1f} | {m['runs'] / m['wall_2']:.2f} | "
        f"{m['wall_1'] / m['wall_2']:.2f} | {m['share_2']:.2f} |",
        "",
        "The last column is the share of a core each worker got (1 on an idle machine): "
        "the ratio to 1 worker can only reach 2 when both workers get a whole core.",
        "",
        "The two tables are identical (timing columns aside). Projected from these figures, "
        f"the default campaign of {TARGET_RUNS} runs (200 healthy, 800 faulty) on 2 workers "
        f"takes {projection(m)[0] / 60:.1f} min at the measured wall times and ratio (this "
        f"load), {projection(m)[1] / 60:.1f} min from the CPU times on two idle cores, "
        f"against the {TARGET_SECONDS // 60}-minute target.",
    ]
    if report is not None:
        L += _full_campaign(table, report)
    return L


def _full_campaign(table: CampaignTable | None, report: dict) -> list[str]:
    s = report["statistics"]
    h = s["healthy"]
    cpu = ""
    if table is not None and table.rows and "cpu_time" in table.rows[0]:
        total = sum(r["cpu_time"] for r in table.rows)
        cpu = (
            f", {total / 60:.1f} CPU-minutes in the workers ({total / 120:.1f} min on two "
            "otherwise idle cores)"
        )
    L = [
        "",
        f"### A full campaign: `scara-fdi campaign --runs {report['runs']} "
        f"--seed {report['seed']}`",
        "",
        f"Wall time {report['wall_time'] / 60:.1f} min on 2 workers{cpu}; "
        f"{report['errors']} failed runs. Target: {TARGET_RUNS} runs in "
        f"< {TARGET_SECONDS // 60} min.",
        "",
        f"- False alarms: {h['false_alarms']} in {h['runs']} healthy runs (rate "
        f"{_f(h['false_alarm_rate'])}, Clopper-Pearson 95 % upper bound {h['ci95'][1]:.4f}); "
        f"before the onset in faulty runs: {s['pre_fault']['false_alarms']} in "
        f"{s['pre_fault']['runs']}.",
        "",
        "| fault | at the paper's magnitude: detected | median delay (s) | p90 (s) | "
        "missed over the sweep | minimum detectable (x paper) | isolation | "
        "median estimate error |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, fam in s["families"].items():
        ref = report["at_reference"][name] or {}
        mdm = fam["minimum_detectable"]
        mtxt = (
            "-"
            if mdm is None
            else (f"<= {mdm['relative']:.2g}" if mdm["below_sweep"] else f"{mdm['relative']:.2g}")
        )
        L.append(
            f"| {name} ({fam['target']}) | {ref.get('detected')}/{ref.get('runs')} | "
            f"{_f(ref.get('median_delay'))} | {_f(ref.get('p90_delay'))} | "
            f"{_f(fam['missed_detection_rate'])} | {mtxt} | {_f(fam['isolation_accuracy'])} | "
            f"{_f(fam['estimation_error_median'])} |"
        )
    L += ["", "Details, method and figures: [campaign.md](campaign.md)."]
    return L


SPEED_SECTION = "## Campaign runs: the diagnosis' exact shortcuts (issue 13)"

#: Where a run's CPU goes: the profiled functions, by the name the table shows.
BUCKETS = (
    ("simulate (`ScaraSystem.run`)", "system.py", "run"),
    ("evaluate the ARRs and sensitivities (`Diagnoser.evaluate`)", "diagnosis.py", "evaluate"),
    ("step-time search of the signal faults (`Diagnoser._stepped`)", "diagnosis.py", "_stepped"),
    ("their bands without the bias (`Diagnoser._rebanded`: one ARR evaluation each)",
     "diagnosis.py", "_rebanded"),
    ("hull of the bound over the step times (`Diagnoser._step_hull`)", "diagnosis.py",
     "_step_hull"),
    ("the other hypotheses on the window (`Diagnoser._single` from `__call__`)",
     "diagnosis.py", "_single"),
)


def speed(runs: int, seed: int = 0) -> dict:
    """A sample of the default campaign's specs: the worker's CPU per run, the diagnosis
    on its reference path (CPU, and whether it differs), and a profile per kind of run."""
    import cProfile
    import pstats
    import random

    out = {"load_before": _load()}
    t0 = time.process_time()
    system = scara_system("paper")
    out["compile_cpu"] = time.process_time() - t0
    specs = default_specs(1000, seed=seed)
    rng = random.Random(13)
    healthy = [x for x in specs if x.fault is None]
    faulty = [x for x in specs if x.fault is not None]
    k = max(1, runs // 5)
    sample = rng.sample(healthy, k) + rng.sample(faulty, runs - k)
    worker = ScaraWorker("paper")
    worker(sample[0])  # warm-up: compiles the diagnosis' sets once
    reference = system.diagnoser.as_reference()
    rows = []
    for spec in sample:
        c0 = time.process_time()
        row = worker(spec)
        c1 = time.process_time()
        run = system.run(spec.faults, seed=spec.seed, params=spec.params)
        c2 = time.process_time()
        fast = system.diagnoser(run)
        c3 = time.process_time()
        ref = reference(run)
        c4 = time.process_time()
        rows.append({"healthy": spec.fault is None, "cpu_run": c1 - c0,
                     "cpu_diagnose": c3 - c2, "cpu_reference": c4 - c3,
                     "status": row["status"], "differences": fast.differences(ref),
                     **{k: row[k] for k in ("t_simulate", "t_evaluate", "t_diagnose")}})
    out["rows"] = rows
    out["screened"] = list(system.diagnoser.screened)
    # where the CPU goes, under cProfile (slower than without: the shares are what counts)
    for label, keep in (("healthy", True), ("faulty", False)):
        sub = [x for x in sample if (x.fault is None) == keep]
        prof = cProfile.Profile(time.process_time)  # CPU time, as the rest
        c0 = time.process_time()
        prof.enable()
        for spec in sub:
            worker(spec)
        prof.disable()
        total = time.process_time() - c0
        stats = pstats.Stats(prof).stats
        parts = {}
        for name, file, func in BUCKETS:
            found = 0.0
            for (fname, _line, fn), (_cc, _nc, _tt, ct, callers) in stats.items():
                if fn != func or not fname.endswith(file):
                    continue
                if func == "_single":  # only its calls from __call__ (not nested ones)
                    found += sum(v[3] for c, v in callers.items() if c[2] == "__call__")
                else:
                    found += ct
            parts[name] = found
        out[f"profile_{label}"] = {"runs": len(sub), "total": total, "parts": parts}
    out["load_after"] = _load()
    return out


def speed_section(m: dict, campaign: dict | None) -> list[str]:
    """The markdown of the speed section."""
    rows = m["rows"]
    mean = statistics.fmean
    h = [r for r in rows if r["healthy"]]
    f = [r for r in rows if not r["healthy"]]
    bad = sum(bool(r["differences"]) for r in rows)
    cpu_run = mean([r["cpu_run"] for r in rows])
    L = [
        SPEED_SECTION,
        "",
        "Measured by `python benchmarks/bench_campaign.py --speed 60 --campaign TIMING.json` "
        "on this "
        f"machine (2 cores shared with six other sessions: load average {m['load_before']} "
        f"before, {m['load_after']} after). A sample of {len(rows)} specs of the default "
        f"campaign (`default_specs(1000, seed=0)`: {len(h)} healthy, {len(f)} faulty), each "
        "run by `ScaraWorker('paper')` and its data diagnosed again on the reference path "
        "(`Diagnoser.as_reference()`, the code before the shortcuts), in one process.",
        "",
        "| CPU per run (s, mean) | healthy | faulty | all |",
        "| --- | ---: | ---: | ---: |",
        f"| whole run in the worker (simulate, evaluate once, diagnose) | "
        f"{mean([r['cpu_run'] for r in h]):.3f} | {mean([r['cpu_run'] for r in f]):.3f} | "
        f"{cpu_run:.3f} |",
        f"| diagnosis (evaluation included), default path | "
        f"{mean([r['cpu_diagnose'] for r in h]):.3f} | "
        f"{mean([r['cpu_diagnose'] for r in f]):.3f} | "
        f"{mean([r['cpu_diagnose'] for r in rows]):.3f} |",
        f"| diagnosis (evaluation included), reference path | "
        f"{mean([r['cpu_reference'] for r in h]):.3f} | "
        f"{mean([r['cpu_reference'] for r in f]):.3f} | "
        f"{mean([r['cpu_reference'] for r in rows]):.3f} |",
        "",
        f"Diagnoses differing from the reference: **{bad} of {len(rows)}** (verdict, "
        "candidates and their order, estimates, bounds, intervals, violations and fits "
        "compared to 1e-9 relative by `Diagnosis.differences`; they are the same bits). "
        f"The step-time search screened {m['screened'][0]} trials and costed "
        f"{m['screened'][1]} exactly; the hull screened {m['screened'][2]} and computed "
        f"{m['screened'][3]} exactly. Compiling the SCARA once per process: "
        f"{m['compile_cpu']:.1f} s CPU.",
        "",
        "Where a run's CPU goes (under cProfile, which slows Python calls: read the shares; "
        "the diagnosis parts nest: the search includes its re-runs on the rebanded data):",
        "",
        "| part | healthy (s per run) | faulty (s per run) |",
        "| --- | ---: | ---: |",
    ]
    ph, pf = m["profile_healthy"], m["profile_faulty"]
    for name, _, _ in BUCKETS:
        L.append(f"| {name} | {ph['parts'][name] / ph['runs']:.3f} | "
                 f"{pf['parts'][name] / pf['runs']:.3f} |")
    L.append(f"| whole run (profiled) | {ph['total'] / ph['runs']:.3f} | "
             f"{pf['total'] / pf['runs']:.3f} |")
    proj = 10_000 * cpu_run / 2
    L += [
        "",
        f"Projected from this sample (the default campaign's 1:4 healthy to faulty): 10^4 "
        f"runs x {cpu_run:.3f} CPU-s / 2 cores = {proj / 60:.1f} min on two otherwise idle "
        f"cores, against the 10-min target (**{'met' if proj <= 600 else 'not met'}**).",
    ]
    if campaign is not None:
        c = campaign
        per = c["cpu_children"] / c["runs"]
        L += [
            "",
            f"Measured: `scara-fdi campaign --runs {c['runs']} --seed 0 --workers 2` "
            f"({c.get('note', '')}load average {c['load']} when it started): "
            f"{c['wall'] / 60:.1f} min "
            f"of wall time, {c['cpu_children'] / 60:.1f} CPU-minutes in the workers "
            f"({per:.3f} CPU-s per run, {c['cpu_self']:.1f} s in the parent: compiling, "
            f"the statistics and the figures). Projected to 10^4 runs: "
            f"{10_000 * per / 2 / 60:.1f} min on two idle cores from the CPU time, "
            f"{c['wall'] * 10 / 60:.0f} min at the wall time of this load.",
        ]
    return L


def main(argv: list[str] | None = None) -> int:
    """Run the measurements; with ``--write-docs`` write the section to docs/benchmarks.md."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16, help="runs per throughput campaign")
    parser.add_argument("--table", help="CSV table of a full campaign to summarise")
    parser.add_argument("--report", help="its scara-fdi campaign --json report")
    parser.add_argument("--figures", help="write the full campaign's figures here (dpi 90)")
    parser.add_argument("--write-docs", action="store_true", help=f"write {DOC}")
    parser.add_argument("--speed", type=int, nargs="?", const=60, metavar="RUNS",
                        help="the diagnosis' shortcuts on a sample of RUNS specs (60)")
    parser.add_argument("--campaign", help="with --speed: a full campaign's timing JSON "
                        "(runs, wall, cpu_children, cpu_self, load)")
    args = parser.parse_args(argv)
    if args.speed:
        m = speed(args.speed)
        campaign = json.loads(Path(args.campaign).read_text()) if args.campaign else None
        lines = speed_section(m, campaign)
        print("\n".join(lines))
        bad = sum(bool(r["differences"]) for r in m["rows"])
        if args.write_docs:
            write_section(DOC, SECTION, "\n".join(lines))
        return 1 if bad else 0
    m = measure(args.runs)
    table = CampaignTable.from_csv(args.table) if args.table else None
    report = json.loads(Path(args.report).read_text()) if args.report else None
    if table is not None and args.figures:
        for p in save_figures(table, args.figures, dpi=90):
            print(f"wrote {p}")
    lines = section(m, table, report)
    print("\n".join(lines))
    if args.write_docs:
        write_section(DOC, SECTION, "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
