"""Temporal plans and the IPC text format: ``12.005: (move kenny toy1_wp box1_wp) [10.000]``."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

_LINE = re.compile(r"^\s*([0-9.eE+-]+)\s*:\s*\(([^()]*)\)\s*(?:\[\s*([0-9.eE+-]+)\s*\])?\s*$")


def fmt(x: float) -> str:
    """Three decimals when that is exact (to 1e-9), else enough digits to be faithful."""
    if abs(x - round(x, 3)) < 1e-9:
        return f"{round(x, 3):.3f}"
    return f"{x:.6f}"


@dataclass(frozen=True)
class Step:
    time: float
    name: str
    args: tuple[str, ...]
    duration: float | None = None  # None: an instantaneous action

    def to_ipc(self) -> str:
        label = "(" + " ".join((self.name, *self.args)) + ")"
        dur = "" if self.duration is None else f" [{fmt(self.duration)}]"
        return f"{fmt(self.time)}: {label}{dur}"


@dataclass
class Plan:
    steps: list[Step] = field(default_factory=list)
    stats: dict = field(default_factory=dict)  # search statistics (not part of the plan)

    @property
    def makespan(self) -> float:
        return max((s.time + (s.duration or 0.0) for s in self.steps), default=0.0)

    def to_ipc(self) -> str:
        return "".join(s.to_ipc() + "\n" for s in sorted(self.steps, key=lambda s: (s.time, s.name, s.args)))

    def __len__(self) -> int:
        return len(self.steps)


class PlanFormatError(ValueError):
    """A plan file line that is not ``TIME: (ACTION ARGS) [DURATION]``; says which line."""

    def __init__(self, source: str, line: int, message: str):
        super().__init__(f"{source}:{line}: {message}")
        self.source, self.line = source, line


def parse_ipc(text: str, source: str = "<plan>") -> Plan:
    """Read an IPC plan; blank lines and ``;`` comments are skipped, names lower-cased."""
    steps = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        m = _LINE.match(line)
        if not m:
            raise PlanFormatError(source, n, f"expected 'TIME: (ACTION ARGS) [DURATION]', found '{line}'")
        words = m.group(2).lower().split()
        if not words:
            raise PlanFormatError(source, n, "empty action '()'")
        try:
            time = float(m.group(1))
            duration = float(m.group(3)) if m.group(3) is not None else None
        except ValueError:
            raise PlanFormatError(source, n, f"bad number in '{line}'") from None
        steps.append(Step(time, words[0], tuple(words[1:]), duration))
    return Plan(steps)
