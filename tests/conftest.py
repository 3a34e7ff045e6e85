"""Shared fixtures and markers (the example models are :mod:`bondgraph.examples`)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def requires_tool(name: str) -> pytest.MarkDecorator:
    """Skip when the external tool ``name`` is missing, except in CI (``CI=true``), where
    it is required: there the test runs and fails if the tool is absent."""
    missing = shutil.which(name) is None and os.environ.get("CI") != "true"
    return pytest.mark.skipif(missing, reason=f"{name} is not installed (CI installs it)")


requires_octave = requires_tool("octave")


@pytest.fixture
def dc_motor():
    from bondgraph.examples.dc_motor import dc_motor_joint

    return dc_motor_joint()


# Table 2 of the paper, nominal values: used by hand derivations in the tests.
PAPER = dict(Ra=8.13, La=0.085, K=0.043, Jm=0.03, fm=0.4, N=30.0, Jz=1.0)
