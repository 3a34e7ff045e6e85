"""Shared fixtures: the example models are importable from ``examples/``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))


@pytest.fixture
def dc_motor():
    from dc_motor import dc_motor_joint

    return dc_motor_joint()


# Table 2 of the paper, nominal values: used by hand derivations in the tests.
PAPER = dict(Ra=8.13, La=0.085, K=0.043, Jm=0.03, fm=0.4, N=30.0, Jz=1.0)
