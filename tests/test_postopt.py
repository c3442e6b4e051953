"""Schedule post-optimisation: each move makes a valid plan strictly shorter, and stays valid."""

from __future__ import annotations

import time

from planner.ground import ground
from planner.pddl import parse_domain, parse_problem
from planner.plan import parse_ipc
from planner.search import plan
from planner.search.postopt import Polisher
from planner.search.schedule import happenings_of
from planner.validate import validate

DOMAIN = """
(define (domain comfort_bot)
 (:requirements :typing :durative-actions :duration-inequalities :numeric-fluents)
 (:types robot child waypoint toy)
 (:constants c1 - child)
 (:predicates (robot_at ?r - robot ?w - waypoint) (toy_at ?t - toy ?w - waypoint)
              (stored ?t - toy) (not_busy))
 (:functions (pleasure ?c - child))
 (:durative-action move
  :parameters (?r - robot ?from ?to - waypoint)
  :duration (= ?duration 10)
  :condition (and (at start (robot_at ?r ?from)) (at start (not_busy)) (at start (>= (pleasure c1) 0)))
  :effect (and (at start (not (robot_at ?r ?from))) (at end (robot_at ?r ?to))
               (at start (not (not_busy))) (at end (not_busy))
               (at end (decrease (pleasure c1) 0.1))))
 (:durative-action store
  :parameters (?r - robot ?t - toy ?w - waypoint)
  :duration (= ?duration 5)
  :condition (and (over all (robot_at ?r ?w)) (at start (toy_at ?t ?w)) (at start (not_busy))
                  (at start (>= (pleasure c1) 0)))
  :effect (and (at start (not (toy_at ?t ?w))) (at end (stored ?t))
               (at start (not (not_busy))) (at end (not_busy))
               (at end (decrease (pleasure c1) 0.1))))
 (:durative-action soothe
  :parameters (?c - child)
  :duration (and (>= ?duration 1) (<= ?duration 30))
  :condition (and (at start (not_busy)) (at start (< (pleasure ?c) 0.5)))
  :effect (and (at start (not (not_busy))) (at end (not_busy))
               (at end (increase (pleasure ?c) (* ?duration 0.01)))))
 (:durative-action cheer
  :parameters (?c - child)
  :duration (and (>= ?duration 1) (<= ?duration 30))
  :condition (and (at start (not_busy)) (at start (<= (pleasure ?c) 0.2)))
  :effect (and (at start (not (not_busy))) (at end (not_busy))
               (at end (increase (pleasure ?c) (* ?duration 0.02))))))
"""
PROBLEM = """
(define (problem one_toy) (:domain comfort_bot)
 (:objects kenny - robot home w1 w2 - waypoint t1 - toy)
 (:init (robot_at kenny home) (not_busy) (toy_at t1 w1) (= (pleasure c1) 0.05))
 (:goal (stored t1)))
"""


# move to the toy, cheer 30 s (far longer than store's pleasure condition needs), store
CHEER_PLAN = ("0.000: (move kenny home w1) [10.000]\n10.001: (cheer c1) [30.000]\n"
              "40.002: (store kenny t1 w1) [5.000]\n")


def _grounded(domain_text: str = DOMAIN, problem_text: str = PROBLEM):
    """(domain, problem, task) of a domain and problem text (by default the ones above)."""
    domain = parse_domain(domain_text, "d")
    problem = parse_problem(problem_text, "p", domain)
    return domain, problem, ground(domain, problem)



def _polish(task, text: str, seconds: float = 5.0):
    seq = sorted(happenings_of(task, parse_ipc(text)), key=lambda h: (h.time, h.kind != "end"))
    polisher = Polisher(task, task.init_atoms, task.init_values)
    return polisher.improve(seq, time.monotonic() + seconds)


def _steps(task, seq):
    return [(task.actions[h.action].name, round(h.duration, 3)) for h in seq if h.kind == "start"]


