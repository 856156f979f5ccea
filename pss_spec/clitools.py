"""What every console script of the toolkit shares: exit codes, one-line errors, checked paths.

:func:`cli_main` wraps a ``main(argv) -> int`` so that, whatever happens inside it,

* a user mistake (:class:`UsageError`, or a :class:`~pss_spec.SpecError` that reaches it)
  ends with one line on stderr and exit :data:`EXIT_USAGE` (2);
* a closed output pipe (``pss-spec | head -1``) ends quietly with exit :data:`EXIT_PIPE`
  (141, what a process killed by SIGPIPE reports), Ctrl-C with 130;
* any other exception is an internal error: one line ``PROG: internal error: TYPE: MESSAGE
  (please report ...)`` and exit :data:`EXIT_INTERNAL` (4) — never 1 (pss-check's "property
  refuted") nor 3 (pss-check's "verdict unknown"); ``PSS_DEBUG=1`` prints the traceback too.

``SystemExit`` passes through (argparse's ``--help``, ``--version`` and its own errors).
The helpers below check numbers and output paths *before* a tool starts its work, so a bad
``--out`` is never found only after a long run. Standard library only (no numpy, no torch).
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import sys
import textwrap
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, TypeVar

from .errors import SpecError

__all__ = [
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_PIPE",
    "EXIT_USAGE",
    "ISSUE_TRACKER",
    "OneLineParser",
    "UsageError",
    "at_least",
    "check_input_file",
    "check_output_dir",
    "check_output_file",
    "cli_main",
    "debug_enabled",
    "exit_codes_epilog",
    "in_range",
    "internal_error_line",
    "output_dir_problem",
    "output_file_problem",
    "positive",
    "spec_error_line",
    "toolkit_version",
    "write_output",
]

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_INTERNAL = 4
EXIT_PIPE = 141  # 128 + SIGPIPE
EXIT_INTERRUPTED = 130  # 128 + SIGINT
ISSUE_TRACKER = "the PSS toolkit issue tracker"
DEBUG_ENV = "PSS_DEBUG"

Main = Callable[..., int]
F = TypeVar("F", bound=Main)


class UsageError(Exception):
    """A command-line value that cannot be used: printed as ``PROG: error: MESSAGE``, exit 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse, but an error is one line (``PROG: error: MESSAGE (see PROG --help)``), exit 2.

    Subparsers made with ``add_subparsers`` are of this class too.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.prog and " " not in self.prog:  # every console script; not its subcommands
            self.add_argument("--version", action="version", version=f"{self.prog} {toolkit_version()}",
                              help="print the toolkit's version and exit")

    def error(self, message: str) -> NoReturn:
        top = self.prog.split()[0] if self.prog else "error"
        print(f"{self.prog}: error: {message} (see '{top} --help')", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def toolkit_version() -> str:
    """The installed pss-toolkit version ("unknown" when run from a bare source tree)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pss-toolkit")
    except PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown"


def exit_codes_epilog(*specific: str, usage: str = "bad usage or invalid spec") -> str:
    """The ``--help`` epilog: 0, the tool's own codes (``"1 a property is refuted"``...), 2, 4."""
    codes = ["0 success", *specific, f"2 {usage} (reported before any work, no traceback)",
             f"{EXIT_INTERNAL} internal error (a bug: please report it; {DEBUG_ENV}=1 prints the traceback)"]
    return textwrap.fill("exit codes: " + "; ".join(codes) + ".", 88)


def debug_enabled() -> bool:
    """``PSS_DEBUG`` is set to something other than '' or '0'."""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _one_line(text: str, limit: int = 400) -> str:
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


def spec_error_line(exc: SpecError) -> str:
    """The first diagnostic of a SpecError as one line, plus how many more there are."""
    d = exc.first
    more = len(exc.diagnostics) - 1
    tail = f" (and {more} more; pss-spec {d.file} lists them all)" if more else ""
    return f"{d.file}:{d.line}:{d.col}: {d.severity}[{d.code}]: {_one_line(d.message)}{tail}"


def _quiet_stdout() -> None:
    """After a broken pipe: point stdout at /dev/null so the interpreter's last flush is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # not a real file (pytest's capture, closed)
        pass


def internal_error_line(prog: str, exc: BaseException) -> str:
    msg = _one_line(str(exc)) or "(no message)"
    return (f"{prog}: internal error: {type(exc).__name__}: {msg} (please report at {ISSUE_TRACKER}; "
            f"rerun with {DEBUG_ENV}=1 for the traceback)")


def cli_main(prog: str) -> Callable[[F], F]:
    """Decorate a console script's ``main(argv=None) -> int`` with the toolkit's exit codes."""

    def deco(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(*args: object, **kwargs: object) -> int:
            try:
                rc = fn(*args, **kwargs)
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
                return rc
            except SystemExit:
                raise
            except BrokenPipeError:
                _quiet_stdout()
                return EXIT_PIPE
            except KeyboardInterrupt:
                print(f"{prog}: interrupted", file=sys.stderr)
                return EXIT_INTERRUPTED
            except UsageError as exc:
                print(f"{prog}: error: {_one_line(str(exc), 1000)}", file=sys.stderr)
                return EXIT_USAGE
            except SpecError as exc:
                print(f"{prog}: error: {spec_error_line(exc)}", file=sys.stderr)
                return EXIT_USAGE
            except Exception as exc:
                if debug_enabled():
                    traceback.print_exc()
                print(internal_error_line(prog, exc), file=sys.stderr)
                return EXIT_INTERNAL

        return wrapper  # type: ignore[return-value]

    return deco


# ---- numbers -------------------------------------------------------------------------------
N = TypeVar("N", int, float)


def at_least(option: str, value: N | None, low: N, *, finite: bool = True) -> N | None:
    """``value`` when it is None or >= low (and finite), else UsageError naming the option."""
    if value is None:
        return None
    if finite and isinstance(value, float) and not math.isfinite(value):
        raise UsageError(f"{option} must be a finite number, not {value}")
    if value < low:
        raise UsageError(f"{option} must be at least {low}, not {value}")
    return value


def positive(option: str, value: float | None) -> float | None:
    """``value`` when it is None or a finite number > 0, else UsageError naming the option."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{option} must be a finite number greater than 0, not {value}")
    return value


