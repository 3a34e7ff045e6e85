"""The DC-motor joint: one SCARA joint of the paper (motor, gear N = 30, rigid load).

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> dc_motor_joint().arrs().names
('ARR1', 'ARR2')
"""

from bondgraph import GY, TF, BondGraph, Df, I, MSe, One, R, Uncertain

__all__ = ["dc_motor_joint"]


def dc_motor_joint(
    current_bound: float | None = None, speed_bound: float | None = None
) -> BondGraph:
    """One SCARA joint of the paper: motor, gear N = 30, rigid load Jz.

    The sensors are exact unless error bounds are given (A for the current, rad/s for the
    speed).
    """
    bg = BondGraph("dc_motor_joint")
    U = bg.add(MSe("U"))  # controller voltage, a known input
    je = bg.add(One("je"))  # electrical mesh: one current
    Ra = bg.add(R("Ra", Uncertain(8.13, 0.5)))
    La = bg.add(I("La", Uncertain(0.085, 0.005)))
    K = bg.add(GY("K", Uncertain(0.043, 0.004)))
    jm = bg.add(One("jm"))  # motor shaft: one speed
    Jm = bg.add(I("Jm", Uncertain(0.03, 0.03)))
    fm = bg.add(R("fm", Uncertain(0.4, 0.04)))
    N = bg.add(TF("N", 30))  # gear: motor speed = N x load speed
    jl = bg.add(One("jl"))  # load shaft
    Jz = bg.add(I("Jz", 1.0))
    i = bg.add(Df("i", current_bound))  # current sensor
    w = bg.add(Df("omega", speed_bound))  # motor speed sensor
    for a, b in [
        (U, je),
        (je, Ra),
        (je, La),
        (je, K),
        (K, jm),
        (jm, Jm),
        (jm, fm),
        (jm, N),
        (N, jl),
        (jl, Jz),
        (je, i),
        (jm, w),
    ]:
        bg.connect(a, b)  # power flows from a to b
    return bg
