"""The memos of the threshold derivation (issue 13) change no result.

``positive_abs``, ``real_gradient``, ``frozen_abs``, ``abs_of``, the vertex ``|e|`` of
``SensorBox.sup``, the renaming of a copy's ARR and the propagation's small expressions are
memoised in the project's own dicts (``bondgraph.symbols.memo``, emptied by sympy's
``clear_cache``), and a ``SensorBox`` computes each of its bounds once per expression.
The reference is the derivation with every memo switched off (the undecorated functions),
compared as text (``sympy.srepr``) as tests/test_derivation_reference.py compares with the
stored derivations.
"""

from __future__ import annotations

import json
import warnings

import pytest
import sympy as sp
from derivation_reference import MODELS, snapshot
from sympy.core.cache import clear_cache

import bondgraph.arr as arr_module
import bondgraph.bounds as bounds_module
import bondgraph.causality as causality_module
import bondgraph.symbols as symbols_module
from bondgraph.elements import signal
from bondgraph.symbols import positive_abs

_MEMOS = [
    (symbols_module, "_positive_abs"),
    (symbols_module, "_real_gradient"),
    (symbols_module, "_frozen_abs"),
    (bounds_module, "_vertex_dummy"),
    (bounds_module, "_xreplace"),
    (symbols_module, "_abs_of"),
    (arr_module, "_rename_all"),
    (causality_module, "_combination"),
    (causality_module, "_solved"),
    (causality_module, "_difference"),
    (causality_module, "_product"),
    (causality_module, "_quotient"),
]


def _derive(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return json.dumps(snapshot(MODELS[name]().arrs()))


def test_positive_abs_by_hand():
    """|-R i| = R |i| with R positive; the memo keeps the case of R of unknown sign apart."""
    R, i = sp.Symbol("R"), signal("i")
    assert positive_abs(-R * i, {R: sp.Dummy("R", positive=True)}) == R * sp.Abs(i)
    assert str(positive_abs(-R * i, {})) == "Abs(R*i(t))"  # nothing known to pull out
    assert positive_abs(-R * i, {R: sp.Dummy("R", positive=True)}) == R * sp.Abs(i)


def test_clear_cache_empties_the_memos():
    """A cold derivation (the benchmark's) starts from empty memos."""
    positive_abs(sp.Symbol("x") - 1, {})
    clear_cache()
    for module, name in _MEMOS:
        assert getattr(module, name).cache_info().currsize == 0, name


@pytest.mark.parametrize("name", ["scara_paper", "planar_arm", "box_two_tanks_sensors"])
def test_memoised_derivation_equals_the_unmemoised_one(monkeypatch, name):
    with monkeypatch.context() as m:  # every memo off: each call computed on its own
        for module, attr in _MEMOS:
            m.setattr(module, attr, getattr(module, attr).__wrapped__)
        m.setattr(bounds_module.SensorBox, "_once", lambda self, kind, e, bound: bound(e))
        clear_cache()
        direct = _derive(name)
    clear_cache()
    cold = _derive(name)
    warm = _derive(name)  # the memos filled by the first
    assert cold == direct
    assert warm == direct
