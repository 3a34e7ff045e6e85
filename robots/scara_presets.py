"""The SCARA's two parameter sets: motor, transmission, sensors, control and task timing.

``paper`` is the paper's Table 2 as printed; ``catalog`` divides its friction and rotor
inertia by 1000 (the likely unit error) for a full-size task.  :func:`scara_preset` looks
one up by name.

Examples
--------
>>> sorted(SCARA_PRESETS), scara_preset("paper").gear
(['catalog', 'paper'], 30.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bondgraph.uncertainty import Uncertain
from robots.drilling import DrillTiming
from robots.parts import MotorParams

__all__ = ["SCARA_PRESETS", "ScaraPreset", "scara_preset"]


@dataclass(frozen=True)
class ScaraPreset:
    """Motor, transmission, sensors, arm and control of one SCARA parameter set.

    ``paper`` is Table 2 exactly as printed: Jm +-100 % (the bound equals the value, which
    allows Jm = 0; probably a typo), and fm, Jm about a thousand times too large for a motor
    of this torque constant (it turns 0.013 rad/s per volt), so that only small, slow moves
    are possible within the 24 V supply.  ``catalog`` keeps K, Ra and La and divides fm and
    Jm by 1000 (the likely unit error), with a 10 % bound on Jm.  See ``docs/scara.md``.

    Examples
    --------
    >>> p = SCARA_PRESETS["catalog"]
    >>> p.controller, p.timing.total(3), round(p.motor.speed_per_volt, 1)
    ('PIV', 12.0, 8.4)
    """

    name: str
    motor: MotorParams
    gear: float
    lead: float
    gear4: float
    supply: float
    current_bound: float
    speed_bound: float
    angle_resolution: float
    stroke_resolution: float
    controller: str
    bandwidth: float
    damping: float = 0.8
    descent: float | None = None
    timing: DrillTiming | None = None
    note: str = ""


def _presets() -> dict[str, ScaraPreset]:
    paper_motor = MotorParams(
        K=Uncertain(0.043, 0.004),
        Ra=Uncertain(8.13, 0.5),
        La=Uncertain(0.085, 0.005),
        Jm=Uncertain(0.03, 0.03),
        fm=Uncertain(0.4, 0.04),
    )
    catalog_motor = MotorParams(
        K=Uncertain(0.043, 0.004),
        Ra=Uncertain(8.13, 0.5),
        La=Uncertain(0.085, 0.005),
        Jm=Uncertain(3e-5, 3e-6),
        fm=Uncertain(4e-4, 4e-5),
    )
    return {
        "paper": ScaraPreset(
            # the quill: N = 30 and a 0.2 m lead (942 rad/m): holding it takes 0.29 A; the
            # motor's 0.013 rad/s per volt allows 0.3 mm/s, hence the 0.05 mm plunge
            name="paper",
            motor=paper_motor,
            gear=30.0,
            lead=0.2,
            gear4=30.0,
            supply=24.0,
            current_bound=0.005,
            speed_bound=0.001,
            angle_resolution=2 * math.pi / 2**20,
            stroke_resolution=1e-7,
            controller="PI",
            bandwidth=6.0,
            descent=5e-5,
            note="Table 2 as printed: joints below 0.01 rad/s, a 0.05 mm plunge",
        ),
        "catalog": ScaraPreset(
            # the quill: a 25 mm lead screw behind a 2:1 gear (503 rad/m at the motor), so
            # that the 0.19 m/s plunge needs 94 rad/s, holding 9.8 N takes 0.45 A, and the
            # plunge's friction, inertia, gravity and back-EMF stay inside 24 V (with the
            # paper's N = 30 the motor would need 2800 rad/s)
            name="catalog",
            motor=catalog_motor,
            gear=30.0,
            lead=0.025,
            gear4=2.0,
            supply=24.0,
            current_bound=0.01,
            speed_bound=0.05,
            angle_resolution=2 * math.pi / 2**18,
            stroke_resolution=1e-6,
            controller="PIV",
            bandwidth=25.0,
            # a short first transfer (5 s to 6.5 s): at 6 s joint 2 brakes hard, so that
            # current flows when the faults start (the faults need current to flow;
            # this motor's friction is small)
            timing=DrillTiming(approach=3.0, transfers=(1.5, 1.5)),
            note="fm and Jm / 1000: a full-size task, tool speeds about 0.5 m/s",
        ),
    }


#: The two parameter sets, by name.
SCARA_PRESETS: dict[str, ScaraPreset] = _presets()


def scara_preset(name: str) -> ScaraPreset:
    """The preset called ``name`` (``"paper"`` or ``"catalog"``).

    Parameters
    ----------
    name : str

    Returns
    -------
    ScaraPreset

    Raises
    ------
    ValueError
        No preset of that name (the message lists the names).

    Examples
    --------
    >>> scara_preset("paper").bandwidth
    6.0
    >>> scara_preset("lab")
    Traceback (most recent call last):
    ...
    ValueError: unknown SCARA preset 'lab': use one of catalog, paper
    """
    try:
        return SCARA_PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown SCARA preset {name!r}: use one of {', '.join(sorted(SCARA_PRESETS))}"
        ) from None
