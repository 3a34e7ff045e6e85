"""The online monitor on an ARR set with a numeric rigid body (derived signals).

The planar arm with a numeric I-field (:class:`robots.rigid_body.NumericIField`, its port
forces by Pinocchio on the filtered samples): the monitor computes the derived signals
block by block from its own causal filter states; batch ``arrs.evaluate(...,
sampling="causal")`` computes them over the whole record (a second implementation:
scipy's filter from the first sample, the inputs filtered once).  Equal to 1e-12 of the
ARR's largest threshold, alarms exactly, over random block splits and single samples.
The residuals also match the symbolic I-field's monitor (a second model of the arm).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from test_monitor import assert_equal_to_batch, run_blocks
from test_numeric_dynamics import planar_body, synthetic

from bondgraph import DataError, simulate, t
from bondgraph.examples.planar_arm import planar_arm
from bondgraph.monitor import Monitor
from robots.describe import with_numeric_arm


@pytest.fixture(scope="module")
def arm():
    """(symbolic set, numeric set, healthy simulated record, synthetic record, the healthy
    record's true signals)."""
    bg = planar_arm()
    run = simulate(
        bg, 0.3, {"U1": 6.0 * (1 + sp.sin(15 * t) / 2), "U2": 4.0 * sp.cos(10 * t)}, 1000.0
    )
    sym = bg.arrs()
    num = with_numeric_arm(bg, planar_body()).arrs()
    clean = {"t": run.t, **run.inputs, **run.true}
    return sym, num, {"t": run.t, **run.signals()}, synthetic(sym, 3, n=300), clean


@pytest.fixture(scope="module")
def monitor(arm):
    return Monitor(arm[1], dt=1e-3, diagnose=False)


def _mech(num):
    return [a for a in num.names if any(s.startswith("tau_arm") for s in num[a].signals)]


@pytest.mark.parametrize("record", [2, 3])
@pytest.mark.parametrize("seed", [0, 1])
def test_random_blocks_equal_batch(arm, monitor, record, seed):
    """Blocks of 1 to 40 samples (odd single samples as floats, the fast path's fallback);
    the healthy run raises no alarm, the synthetic one raises some (not all)."""
    num, data = arm[1], arm[record]
    assert _mech(num), "the set reads the numeric rigid body"
    ev = num.evaluate(data, method="filter", sampling="causal")
    n = len(data["t"])
    rng = np.random.default_rng(seed)
    cuts = np.cumsum(rng.integers(1, 40, size=n))
    out = run_blocks(monitor, data, [int(c) for c in cuts if c < n])
    assert_equal_to_batch(out, ev)
    fired = sum(int(ev.alarms[a].sum()) for a in ev.names)
    assert (fired == 0) == (record == 2)
    assert fired < len(ev.names) * n


def test_sample_by_sample_equals_batch(arm, monitor):
    num, data = arm[1], arm[2]
    n = 120
    head = {k: v[:n] for k, v in data.items()}
    ev = num.evaluate(head, method="filter", sampling="causal")
    assert_equal_to_batch(run_blocks(monitor, head, range(n)), ev)


def test_residuals_match_the_symbolic_arm(arm):
    """The numeric rigid body's residuals against the symbolic I-field's, both online, in
    the form both have: the laws applied to the filtered signals (``commute=False``; the
    numeric path's default, the momentum form, is checked below)."""
    sym, num, data = arm[:3]
    out = run_blocks(Monitor(num, dt=1e-3, diagnose=False, commute=False), data, [37, 38, 150])
    ref = run_blocks(Monitor(sym, dt=1e-3, diagnose=False, commute=False), data, [10, 200])
    for a in sym.names:
        r, s = ref["residuals"][a], out["residuals"][a]
        assert np.abs(r - s).max() <= 1e-9 * max(1.0, np.abs(r).max()), a
    assert max(np.abs(ref["residuals"][a]).max() for a in _mech(num)) > 1e-6


def test_the_momentum_form_removes_the_commutation_error_online(arm, monitor):
    """On the noise-free simulated run the true residuals are zero: what the filtered
    law M(Fq) F[vd] + ... leaves is the filter's commutation error; the momentum form
    (sF[p] - F[c], the monitor's default) leaves interpolation and integration error only,
    far below it (after the filters' start-up transient, which both share: 15 tau)."""
    num, data = arm[1], arm[4]
    law = run_blocks(Monitor(num, dt=1e-3, diagnose=False, commute=False), data, [300])
    out = run_blocks(monitor, data, [37, 38, 150])
    late = data["t"] >= 0.15
    for a in _mech(num):
        old = np.abs(law["residuals"][a][late]).max()
        new = np.abs(out["residuals"][a][late]).max()
        print(f"{a}: max |r| filtered law {old:.3g}, momentum form {new:.3g}")
        assert new < 0.01 * old, a


def test_method_exact_still_refuses_the_numeric_field(arm):
    with pytest.raises(DataError, match=r"tau_arm_q1, tau_arm_q2\) that 'arm' computes"):
        Monitor(arm[1], dt=1e-3, method="exact", diagnose=False)


def test_the_ur5_online_equals_batch():
    """The six-axis arm: gravity, a payload direction (regressor channels), bounded
    sensors (the sF bounds' running maxima carried between blocks); a short noisy record in
    random blocks, single samples among them, against batch."""
    from robots.six_axis import SixAxisArm

    arm = SixAxisArm()
    run = arm.run(seed=3, t_end=0.25)
    data = {"t": run.t, **run.signals()}
    ev = arm.arrs.evaluate(data, method="filter", sampling="causal")
    mon = Monitor(arm.arrs, dt=float(run.t[1] - run.t[0]), diagnose=False)
    assert mon._raw, "the momentum form runs online"
    n = len(run.t)
    cuts = np.cumsum(np.random.default_rng(2).integers(1, 60, size=n))
    assert_equal_to_batch(run_blocks(mon, data, [int(c) for c in cuts if c < n]), ev)
