"""The numpy backend's fast path for sets affine in their inputs and their magnitudes."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from codegen.errors import DataError
from codegen.numeric import compile_expressions

i, di, w, dw, U = sp.symbols("i di w dw U")
INPUTS = [i, di, w, dw, U]
# the DC-motor joint's two ARRs and BG-LFT thresholds, written out by hand
DC_MOTOR = {
    "r1": U - 0.085 * di - 8.13 * i - 0.043 * w,
    "r2": 0.043 * i - 0.4 * w - (0.03 + 1 / 900) * dw,
    "a1": 0.5 * sp.Abs(i) + 0.005 * sp.Abs(di) + 0.004 * sp.Abs(w) + 0.05,
    "a2": 0.004 * sp.Abs(i) + 0.04 * sp.Abs(w) + 0.03 * sp.Abs(dw),
}


def _data(n, seed=0):
    rng = np.random.default_rng(seed)
    return {s.name: rng.standard_normal(n) for s in INPUTS}


def _by_hand(d):
    return {
        "r1": d["U"] - 0.085 * d["di"] - 8.13 * d["i"] - 0.043 * d["w"],
        "r2": 0.043 * d["i"] - 0.4 * d["w"] - (0.03 + 1 / 900) * d["dw"],
        "a1": 0.5 * abs(d["i"]) + 0.005 * abs(d["di"]) + 0.004 * abs(d["w"]) + 0.05,
        "a2": 0.004 * abs(d["i"]) + 0.04 * abs(d["w"]) + 0.03 * abs(d["dw"]),
    }


@pytest.mark.parametrize("n", [1, 7, 4096, 10_001])
def test_affine_path_is_taken_and_exact(n):
    ev = compile_expressions(DC_MOTOR, INPUTS, chunk_size=4096)
    assert "np.matmul" in ev.source  # the fast path
    d = _data(n)
    got, hand = ev(d), _by_hand(d)
    for k in DC_MOTOR:
        np.testing.assert_allclose(got[k], hand[k], rtol=1e-13, atol=1e-15)


def test_non_affine_sets_use_the_general_kernel():
    ev = compile_expressions({"y": i * w + sp.Abs(di)}, INPUTS)
    assert "np.matmul" not in ev.source
    d = _data(100)
    np.testing.assert_allclose(ev(d)["y"], d["i"] * d["w"] + abs(d["di"]), rtol=1e-14)
    for e in (sp.Abs(i + w), sp.sin(i), i**2):  # |sum| and other nonlinear terms
        assert "np.matmul" not in compile_expressions({"y": e}, INPUTS).source


def test_affine_path_flags_bad_samples():
    d = _data(50)
    d["dw"][17] = np.nan
    with pytest.raises(DataError, match=r"'dw'.*17"):
        compile_expressions(DC_MOTOR, INPUTS)(d)
    out = compile_expressions(DC_MOTOR, INPUTS, nan_policy="propagate")(d)
    for k in DC_MOTOR:  # every output is NaN where an input is, and only there
        assert np.isnan(out[k][17]) and np.isfinite(np.delete(out[k], 17)).all()
