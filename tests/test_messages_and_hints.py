"""Messages and hints (issue 16): the unit of a fault's magnitude, errors that name the
element or ARR at fault, numbers without numpy reprs, physical parameter intervals."""

from __future__ import annotations

import pytest

from bondgraph.errors import SimulationError
from bondgraph.faults import ActuatorFault, ParameterChange, SensorBias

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
