"""The ``"c"`` backend's build: ``gcc`` on the generated kernel, an on-disk cache, ctypes.

:func:`build_c` compiles C99 source (:func:`codegen.ckernel.c_kernel_source` writes it)
into a shared library with ``gcc -O3 -march=native``, keeps the library in
:func:`cache_dir` under :func:`cache_key`, and loads the kernel through :mod:`ctypes`;
:func:`c_runner` calls it on blocks of samples over the threads of :mod:`codegen.threads`.

The key hashes the source, the flags, the compiler's version and the CPU that
``-march=native`` resolves to (:func:`cpu_identity`): a cache directory shared between
machines (a network home, a container image) never hands a library built for one CPU to
another, which could die there on an illegal instruction.

Examples
--------
>>> len(cache_key("int f(void) { return 0; }", "gcc"))
20
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from codegen.errors import CodegenError
from codegen.threads import Run, spread

__all__ = [
    "CACHE_ENV",
    "C_FLAGS",
    "build_c",
    "c_runner",
    "cache_dir",
    "cache_key",
    "cpu_identity",
    "gcc_path",
]

#: The flags every kernel is compiled with (``-march=native`` is dropped where gcc refuses it).
C_FLAGS = ("-std=c99", "-O3", "-march=native", "-fno-math-errno", "-fPIC", "-shared")

#: Environment variable naming the cache directory of built kernels.
CACHE_ENV = "CODEGEN_CACHE_DIR"

# Samples per ctypes call: blocks of 64k keep the call overhead (a few microseconds)
# negligible.
_C_BLOCK = 1 << 16


def gcc_path() -> str | None:
    """The ``gcc`` on the PATH, or None.

    Examples
    --------
    >>> gcc_path() is None or gcc_path().endswith("gcc")
    True
    """
    return shutil.which("gcc")


def cache_dir() -> Path:
    """The directory of built kernels (created if absent).

    ``$CODEGEN_CACHE_DIR`` if set, else ``codegen-cache-<uid>`` in the temporary directory.

    Returns
    -------
    Path

    Examples
    --------
    >>> cache_dir().is_dir()
    True
    """
    base = os.environ.get(CACHE_ENV) or os.path.join(
        tempfile.gettempdir(), f"codegen-cache-{os.getuid() if hasattr(os, 'getuid') else 0}"
    )
    path = Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path


@functools.cache
def cpu_identity(gcc: str) -> str:
    """What the code *gcc* builds depends on besides the source: compiler and CPU.

    The first line of ``gcc --version`` and the target options ``-march=native`` resolves
    to (``gcc -march=native -Q --help=target``: the architecture, the tuning and every
    instruction-set flag).  Where gcc cannot run or refuses ``-march=native``, the model
    name and flags of ``/proc/cpuinfo`` stand for the CPU.  Probed once per process.

    Parameters
    ----------
    gcc : str
        The compiler's path.

    Returns
    -------
    str

    Examples
    --------
    >>> platform.machine() in cpu_identity("gcc")
    True
    """
    parts = [platform.machine()]
    version = _run([gcc, "--version"])
    parts.append(version.splitlines()[0] if version else "no compiler version")
    target = _run([gcc, "-march=native", "-Q", "--help=target"])
    # The option lines; the lists of valid arguments that follow are the same on any CPU.
    options = target.split("Known valid arguments")[0]
    resolved = [" ".join(line.split()) for line in options.splitlines() if "-m" in line]
    parts += resolved or _cpuinfo()
    return "\n".join(parts)


def _run(cmd: list[str]) -> str:
    """The standard output of *cmd*, or "" where it cannot run or fails."""
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return ""
    return res.stdout if res.returncode == 0 else ""


def _cpuinfo() -> list[str]:
    """The model name and flags of the first CPU in ``/proc/cpuinfo`` (Linux), or []."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return [platform.processor()]
    first = text.split("\n\n")[0].splitlines()
    return [line for line in first if line.split(":")[0].strip() in ("model name", "flags")]


