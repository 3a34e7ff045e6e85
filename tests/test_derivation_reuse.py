"""Copies of one sub-system reuse its derived ARR: the same ARRs as deriving each copy.

``derive_arrs`` derives the ARR of a residual that differs from an earlier one only in the
names of its parameters and signals by renaming that one's (``bondgraph.arr._Derived``).
The reference here is the derivation with the reuse switched off (each residual through
``robust_arr``), compared as text (``sympy.srepr``) field by field, as
tests/test_derivation_reference.py compares with the stored derivations.
"""

from __future__ import annotations

import json
import re
import warnings

import pytest
from derivation_reference import snapshot

import bondgraph.arr as arr_module
from bondgraph import BondGraph
from bondgraph.examples.dc_motor import dc_motor_joint


def _copies(joints, name="copies"):
    bg = BondGraph(name)
    for k, joint in enumerate(joints, start=1):
        bg.include(joint, suffix=str(k))
    return bg


def _direct(monkeypatch, derive):
    with monkeypatch.context() as m:  # no key: every residual derived on its own
        m.setattr(arr_module._Derived, "_key", lambda *a: (_ for _ in ()).throw(TypeError))
        return derive()


def _derivations(monkeypatch, build):
    calls = []
    inner = arr_module.robust_arr

    def counted(*args, **kw):
        calls.append(args[0])
        return inner(*args, **kw)

    with monkeypatch.context() as m:
        m.setattr(arr_module, "robust_arr", counted)
        reused = build().arrs()
    return reused, calls


@pytest.fixture(scope="module")
def three_joints():
    return lambda: _copies([dc_motor_joint(0.005, 0.01)] * 3)


def test_copies_give_the_arrs_of_their_own_derivation(monkeypatch, three_joints):
    reused, calls = _derivations(monkeypatch, three_joints)
    assert len(calls) == 2 and len(reused) == 6  # one joint's two ARRs; the rest renamed
    direct = _direct(monkeypatch, lambda: three_joints().arrs())
    assert json.dumps(snapshot(reused)) == json.dumps(snapshot(direct))
    # and each renamed ARR names its own joint's parameters, bounds and sensors only
    for a in reused:
        joint = {s.name[-1] for s in a.residual.free_symbols if s.name != "t"}
        names = {s.name for s in a.threshold.free_symbols} - {"t"}
        own = {re.sub(r"_d\d+$", "", n)[-1] for n in names}  # zeta_i2_d1: joint 2
        assert len(joint) == 1 and own == joint, (a.name, names)
        assert {str(s) for s in a.bounds} <= names | {str(s) for s in a.values}


def test_copies_with_other_values_are_derived_again(monkeypatch):
    bg_other = _copies([dc_motor_joint(0.005, 0.01), dc_motor_joint(0.002, 0.01)])
    reused, calls = _derivations(monkeypatch, lambda: bg_other)
    # the second joint's current bound differs: its electrical ARR is its own derivation
    assert len(calls) > 2
    bg_other = _copies([dc_motor_joint(0.005, 0.01), dc_motor_joint(0.002, 0.01)])
    direct = _direct(monkeypatch, bg_other.arrs)
    assert json.dumps(snapshot(reused)) == json.dumps(snapshot(direct))


def test_a_warning_is_raised_for_every_copy(monkeypatch):
    def warned(*args, **kw):
        warnings.warn(f"{args[0]}: first order", UserWarning, stacklevel=2)
        return inner(*args, **kw)

    inner = arr_module.robust_arr
    monkeypatch.setattr(arr_module, "robust_arr", warned)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _copies([dc_motor_joint()] * 2).arrs()
    # a derivation that warns is not reused: each copy warns with its own ARR's name
    assert sorted(str(w.message) for w in caught) == [f"ARR{k}: first order" for k in (1, 2, 3, 4)]


def test_first_order_copies_give_their_own_derivation(monkeypatch):
    def build():
        return arr_module.derive_arrs(
            _copies([dc_motor_joint(0.005, 0.01)] * 2), bounds="first-order"
        )

    direct = _direct(monkeypatch, build)
    assert json.dumps(snapshot(build())) == json.dumps(snapshot(direct))
