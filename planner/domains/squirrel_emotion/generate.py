"""Domains and problems of the emotion-aware toy-sorting task, the paper's and larger ones.

The domain depends on the children: the paper declares them as constants
(``c1 c2 c3``) and every task action requires *every* child's pleasure, arousal
and dominance to be non-negative. POPF has no ``forall`` in conditions (our
parser has), so those conditions are written once per child; the domain for
N children is rendered here, and ``domain.pddl`` beside this file is exactly
``domain_text(3)``. See README.md for every modelling decision.

``python -m planner.domains.squirrel_emotion.generate --toys 12 --children 5 --seed 1 OUT``
writes ``OUT/domain.pddl`` and ``OUT/problem.pddl``; ``--unsolvable`` makes one
whose goal cannot be reached (a goal box that stands nowhere).

``--continuous`` renders the variant with continuous PAD dynamics (README,
"Continuous PAD dynamics"): pleasure and arousal drift at a rate while children
wait and while task actions run, social actions change their child at a rate over
their duration, and a timed initial literal ends the session at ``--session``
seconds; the goal is ``--sort`` toys in their boxes (default: all).
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Durations of the task actions (seconds), as in the paper's plan.
TASK_DURATIONS = {"move": 10, "classify": 60, "pickup": 60, "tidy": 30, "kid_give": 60}
#: Every task action lowers every child's pleasure by this much per second.
TASK_PLEASURE_RATE = 0.002
#: A social action lasts between these bounds; the planner picks the duration.
SOCIAL_MIN, SOCIAL_MAX = 1, 30
#: Table 2's symbols as rates per second of a social action.
RATE = {"+": 0.01, "++": 0.02, "-": 0.01, "--": 0.02}
#: The level that separates "low" from "high" (the fragment's own threshold).
HIGH = 0.5

#: Continuous variant: while a task action runs, every child's arousal falls at this rate
#: (pleasure at TASK_PLEASURE_RATE); while a social action runs, the children it does not
#: attend wait, and both fall at WAIT_RATE per second.
TASK_AROUSAL_RATE = 0.001
WAIT_RATE = 0.001
#: Continuous variant: seconds of session per toy when --session is not given (a toy's
#: five task actions take 170 s).
SESSION_PER_TOY = 220

PAPER_CHILDREN = {"c1": (0.4, 0.4, 0.45), "c2": (1.0, 1.0, 1.0), "c3": (0.83, 0.98, 0.6)}


def child_names(n: int) -> list[str]:
    return [f"c{i}" for i in range(1, n + 1)]


def _nonnegative(children: list[str]) -> str:
    lines = []
    for c in children:
        lines.append(f"\t\t(at start (>= (pleasure {c}) 0)) (at start (>= (arousal {c}) 0)) "
                     f"(at start (>= (dominance {c}) 0))")
    return "\n".join(lines)


def _drift(continuous: bool = False) -> str:
    if continuous:
        return (f"\t\t(forall (?k - child) (decrease (pleasure ?k) (* #t {TASK_PLEASURE_RATE})))\n"
                f"\t\t(forall (?k - child) (decrease (arousal ?k) (* #t {TASK_AROUSAL_RATE})))")
    return (f"\t\t(forall (?k - child) (at end (decrease (pleasure ?k) "
            f"(* ?duration {TASK_PLEASURE_RATE}))))")


def _session(continuous: bool) -> str:
    return "\n\t\t(over all (session_open))" if continuous else ""


def _busy() -> str:
    return "\t\t(at start (not (not_busy)))\n\t\t(at end (not_busy))"


def _task(name: str, params: str, conditions: str, effects: str, children: list[str],
          drift: bool = True, continuous: bool = False) -> str:
    return f"""
