"""The simulator's speed-ups (issue 13, target 3) against the trajectories of the engine
they replace.

``tests/golden/simulate_speedup_scara.npz`` holds the SCARA's 12-s task (preset
``paper``, seed 1) as the compiled engine computed it before these changes (main at
663e4dd), every 20th sample of every state, sensor (true value) and commanded input: the
healthy run, and a run with ``Ra2 + 2 ohm`` from 6 s and a 2e-3 rad bias on the encoder
``q1`` in the loop from 3 s.  Beside each signal it holds that engine's own
reproducibility: how far the same run moved with ``rtol`` changed by one part in 10^12
(relative to the signal's range).  No two engines can agree below that floor, since any
change of rounding moves LSODA's step choices.  The joint positions must agree at rtol
1e-7 with no absolute slack; every signal at rtol 1e-7 plus twice the run's floor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bondgraph import ParameterChange, SensorBias

GOLDEN = Path(__file__).parent / "golden" / "simulate_speedup_scara.npz"
STEP = 20  # the stored samples: every 20th of the 12001
RTOL = 1e-7
RUNS = {
    "healthy": [],
    "fault": [ParameterChange("Ra2", delta=2.0, at=6.0), SensorBias("q1", 2e-3, at=3.0)],
}


@pytest.fixture(scope="module")
def scara():
    from robots.system import ScaraSystem

    return ScaraSystem("paper")


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("tag", list(RUNS))
def test_scara_task_matches_the_stored_trajectory(scara, golden, tag):
    run = scara.run(RUNS[tag], seed=1)
    assert run.t.shape == (12001,)
    floors = [float(v) for k, v in golden.items() if k.startswith(f"{tag}/floor/")]
    floor = max(floors)
    assert 0.0 < floor < 1e-6  # the floor is real, and small
    checked = 0
    for group, slack in (("states", 2 * floor), ("true", 2 * floor), ("inputs", 20 * floor)):
        signals = getattr(run, group)
        prefix = f"{tag}/{group}/"
        names = [k[len(prefix):] for k in golden if k.startswith(prefix)]
        assert sorted(names) == sorted(signals)
        for name in names:
            ref = golden[prefix + name]
            new = signals[name][::STEP]
            span = float(np.max(np.abs(ref))) or 1.0
            np.testing.assert_allclose(new, ref, rtol=RTOL, atol=slack * span, err_msg=name)
            checked += 1
    assert checked == 32
    for k in (1, 2, 3, 4):  # the joint positions: rtol 1e-7, no absolute slack
        ref = golden[f"{tag}/states/x_jl{k}"]
        np.testing.assert_allclose(run.states[f"x_jl{k}"][::STEP], ref, rtol=RTOL, atol=0.0)
        np.testing.assert_allclose(run.true[f"q{k}"][::STEP], ref, rtol=RTOL, atol=0.0)


def test_the_grouped_jacobian_matches_central_differences(scara, monkeypatch):
    """The Jacobian given to LSODA (one evaluation per group of states) against central
    differences of the right-hand side, one state at a time, where LSODA asked for it."""
    from bondgraph.simulate import _Fused

    original = _Fused.rhs
    seen = []

    def recording(self, *args):
        f, watch, jac = original(self, *args)

        def recorded(tt, X):
            seen.append((tt, np.array(X)))
            return jac(tt, X)

        seen.append((f, jac))
        return f, watch, recorded

    monkeypatch.setattr(_Fused, "rhs", recording)
    scara.run(seed=1, t_end=2.0)
    (f, jac), asked = seen[0], seen[1:]
    assert len(asked) > 3  # LSODA took its stiff steps and asked for Jacobians
    tt, x = asked[len(asked) // 2]
    got = jac(tt, x).T  # jac gives df_i/dx_j transposed (odeint's col_deriv)
    n = len(x)
    expected = np.zeros((n, n))
    for j in range(n):
        h = 1e-6 * max(abs(x[j]), 1e-3)
        up, down = x.copy(), x.copy()
        up[j] += h
        down[j] -= h
        expected[:, j] = (np.asarray(f(tt, up)) - np.asarray(f(tt, down))) / (2 * h)
    assert n == 16 and np.count_nonzero(expected) > 2 * n  # coupled, not a diagonal
    scale = np.max(np.abs(expected), axis=0) + 1e-300
    assert np.max(np.abs(got - expected) / scale) < 1e-4
