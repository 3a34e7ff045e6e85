"""Models for the diagnosis tests: a DC motor with 5 % bounds, a DC motor with a flexible
shaft and three sensors, and the excitation they run under."""

from __future__ import annotations

import numpy as np

from bondgraph import GY, TF, BondGraph, C, Df, I, MSe, One, R, Uncertain, Zero


def tight_motor(load_torque: bool = False) -> BondGraph:
    """The README's DC-motor joint with every uncertain parameter known to 5 %.

    ``load_torque``: the plant has an extra torque source ``Tl`` on the load shaft, an
    effect the diagnosis model does not hold.
    """
    bg = BondGraph("tight_motor" + ("_loaded" if load_torque else ""))
    for el in (
        MSe("U"), One("je"), R("Ra", Uncertain(8.13, rel=0.05)),
        I("La", Uncertain(0.085, rel=0.05)), GY("K", Uncertain(0.043, rel=0.05)),
        One("jm"), I("Jm", Uncertain(0.03, rel=0.05)), R("fm", Uncertain(0.4, rel=0.05)),
        TF("N", 30), One("jl"), I("Jz", 1.0), Df("i"), Df("omega"),
    ):
        bg.add(el)
    bonds = [("U", "je"), ("je", "Ra"), ("je", "La"), ("je", "K"), ("K", "jm"), ("jm", "Jm"),
             ("jm", "fm"), ("jm", "N"), ("N", "jl"), ("jl", "Jz"), ("je", "i"), ("jm", "omega")]
    if load_torque:
        bg.add(MSe("Tl"))
        bonds.append(("Tl", "jl"))
    for a, b in bonds:
        bg.connect(a, b)
    return bg


def flexible_shaft() -> BondGraph:
    """A DC motor driving a load through a compliant shaft; current, motor-speed and
    load-speed sensors (each bounded by 1e-3)."""
    bg = BondGraph("flexible_shaft")
    for el in (
        MSe("U"), One("je"), R("Ra", Uncertain(1.0, 0.05)), I("La", Uncertain(0.01, 0.0005)),
        GY("K", Uncertain(0.05, 0.002)), One("jm"), I("Jm", Uncertain(1e-3, 5e-5)),
        R("fm", Uncertain(1e-3, 1e-4)), Zero("shaft"), C("Cs", Uncertain(0.01, 0.0005)),
        One("jl"), I("Jl", Uncertain(2e-3, 1e-4)), R("fl", Uncertain(2e-3, 2e-4)),
        Df("i", bound=1e-3), Df("wm", bound=1e-3), Df("wl", bound=1e-3),
    ):
        bg.add(el)
    for a, b in [("U", "je"), ("je", "Ra"), ("je", "La"), ("je", "K"), ("K", "jm"),
                 ("jm", "Jm"), ("jm", "fm"), ("jm", "shaft"), ("shaft", "Cs"), ("shaft", "jl"),
                 ("jl", "Jl"), ("jl", "fl"), ("je", "i"), ("jm", "wm"), ("jl", "wl")]:
        bg.connect(a, b)
    return bg


def sine_command(mean: float, amplitude: float, hz: float):
    """``mean + amplitude sin(2 pi hz t)``: a command that excites every term."""
    return lambda t: mean + amplitude * np.sin(2 * np.pi * hz * np.asarray(t))