(:durative-action {name}
	:parameters ({params})
	:duration (= ?duration {TASK_DURATIONS[name]})
	:condition (and
{conditions}
		(at start (not_busy)){_session(continuous)}
		; a task action waits until no child's state is negative (paper, Sec. 4.1)
{_nonnegative(children)}
	)
	:effect (and
{_busy()}
{effects}{chr(10) + _drift(continuous) if drift else ""}
	)
)
"""


# Table 1 as conditions on one child ?c: "high" is >= 0.5, "low" is < 0.5.
def _low(f: str) -> str:
    return f"(at start (< ({f} ?c) {HIGH}))"


def _high(f: str) -> str:
    return f"(at start (>= ({f} ?c) {HIGH}))"


EMOTION = {
    "distress": [_low("pleasure"), _high("arousal"), _high("dominance")],
    "sadness": [_low("pleasure"), _low("arousal"), _high("dominance")],
    "boredom": [_low("pleasure"), _low("arousal"), _low("dominance")],
    "happiness": [_high("pleasure"), _high("dominance")],
    # our reading: content but withdrawn -- pleasure high, arousal low (any dominance)
    "introvert": [_high("pleasure"), _low("arousal")],
}


@dataclass(frozen=True)
class Social:
    """One non-zero cell row of Table 2: a strategy applied to an emotion."""

    strategy: str
    emotion: str
    effects: tuple[tuple[str, str], ...]  # (fluent, symbol)
    bounds: tuple[str, ...] = ()  # extra at-start conditions keeping values in [-1, 1]
    invariants: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"{self.strategy}-{self.emotion}"


SOCIAL = (
    Social("accommodate", "distress", (("pleasure", "+"), ("arousal", "--")),
           invariants=("(over all (< (pleasure ?c) 1))", "(over all (> (arousal ?c) 0))")),
    Social("improve", "distress", (("pleasure", "++"), ("arousal", "--")),
           bounds=("(at start (<= (pleasure ?c) 0.4))",),
           invariants=("(over all (< (pleasure ?c) 1))", "(over all (> (arousal ?c) 0))")),
    Social("accommodate", "sadness", (("pleasure", "+"),)),
    Social("improve", "sadness", (("pleasure", "++"),),
           bounds=("(at start (<= (pleasure ?c) 0.4))",)),
    Social("improve", "boredom", (("pleasure", "+"), ("arousal", "+"), ("dominance", "+"))),
    Social("maintain", "happiness", (("arousal", "-"),),
           bounds=("(at start (>= (arousal ?c) -0.7))",)),
    Social("improve", "introvert", (("arousal", "+"),)),
)


def _signed(sym: str) -> float:
    return RATE[sym] if "+" in sym else -RATE[sym]


def _social_duration(duration: float | None) -> str:
    if duration is None:
        return f"(and (>= ?duration {SOCIAL_MIN}) (<= ?duration {SOCIAL_MAX}))"
    return f"(= ?duration {duration:g})"


def _social(a: Social, continuous: bool = False, duration: float | None = None) -> str:
    conds = "\n".join(f"\t\t{c}" for c in (*EMOTION[a.emotion], *a.bounds, *a.invariants))
    effs = []
    if continuous:
        # every child waits (drifts), but the one attended: its change is the strategy's alone
        rates = {"pleasure": WAIT_RATE, "arousal": WAIT_RATE, "dominance": 0.0}
        for fluent in ("pleasure", "arousal"):
            effs.append(f"\t\t(forall (?k - child) (decrease ({fluent} ?k) (* #t {WAIT_RATE})))")
        change = dict.fromkeys(rates, 0.0) | {f: _signed(sym) for f, sym in a.effects}
        for fluent in ("pleasure", "arousal", "dominance"):
            r = round(change[fluent] + rates[fluent], 6)
            if r:
                op = "increase" if r > 0 else "decrease"
                effs.append(f"\t\t({op} ({fluent} ?c) (* #t {abs(r):g}))")
        conds += "\n\t\t(over all (session_open))"
    else:
        for fluent, sym in a.effects:
            op = "increase" if "+" in sym else "decrease"
            effs.append(f"\t\t(at end ({op} ({fluent} ?c) (* ?duration {RATE[sym]})))")
    return f"""
