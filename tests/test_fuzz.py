"""Fuzzing with hypothesis: bad input gets one of the project's own errors, never a crash.

Every generated bond graph (valid or broken, see :mod:`fuzz_models`) goes through
validation, both causal readings, the state equations, ARR derivation, compilation and
code generation; each step either returns or raises a :class:`bondgraph.errors.BondGraphError`
or :class:`codegen.errors.CodegenError`.  Small valid graphs are simulated.  Corrupted
measured data for the DC-motor joint must raise :class:`bondgraph.errors.DataError` naming
the signal and the sample.  See ``docs/fuzzing.md``.

``FUZZ_EXAMPLES=N`` raises the number of examples per property (default: a CI budget);
``CI=true`` selects a derandomized profile so that CI runs are reproducible.
"""

from __future__ import annotations

import os
import re
import signal as _signal
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, currently_in_test_context, given, settings
from hypothesis import note as hypothesis_note
from hypothesis import strategies as st

import codegen
from bondgraph import (
    GY,
    MGY,
    MTF,
    BondGraph,
    BondGraphError,
    CausalityError,
    DataError,
    De,
    DerivationError,
    Df,
    I,
    ModelError,
    MSf,
    One,
    R,
    Se,
    Sf,
    SimulationError,
    Uncertain,
    Zero,
    flow,
    simulate,
)
from bondgraph import signal as bsignal
from bondgraph.arr import ARRSet
from bondgraph.evaluation import compile_arrs
from bondgraph.simulate import Simulator
from codegen.errors import CodegenError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fuzz_models import GraphPlan, broken_graphs, graph_plans, small_valid_graphs

# --- budget and profiles -------------------------------------------------------------------------

#: Examples per property; ``FUZZ_EXAMPLES`` raises it for a longer local run.
N_EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "0")) or None
#: Hard wall-clock limit per generated case (s), enforced with SIGALRM.
CASE_TIMEOUT = int(os.environ.get("FUZZ_CASE_TIMEOUT", "90"))
#: Limit per pipeline stage (s): a stage slower than this on these small graphs is a hang
#: (derivation with the enclosing sensor terms takes seconds on a loaded 2-core machine;
#: with twice as many test workers as cores a stage took over 20 s once, a false "hang").
STAGE_TIMEOUT = int(os.environ.get("FUZZ_STAGE_TIMEOUT", "60"))