def in_range(option: str, value: N | None, low: N, high: N) -> N | None:
    """``value`` when it is None or in [low, high], else UsageError naming the option and range."""
    if value is not None and not low <= value <= high:
        raise UsageError(f"{option} must be between {low} and {high}, not {value}")
    return value


# ---- paths ---------------------------------------------------------------------------------
def _first_existing(path: Path) -> Path:
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def output_dir_problem(path: str | os.PathLike[str], option: str = "--out") -> str | None:
    """Why ``path`` cannot be an output folder (made if missing), or None; nothing is created."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            return f"{option} {p} exists and is not a directory"
        if not os.access(p, os.W_OK | os.X_OK):
            return f"{option} {p} is not writable"
        return None
    anc = _first_existing(p)
    if not anc.is_dir():
        return f"{option} {p} cannot be created: {anc} is not a directory"
    if not os.access(anc, os.W_OK | os.X_OK):
        return f"{option} {p} cannot be created: {anc} is not writable"
    return None


def output_file_problem(path: str | os.PathLike[str], option: str = "-o") -> str | None:
    """Why ``path`` cannot be written as a file (its missing folders made), or None."""
    p = Path(path)
    if p.is_dir():
        return f"{option} {p} is a directory"
    if p.exists():
        return None if os.access(p, os.W_OK) else f"{option} {p} is not writable"
    anc = _first_existing(p)
    if not anc.is_dir():
        return f"{option} {p} cannot be created: {anc} is not a directory"
    if not os.access(anc, os.W_OK | os.X_OK):
        return f"{option} {p} cannot be created: {anc} is not writable"
    return None


def check_output_dir(path: str | os.PathLike[str], option: str = "--out") -> Path:
    why = output_dir_problem(path, option)
    if why:
        raise UsageError(why)
    return Path(path)


def check_output_file(path: str | os.PathLike[str], option: str = "-o", suffixes: Sequence[str] = ()) -> Path:
    p = Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        names = ", ".join(suffixes[:-1]) + (" or " if len(suffixes) > 1 else "") + suffixes[-1]
        raise UsageError(f"{option} {p}: the name must end in {names}")
    why = output_file_problem(p, option)
    if why:
        raise UsageError(why)
    return p


def check_input_file(path: str | os.PathLike[str], option: str) -> Path:
    """An existing regular file, else UsageError ('no such file' / 'is a directory')."""
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{option} {p} is a directory, not a file")
    if not p.is_file():
        raise UsageError(f"{option} {p}: no such file")
    return p


def write_output(path: str | os.PathLike[str], text: str, option: str = "-o") -> Path:
    """Write ``text`` to ``path``, making its missing folders; an OSError is a UsageError."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{option} {p}: cannot write: {exc.strerror or exc}") from None
    return p