(:durative-action {a.name}
	:parameters (?c - child)
	:duration {_social_duration(duration)}
	:condition (and
{conds}
		(at start (not_busy))
	)
	:effect (and
{_busy()}
{chr(10).join(effs)}
	)
)
"""


def domain_text(n_children: int = 3, continuous: bool = False, social_duration: float | None = None) -> str:
    """The domain for children c1..cN (N >= 1); N = 3 is the paper's.

    ``continuous``: the variant with continuous PAD dynamics and a session end.
    ``social_duration``: every social action lasts exactly this long (the ground POPF
    and OPTIC handle: no choice of duration), instead of 1-30 s.
    """
    if n_children < 1:
        raise ValueError("at least one child")
    kids = child_names(n_children)
    gain = TASK_DURATIONS["kid_give"] * 0.005
    c = continuous
    variant = "\n;; Continuous PAD dynamics (#t) and a session that a timed literal ends." if c else ""
    name = "squirrel_emotion_continuous" if c else "squirrel_emotion"
    extra_req = " :continuous-effects :timed-initial-literals" if c else ""
    extra_pred = "\n\t(session_open)\n\t(goal_box ?o - object ?b - box)" if c else ""
    extra_func = "\n\t(sorted)" if c else ""
    head = f""";; Emotion-aware toy sorting (Charisi et al.), reconstructed from the paper's