def cache_key(source: str, gcc: str, flags: tuple[str, ...] = ()) -> str:
    """The name a kernel's library is cached under: 20 hex digits of a SHA-256.

    The hash covers *source*, :data:`C_FLAGS` and the extra *flags*, and
    :func:`cpu_identity` of *gcc*.

    Parameters
    ----------
    source : str
        The C source.
    gcc : str
        The compiler that builds it; its version and the CPU it targets enter the key.
    flags : tuple of str
        Flags added to :data:`C_FLAGS` for this kernel.

    Returns
    -------
    str
        The library is ``k_<key>.so`` in :func:`cache_dir`.

    Examples
    --------
    >>> cache_key("int f(void);", "gcc") == cache_key("int f(void);", "gcc")
    True
    """
    text = "\n".join([source, " ".join(C_FLAGS + tuple(flags)), cpu_identity(gcc)])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def build_c(
    source: str, func: str, nin: int, npar: int, nout: int, flags: tuple[str, ...] = ()
) -> Callable[..., int]:
    """The kernel *func* of *source*, compiled (or taken from the cache) and loaded.

    Parameters
    ----------
    source : str
        C99 source defining ``int func(size_t n, const double *x0, ..., double p0, ...,
        double *o0, ...)``.
    func : str
        The kernel's name.
    nin, npar, nout : int
        Its numbers of input arrays, scalar parameters and output arrays.
    flags : tuple of str
        Flags added to :data:`C_FLAGS` (``-ffp-contract=fast`` for the raw path's
        recursion, whose multiply-adds then fuse).

    Returns
    -------
    ctypes function
        ``func(n, *input pointers, *parameters, *output pointers) -> int``.

    Raises
    ------
    CodegenError
        No gcc on the PATH, or gcc fails on the source.

    Examples
    --------
    >>> import numpy as np
    >>> src = "#include <stddef.h>\\nint twice(size_t n, const double *x, double *y)"
    >>> src += "{ for (size_t k = 0; k < n; ++k) y[k] = 2 * x[k]; return 0; }\\n"
    >>> x, y = np.arange(3.0), np.empty(3)
    >>> if gcc_path():  # without gcc there is nothing to build
    ...     _ = build_c(src, "twice", 1, 0, 1)(3, x.ctypes.data, y.ctypes.data)
    ... else:
    ...     y = 2 * x
    >>> y
    array([0., 2., 4.])
    """
    gcc = gcc_path()
    if gcc is None:
        raise CodegenError("backend 'c' needs gcc on the PATH")
    lib = cache_dir() / f"k_{cache_key(source, gcc, flags)}.so"
    if not lib.exists():
        src = lib.with_suffix(".c")
        src.write_text(source)
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        cmd = [gcc, *C_FLAGS, *flags, "-o", str(tmp), str(src), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0 and "-march=native" in res.stderr:
            cmd.remove("-march=native")
            res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode != 0:
            raise CodegenError(f"gcc failed on the generated kernel {func!r}:\n{res.stderr}")
        os.replace(tmp, lib)  # atomic: concurrent builders never see a partial library
    cfunc = getattr(ctypes.CDLL(str(lib)), func)
    cfunc.restype = ctypes.c_int
    cfunc.argtypes = (
        [ctypes.c_size_t]
        + [ctypes.c_void_p] * nin
        + [ctypes.c_double] * npar
        + [ctypes.c_void_p] * nout
    )
    return cfunc


def c_runner(cfunc: Callable[..., int], threads: int, chunk_size: int | None = None) -> Run:
    """``run(ins, ps, outs, blocks, n, check)`` calling a built kernel over threads.

    The kernel flags non-finite inputs itself (its return value); each call covers a
    block of at least 65536 samples (more if *chunk_size* says so), and ctypes releases
    the GIL.  *blocks* is ignored (the C kernel writes the outputs directly).

    Parameters
    ----------
    cfunc : ctypes function
        As :func:`build_c` returns it.
    threads : int
        Threads long inputs are split over.
    chunk_size : int, optional
        Samples per call, at least 65536.

    Returns
    -------
    callable
        As :func:`codegen.threads.spread`.

    Examples
    --------
    >>> import numpy as np
    >>> def twice(n, x, y):  # a stand-in for a built kernel: no NaN, nothing flagged
    ...     return 0
    >>> c_runner(twice, 1)([np.ones(3)], [], [np.empty(3)], None, 3, True)
    []
    """
    step = max(chunk_size or 0, _C_BLOCK)

    def span(ins, ps, outs, blocks, lo, hi, chunk, check):
        iptr = [a.ctypes.data for a in ins]
        optr = [o.ctypes.data for o in outs]
        flagged = []
        for b in range(lo, hi, step):
            m = min(step, hi - b)
            off = 8 * b
            if cfunc(m, *[p + off for p in iptr], *ps, *[p + off for p in optr]) and check:
                flagged.append((b, b + m))
        return flagged

    return spread(span, threads, step, step)
