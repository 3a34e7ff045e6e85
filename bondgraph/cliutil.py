"""One error convention for the project's command lines (``bondgraph`` and ``scara-fdi``).

Every error, a bad command line or a library error, prints one line
``PROG: error: MESSAGE`` on stderr and gives the exit status :data:`EXIT_ERROR` (2); a bad
command line adds ``(see PROG [COMMAND] --help)``.  Nothing else is printed: no usage
block, no traceback.  A command line uses :class:`ArgumentParser` (argparse whose errors
raise :class:`UsageError` instead of exiting) and :func:`run_command`, which parses, runs
and turns the errors into that line.

Examples
--------
>>> import io
>>> parser = ArgumentParser(prog="demo")
>>> _ = parser.add_argument("--n", type=int, required=True)
>>> err = io.StringIO()
>>> run_command("demo", lambda: parser.parse_args(["--n", "x"]), lambda a: 0, stream=err)
2
>>> print(err.getvalue(), end="")
demo: error: argument --n: invalid int value: 'x' (see demo --help)
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import NoReturn, TextIO

from bondgraph.errors import BondGraphError

__all__ = [
    "EXIT_ERROR",
    "ArgumentParser",
    "CLIError",
    "UsageError",
    "error_line",
    "report_error",
    "run_command",
]

#: The exit status of every error of every command line of the project.
EXIT_ERROR = 2


class CLIError(BondGraphError):
    """A command-line problem, reported as ``PROG: error: MESSAGE`` with status 2.

    Examples
    --------
    >>> error_line("bondgraph", CLIError("--tau must be positive, got 0.0"))
    'bondgraph: error: --tau must be positive, got 0.0'
    """


class UsageError(CLIError):
    """A bad command line; ``command`` is the (sub)command whose ``--help`` explains it.

    Parameters
    ----------
    message : str
        What is wrong.
    command : str, optional
        E.g. ``"scara-fdi campaign"``; the report then ends ``(see COMMAND --help)``.

    Examples
    --------
    >>> str(UsageError("--json needs --scenario", "scara-fdi"))
    '--json needs --scenario (see scara-fdi --help)'
    """

    def __init__(self, message: str, command: str | None = None) -> None:
        self.message = message
        self.command = command
        hint = f" (see {command} --help)" if command else ""
        super().__init__(f"{message}{hint}")


class ArgumentParser(argparse.ArgumentParser):
    """:class:`argparse.ArgumentParser` whose errors raise :class:`UsageError`.

    argparse would print its usage block and exit; the error then names this parser's
    ``prog`` (for a subcommand, ``"PROG COMMAND"``) as the place to read ``--help``.
    Subparsers made with ``add_subparsers`` are of this class too.

    Examples
    --------
    >>> p = ArgumentParser(prog="demo")
    >>> p.parse_args(["--bogus"])
    Traceback (most recent call last):
    ...
    bondgraph.cliutil.UsageError: unrecognized arguments: --bogus (see demo --help)
    """

    def error(self, message: str) -> NoReturn:
        raise UsageError(message, self.prog)

    def add_subparsers(self, **kwargs):  # type: ignore[no-untyped-def]
        kwargs.setdefault("parser_class", type(self))
        return super().add_subparsers(**kwargs)


def error_line(prog: str, error: BaseException | str) -> str:
    """The one line that reports ``error``: ``PROG: error: MESSAGE``, whitespace collapsed.

    Parameters
    ----------
    prog : str
        The program's name.
    error : exception or str
        An exception with an empty message is reported by its class name.

    Returns
    -------
    str

    Examples
    --------
    >>> error_line("scara-fdi", ValueError("bad\\n  value"))
    'scara-fdi: error: bad value'
    >>> error_line("scara-fdi", KeyError())
    'scara-fdi: error: KeyError'
    """
    text = " ".join(str(error).split())
    if not text and isinstance(error, BaseException):
        text = type(error).__name__
    return f"{prog}: error: {text}"


def report_error(prog: str, error: BaseException | str, stream: TextIO | None = None) -> int:
    """Write :func:`error_line` to ``stream`` (stderr by default); return :data:`EXIT_ERROR`.

    Parameters
    ----------
    prog : str
    error : exception or str
    stream : file, optional

    Returns
    -------
    int
        2.

    Examples
    --------
    >>> import io
    >>> err = io.StringIO()
    >>> report_error("bondgraph", "no such file 'x.py'", err), err.getvalue()
    (2, "bondgraph: error: no such file 'x.py'\\n")
    """
    stream = sys.stderr if stream is None else stream
    stream.write(error_line(prog, error) + "\n")
    stream.flush()
    return EXIT_ERROR


def run_command(
    prog: str,
    parse: Callable[[], argparse.Namespace],
    run: Callable[[argparse.Namespace], int],
    *,
    errors: tuple[type[BaseException], ...] = (BondGraphError,),
    stream: TextIO | None = None,
) -> int:
    """Parse, run, and report any error of a command line in the one convention.

    Parameters
    ----------
    prog : str
        The program's name, the prefix of the error line.
    parse : callable
        Returns the parsed arguments (``--help`` exits through it with status 0).
    run : callable
        Runs the job on them and returns the exit status.
    errors : tuple of exception classes
        What ``run`` may raise that is reported as one line (besides :class:`CLIError`);
        anything else is a bug and propagates with its traceback.
    stream : file, optional
        Where errors go (stderr by default).

    Returns
    -------
    int
        ``run``'s status, 0 after ``--help``, 2 after an error or an interrupt.

    Examples
    --------
    >>> def job(args):
    ...     raise ValueError("t_end must be positive")
    >>> import io
    >>> err = io.StringIO()
    >>> run_command("demo", argparse.Namespace, job, errors=(ValueError,), stream=err)
    2
    >>> err.getvalue()
    'demo: error: t_end must be positive\\n'
    """
    try:
        args = parse()
    except SystemExit as exc:  # --help or --version: argparse has printed it
        return int(exc.code or 0)
    except CLIError as exc:
        return report_error(prog, exc, stream)
    reported: tuple[type[BaseException], ...] = (CLIError, *errors)
    try:
        return run(args)
    except reported as exc:
        return report_error(prog, exc, stream)
    except KeyboardInterrupt:
        return report_error(prog, "interrupted", stream)
