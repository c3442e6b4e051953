"""A shorter constructive plan than the witness: children hand toys over, the robot tours.

The witness (``generate.witness_plan``) fetches every toy itself: two moves and a
pickup per toy, and every 60 s pickup lowers every child's pleasure. ``kid_give``
is a pickup that does not: a child brings the toy (its pleasure, arousal and
dominance rise by 0.3, so it may help while all three are at most 0.7), and the
robot need not stand at the toy. So here:

- toys go box by box; the robot visits each toy once to classify it; a toy some
  child can still bring is left there ("pending"), the others are picked up and
  carried to their box as in the witness; helps early in the plan save more
  repairs than late ones, so variants hand some toys over where they stand
  (``handover_plan`` says which) and the shortest is kept;
- at its box the robot has each pending toy handed over by the eligible child
  that needs pleasure most (a child of low dominance first: the help lifts it out
  of boredom, whose repair is half as fast), then tidies it; a toy no child can
  bring after all is fetched;
- before each task action every child with negative pleasure is lifted just above
  0 by the fastest strategy its emotion allows, at most 30 s an action
  (improve-boredom stops where dominance reaches 0.5: sadness and distress are
  repaired twice as fast).

The plan is simulated exactly as the domain states it; the post-optimiser
(``planner.search.postopt``) cuts what is left. ``None`` when the recipe gets
stuck (a child no strategy applies to), never an invalid plan on purpose; callers
validate it anyway.
"""

from __future__ import annotations

import itertools
import math

from .generate import (
    HIGH,
    RATE,
    SOCIAL_MAX,
    SOCIAL_MIN,
    TASK_DURATIONS,
    TASK_PLEASURE_RATE,
    Instance,
)

TOL = 1e-9  # the planner's numeric tolerance (planner.task.TOLERANCE)
HELP_GAIN = TASK_DURATIONS["kid_give"] * 0.005  # what a help adds to each of P, A, D
HELP_CAP = round(1 - HELP_GAIN, 6)  # a helper's P, A and D must be at most this
TARGET = 1e-4  # a repair lifts pleasure to at least this


def _ceil_ms(x: float) -> float:
    return math.ceil(x * 1000.0 - 1e-6) / 1000.0


def _high(v: float) -> bool:
    return v - HIGH >= -TOL


def handover_plan(inst: Instance) -> str | None:
    """The shortest of the recipe's variants (module doc), in IPC format, or None.

    A help lifts its helper's pleasure by 0.3, which only saves repairs while pleasure is
    still to be lost: a help at the end of the plan saves the pickup's drift and a move,
    little else. So the first ``direct`` toys are handed over at their own waypoint as
    soon as they are classified (a move more each, the help early), and with ``carry``
    the first toy of each box's tour is handed over where it stands and carried along
    the tour (the help early, no move more); every split, with and without, is tried.
    """
    best = None
    for direct, carry in itertools.product(range(len(inst.toys) + 1), (False, True)):
        text = _variant(inst, direct, carry)
        if text is None:
            continue
        # the same recipe again with each child's repairs in fewer, longer actions: the
        # first pass says how much pleasure each child gets in all
        given = _repairs(text)
        for candidate in (text, _variant(inst, direct, carry, lump=given)):
            if candidate is not None:
                key = (_makespan(candidate), len(candidate.splitlines()))
                if best is None or key[0] < best[0][0] - 1e-9 or (key[0] < best[0][0] + 1e-6 and key[1] < best[0][1]):
                    best = (key, candidate)
    return None if best is None else best[1]


def _repairs(text: str) -> dict[str, float]:
    """Pleasure each child gets from the 0.02-a-second repairs of a plan (sadness, distress)."""
    out: dict[str, float] = {}
    for line in text.splitlines():
        if "(improve-sadness " in line or "(improve-distress " in line:
            c = line.split("(", 1)[1].split(")", 1)[0].split()[1]
            out[c] = out.get(c, 0.0) + RATE["++"] * float(line.rsplit("[", 1)[1].rstrip("]"))
    return out


