"""One error type for bad user input, and a guard that turns it into one line.

Commands never show a traceback for bad input: they print
``<command>: <file>: <what is wrong>`` on stderr and exit non-zero, after
everything already computed has been written.
"""

from __future__ import annotations

import functools
import importlib
import sys
import warnings
from collections.abc import Callable


class InputError(Exception):
    """A file or argument the user gave is unusable; the message names it."""

    def __init__(self, source: object, problem: str):
        self.source = str(source)
        self.problem = problem
        super().__init__(f"{self.source}: {problem}")


EXIT_INPUT_ERROR = 2
EXIT_INTERRUPTED = 130


def need_extra(module: str, extra: str, what: str):
    """``module`` imported, or an InputError saying in one line which extra installs it
    (the base install is the runtime; training, export and the baselines are extras)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(module, f"not installed; {what} needs the [{extra}] extra: "
                                 f"pip install 'squirrel-ser[{extra}]'") from None


def npz_problem(exc: Exception) -> str:
    """What is wrong with a file ``np.load(..., allow_pickle=False)`` refused, in the
    user's terms (numpy's own text suggests allow_pickle, which a model never needs)."""
    if isinstance(exc, ValueError) and "pickle" in str(exc):
        return "not a .npz archive"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc).split(":")[-1].strip() or type(exc).__name__
    return f"a damaged .npz archive ({text})"


def report(command: str, error: BaseException) -> None:
    """Print one line for ``error`` on stderr, prefixed by the command name."""
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    print(f"{command}: {text}", file=sys.stderr, flush=True)


def one_line_warnings(command: str) -> Callable[..., None]:
    """A ``warnings.showwarning`` that prints ``<command>: warning: <message>``, one line."""

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        report(command, f"warning: {message}")

    return show


def cli_guard(command: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Wrap a ``main`` so InputError, OSError and Ctrl-C end in one line, not a traceback,
    and warnings (ClippingWarning) are one line too, without the source line under them."""

    one_line = one_line_warnings(command)

    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def guarded(*args, **kwargs) -> int:
            try:
                with warnings.catch_warnings():
                    warnings.showwarning = one_line
                    return main(*args, **kwargs)
            except InputError as exc:
                report(command, exc)
                return EXIT_INPUT_ERROR
            except OSError as exc:
                name = getattr(exc, "filename", None)
                report(command, f"{name}: {exc.strerror}" if name else exc)
                return EXIT_INPUT_ERROR
            except KeyboardInterrupt:
                report(command, "interrupted")
                return EXIT_INTERRUPTED
            except BrokenPipeError:
                return 0

        return guarded

    return wrap
