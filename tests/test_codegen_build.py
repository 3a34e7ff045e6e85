"""The C backend's build cache: its key follows the CPU that -march=native compiles for."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
import sympy as sp
from conftest import requires_tool

from codegen import cbuild, compile_expressions

SOURCE = "int f(void) { return 0; }\n"


@pytest.fixture
def cpu(monkeypatch):
    """Set the CPU identity the probe reports (the probe itself is not run)."""

    def set_identity(identity: str) -> None:
        monkeypatch.setattr(cbuild, "cpu_identity", lambda gcc: identity)

    return set_identity


def test_the_key_follows_the_cpu_identity(cpu):
    cpu("gcc 12.2.0\n-march= rocketlake\n-mavx512f [enabled]")
    a = cbuild.cache_key(SOURCE, "gcc")
    assert cbuild.cache_key(SOURCE, "gcc") == a  # the same CPU: the same key
    cpu("gcc 12.2.0\n-march= znver3\n-mavx512f [disabled]")
    b = cbuild.cache_key(SOURCE, "gcc")
    assert b != a
    cpu("gcc 12.2.0\n-march= rocketlake\n-mavx512f [enabled]")
    assert cbuild.cache_key(SOURCE, "gcc") == a
    # ... and still the source: another kernel on the same CPU is another library
    assert cbuild.cache_key(SOURCE + "\n", "gcc") != a


def test_the_key_follows_the_compiler_version(cpu):
    cpu("gcc 12.2.0\n-march= rocketlake")
    a = cbuild.cache_key(SOURCE, "gcc")
    cpu("gcc 13.1.0\n-march= rocketlake")
    assert cbuild.cache_key(SOURCE, "gcc") != a


@requires_tool("gcc")
def test_the_probe_reads_what_gcc_resolves_native_to():
    gcc = cbuild.gcc_path()
    identity = cbuild.cpu_identity(gcc)
    # asked of gcc here by other means than the probe's
    version = subprocess.run([gcc, "-dumpfullversion"], capture_output=True, text=True).stdout
    assert version.strip() in identity
    native = subprocess.run(
        [gcc, "-march=native", "-Q", "--help=target"], capture_output=True, text=True
    ).stdout
    march = next(line.split()[1] for line in native.splitlines() if line.split()[:1] == ["-march="])
    assert f"-march= {march}" in identity.splitlines()


@requires_tool("gcc")
def test_another_cpu_builds_its_own_library(cpu, monkeypatch, tmp_path):
    monkeypatch.setenv(cbuild.CACHE_ENV, str(tmp_path))
    x = sp.Symbol("x")
    expected = np.array([1.0, 3.0, 5.0])  # 2 x + 1 by hand

    def evaluate() -> np.ndarray:
        ev = compile_expressions({"y": 2 * x + 1}, [x], backend="c", threads=1)
        return ev({"x": np.arange(3.0)})["y"]

    cpu("cpu A")
    np.testing.assert_array_equal(evaluate(), expected)
    assert len(list(tmp_path.glob("k_*.so"))) == 1
    np.testing.assert_array_equal(evaluate(), expected)  # the same CPU: from the cache
    assert len(list(tmp_path.glob("k_*.so"))) == 1
    cpu("cpu B")
    np.testing.assert_array_equal(evaluate(), expected)
    assert len(list(tmp_path.glob("k_*.so"))) == 2
