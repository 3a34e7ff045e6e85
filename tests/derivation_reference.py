"""Every ARR of the reference models as text, to compare derivations.

Used by tests/test_derivation_reference.py.

:func:`snapshot` writes each ARR's residual, thresholds (``a``, low, high), values, bound
meanings and parameter groups as ``sympy.srepr`` text, so that two derivations compare
structurally; ``python tests/derivation_reference.py`` writes the reference of every model
in :data:`MODELS` to ``tests/golden/derivation/``.  The reference was written by the
derivation of main before issue 13's speed-ups.
"""

from __future__ import annotations

import json
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from box_models import MODELS as BOX_MODELS
from box_models import SENSOR_MODELS
from diagnosis_models import flexible_shaft, tight_motor

from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.examples.planar_arm import planar_arm

__all__ = ["GOLDEN", "MODELS", "snapshot", "write"]

GOLDEN = Path(__file__).resolve().parent / "golden" / "derivation"


def _scara(preset: str):
    def build():
        from robots.scara import Scara, scara_bond_graph

        return scara_bond_graph(Scara(), preset)

    return build


#: name -> factory of every model whose derivation is compared with the reference.
MODELS: dict[str, Callable] = {
    **{f"box_{k}": m.factory for k, m in BOX_MODELS.items()},
    **{f"box_{k}": m.factory for k, m in SENSOR_MODELS.items()},
    "tight_motor": tight_motor,
    "tight_motor_load": lambda: tight_motor(load_torque=True),
    "flexible_shaft": flexible_shaft,
    "dc_motor": dc_motor_joint,
    "dc_motor_sensors": lambda: dc_motor_joint(current_bound=0.005, speed_bound=0.01),
    "planar_arm": planar_arm,
    "scara_paper": _scara("paper"),
    "scara_catalog": _scara("catalog"),
}


def _text(e) -> str:
    return sp.srepr(sp.sympify(e))


def snapshot(arrs) -> list[dict]:
    """The ARRs of one derivation as text (srepr), in their order."""
    out = []
    for a in arrs:
        out.append(
            {
                "name": a.name,
                "junction": a.junction,
                "residual": _text(a.residual),
                "threshold": _text(a.threshold),
                "threshold_low": _text(a.threshold_low),
                "threshold_high": _text(a.threshold_high),
                "values": {str(k): repr(float(v)) for k, v in sorted(a.values.items(), key=str)},
                "bounds": {str(k): repr(v) for k, v in sorted(a.bounds.items(), key=str)},
                "parameter_terms": {str(k): _text(v) for k, v in a.parameter_terms.items()},
                "measurement_terms": {
                    f"{k[0]}:{k[1]}": _text(v) for k, v in a.measurement_terms.items()
                },
                "support": list(a.support),
                "first_order": a.first_order,
                "groups": [
                    [
                        list(g.parameters),
                        g.method,
                        _text(g.part),
                        _text(g.threshold),
                        [list(b) for b in g.box],
                    ]
                    for g in a.groups
                ],
            }
        )
    return out


def derive(name: str) -> list[dict]:
    """The snapshot of model ``name``'s ARRs (warnings of first-order bounds silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return snapshot(MODELS[name]().arrs())


def write(names=None) -> None:
    """Write the reference snapshot of each model to ``GOLDEN/<name>.json``."""
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name in names or MODELS:
        (GOLDEN / f"{name}.json").write_text(json.dumps(derive(name), indent=1) + "\n")


if __name__ == "__main__":
    write(sys.argv[1:] or None)
