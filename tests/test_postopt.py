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


def _setup():
    domain = parse_domain(DOMAIN, "d")
    problem = parse_problem(PROBLEM, "p", domain)
    return domain, problem, ground(domain, problem)


def _polish(task, text: str, seconds: float = 5.0):
    seq = sorted(happenings_of(task, parse_ipc(text)), key=lambda h: (h.time, h.kind != "end"))
    polisher = Polisher(task, task.init_atoms, task.init_values)
    return polisher.improve(seq, time.monotonic() + seconds)


def _steps(task, seq):
    return [(task.actions[h.action].name, round(h.duration, 3)) for h in seq if h.kind == "start"]


def test_overlong_comfort_is_cut_to_what_the_next_condition_needs():
    # the move leaves pleasure at -0.05; store needs >= 0: cheer for 2.5 s is enough, not 30
    domain, problem, task = _setup()
    text = ("0.000: (move kenny home w1) [10.000]\n10.001: (cheer c1) [30.000]\n"
            "40.002: (store kenny t1 w1) [5.000]\n")
    assert validate(domain, problem, text).valid
    makespan, seq = _polish(task, text)
    assert _steps(task, seq) == [("move", 10.0), ("cheer", 2.5), ("store", 5.0)]
    assert abs(makespan - 17.502) < 1e-6


def test_detour_is_eliminated_and_a_broken_move_replaced():
    # home -> w2 -> w1: the move to w2 does nothing useful; w2 -> w1 becomes home -> w1
    domain, problem, task = _setup()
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
    domain, problem, task = _setup()
    text = ("0.000: (soothe c1) [20.000]\n20.001: (move kenny home w1) [10.000]\n"
            "30.002: (store kenny t1 w1) [5.000]\n")
    assert validate(domain, problem, text).valid
    makespan, seq = _polish(task, text)
    assert [n for n, _ in _steps(task, seq)] == ["cheer", "move", "store"]
    assert _steps(task, seq)[0][1] == 2.5  # and no longer than the move's drop needs
    assert abs(makespan - 17.502) < 1e-6


def test_incumbent_is_the_floor_and_a_bad_one_is_ignored():
    domain, problem, task = _setup()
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

    domain, problem, task = _setup()
    text = ("0.000: (move kenny home w1) [10.000]\n10.001: (cheer c1) [30.000]\n"
            "40.002: (store kenny t1 w1) [5.000]\n")
    seq = sorted(happenings_of(task, parse_ipc(text)), key=lambda h: (h.time, h.kind != "end"))
    polisher = Polisher(task, task.init_atoms, task.init_values)
    makespan, _ = polisher.evaluate(polisher.draft(seq))
    assert abs(makespan - 45.002) < 1e-6  # the store's end, not its start
    got = polish(task, seq, time.monotonic() + 5.0)
    assert abs(got[0] - 17.502) < 1e-6
    patient = Polisher(task, task.init_atoms, task.init_values).improve(
        seq, time.monotonic() + 5.0, patience=5.0)
    assert abs(patient[0] - 17.502) < 1e-6
