"""``robot-fdi``: the main job on any described serial robot.

``robot-fdi URDF --motors FILE [--fault SPEC]... [--json]`` builds the robot from its URDF
and drive table (:func:`robots.from_urdf`), derives its ARRs, simulates a pick-and-place
task (the UR5's own poses for ``ur5``, else the middle of each joint's range and +-0.4 rad),
with the faults given as ``PARAM*FACTOR[@TIME]``, ``PARAM+DELTA[@TIME]`` (default time
:data:`robots.six_axis.FAULT_TIME`) or a ``scara-fdi --fault`` SPEC (sensor biases and drive
faults too), and diagnoses it from the data alone (:class:`bondgraph.diagnosis.Diagnoser`):
the alarms, the consistent candidates, the joints they point to, and the isolated fault
with its estimate and guaranteed interval.  The sensors are the drive table's: per joint
any of the current, motor-speed, encoder and joint torque sensors (``tauk``, whose bias
is ``bias:tauk:VALUE@T``).  ``URDF`` may be ``ur5``: the UR5 of the
``example-robot-data`` wheel, whose drive table :data:`robots.six_axis.UR5_DRIVES` is then
the default.  Exit status 0 when no alarm, 1 with alarms, 2 on a bad description.

Examples
--------
>>> build_parser().parse_args(["ur5", "--fault", "K2*0.7@0.9", "--json"]).fault
['K2*0.7@0.9']
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from bondgraph.elements import Sensor
from bondgraph.errors import ModelError

__all__ = ["build_parser", "main", "run_job"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robot-fdi``.

    Examples
    --------
    >>> build_parser().parse_args(["ur5", "--json"]).json
    True
    """
    p = argparse.ArgumentParser(
        prog="robot-fdi",
        description="Bond-graph fault diagnosis of a serial robot from its URDF and motors.",
    )
    p.add_argument("urdf", help="URDF file, or 'ur5' (the example-robot-data UR5)")
    p.add_argument("--motors", help="drive table (TOML): motors, gears, sensors, payload")
    p.add_argument(
        "--fault", action="append", default=[],
        help="PARAM*FACTOR[@TIME], PARAM+DELTA[@TIME] (e.g. K2*0.7@0.9) or a scara-fdi SPEC "
        "(bias:q5:0.002@0.9, actuator:U2:-3@0.9, factor:K2:0.7@0.9; repeatable)",
    )
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def run_job(urdf: str, motors: str | None, faults: Sequence[str] = (), seed: int = 0) -> dict:
    """Build, simulate, diagnose; the summary as a dict (what ``--json`` prints).

    Examples
    --------
    >>> run_job("arm.urdf", None)
    Traceback (most recent call last):
    ...
    bondgraph.errors.ModelError: --motors FILE is needed for a URDF other than 'ur5'
    """
    from robots.six_axis import FAULT_TIME, UR5_DRIVES, SixAxisArm, parse_fault

    start = time.perf_counter()
    if urdf == "ur5":
        arm = SixAxisArm(drives=motors or UR5_DRIVES)
    else:
        if motors is None:
            raise ModelError("--motors FILE is needed for a URDF other than 'ur5'")
        arm = SixAxisArm(urdf, drives=motors)
    arrs = arm.arrs
    built = time.perf_counter()
    changes = [parse_fault(f) for f in faults]
    run = arm.run(changes, seed=seed)
    simulated = time.perf_counter()
    after = min((f.at for f in changes), default=0.0)
    d = arm.diagnose(run, after=after if changes else 0.0, estimate=True)
    done = time.perf_counter()
    return {
        "robot": urdf if urdf == "ur5" else arm.robot.name,
        "joints_named": list(arm.robot.joints),
        "arrs": len(arrs),
        "sensors": sorted(s.name for s in arm.robot.graph.of_type(Sensor)),
        "faults": [str(f) for f in faults],
        "fault_time": after if changes else FAULT_TIME,
        **d.to_dict(),
        "seconds": {
            "arrs": round(built - start, 3),
            "simulation": round(simulated - built, 3),
            "diagnosis": round(done - simulated, 3),
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``robot-fdi``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        out = run_job(args.urdf, args.motors, args.fault, args.seed)
    except ModelError as exc:
        print(f"robot-fdi: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['robot']}: {out['arrs']} ARRs, faults: {', '.join(out['faults']) or 'none'}")
        print(f"  sensors: {', '.join(out['sensors'])}")
        if out["alarms"]:
            print(f"  alarms: {', '.join(out['alarms'])} (first at t = {out['first_alarm']} s)")
            print(f"  {out['status']}: {', '.join(out['candidates']) or 'no consistent fault'}"
                  f"; joints {out['joints']}")
            best = (out["diagnosis"] or {}).get("candidates") or [None]
            if out["isolated"] and best[0] is not None:
                c = best[0]
                lo_hi = c["bound"]
                bound = "" if lo_hi is None else f", guaranteed in [{lo_hi[0]:.4g}, {lo_hi[1]:.4g}]"
                print(f"  estimate: {c['fault']} {c['estimate']:+.4g}{bound}")
        else:
            print("  no alarm")
        print(f"  times (s): {out['seconds']}")
    return 1 if out["alarms"] else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