_common: dict[str, Any] = dict(
    deadline=None,  # the hard per-case timeout below is what bounds a case
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
settings.register_profile("fuzz-dev", **_common)
settings.register_profile("fuzz-ci", derandomize=True, database=None, **_common)
settings.load_profile("fuzz-ci" if os.environ.get("CI", "").lower() == "true" else "fuzz-dev")

PROJECT_ERRORS: tuple[type[Exception], ...] = (BondGraphError, CodegenError)

F = TypeVar("F", bound=Callable[..., Any])


def budget(n: int, deadline_ms: int = 5000) -> Callable[[F], F]:
    """``settings`` with ``n`` examples (or ``FUZZ_EXAMPLES``) and a per-example deadline.

    The deadline is only enforced on longer local runs (``FUZZ_EXAMPLES`` set): in CI the
    first example of a run pays sympy's cold caches, and a flaky deadline is worse than
    none; the hard :func:`case_timeout` guards against hangs in both.
    """
    return settings(
        max_examples=N_EXAMPLES or n,
        deadline=deadline_ms if N_EXAMPLES else None,
    )


class CaseTimeoutError(Exception):
    """A single generated case ran longer than :data:`CASE_TIMEOUT` seconds (a hang)."""


@contextmanager
def case_timeout(seconds: int = CASE_TIMEOUT) -> Iterator[None]:
    """Raise :class:`CaseTimeoutError` if the body runs longer than ``seconds`` (POSIX only)."""
    if not hasattr(_signal, "SIGALRM"):
        yield
        return

    def fire(signum: int, frame: object) -> None:
        raise CaseTimeoutError(f"case exceeded {seconds} s")

    old = _signal.signal(_signal.SIGALRM, fire)
    _signal.alarm(seconds)
    try:
        yield
    finally:
        _signal.alarm(0)
        _signal.signal(_signal.SIGALRM, old)


def note(value: str) -> None:
    """``hypothesis.note`` inside a property, nothing outside one (the plain tests)."""
    if currently_in_test_context():
        hypothesis_note(value)


def attempt(
    step: str, fn: Callable[[], Any], plan: GraphPlan | None = None
) -> tuple[Any, BaseException | None]:
    """Run ``fn`` under :data:`STAGE_TIMEOUT`; return ``(result, None)`` or ``(None, error)``.

    Project errors are returned; any other exception, or a stage over the time limit,
    propagates and fails the property.
    """
    note(f"step: {step}")
    try:
        with case_timeout(STAGE_TIMEOUT):
            return fn(), None
    except PROJECT_ERRORS as exc:
        assert str(exc).strip(), f"{step}: {type(exc).__name__} with an empty message"
        note(f"{step}: {type(exc).__name__}: {exc}")
        return None, exc


# --- graphs: every stage returns or raises a project error ---------------------------------------


def pipeline(plan: GraphPlan, targets: tuple[str, ...] = ("python",)) -> dict[str, Any]:
    """Build ``plan`` and run every stage on it; return what each stage gave."""
    note(repr(plan))
    out: dict[str, Any] = {}
    bg, err = attempt("build", plan.build, plan)
    if err is not None:
        return {"build": err}
    assert isinstance(bg, BondGraph)
    out["validate"] = attempt("validate", bg.validate, plan)[1]
    out["integral"] = attempt("causality integral", lambda: bg.causality("integral"), plan)[0]
    out["derivative"] = attempt("causality derivative", lambda: bg.causality("derivative"), plan)[0]
    out["state"] = attempt("state_equations", bg.state_equations, plan)[0]
    arrs, _ = attempt("arrs", bg.arrs, plan)
    out["arrs"] = arrs
    if isinstance(arrs, ARRSet) and len(arrs):
        attempt("signature", lambda: arrs.signature, plan)
        es, _ = attempt("compile_arrs", lambda: compile_arrs(arrs), plan)
        out["exprset"] = es
        if es is not None:
            for target in targets:
                with tempfile.TemporaryDirectory() as tmp:
                    paths, _ = attempt(
                        f"write_target {target}",
                        lambda target=target, tmp=tmp: codegen.write_target(target, es, tmp),
                        plan,
                    )
                    if paths and target == "python":
                        for p in paths:
                            compile(p.read_text(), str(p), "exec")  # valid Python source
    return out


@budget(40)
@given(graph_plans())
def test_valid_graphs_raise_only_project_errors(plan: GraphPlan) -> None:
    """Structurally valid graphs: validate() passes; every other stage returns or raises ours."""
    with case_timeout():
        out = pipeline(plan)
    assert out.get("build") is None, f"a valid plan failed to build: {out.get('build')}"
    assert out["validate"] is None, f"a valid plan failed validation: {out['validate']}"


@budget(60)
@given(broken_graphs())
def test_broken_graphs_raise_only_project_errors(plan: GraphPlan) -> None:
    """Mutated graphs (dropped/added/reversed bonds, bad sensors, duplicates, self-bonds)."""
    with case_timeout():
        pipeline(plan)


@budget(10)
@given(graph_plans(max_junctions=3, max_one_ports=4, max_sensors=3))
def test_c_and_octave_targets(plan: GraphPlan) -> None:
    """C and Octave code generation on a few graphs; the C source compiles when gcc is here."""
    with case_timeout():
        out = pipeline(plan, targets=())
        es = out.get("exprset")
        assume(es is not None)
        with tempfile.TemporaryDirectory() as tmp:
            for target in ("c", "octave"):
                paths, _ = attempt(
                    f"write_target {target}",
                    lambda t=target: codegen.write_target(t, es, tmp),
                    plan,
                )
                if target == "c" and paths:
                    c_files = [str(p) for p in paths if p.suffix == ".c"]
                    res = _gcc_syntax_only(c_files, tmp)
                    assert res is None or res.returncode == 0, res.stderr if res else ""


def _gcc_syntax_only(files: list[str], cwd: str) -> subprocess.CompletedProcess | None:
    """``gcc -std=c99 -fsyntax-only`` on ``files``, or None if there is no gcc."""
    from shutil import which

    gcc = which("gcc") or which("cc")
    if gcc is None or not files:
        return None
    return subprocess.run(
        [gcc, "-std=c99", "-fsyntax-only", "-Wall", *files],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )


# --- simulation of small valid graphs -----------------------------------------------------------


@budget(25)
@given(small_valid_graphs(), st.data())
def test_simulation_finite_or_project_error(plan: GraphPlan, data: st.DataObject) -> None:
    """0.1 s of a small linear graph with constant inputs: finite outputs, or our error."""
    with case_timeout():
        note(repr(plan))
        bg = plan.build()
        bg.validate()
        try:
            sim = Simulator(bg)
        except (SimulationError, CausalityError, DerivationError) as exc:
            note(f"Simulator: {type(exc).__name__}: {exc}")
            return
        inputs = {
            u: data.draw(st.floats(-10.0, 10.0, allow_nan=False), label=u) for u in sim.input_names
        }
        try:
            run = simulate(bg, t_end=0.1, inputs=inputs, rate=100.0, seed=0)
        except (SimulationError, CausalityError, DerivationError) as exc:
            note(f"simulate: {type(exc).__name__}: {exc}")
            return
        assert run.t.shape == (11,)
        for kind, signals in (("true", run.true), ("measured", run.measured)):
            for name, v in signals.items():
                assert np.all(np.isfinite(v)), f"{kind} {name!r} is not finite: {v}"
        for name, v in run.states.items():
            assert np.all(np.isfinite(v)), f"state {name!r} is not finite"


# --- measured data for the DC-motor joint --------------------------------------------------------

SIGNALS = ("U", "i", "omega")
DERIVED = ("i", "omega")  # the signals whose first derivative the ARRs read
METHODS = ("filter", "savgol", "diff", "exact")


@cache
def motor_arrs() -> ARRSet:
    """The DC-motor joint's ARRs with sensor bounds (derived once per session)."""
    from bondgraph.examples.dc_motor import dc_motor_joint

    return dc_motor_joint(current_bound=0.005, speed_bound=0.01).arrs()


@st.composite
def motor_data(
    draw: st.DrawFn, min_n: int = 60, max_n: int = 200
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Valid samples for the motor: uniform t, finite U, i, omega and exact derivatives."""
    n = draw(st.integers(min_n, max_n))
    dt = draw(st.sampled_from([1e-3, 2e-3, 1e-2]))
    t0 = draw(st.sampled_from([0.0, 1.5]))
    t = t0 + dt * np.arange(n)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    data: dict[str, Any] = {"t": t}
    for s in SIGNALS:
        data[s] = rng.uniform(-5.0, 5.0) + 0.1 * rng.standard_normal(n)
    derivs = {s: rng.standard_normal(n) for s in DERIVED}
    return data, derivs


def run_eval(data: Mapping[str, Any], method: str, derivs: Mapping[str, Any]) -> Any:
    """``arrs.evaluate`` with ``derivatives=`` for the exact method."""
    arrs = motor_arrs()
    if method == "exact":
        return arrs.evaluate(data, method=method, derivatives=derivs)
    window = 11 if method == "savgol" else None
    return arrs.evaluate(data, method=method, window=window)


def names_signal(msg: str, name: str) -> bool:
    """Whether ``msg`` names signal ``name`` (quoted; 't' may also be called time stamps)."""
    if re.search(rf"['\"]{re.escape(name)}(_d1)?['\"]", msg):
        return True
    return name == "t" and "time" in msg


def names_sample(msg: str, k: int) -> bool:
    """Whether ``msg`` names sample index ``k``."""
    return re.search(rf"\b(sample|index)\s*{k}\b", msg) is not None


def expect_data_error(
    data: Mapping[str, Any],
    method: str,
    derivs: Mapping[str, Any],
    signal_name: str,
    sample: int | None = None,
    match: str | None = None,
) -> None:
    """Evaluation must raise DataError naming ``signal_name`` (and ``sample`` if given;
    the message must also match the regular expression ``match`` if given)."""
    note(f"method={method}, corrupted {signal_name!r} at {sample}")
    with case_timeout(), pytest.raises(DataError, match=match) as info:
        run_eval(data, method, derivs)
    msg = str(info.value)
    assert names_signal(msg, signal_name), f"message does not name {signal_name!r}: {msg}"
    if sample is not None:
        assert names_sample(msg, sample), f"message does not name sample {sample}: {msg}"


@budget(20)
@given(motor_data(), st.sampled_from(METHODS))
def test_valid_data_evaluates_finite(
    case: tuple[dict[str, Any], dict[str, Any]], method: str
) -> None:
    """Clean uniform samples give finite residuals and thresholds for every method."""
    data, derivs = case
    with case_timeout():
        ev = run_eval(data, method, derivs)
    n = len(data["t"])
    for name in ev.names:
        for what in (ev.residuals, ev.thresholds, ev.lower, ev.upper):
            assert what[name].shape == (n,)
            assert np.all(np.isfinite(what[name])), f"{method}: {name} not finite"


@budget(40)
@given(
    motor_data(),
    st.sampled_from(METHODS),
    st.sampled_from(("t", *SIGNALS)),
    st.sampled_from([np.nan, np.inf, -np.inf]),
    st.data(),
)
def test_non_finite_sample_is_named(
    case: tuple[dict[str, Any], dict[str, Any]],
    method: str,
    name: str,
    bad: float,
    data: st.DataObject,
) -> None:
    """NaN or inf in t or a signal: DataError naming the signal and the first bad sample."""
    d, derivs = case
    n = len(d["t"])
    k = data.draw(st.integers(0, n - 1), label="k")
    d[name] = np.array(d[name], dtype=float)
    d[name][k] = bad
    expect_data_error(d, method, derivs, name, k)


@budget(10)
@given(motor_data(), st.sampled_from(DERIVED), st.sampled_from([np.nan, np.inf]), st.data())
def test_non_finite_derivative_is_named(
    case: tuple[dict[str, Any], dict[str, Any]], name: str, bad: float, data: st.DataObject
) -> None:
    """NaN or inf in a given exact derivative: DataError naming the signal and sample."""
    d, derivs = case
    k = data.draw(st.integers(0, len(d["t"]) - 1), label="k")
    derivs[name] = np.array(derivs[name])
    derivs[name][k] = bad
    expect_data_error(d, "exact", derivs, name, k)


@budget(20)
@given(motor_data(), st.sampled_from(METHODS), st.data())
def test_time_not_increasing_is_named(
    case: tuple[dict[str, Any], dict[str, Any]], method: str, data: st.DataObject
) -> None:
    """A repeated or decreasing time stamp: DataError naming t and the sample."""
    d, derivs = case
    t = np.array(d["t"])
    k = data.draw(st.integers(1, len(t) - 1), label="k")
    t[k] = t[k - 1] - data.draw(st.sampled_from([0.0, 1e-4, 1.0]), label="step back")
    d["t"] = t
    expect_data_error(d, method, derivs, "t", k)


@budget(20)
@given(motor_data(), st.sampled_from(("filter", "savgol", "diff")), st.data())
def test_time_gap_is_named(
    case: tuple[dict[str, Any], dict[str, Any]], method: str, data: st.DataObject
) -> None:
    """A gap (non-uniform t) breaks the derivative estimators: DataError naming t, sample."""
    d, derivs = case
    t = np.array(d["t"])
    k = data.draw(st.integers(2, len(t) - 1), label="k")  # a gap at 1 changes the reference
    t[k:] += data.draw(st.sampled_from([0.5, 3.0, 50.0]), label="gap") * (t[1] - t[0])
    d["t"] = t
    expect_data_error(d, method, derivs, "t", k)


@budget(10)
@given(motor_data(), st.data())
def test_time_gap_with_exact_derivatives(
    case: tuple[dict[str, Any], dict[str, Any]], data: st.DataObject
) -> None:
    """Exact derivatives need no uniform grid: a gap still evaluates to finite arrays."""
    d, derivs = case
    t = np.array(d["t"])
    k = data.draw(st.integers(1, len(t) - 1), label="k")
    t[k:] += 3.0 * (t[1] - t[0])
    d["t"] = t
    with case_timeout():
        ev = run_eval(d, "exact", derivs)
    assert all(np.all(np.isfinite(ev.residuals[a])) for a in ev.names)


@budget(30)
@given(
    motor_data(),
    st.sampled_from(METHODS),  # exact too, since D4 and D6 are fixed
    st.sampled_from(("t", *SIGNALS)),
    st.integers(-5, 5).filter(lambda x: x != 0),
)
def test_unequal_lengths_are_named(
    case: tuple[dict[str, Any], dict[str, Any]], method: str, name: str, delta: int
) -> None:
    """One array longer or shorter than the others: DataError naming it (or t)."""
    d, derivs = case
    v = np.asarray(d[name], dtype=float)
    d[name] = v[:delta] if delta < 0 else np.concatenate([v, v[-1] + np.arange(1, delta + 1)])
    note(f"method={method}, {name!r} has {len(d[name])} samples, t has {len(d['t'])}")
    with case_timeout(), pytest.raises(DataError) as info:
        run_eval(d, method, derivs)
    msg = str(info.value)
    assert names_signal(msg, name) or (
        name == "t" and any(names_signal(msg, s) for s in SIGNALS)
    ), msg


@budget(20)
@given(motor_data(), st.sampled_from(METHODS), st.sampled_from(SIGNALS))
def test_missing_signal_is_named(
    case: tuple[dict[str, Any], dict[str, Any]], method: str, name: str
) -> None:
    """A signal the ARRs read is absent: DataError naming it."""
    d, derivs = case
    del d[name]
    expect_data_error(d, method, derivs, name)


@budget(30)
@given(
    motor_data(),
    st.sampled_from(METHODS),
    st.sampled_from(("t", *SIGNALS)),
    st.sampled_from(("2d", "empty", "strings", "object", "none", "complex")),  # D1, D2, D7 fixed
)
def test_wrong_shape_is_named(
    case: tuple[dict[str, Any], dict[str, Any]], method: str, name: str, how: str
) -> None:
    """2-D, empty, string, object, None or complex data: DataError naming the signal."""
    d, derivs = case
    v = np.asarray(d[name], dtype=float)
    d[name] = {
        "2d": np.stack([v, v]),
        "strings": np.array([f"{x:.3f}" for x in v]),
        "object": [{"x": x} for x in v],
        "empty": np.array([]),
        "none": None,
        "complex": v + 1j,
    }[how]
    expect_data_error(d, method, derivs, name)


@budget(10)
@given(st.sampled_from(METHODS), st.sampled_from(["empty", "single"]))
def test_empty_or_single_sample(method: str, how: str) -> None:
    """No samples, or one: DataError naming t (exact may evaluate one sample finitely)."""
    n = 0 if how == "empty" else 1
    d = {"t": np.arange(n) * 1e-3, **{s: np.ones(n) for s in SIGNALS}}
    derivs = {s: np.zeros(n) for s in DERIVED}
    with case_timeout():
        try:
            ev = run_eval(d, method, derivs)
        except DataError as exc:
            assert names_signal(str(exc), "t"), str(exc)
            return
    assert method == "exact" and n == 1, f"{method} accepted {how} data"
    assert all(np.all(np.isfinite(ev.residuals[a])) for a in ev.names)


def test_profiles_registered() -> None:
    """The CI profile is derandomized (reproducible runs)."""
    assert settings.get_profile("fuzz-ci").derandomize


# --- bugs the fuzzer found (docs/fuzzing.md), now fixed: each test asserts the fixed behaviour --

_k, _a, _b = (sp.Symbol(n) for n in ("k", "a", "b"))


def _graph(elements: list[Any], bonds: list[tuple[str, str]]) -> BondGraph:
    """A graph named ``bug`` from elements and (tail, head) bonds."""
    return GraphPlan(elements=elements, bonds=bonds).build()


def test_f1_modulus_loop_is_a_causality_error_naming_the_sensor() -> None:
    """F1: two modulated two-ports read ``y0``, which their own junction sets.  The sensor
    substitution in ``state_equations`` once grew the expressions without end (a hang);
    it is an algebraic loop through the modulation: CausalityError naming y0, w1 and w3."""
    y = bsignal("y0")
    bg = _graph(
        [
            One("j0"), One("j1"), Zero("j2"), One("j3"),
            MTF("w1", _k * (sp.sin(y) + 2), params={"k": 1.0}),
            MGY("w3", _b + sp.cos(y), params={"b": 2.0}),
            I("p0", 11.0), MSf("p1"), De("y0"), R("r", 80.0),
        ],
        [("j0", "w1"), ("w1", "j1"), ("j2", "j0"), ("j3", "w3"), ("w3", "j0"),
         ("j2", "p0"), ("p1", "j1"), ("j2", "y0"), ("j3", "r")],
    )  # fmt: skip
    with case_timeout(5), pytest.raises(CausalityError) as info:
        bg.state_equations()
    msg = str(info.value)
    assert "y0" in msg and "w1" in msg and "w3" in msg and "loop" in msg, msg


def test_f2_uncertain_modulated_gyrators_derive_the_hand_written_arr() -> None:
    """F2: Uncertain modulus parameters of MGYs reading ``y0`` and a sign-law R once made
    ``arr._robust``'s ``sp.simplify`` run for minutes.  The one ARR (the flow balance of
    the 0-junction j0, whose effort y0 measures) derives, and equals the one by hand:

    * GY ``w1`` (r1 = k1 + cos y0): the flow through j1 is ``f1 = y0 / r1``;
    * GY ``w2`` (r2 = k2 y0) into the 1-junction j2 with ``r``: its flow ``r2 f1 / r``,
      so w2's input effort is ``r2^2 f1 / r``;
    * j1's effort balance: w1's input effort ``e1 = -(a sign f1 + b f1 + r2^2 f1 / r)``;
    * j0's flow balance: ``e1 / r1`` from w1, ``-y0 / p1`` through j3 and ``p1``.
    """
    y = bsignal("y0")
    bg = _graph(
        [
            Zero("j0"), One("j1"), One("j2"), One("j3"),
            MGY("w1", sp.Symbol("k1") + sp.cos(y), params={"k1": Uncertain(1.0, 0.1)}),
            MGY("w2", sp.Symbol("k2") * y, params={"k2": Uncertain(2.0, 0.2)}),
            R("p0", effort_law=_a * sp.sign(flow) + _b * flow, params={"a": 1.0, "b": 2.0}),
            R("p1", Uncertain(99.0, lower=69.58, upper=99.0)), De("y0", 0.08),
            R("r", Uncertain(38.0, 10.2)),
        ],
        [("j1", "w1"), ("w1", "j0"), ("j1", "w2"), ("w2", "j2"), ("j3", "j0"),
         ("j1", "p0"), ("p1", "j3"), ("j0", "y0"), ("j2", "r")],
    )  # fmt: skip
    with case_timeout(5), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the sign term's bound is first order: warned
        arrs = bg.arrs()
    assert len(arrs) == 1
    (arr,) = arrs
    assert arr.junction == "j0" and set(arr.signals) == {"y0"}
    k1, k2, r, p1 = sp.symbols("k1 k2 r p1")
    r1, r2 = k1 + sp.cos(y), k2 * y
    f1 = y / r1
    hand = -(_a * sp.sign(f1) + _b * f1 + r2**2 * f1 / r) / r1 - y / p1
    fn = sp.lambdify((y, _a, _b, k1, k2, r, p1), [arr.residual, hand], "numpy")
    for point in [(0.3, 1, 2, 1, 2, 38, 99), (-1.2, 0.5, 3, 1.1, 1.8, 30, 70)]:
        got, want = fn(*point)
        assert got == pytest.approx(want, rel=1e-12) or got == pytest.approx(-want, rel=1e-12)
        assert got != 0


def test_f3_arr_without_signals_is_a_derivation_error_naming_the_junction() -> None:
    """F3: Sf -> 0 -> GY -> 1 -> Df: the balance of j1 is ``Q*w = 0``, with no signal.
    It once became an ARR without signals on which code generation crashed (``max()`` of
    nothing); derivation now refuses it, naming the junction and the relation."""
    bg = _graph(
        [Zero("j0"), One("j1"), GY("w", 2.0), Sf("Q", 1.0), Df("y")],
        [("j0", "w"), ("w", "j1"), ("Q", "j0"), ("j1", "y")],
    )
    with pytest.raises(DerivationError, match=r"'j1'.*Q\*w = 0.*no measurement"):
        bg.arrs()


def test_f4_conflicting_law_parameters_are_a_model_error() -> None:
    """F4: two elements declare law parameter ``k`` with different values; the graph once
    kept the last silently.  Now a ModelError naming ``k``."""
    bg = BondGraph("bug")
    with pytest.raises(ModelError, match="'k'"):
        for el in (
            Se("V", 1.0), One("j0"), Df("y"),
            R("R1", effort_law=_k * flow, params={"k": 1.0}),
            R("R2", effort_law=_k * flow, params={"k": 5.0}),
        ):  # fmt: skip
            bg.add(el)
        for a, b in [("V", "j0"), ("j0", "R1"), ("j0", "R2"), ("j0", "y")]:
            bg.connect(a, b)
        bg.validate()


def _motor_case(n: int = 100) -> tuple[dict[str, Any], dict[str, Any]]:
    """Deterministic clean motor data and exact derivatives."""
    rng = np.random.default_rng(0)
    d = {"t": np.arange(n) * 1e-3, **{s: rng.standard_normal(n) for s in SIGNALS}}
    return d, {s: rng.standard_normal(n) for s in DERIVED}


def _motor_case(n: int = 100) -> tuple[dict[str, Any], dict[str, Any]]:
    """Deterministic clean motor data and exact derivatives."""
    rng = np.random.default_rng(0)
    d = {"t": np.arange(n) * 1e-3, **{s: rng.standard_normal(n) for s in SIGNALS}}
    return d, {s: rng.standard_normal(n) for s in DERIVED}


@pytest.mark.parametrize("method", METHODS)
def test_d1_numeric_strings_are_a_data_error(method: str) -> None:
    """D1: ``data["i"] = np.array(["0.123", ...])`` was once parsed silently as numbers:
    now a DataError naming ``i`` and its dtype."""
    d, derivs = _motor_case()
    d["i"] = np.array([f"{x:.3f}" for x in d["i"]])
    expect_data_error(d, method, derivs, "i", match=r"must be real numbers, got dtype <U")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["t", "i"])
def test_d1_objects_are_a_data_error(name: str, method: str) -> None:
    """D1: a list of dicts as a signal once gave a bare TypeError from float(): now a
    DataError naming the signal and the object dtype."""
    d, derivs = _motor_case()
    d[name] = [{"x": x} for x in d[name]]
    expect_data_error(d, method, derivs, name, match="must be real numbers, got dtype object")


@pytest.mark.parametrize("method", METHODS)
def test_d2_complex_samples_are_a_data_error(method: str) -> None:
    """D2: complex samples were once cast to float (only a ComplexWarning): now a
    DataError naming ``omega`` and no warning."""
    d, derivs = _motor_case()
    d["omega"] = d["omega"] + 1j
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the cast's ComplexWarning would fail the test
        expect_data_error(d, method, derivs, "omega", match="got dtype complex")


@pytest.mark.parametrize("k", [0, 50, 99])
def test_d3_exact_nan_time_is_a_data_error_at_its_sample(k: int) -> None:
    """D3: ``method="exact"`` once let a NaN in ``t`` pass (``np.diff(t) <= 0`` is false
    for NaN): now a DataError naming ``t`` and sample ``k``."""
    d, derivs = _motor_case()
    d["t"] = d["t"].copy()
    d["t"][k] = np.nan
    expect_data_error(d, "exact", derivs, "t", k, match="not finite")


@pytest.mark.parametrize(
    ("how", "match"), [("short", "'t' has 97"), ("2d", "1-D"), ("scalar", "1-D")]
)
def test_d4_exact_time_shape_is_a_data_error(how: str, match: str) -> None:
    """D4: ``method="exact"`` once never checked ``t`` against the signals (a numpy
    broadcast ValueError or ``len() of unsized object``): now a DataError naming ``t``."""
    d, derivs = _motor_case()
    d["t"] = {"short": d["t"][:-3], "2d": np.stack([d["t"]] * 2), "scalar": 0.0}[how]
    expect_data_error(d, "exact", derivs, "t", match=match)


def test_d5_exact_empty_is_a_data_error() -> None:
    """D5: all arrays empty with ``method="exact"`` once crashed the generated kernel
    (``range() arg 3 must not be zero``): now a DataError saying ``t`` holds no sample."""
    d = {"t": np.array([]), **{s: np.array([]) for s in SIGNALS}}
    derivs = {s: np.array([]) for s in DERIVED}
    expect_data_error(d, "exact", derivs, "t", match="no sample")


def test_d6_exact_length_blames_the_short_signal() -> None:
    """D6: ``U`` shortened by 3 was once reported against ``'i'`` (lengths compared to the
    first signal): now the message names ``U``, its length and ``t``'s, and not ``i``."""
    d, derivs = _motor_case()
    d["U"] = d["U"][:-3]
    expect_data_error(d, "exact", derivs, "U", match="'U' has 97 samples, 't' has 100")
    with pytest.raises(DataError) as info:
        run_eval(d, "exact", derivs)
    assert "'i'" not in str(info.value), str(info.value)


@pytest.mark.parametrize("method", METHODS)
def test_d7_none_signal_is_a_data_error(method: str) -> None:
    """D7: ``data["U"] = None`` once gave a bare TypeError (filter) or NaN (exact): now a
    DataError saying ``U`` is None."""
    d, derivs = _motor_case()
    d["U"] = None
    expect_data_error(d, method, derivs, "U", match="is None")
