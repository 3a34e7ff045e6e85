"""Messages and hints (issue 16): the unit of a fault's magnitude, errors that name the
element or ARR at fault, numbers without numpy reprs, physical parameter intervals."""

from __future__ import annotations

import re
import warnings

import pytest
import sympy as sp

from bondgraph import GY, TF, C, I, R, Se, Uncertain, flow
from bondgraph.errors import ModelError, SimulationError
from bondgraph.faults import ActuatorFault, ParameterChange, SensorBias
from bondgraph.uncertainty import IntervalWarning

#: a law parameter's interval across 0: its sign is the law's business, not the element's
U_ACROSS = Uncertain(0.1, lower=-0.3, upper=0.5)


def flow_sign() -> sp.Expr:
    return sp.sign(flow)


# -- the unit of a fault's magnitude ------------------------------------------------------


@pytest.mark.parametrize(
    ("fault", "magnitude", "relative", "healthy", "change"),
    [
        # (healthy value -> faulty value) worked by hand
        (SensorBias("i", 0.6, at=1.0), 0.6, False, 2.0, 0.6),
        (ParameterChange("Ra", delta=2.0, at=1.0), 2.0, False, 8.0, 2.0),  # 8 -> 10 ohm
        (ParameterChange("Ra", factor=1.25, at=1.0), 0.25, True, 8.0, 2.0),  # 8 -> 10 ohm
        (ActuatorFault("U", offset=-3.0, at=1.0), -3.0, False, 24.0, -3.0),  # 24 -> 21 V
        (ActuatorFault("U", gain=0.5, at=1.0), -0.5, True, 24.0, -12.0),  # 24 -> 12 V
    ],
)
def test_a_fault_says_the_unit_of_its_magnitude(fault, magnitude, relative, healthy, change):
    assert fault.magnitude == pytest.approx(magnitude)
    assert fault.is_relative is relative
    assert fault.absolute_magnitude(healthy) == pytest.approx(change)


def test_a_fault_with_both_units_has_no_single_magnitude():
    # 8 ohm * 2 + 1 = 17 ohm: neither delta (1) nor factor - 1 (1) is the change (9 ohm)
    fault = ParameterChange("Ra", delta=1.0, factor=2.0, at=1.0)
    assert fault.absolute_magnitude(8.0) == pytest.approx(9.0)
    with pytest.raises(SimulationError, match=r"'Ra'.*no single unit"):
        _ = fault.magnitude
    with pytest.raises(SimulationError, match=r"'U'.*no single unit"):
        _ = ActuatorFault("U", offset=1.0, gain=0.5).magnitude


# -- unknown names in the signature matrix ------------------------------------------------


@pytest.fixture(scope="module")
def signature():
    from bondgraph.examples.dc_motor import dc_motor_joint

    return dc_motor_joint().arrs().signature


@pytest.mark.parametrize(
    "call",
    [
        lambda sig: sig.isolate({"ARR9": True}),
        lambda sig: sig.isolate({"ARR1": True, "ARR9": False}),
        lambda sig: sig.isolate(["ARR9"]),
        lambda sig: sig.sensitive_to("ARR9"),
    ],
)
def test_an_unknown_arr_is_named_with_the_known_ones(signature, call):
    from bondgraph.errors import BondGraphError, UnknownNameError

    with pytest.raises(UnknownNameError) as info:
        call(signature)
    assert isinstance(info.value, BondGraphError) and isinstance(info.value, KeyError)
    # the dc motor joint has two ARRs (its two junctions' redundancy), ARR1 and ARR2
    assert str(info.value) == "unknown ARR 'ARR9' (have ARR1, ARR2)"


def test_an_unknown_fault_candidate_is_named(signature):
    from bondgraph.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match=r"^no fault candidate 'Rx' \(have .*\bRa\b"):
        signature.column("Rx")


# -- causality: one source over-determines --------------------------------------------------


def test_one_conflicting_source_over_determines():
    from bondgraph import BondGraph, CausalityError, Zero

    bg = BondGraph("bad")  # two effort sources on one 0-junction
    for el in (Se("E1", 1.0), Se("E2", 2.0), Zero("n"), R("R1", 1.0)):
        bg.add(el)
    for source in ("E1", "E2"):
        bg.connect(source, "n")
    bg.connect("n", "R1")
    with pytest.raises(CausalityError) as info:
        bg.state_equations()
    # one source named: the verb agrees with it ("'E1' over-determine" before)
    assert re.search(r": 'E[12]' over-determines its \w+ equation$", str(info.value))