def test_overlong_comfort_is_cut_to_what_the_next_condition_needs():
    # the move leaves pleasure at -0.05; store needs >= 0: cheer for 2.5 s is enough, not 30
    domain, problem, task = _grounded()
    text = CHEER_PLAN
    assert validate(domain, problem, text).valid
    makespan, seq = _polish(task, text)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 2.5), ("store", 5.0)]
    assert abs(makespan - 17.502) < 1e-6


def test_detour_is_eliminated_and_a_broken_move_replaced():
    # home -> w2 -> w1: the move to w2 does nothing useful; w2 -> w1 becomes home -> w1
    domain, problem, task = _grounded()
    text = ("0.000: (move kenny home w2) [10.000]\n10.001: (cheer c1) [10.000]\n"
            "20.002: (move kenny w2 w1) [10.000]\n30.003: (cheer c1) [10.000]\n"
            "40.004: (store kenny t1 w1) [5.000]\n")
    assert validate(domain, problem, text).valid
    makespan, seq = _polish(task, text)
    names = [n for n, _ in _steps(task, seq)]
    assert names.count("move") == 1 and names.count("cheer") == 1
    plan_text = "".join(f"{h.time:.3f}: {task.actions[h.action].label()} [{h.duration:.3f}]\n"
                        for h in seq if h.kind == "start")
    result = validate(domain, problem, plan_text)
    assert result.valid and abs(result.makespan - makespan) < 1e-6 and makespan < 20


def test_slow_strategy_gives_way_to_a_faster_one():
    # soothe (0.01/s) for 20 s gives what cheer (0.02/s) gives in 10 s
    domain, problem, task = _grounded()
    text = ("0.000: (soothe c1) [20.000]\n20.001: (move kenny home w1) [10.000]\n"
            "30.002: (store kenny t1 w1) [5.000]\n")
    assert validate(domain, problem, text).valid
    makespan, seq = _polish(task, text)
    assert [n for n, _ in _steps(task, seq)] == ["cheer", "move", "store"]
    assert _steps(task, seq)[0][1] == 2.5  # and no longer than the move's drop needs
    assert abs(makespan - 17.502) < 1e-6


def test_incumbent_is_the_floor_and_a_bad_one_is_ignored():
    domain, problem, task = _grounded()
    good = parse_ipc("0.000: (soothe c1) [30.000]\n30.001: (move kenny home w1) [10.000]\n"
                     "40.002: (store kenny t1 w1) [5.000]\n")
    p = plan(task, time_limit=5.0, anytime=True, patience=1.0, incumbent=good)
    assert p.stats["incumbent"].startswith("makespan 45.002")
    assert p.makespan <= 45.002 and validate(domain, problem, p.to_ipc()).valid
    bad = parse_ipc("0.000: (store kenny t1 w1) [5.000]\n")  # the robot is not at w1
    p = plan(task, time_limit=5.0, anytime=True, patience=1.0, incumbent=bad)
    assert p.stats["incumbent"].startswith("rejected")
    assert validate(domain, problem, p.to_ipc()).valid


def test_paper_problem_anytime_is_no_worse_than_before():
    from pathlib import Path

    from planner.pddl import load
    here = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"
    domain, problem = load(str(here / "domain.pddl"), str(here / "problem.pddl"))
    p = plan(ground(domain, problem), time_limit=20.0, anytime=True, patience=2.0)
    result = validate(domain, problem, p.to_ipc())
    assert result.valid and result.makespan <= 536.016 + 1e-6