;; fragment and its two tables; generated by generate.py for {n_children} children.
;; Decisions and fixes of the fragment: README.md beside this file.{variant}
(define (domain {name})
(:requirements :typing :durative-actions :duration-inequalities :fluents :conditional-effects{extra_req})
(:types robot child waypoint box object)
(:constants {" ".join(kids)} - child)
(:predicates
	(robot_at ?v - robot ?wp - waypoint)
	(object_at ?o - object ?wp - waypoint)
	(box_at ?b - box ?wp - waypoint)
	(classified ?o - object)
	(in_box ?b - box ?o - object)
	(holding ?v - robot ?o - object)
	(gripper_empty ?v - robot)
	(not_busy){extra_pred}
)
(:functions
	(pleasure ?c - child)
	(arousal ?c - child)
	(dominance ?c - child){extra_func}
)
"""
    parts = [head, ";; ---- social strategies (Table 2, non-zero cells), on one child ----"]
    parts += [_social(a, c, social_duration) for a in SOCIAL]
    parts.append(";; ---- task actions: they lower every child's pleasure ----")
    parts.append(_task(
        "move", "?v - robot ?from ?to - waypoint",
        "\t\t(at start (robot_at ?v ?from))",
        "\t\t(at start (not (robot_at ?v ?from)))\n\t\t(at end (robot_at ?v ?to))", kids, continuous=c))
    parts.append(_task(
        "classify", "?v - robot ?o - object ?wp - waypoint",
        "\t\t(over all (robot_at ?v ?wp))\n\t\t(at start (object_at ?o ?wp))",
        "\t\t(at end (classified ?o))", kids, continuous=c))
    parts.append(_task(
        "pickup", "?v - robot ?o - object ?wp - waypoint",
        "\t\t(over all (robot_at ?v ?wp))\n\t\t(at start (object_at ?o ?wp))\n"
        "\t\t(at start (gripper_empty ?v))",
        "\t\t(at start (not (object_at ?o ?wp)))\n\t\t(at start (not (gripper_empty ?v)))\n"
        "\t\t(at end (holding ?v ?o))", kids, continuous=c))
    parts.append(_task(
        "tidy", "?v - robot ?o - object ?b - box ?wp - waypoint",
        "\t\t(over all (robot_at ?v ?wp))\n\t\t(at start (box_at ?b ?wp))\n"
        "\t\t(at start (holding ?v ?o))\n\t\t(at start (classified ?o))"
        + ("\n\t\t(at start (goal_box ?o ?b))" if c else ""),
        "\t\t(at start (not (holding ?v ?o)))\n\t\t(at end (in_box ?b ?o))\n"
        "\t\t(at end (gripper_empty ?v))" + ("\n\t\t(at end (increase (sorted) 1))" if c else ""),
        kids, continuous=c))
    bound = round(1 - gain, 6)
    parts.append(_task(
        "kid_give", "?c - child ?v - robot ?o - object ?robot_wp ?object_wp - waypoint",
        "\t\t(over all (robot_at ?v ?robot_wp))\n\t\t(at start (gripper_empty ?v))\n"
        "\t\t(at start (object_at ?o ?object_wp))\n"
        f"\t\t; the helper gains {gain:g} in each dimension: stay within [-1, 1]\n"
        f"\t\t(at start (<= (pleasure ?c) {bound:g})) (at start (<= (arousal ?c) {bound:g}))"
        f" (at start (<= (dominance ?c) {bound:g}))",
        "\t\t(at start (not (gripper_empty ?v)))\n\t\t(at end (holding ?v ?o))\n"
        "\t\t(at start (not (object_at ?o ?object_wp)))\n"
        + ("".join(f"\t\t(increase ({f} ?c) (* #t 0.005))" + ("\n" if f != "dominance" else "")
                   for f in ("pleasure", "arousal", "dominance")) if c else
           "\t\t(at end (increase (pleasure ?c) (* ?duration 0.005)))\n"
           "\t\t(at end (increase (arousal ?c) (* ?duration 0.005)))\n"
           "\t\t(at end (increase (dominance ?c) (* ?duration 0.005)))"), kids, drift=False, continuous=c))
    parts.append(")\n")
    return "\n".join(parts)


def problem_text(name: str, toys: list[str], boxes: list[str], goal: dict[str, str],
                 children: dict[str, tuple[float, float, float]],
                 box_places: dict[str, str] | None = None, metric: bool = False,
                 session_end: float | None = None, at_least: int | None = None) -> str:
    """A problem: each toy at its own waypoint, each box at its own, the robot at kenny_wp.

    ``box_places`` maps a box to its waypoint; a box left out stands nowhere.
    ``session_end`` makes the continuous variant's problem: the session closes then
    (a timed initial literal) and the goal is ``at_least`` toys (default all) sorted,
    each into its own goal box.
    """
    continuous = session_end is not None
    box_places = {b: f"{b}_wp" for b in boxes} if box_places is None else box_places
    wps = ["kenny_wp", *(f"{t}_wp" for t in toys), *(f"{b}_wp" for b in boxes)]
    domain_name = "squirrel_emotion_continuous" if continuous else "squirrel_emotion"
    lines = [f"(define (problem {name})", f"(:domain {domain_name})", "(:objects",
             f"\t{' '.join(toys)} - object", f"\t{' '.join(boxes)} - box", "\tkenny - robot",
             f"\t{' '.join(wps)} - waypoint", ")", "(:init", "\t(not_busy)",
             "\t(robot_at kenny kenny_wp)", "\t(gripper_empty kenny)"]
    lines += [f"\t(box_at {b} {w})" for b, w in box_places.items()]
    lines += [f"\t(object_at {t} {t}_wp)" for t in toys]
    if continuous:
        lines += [f"\t(goal_box {t} {goal[t]})" for t in toys]
        lines += ["\t(= (sorted) 0)", "\t(session_open)",
                  f"\t(at {session_end:g} (not (session_open)))  ; the play session ends"]
    for c, (p, a, d) in children.items():
        lines += ["", f"\t(= (pleasure {c}) {p:g})", f"\t(= (arousal {c}) {a:g})",
                  f"\t(= (dominance {c}) {d:g})"]
    if continuous and at_least is not None and at_least < len(toys):  # the planner picks which
        lines += [")", f"(:goal (>= (sorted) {at_least}))"]
    else:
        lines += [")", "(:goal (and"]
        lines += [f"\t(in_box {goal[t]} {t})" for t in toys]
        lines.append("))")
    if metric:
        lines.append("(:metric minimize (total-time))")
    lines.append(")")
    return "\n".join(lines) + "\n"


def paper_problem_text() -> str:
    """The paper's problem (Fig. 1): 3 toys, one box, c1 c2 c3 with its PAD values."""
    toys = ["toy1", "toy2", "toy3"]
    return problem_text("squirrel_emotion_problem", toys, ["box1"], dict.fromkeys(toys, "box1"),
                        PAPER_CHILDREN)


def _level(rng: random.Random, lo: float, hi: float) -> float:
    """A value in [lo, hi] on a 0.01 grid, never exactly the 0.5 threshold."""
    while True:
        v = round(rng.uniform(lo, hi), 2)
        if v != HIGH:
            return v


def random_child(rng: random.Random) -> tuple[float, float, float]:
    """A child from which the task can always go on (README, 'solvable by construction').

    All three values are non-negative and either dominance is high, or dominance is
    at least arousal; those are kept by every repair the argument needs.
    """
    p, a, d = _level(rng, 0, 1), _level(rng, 0, 1), _level(rng, 0, 1)
    if d < HIGH and a > d:
        a, d = d, a  # now dominance > arousal (and possibly high)
    return p, a, d


def generate(toys: int, children: int, boxes: int = 1, seed: int = 0,
             unsolvable: bool = False, continuous: bool = False, session: float | None = None,
             at_least: int | None = None, social_duration: float | None = None) -> tuple[str, str]:
    """(domain text, problem text) of a random instance; solvable unless ``unsolvable``.

    ``continuous``: the variant with continuous PAD dynamics, a session that ends at
    ``session`` seconds (default SESSION_PER_TOY per toy) and ``at_least`` toys to sort;
    it is not solvable by construction (README).
    """
    inst = instance(toys, children, boxes, seed, unsolvable)
    tag = ("u" if unsolvable else "s") + ("_cont" if continuous else "")
    name = f"squirrel_t{toys}_c{children}_b{boxes}_s{seed}_{tag}"
    end = (session if session is not None else SESSION_PER_TOY * toys) if continuous else None
    return domain_text(children, continuous, social_duration), problem_text(name, inst.toys, inst.boxes, inst.goal,
                                                           inst.children, inst.box_places,
                                                           session_end=end, at_least=at_least)


@dataclass
class Instance:
    """The parameters of a generated problem, enough to rebuild its texts and a witness plan."""

    toys: list[str]
    boxes: list[str]
    goal: dict[str, str]
    children: dict[str, tuple[float, float, float]]
    box_places: dict[str, str]


def instance(toys: int, children: int, boxes: int = 1, seed: int = 0,
             unsolvable: bool = False) -> Instance:
    if toys < 1 or boxes < 1 or children < 1:
        raise ValueError("need at least one toy, one box and one child")
    rng = random.Random(seed)
    toy_names = [f"toy{i}" for i in range(1, toys + 1)]
    box_names = [f"box{i}" for i in range(1, boxes + 1)]
    goal = {t: rng.choice(box_names) for t in toy_names}
    kids = {c: random_child(rng) for c in child_names(children)}
    places = {b: f"{b}_wp" for b in box_names}
    if unsolvable:
        del places[goal[toy_names[-1]]]  # the last toy's box stands nowhere: tidy never applies
    return Instance(toy_names, box_names, goal, kids, places)


def witness_plan(inst: Instance) -> str:
    """The constructive plan of README's solvability argument, in IPC format.

    Toy after toy: move, classify, pickup, move, tidy; before each task action every
    child with negative pleasure is repaired by the strategy its emotion allows
    (improve-distress, improve-sadness or improve-boredom), just long enough.
    """
    pad = {c: list(v) for c, v in inst.children.items()}
    lines: list[str] = []
    t = 0.0

    def emit(text: str, duration: float) -> None:
        nonlocal t
        lines.append(f"{t:.3f}: {text} [{duration:.3f}]")
        t = round(t + duration + 0.001, 6)

    def repair() -> None:
        for c, (p, a, d) in pad.items():
            if p >= 0.0005:
                continue
            need = 0.01 - p  # lift pleasure to 0.01, above VAL's slack
            if d >= HIGH:
                # a float a hair below 0.5 is exactly 0.5: distress (>= 0.5), not sadness (< 0.5)
                distress = a >= HIGH - 1e-9
                name = "improve-distress" if distress else "improve-sadness"
                dur = max(SOCIAL_MIN, math.ceil(need / RATE["++"]))
                pad[c] = [p + RATE["++"] * dur, a - (RATE["--"] * dur if distress else 0), d]
            else:
                name, dur = "improve-boredom", max(SOCIAL_MIN, math.ceil(need / RATE["+"]))
                pad[c] = [p + 0.01 * dur, a + 0.01 * dur, d + 0.01 * dur]
            emit(f"({name} {c})", dur)

    def task(text: str, name: str) -> None:
        repair()
        emit(text, TASK_DURATIONS[name])
        for v in pad.values():
            v[0] -= TASK_PLEASURE_RATE * TASK_DURATIONS[name]

    here = "kenny_wp"
    for toy in inst.toys:
        box = inst.goal[toy]
        task(f"(move kenny {here} {toy}_wp)", "move")
        task(f"(classify kenny {toy} {toy}_wp)", "classify")
        task(f"(pickup kenny {toy} {toy}_wp)", "pickup")
        task(f"(move kenny {toy}_wp {box}_wp)", "move")
        task(f"(tidy kenny {toy} {box} {box}_wp)", "tidy")
        here = f"{box}_wp"
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="squirrel-generate", description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder for domain.pddl and problem.pddl")
    ap.add_argument("--toys", type=int, default=3)
    ap.add_argument("--children", type=int, default=3)
    ap.add_argument("--boxes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--unsolvable", action="store_true", help="a goal box that stands nowhere")
    ap.add_argument("--paper", action="store_true", help="write the paper's domain and problem")
    ap.add_argument("--social-duration", type=float, metavar="S",
                    help="every social action lasts exactly S seconds (e.g. 25-30; no witness then)")
    ap.add_argument("--witness", action="store_true",
                    help="also write witness.plan, the constructive plan (README)")
    ap.add_argument("--handover", action="store_true",
                    help="also write handover.plan, the shorter recipe in which children hand toys over")
    ap.add_argument("--continuous", action="store_true",
                    help="continuous PAD dynamics and a session end (README, 'Continuous PAD dynamics')")
    ap.add_argument("--session", type=float, help=f"with --continuous: seconds until the session ends "
                    f"(default {SESSION_PER_TOY} per toy)")
    ap.add_argument("--sort", type=int, help="with --continuous: toys to sort (default all)")
    args = ap.parse_args(argv)
    if (args.session is not None or args.sort is not None) and not args.continuous:
        ap.error("--session and --sort need --continuous")
    if (args.witness or args.handover) and args.social_duration is not None:
        ap.error("--witness and --handover repair with free durations; no plan for --social-duration")
    if args.continuous and (args.paper or args.witness or args.handover):
        ap.error("--continuous has no paper problem and no witness or handover plan")
    if args.paper:
        domain, problem = domain_text(3), paper_problem_text()
        toys = ["toy1", "toy2", "toy3"]
        inst = Instance(toys, ["box1"], dict.fromkeys(toys, "box1"), PAPER_CHILDREN, {"box1": "box1_wp"})
    else:
        domain, problem = generate(args.toys, args.children, args.boxes, args.seed, args.unsolvable,
                                   args.continuous, args.session, args.sort,
                                   social_duration=args.social_duration)
        inst = instance(args.toys, args.children, args.boxes, args.seed, args.unsolvable)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "domain.pddl").write_text(domain, encoding="utf-8")
    (args.out / "problem.pddl").write_text(problem, encoding="utf-8")
    if args.witness:
        (args.out / "witness.plan").write_text(witness_plan(inst), encoding="utf-8")
    if args.handover:
        from .handover import handover_plan  # it builds on this module's constants

        text = handover_plan(inst)
        if text is None:
            print(f"{args.out}: the handover recipe finds no plan for this problem", file=sys.stderr)
            return 1
        (args.out / "handover.plan").write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
