"""Robots built from the reusable parts: the SCARA, and any serial arm from a DH table or URDF.

``robots.from_dh`` and ``robots.from_urdf`` (:mod:`robots.describe`) build a robot's bond
graph from its description and a drive table; they are imported on first use.

Examples
--------
>>> import robots
>>> robots.from_dh.__module__
'robots.describe'
"""

from __future__ import annotations

__all__ = ["from_dh", "from_urdf"]


def __getattr__(name: str):
    if name in __all__:
        from robots import describe

        return getattr(describe, name)
    raise AttributeError(f"module 'robots' has no attribute {name!r}")