def test_mid_execution_anytime_plan_is_valid_with_the_running_action():
    # cut the paper's plan with an action running; the polished rest, after the executed
    # prefix, is one valid plan, starts no earlier than the cut and repeats nothing running
    from pathlib import Path

    from planner.pddl import load
    from planner.plan import Plan
    from planner.state import State

    here = Path(__file__).resolve().parent.parent / "planner" / "domains" / "squirrel_emotion"
    domain, problem = load(str(here / "domain.pddl"), str(here / "problem.pddl"))
    task = ground(domain, problem)
    first = plan(task, time_limit=5.0)
    cut = first.makespan * 0.3
    started = [s for s in sorted(first.steps, key=lambda s: s.time) if s.time <= cut]
    state = State.initial(task)
    for s in started:
        state = state.advance(task, s.time).start(task, s.name, s.args, s.duration, s.time)
    state = state.advance(task, cut)
    assert state.running
    rest = plan(task, state=state, time_limit=10.0, anytime=True, patience=1.0)
    assert all(s.time >= cut - 1e-9 for s in rest.steps)
    result = validate(domain, problem, Plan(started + list(rest.steps)).to_ipc())
    assert result.valid and result.makespan <= first.makespan + 1e-6


def test_evaluate_polish_and_patience_agree_on_the_overlong_comfort():
    from planner.search.postopt import polish

    domain, problem, task = _grounded()
    text = CHEER_PLAN
    seq = sorted(happenings_of(task, parse_ipc(text)), key=lambda h: (h.time, h.kind != "end"))
    polisher = Polisher(task, task.init_atoms, task.init_values)
    makespan, _ = polisher.evaluate(polisher.draft(seq))
    assert abs(makespan - 45.002) < 1e-6  # the store's end, not its start
    got = polish(task, seq, time.monotonic() + 5.0)
    assert abs(got[0] - 17.502) < 1e-6
    patient = Polisher(task, task.init_atoms, task.init_values).improve(
        seq, time.monotonic() + 5.0, patience=5.0)
    assert abs(patient[0] - 17.502) < 1e-6


def _seq(task, text: str):
    return sorted(happenings_of(task, parse_ipc(text)), key=lambda h: (h.time, h.kind != "end"))


def test_the_checked_shrink_halves_a_cut_until_the_plan_holds():
    # the slow path alone: cheer's cut from 30 s to its bound of 1 s breaks store's
    # (>= pleasure 0); half that cut (to 15.5 s) holds, and is taken at once
    _, _, task = _grounded()
    text = CHEER_PLAN
    polisher = Polisher(task, task.init_atoms, task.init_values)
    draft = polisher.draft(_seq(task, text))
    before = [list(o) for o in draft.occs]
    shorter, (makespan, seq) = polisher._shrink_checked(draft, 45.002, time.monotonic() + 60.0)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 15.5), ("store", 5.0)]
    assert abs(makespan - 30.502) < 1e-6
    assert [d for _, d in shorter.occs] == [10.0, 15.5, 5.0]
    assert draft.occs == before  # the draft given is left as it was
    # nothing shorter than the makespan it must beat: no result
    assert polisher._shrink_checked(draft, 30.0, time.monotonic() + 60.0) is None


STRICT = DOMAIN.replace("(at start (toy_at ?t ?w)) (at start (not_busy))\n"
                        "                  (at start (>= (pleasure c1) 0))",
                        "(at start (toy_at ?t ?w)) (at start (not_busy))\n"
                        "                  (at start (> (pleasure c1) 0))")


def test_a_strict_condition_is_kept_just_past_its_threshold():
    # store needs pleasure > 0 (strict); after the move it is -0.05, so cheer (0.02/s) must
    # run more than 2.5 s: 2.501 s, the least on the 1 ms grid
    assert STRICT != DOMAIN
    d, p, task = _grounded(STRICT)
    text = CHEER_PLAN
    assert validate(d, p, text).valid
    polisher = Polisher(task, task.init_atoms, task.init_values)
    # one shrink, by the linearised margins: 2.501 at once, checked once
    _, (makespan, seq) = polisher.shrink(polisher.draft(_seq(task, text)), 45.002,
                                         time.monotonic() + 60.0)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 2.501), ("store", 5.0)]
    assert abs(makespan - 17.503) < 1e-6 and polisher.checks == 1
    makespan, seq = polisher.improve(_seq(task, text), time.monotonic() + 60.0)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 2.501), ("store", 5.0)]
    assert abs(makespan - 17.503) < 1e-6


