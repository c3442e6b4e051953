"""The planner's one-line error guard (planner/ must not import ser/).

Commands print ``<command>: <file>:<line>:<col>: <what is wrong>`` on stderr and exit
EXIT_INPUT_ERROR for bad input, never a traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable

EXIT_INPUT_ERROR = 2
EXIT_INTERRUPTED = 130


def read_source(path) -> str:
    """A PDDL or plan file's text; a file that is not UTF-8 is a PDDLError naming the file,
    line and column of the first bad byte (not a UnicodeDecodeError traceback)."""
    from .pddl import PDDLError

    with open(path, "rb") as f:
        data = f.read()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise PDDLError(str(path), line, column,
                        f"not UTF-8 text (byte 0x{data[exc.start]:02x})") from None


def report(command: str, error: object) -> None:
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    print(f"{command}: {text}", file=sys.stderr, flush=True)


def guard(command: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Wrap ``main``: PDDL/plan-format/grounding errors and OSError become one line, exit 2."""
    from .ground import GroundingError
    from .pddl import PDDLError
    from .plan import PlanFormatError

    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def guarded(*args, **kwargs) -> int:
            try:
                return main(*args, **kwargs)
            except (PDDLError, PlanFormatError, GroundingError) as exc:
                report(command, exc)
                return EXIT_INPUT_ERROR
            except OSError as exc:
                name = getattr(exc, "filename", None)
                report(command, f"{name}: {exc.strerror}" if name else exc)
                return EXIT_INPUT_ERROR
            except KeyboardInterrupt:
                report(command, "interrupted")
                return EXIT_INTERRUPTED

        return guarded

    return wrap
