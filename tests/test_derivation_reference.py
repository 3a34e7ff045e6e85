"""The derivation gives today's ARRs: every model's residuals, thresholds, values, bounds and
groups compared with the reference written before issue 13's speed-ups
(tests/derivation_reference.py, tests/golden/derivation/).

Text is compared first (structural equality); an expression whose text differs must equal
the reference symbolically, ``sympy.simplify(a - b) == 0``.
"""

from __future__ import annotations

import json

import pytest
import sympy as sp
from derivation_reference import GOLDEN, MODELS, derive

_NAMES = dict(vars(sp))  # the names srepr text is made of


def _parse(text: str) -> sp.Expr:
    return eval(text, _NAMES)


def _same(a: str, b: str) -> bool:
    if a == b:
        return True
    ea, eb = _parse(a), _parse(b)
    return ea == eb or sp.simplify(ea - eb) == 0


def _compare(name: str, got: list[dict], ref: list[dict]) -> None:
    assert [a["name"] for a in got] == [a["name"] for a in ref], name
    for g, r in zip(got, ref, strict=True):
        where = f"{name}: {r['name']}"
        for key in ("junction", "values", "bounds", "support", "first_order"):
            assert g[key] == r[key], f"{where}: {key}"
        for key in ("residual", "threshold", "threshold_low", "threshold_high"):
            assert _same(g[key], r[key]), f"{where}: {key}"
        for key in ("parameter_terms", "measurement_terms"):
            assert g[key].keys() == r[key].keys(), f"{where}: {key}"
            for k in r[key]:
                assert _same(g[key][k], r[key][k]), f"{where}: {key}[{k}]"
        assert len(g["groups"]) == len(r["groups"]), f"{where}: groups"
        for gg, rg in zip(g["groups"], r["groups"], strict=True):
            assert gg[0] == rg[0] and gg[1] == rg[1] and gg[4] == rg[4], f"{where}: {rg[0]}"
            assert _same(gg[2], rg[2]) and _same(gg[3], rg[3]), f"{where}: group {rg[0]}"


@pytest.mark.parametrize("name", sorted(MODELS))
def test_derivation_matches_reference(name):
    ref = json.loads((GOLDEN / f"{name}.json").read_text())
    _compare(name, derive(name), ref)


def test_a_changed_threshold_is_caught():
    """The comparison fails on a threshold that differs from the reference."""
    ref = json.loads((GOLDEN / "dc_motor.json").read_text())
    bad = json.loads(json.dumps(ref))
    bad[0]["threshold"] = sp.srepr(2 * _parse(ref[0]["threshold"]))
    with pytest.raises(AssertionError):
        _compare("dc_motor", bad, ref)