# cheer gives a fixed 0.04 and then 0.02/s; nothing but the numeric goal to reach
HEADSTART = DOMAIN.replace("(increase (pleasure ?c) (* ?duration 0.02))",
                          "(increase (pleasure ?c) (+ 0.04 (* ?duration 0.02)))")
CALM = """(define (problem calm) (:domain comfort_bot) (:objects kenny - robot)
 (:init (not_busy) (= (pleasure c1) 0.0)) (:goal (>= (pleasure c1) 0.2)))"""


def test_a_numeric_role_goes_to_a_faster_strategy_at_the_duration_its_rate_needs():
    # soothe 20 s gives 0.2; cheer gives it in (0.2 - 0.04) / 0.02 = 8 s. The substitute's
    # duration comes from cheer's rate alone (0.02/s, its fixed part aside): 10 s, which
    # the shrink then cuts to 8. The state holds nothing but cheer's own precondition.
    assert HEADSTART != DOMAIN
    d, p, task = _grounded(HEADSTART, CALM)
    text = "0.000: (soothe c1) [20.000]\n"
    assert validate(d, p, text).valid
    makespan, seq = Polisher(task, task.init_atoms, task.init_values).improve(
        _seq(task, text), time.monotonic() + 60.0)
    assert _steps(task, seq) == [("cheer", 8.0)]
    assert abs(makespan - 8.0) < 1e-6


class _Pick:
    """A stand-in for the kick's random source: the occurrence, duration and option named."""

    def __init__(self, occ: int, option: int):
        self.occ, self.option = occ, option

    def randrange(self, n):
        return self.occ

    def uniform(self, lo, hi):
        return hi

    def choice(self, options):
        return options[self.option]


def test_a_kick_repairs_the_later_step_it_breaks():
    # cheer set to its longest (30 s) leaves pleasure at 0.55: the soothe after it
    # (pleasure < 0.5) cannot start and is dropped; the rest is a valid, longer plan
    domain, problem, task = _grounded()
    text = ("0.000: (move kenny home w1) [10.000]\n10.001: (cheer c1) [5.000]\n"
            "15.002: (soothe c1) [10.000]\n25.003: (store kenny t1 w1) [5.000]\n")
    assert validate(domain, problem, text).valid
    polisher = Polisher(task, task.init_atoms, task.init_values)
    got = polisher.kick(_seq(task, text), _Pick(occ=1, option=-1))  # the random duration
    assert got is not None
    makespan, seq = got
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 30.0), ("store", 5.0)]
    assert abs(makespan - 45.002) < 1e-6
    plan_text = "".join(f"{h.time:.3f}: {task.actions[h.action].label()} [{h.duration:.3f}]\n"
                        for h in seq if h.kind == "start")
    assert validate(domain, problem, plan_text).valid


def test_patience_is_time_passed_so_a_clock_that_stands_still_never_runs_out(monkeypatch):
    # patience 0 on a clock that does not move: no time passes without a gain, so every
    # move is tried until none helps, as with no patience at all (the detour goes, 17.502)
    from types import SimpleNamespace

    from planner.search import postopt

    _, _, task = _grounded()
    text = ("0.000: (move kenny home w2) [10.000]\n10.001: (cheer c1) [10.000]\n"
            "20.002: (move kenny w2 w1) [10.000]\n30.003: (cheer c1) [10.000]\n"
            "40.004: (store kenny t1 w1) [5.000]\n")
    monkeypatch.setattr(postopt, "_time", SimpleNamespace(monotonic=lambda: 0.0))
    makespan, seq = Polisher(task, task.init_atoms, task.init_values).improve(
        _seq(task, text), 1.0, patience=0.0)
    assert _steps(task, seq) == [("cheer", 2.5), ("move", 10.0), ("store", 5.0)]
    assert abs(makespan - 17.502) < 1e-6