def _makespan(text: str) -> float:
    end = 0.0
    for line in text.splitlines():
        t, rest = line.split(":", 1)
        end = max(end, float(t) + float(rest.rsplit("[", 1)[1].rstrip("]")))
    return end


def _variant(inst: Instance, direct: int, carry: bool = False, lump: dict | None = None) -> str | None:
    """One plan of the recipe: the first ``direct`` toys handed over where they stand,
    ``carry``: each box's first toy of the tour too, carried along (``handover_plan``).
    ``lump``: pleasure per child to give by sadness and distress repairs in all; each such
    repair then gives what is left of it (up to pleasure 0.4 and 30 s), not just enough."""
    left = dict(lump or {})
    pad = {c: list(v) for c, v in inst.children.items()}
    lines: list[str] = []
    clock = [0.0]
    drift_left = [TASK_PLEASURE_RATE * sum(TASK_DURATIONS[n] for n in ("move", "classify", "pickup", "tidy"))
                  * len(inst.toys)]

    def emit(text: str, duration: float) -> None:
        lines.append(f"{clock[0]:.3f}: {text} [{duration:.3f}]")
        clock[0] = round(clock[0] + duration + 0.001, 6)

    def repair_one(c: str) -> bool:
        p, a, d = pad[c]
        need = TARGET - p
        if _high(d):
            if _high(a):  # distress: arousal falls as fast as pleasure rises; keep it >= 0
                name, rate = "improve-distress", RATE["++"]
                cap = math.floor((a - 1e-6) / RATE["--"] * 1000.0) / 1000.0
            else:
                name, rate, cap = "improve-sadness", RATE["++"], SOCIAL_MAX
        elif not _high(a):  # boredom: to dominance 0.5 at most, then the faster strategies
            name, rate = "improve-boredom", RATE["+"]
            cap = max(SOCIAL_MIN, _ceil_ms((HIGH - d) / RATE["+"]))
        else:
            return False  # low dominance, high arousal, low pleasure: no strategy applies
        if p - 0.4 > TOL:
            return False  # the improve strategies need pleasure <= 0.4 (a lazy repair never sees this)
        if name != "improve-boredom" and left.get(c, 0.0) > need:
            need = min(left[c], 0.4 - p)  # the improve strategies need pleasure <= 0.4 next time
        dur = min(max(SOCIAL_MIN, _ceil_ms(need / rate)), cap, SOCIAL_MAX)
        if dur < SOCIAL_MIN:
            return False
        emit(f"({name} {c})", dur)
        if name != "improve-boredom" and c in left:
            left[c] -= rate * dur
        if name == "improve-distress":
            pad[c] = [p + rate * dur, a - RATE["--"] * dur, d]
        elif name == "improve-sadness":
            pad[c] = [p + rate * dur, a, d]
        else:
            pad[c] = [p + rate * dur, a + rate * dur, d + rate * dur]
        return True

    def repair() -> bool:
        for c in pad:
            for _ in range(64):
                if pad[c][0] >= -TOL:
                    break
                if not repair_one(c):
                    return False
            if pad[c][0] < -TOL:
                return False
        return True

    def task(text: str, name: str) -> bool:
        if not repair():
            return False
        emit(text, TASK_DURATIONS[name])
        if name != "kid_give":
            loss = TASK_PLEASURE_RATE * TASK_DURATIONS[name]
            drift_left[0] -= loss
            for v in pad.values():
                v[0] -= loss
        return True

    def eligible(c: str) -> bool:
        return all(v - HELP_CAP <= TOL for v in pad[c])

    def capacity() -> int:
        """Helps the children can still give, judged by arousal and dominance (both only
        rise by a help; pleasure is kept near 0)."""
        n = 0
        for _, a, d in pad.values():
            top = max(a, d)
            if top - HELP_CAP <= TOL:
                n += int((HELP_CAP - top + TOL) / HELP_GAIN) + 1
        return n

    def helper() -> str | None:
        kids = [c for c in pad if eligible(c)]
        if not kids:
            return None
        # the child that needs pleasure most; a bored one (low dominance) first
        return max(kids, key=lambda c: (not _high(pad[c][2]), drift_left[0] - pad[c][0]))

    here, visited = "kenny_wp", 0
    boxes: list[str] = []
    for toy in inst.toys:
        if inst.goal[toy] not in boxes:
            boxes.append(inst.goal[toy])

    def hand_over(pending: list[str], box: str) -> bool:
        """Each pending toy brought by a child and tidied into ``box`` (the robot is there)."""
        for toy in list(pending):
            c = helper()
            if c is None:
                return True  # left for a fetch
            if not task(f"(kid_give {c} kenny {toy} {box}_wp {toy}_wp)", "kid_give"):
                return False
            pad[c] = [v + HELP_GAIN for v in pad[c]]
            if not task(f"(tidy kenny {toy} {box} {box}_wp)", "tidy"):
                return False
            pending.remove(toy)
        return True

    def sort_box(box: str) -> bool:
        """The toys of one box: classified, handed over or fetched, tidied."""
        nonlocal here, visited
        bwp = f"{box}_wp"
        pending: list[str] = []
        carried = None  # a toy handed over where it stood, carried along the tour

        def unload() -> bool:
            """To the box: the carried toy tidied, the pending ones handed over."""
            nonlocal here, carried
            if here != bwp:
                if not task(f"(move kenny {here} {bwp})", "move"):
                    return False
                here = bwp
            if carried is not None:
                if not task(f"(tidy kenny {carried} {box} {bwp})", "tidy"):
                    return False
                carried = None
            return hand_over(pending, box)

        for toy in [t for t in inst.toys if inst.goal[t] == box]:
            if carried is not None and capacity() <= len(pending) and not unload():
                return False  # this toy is for the robot to fetch: its gripper must be free
            if not task(f"(move kenny {here} {toy}_wp)", "move"):
                return False
            here = f"{toy}_wp"
            if not task(f"(classify kenny {toy} {here})", "classify"):
                return False
            visited += 1
            if visited <= direct and not pending and carried is None:  # handed over here and now
                c = helper()
                if c is None:
                    ok = task(f"(pickup kenny {toy} {here})", "pickup")
                else:
                    ok = task(f"(kid_give {c} kenny {toy} {here} {here})", "kid_give")
                    pad[c] = [v + HELP_GAIN for v in pad[c]]
                if not (ok and task(f"(move kenny {here} {bwp})", "move")
                        and task(f"(tidy kenny {toy} {box} {bwp})", "tidy")):
                    return False
                here = bwp
                continue
            if carry and carried is None and not pending and capacity() > 0 and helper() is not None:
                c = helper()  # the tour's first help now, not at the box: carried along
                if not task(f"(kid_give {c} kenny {toy} {here} {here})", "kid_give"):
                    return False
                pad[c] = [v + HELP_GAIN for v in pad[c]]
                carried = toy
                continue
            if capacity() > len(pending):
                pending.append(toy)
                continue
            if not (task(f"(pickup kenny {toy} {here})", "pickup")
                    and task(f"(move kenny {here} {bwp})", "move")
                    and task(f"(tidy kenny {toy} {box} {bwp})", "tidy")):
                return False
            here = bwp
            if not hand_over(pending, box):
                return False
        if (pending or carried is not None) and not unload():
            return False
        for toy in list(pending):  # nobody could bring it after all: fetch it
            if not (task(f"(move kenny {here} {toy}_wp)", "move")
                    and task(f"(pickup kenny {toy} {toy}_wp)", "pickup")
                    and task(f"(move kenny {toy}_wp {bwp})", "move")
                    and task(f"(tidy kenny {toy} {box} {bwp})", "tidy")):
                return False
            here = bwp
        return True

    for box in boxes:
        if not sort_box(box):
            return None
    return "\n".join(lines) + "\n"