# -- a law with a symbol it does not declare ----------------------------------------------


def test_an_undeclared_symbol_names_the_element_and_the_unused_parameter():
    k = sp.Symbol("k")
    with pytest.raises(ModelError) as info:
        R("Rm", effort_law=k * flow, params={"kk": 1.0})
    msg = str(info.value)
    assert msg.startswith("effort_law of R 'Rm' uses k: declare them in params=")
    assert "declared in params= but unused in this law: kk" in msg


def test_a_lookalike_time_symbol_is_pointed_out():
    from bondgraph import MSe

    k, t_plain = sp.Symbol("k"), sp.Symbol("t")  # bondgraph's t is real
    with pytest.raises(ModelError, match=r"^law of MSe 'U' uses t:.*t is not bondgraph's own"):
        MSe("U", law=k * t_plain, params={"k": 2.0})


def test_the_modulus_and_the_mass_matrix_name_their_element():
    from bondgraph import MGY
    from bondgraph.elements import IField

    with pytest.raises(ModelError, match=r"^modulus of MGY 'g' uses k:.*unused in this law: kk"):
        MGY("g", sp.Symbol("k"), params={"kk": 1.0})
    with pytest.raises(ModelError, match=r"^IField 'x': mass_matrix uses m:.*coordinates.*: mp$"):
        IField("x", ("q1",), sp.Matrix([[sp.Symbol("m")]]), params={"mp": 1.0})


# -- uncertain values that leave the physical range -----------------------------------------


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: R("Ra", Uncertain(1.0, 2.0)), r"^R 'Ra': .*\[-1, 3\].*negative values"),
        (lambda: C("Cs", Uncertain(1e-3, lower=-1e-4, upper=2e-3)), r"^C 'Cs': .*compliance"),
        (lambda: I("Jm", Uncertain(0.03, 0.04)), r"^I 'Jm': .*inertia interval \[-0.01, 0.07\]"),
        (lambda: TF("N", Uncertain(30.0, 40.0)), r"^TF 'N': .*\[-10, 70\].*includes 0"),
        (lambda: GY("K", Uncertain(0.043, lower=-0.01, upper=0.05)), r"^GY 'K': .*includes 0"),
    ],
)
def test_an_interval_beyond_the_physical_range_warns_naming_the_element(make, match):
    with pytest.warns(IntervalWarning, match=match) as record:
        make()
    assert record[0].filename == __file__  # pointing at the line that built the element


@pytest.mark.parametrize(
    "make",
    [
        lambda: I("Jm", Uncertain(0.03, 0.03)),  # reaches 0: a BG-LFT bound may
        lambda: TF("N", Uncertain(-30.0, 1.0)),  # a reversing gear keeps its sign
        lambda: Se("U", Uncertain(1.0, 2.0)),  # a source's effort is signed
        lambda: R("fc", effort_law=sp.Symbol("Fc") * flow_sign(), params={"Fc": U_ACROSS}),
    ],
)
def test_physical_or_signed_intervals_do_not_warn(make):
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntervalWarning)
        make()


# -- numbers in messages without numpy's repr -----------------------------------------------


def test_a_time_stamp_is_shown_as_a_number():
    import numpy as np

    from bondgraph.errors import DataError
    from bondgraph.examples.dc_motor import dc_motor_joint

    arrs = dc_motor_joint().arrs()
    t = np.array([0.0, 0.1, 0.099, 0.2])
    data = {"t": t, **{s: np.zeros(4) for s in ("i", "omega", "U")}}
    with pytest.raises(DataError) as info:
        arrs.evaluate(data)
    assert "np." not in str(info.value)
    assert str(info.value).endswith("at sample 2 (t = 0.099 after 0.1)")


@pytest.mark.parametrize(
    ("params", "shown"),
    [
        ({"Ra": -1.0}, "params={'Ra': -1.0} makes R 'Ra' non-physical"),
        ({"Jm": 0.0}, "params= sets Jm = 0.0 (the inertia of I 'Jm')"),
    ],
)
def test_a_numpy_parameter_override_is_shown_as_a_number(params, shown):
    import numpy as np

    from bondgraph import Simulator
    from bondgraph.examples.dc_motor import dc_motor_joint

    numpy_params = {k: np.float64(v) for k, v in params.items()}
    with pytest.raises(SimulationError) as info:
        Simulator(dc_motor_joint()).run(1.0, inputs={"U": 24.0}, params=numpy_params)
    assert shown in str(info.value) and "np.float64" not in str(info.value)