def test_a_substitute_that_breaks_a_later_step_comes_with_its_repair():
    # soothe 20 s (0.2) then cheer 1 s (0.06) reach 0.26. Cheer for 10 s in soothe's place
    # gives 0.24: the later cheer (pleasure <= 0.2) can no longer start, so it becomes a
    # soothe of 6 s (0.06 at 0.01/s); 16.001 s instead of 21.001
    goal = CALM.replace("(>= (pleasure c1) 0.2)", "(>= (pleasure c1) 0.26)")
    assert goal != CALM
    d, p, task = _grounded(HEADSTART, goal)
    text = "0.000: (soothe c1) [20.000]\n20.001: (cheer c1) [1.000]\n"
    assert validate(d, p, text).valid
    polisher = Polisher(task, task.init_atoms, task.init_values)
    got = polisher.substitute(polisher.draft(_seq(task, text)), 21.001, time.monotonic() + 60.0)
    assert got is not None
    makespan, seq = got[1]
    assert _steps(task, seq) == [("cheer", 10.0), ("soothe", 6.0)]
    assert abs(makespan - 16.001) < 1e-6


# pat gives a fixed 0.1 however long it lasts
PAT = DOMAIN.rstrip()[:-1] + """
 (:durative-action pat
  :parameters (?c - child)
  :duration (and (>= ?duration 1) (<= ?duration 30))
  :condition (at start (not_busy))
  :effect (and (at start (not (not_busy))) (at end (not_busy))
               (at end (increase (pleasure ?c) 0.1)))))
"""


def test_a_role_is_transferred_only_to_an_action_whose_change_grows_with_its_duration():
    goal = CALM.replace("(>= (pleasure c1) 0.2)", "(>= (pleasure c1) 0.1)")
    assert goal != CALM
    d, p, task = _grounded(PAT, goal)
    polisher = Polisher(task, task.init_atoms, task.init_values)
    # soothe's 0.05 goes to cheer (0.02/s): 2.5 s more cheer, no soothe
    text = "0.000: (soothe c1) [5.000]\n5.001: (cheer c1) [5.000]\n"
    assert validate(d, p, text).valid
    got = polisher.transfer(polisher.draft(_seq(task, text)), 10.001, time.monotonic() + 60.0)
    assert got is not None and _steps(task, got[1][1]) == [("cheer", 7.5)]
    assert abs(got[1][0] - 7.5) < 1e-6
    # pat's change does not grow with its duration: nothing can be moved onto it, and the
    # soothe's role (not faster than pat's fixed 0.1 in 5 s) is not moved onto soothe either
    text = "0.000: (pat c1) [5.000]\n5.001: (soothe c1) [10.000]\n"
    assert validate(d, p, text).valid
    assert polisher.transfer(polisher.draft(_seq(task, text)), 15.001, time.monotonic() + 60.0) is None


# cheer's gain grows with the square of its duration: 0.001 * d^2
QUAD = DOMAIN.replace("(increase (pleasure ?c) (* ?duration 0.02))",
                      "(increase (pleasure ?c) (* 0.001 (* ?duration ?duration)))")


def test_a_shrink_cuts_again_from_its_first_cut_where_the_effect_is_not_linear():
    # store needs pleasure >= 0, -0.05 after the move. The first pass reads the slope at
    # 30 s (0.059/s, the last second's gain) and cuts to 15.594 s; the second reads it
    # there (0.030188/s, margin 0.193173) and cuts to 9.196 s: one shrink, two checks
    assert QUAD != DOMAIN
    d, p, task = _grounded(QUAD)
    text = CHEER_PLAN
    assert validate(d, p, text).valid
    polisher = Polisher(task, task.init_atoms, task.init_values)
    _, (makespan, seq) = polisher.shrink(polisher.draft(_seq(task, text)), 45.002,
                                         time.monotonic() + 60.0)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 9.196), ("store", 5.0)]
    assert abs(makespan - 24.198) < 1e-6 and polisher.checks == 2
